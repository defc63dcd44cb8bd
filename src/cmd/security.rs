//! `deixis certs` and `deixis acl`: a lab's certificate authority, certificates and password
//! files, and the access control its routers enforce.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use deixis_lab::{security, Lab};

#[derive(Args, Debug)]
pub struct CertsArgs {
    /// The lab file: a certificate for each of its routers, hosts and agents and the
    /// experimenter (with `[security] passwords = true`, their password files too).
    lab: Option<PathBuf>,
    /// Where to write them (keys and passwords with mode 0600).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// More certificates by name (repeatable), with or without a lab file.
    #[arg(long, value_name = "NAME")]
    name: Vec<String>,
    /// Write password files too (implied by the lab's `[security] passwords = true`).
    #[arg(long)]
    passwords: bool,
    /// Make a new CA even if DIR has one (every certificate must then be handed out again).
    #[arg(long)]
    new_ca: bool,
}

#[derive(Args, Debug)]
pub struct AclArgs {
    /// The lab file.
    lab: PathBuf,
}

pub fn certs(args: &CertsArgs) -> anyhow::Result<ExitCode> {
    let lab = match &args.lab {
        Some(path) => Some(Lab::load(path)?),
        None => None,
    };
    let mut names: Vec<String> = lab.as_ref().map(security::nodes).unwrap_or_default();
    for name in &args.name {
        if !deixis_lab::valid_name(name) {
            anyhow::bail!("--name {name:?}: must be letters, digits, '-' or '_'");
        }
        if !names.contains(name) {
            names.push(name.clone());
        }
    }
    if names.is_empty() {
        anyhow::bail!("nothing to certify: give a lab file or --name");
    }
    let sans = lab.as_ref().map(security::router_sans).unwrap_or_default();
    let passwords = args.passwords
        || lab
            .as_ref()
            .and_then(|l| l.security.as_ref())
            .is_some_and(|s| s.passwords);
    let written = security::make_certs(&args.out, &names, &sans, passwords, args.new_ca)
        .map_err(anyhow::Error::msg)?;
    println!(
        "{} the lab CA in {} (fingerprint {}); certificates for {}{}",
        if written.new_ca { "made" } else { "kept" },
        args.out.display(),
        security::fingerprint(&args.out.join("ca.pem")).map_err(anyhow::Error::msg)?,
        names.join(", "),
        if passwords {
            "; password files and the routers' dictionary routers.pwd"
        } else {
            ""
        }
    );
    println!(
        "copy to each host: ca.pem and the .pem, .key{} of its nodes; keep ca.key off the lab network",
        if passwords { ", .pwd" } else { "" }
    );
    Ok(ExitCode::SUCCESS)
}

pub fn acl(args: &AclArgs) -> anyhow::Result<ExitCode> {
    let lab = Lab::load(&args.lab)?;
    let section = security::access_control(&lab);
    println!("{}", serde_json::to_string_pretty(&section)?);
    if lab.security.as_ref().is_none_or(|s| !s.acl) {
        eprintln!(
            "note: {} has no [security] with acl = true: its routers do not enforce this",
            args.lab.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
