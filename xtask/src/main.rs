//! `cargo x RECIPE [ARGS]`: the Justfile's recipes through cargo alone.
//!
//! A machine with only the Rust toolchain has no `just`; this installs it once
//! (`cargo install just --locked`, from crates.io) and then runs `just RECIPE [ARGS]` in the
//! repository, with just's exit status. The Justfile stays the one place the recipes live.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let just = match find_just().map_or_else(install_just, Ok) {
        Ok(just) => just,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    match Command::new(&just).args(&args).current_dir(&root).status() {
        Ok(status) => match status.code() {
            Some(0) => ExitCode::SUCCESS,
            Some(code) => ExitCode::from(u8::try_from(code).unwrap_or(1)),
            // Ended by a signal (Ctrl-C): the shell's convention is 128 + the signal.
            None => ExitCode::from(130),
        },
        Err(e) => {
            eprintln!("error: could not run {}: {e}", just.display());
            ExitCode::FAILURE
        }
    }
}

/// `just` on PATH, or where `cargo install` puts it.
fn find_just() -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect())
        .unwrap_or_default();
    dirs.extend(cargo_bin());
    dirs.into_iter()
        .map(|d| d.join("just"))
        .find(|p| p.is_file())
}

fn cargo_bin() -> Option<PathBuf> {
    std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")))
        .map(|home| home.join("bin"))
}

fn install_just() -> Result<PathBuf, String> {
    eprintln!("xtask: `just` is not installed; installing it once with `cargo install just --locked` (about 2 minutes on 2 cores)");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args(["install", "just", "--locked"])
        .status()
        .map_err(|e| format!("could not run cargo install just: {e}"))?;
    if !status.success() {
        return Err(format!(
            "`cargo install just --locked` failed ({status}); install just by hand and run `just` instead"
        ));
    }
    find_just().ok_or_else(|| {
        "`cargo install just` succeeded but no `just` is on PATH or in ~/.cargo/bin".to_string()
    })
}
