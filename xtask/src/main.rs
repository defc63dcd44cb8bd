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
    let mut command = Command::new(&just);
    command.args(&args).current_dir(&root);
    // `cargo run` gave this process its package's variables (CARGO_MANIFEST_DIR,
    // CARGO_PKG_NAME, ...). Build scripts that watch them (ring, aws-lc-sys, rustix) would see
    // other values than under a plain `just` and rebuild half the tree each time one is used
    // after the other, so the recipes get the environment the user had.
    for (name, _) in std::env::vars_os() {
        if name.to_str().is_some_and(set_by_cargo_run) {
            command.env_remove(&name);
        }
    }
    match command.status() {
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

/// The variables `cargo run` sets for the binary it runs.
fn set_by_cargo_run(name: &str) -> bool {
    name == "CARGO"
        || name.starts_with("CARGO_PKG_")
        || name.starts_with("CARGO_MANIFEST_")
        || matches!(
            name,
            "CARGO_CRATE_NAME" | "CARGO_BIN_NAME" | "CARGO_PRIMARY_PACKAGE"
        )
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
    eprintln!("xtask: `just` is not installed; installing it once with `cargo install just --locked` (a few minutes on 2 cores)");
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

#[cfg(test)]
mod tests {
    use super::set_by_cargo_run;

    #[test]
    fn the_users_cargo_settings_stay_and_cargo_runs_own_go() {
        for name in ["CARGO_HOME", "CARGO_TARGET_DIR", "CARGO_TERM_COLOR", "PATH"] {
            assert!(!set_by_cargo_run(name), "{name}");
        }
        for name in [
            "CARGO",
            "CARGO_MANIFEST_DIR",
            "CARGO_PKG_NAME",
            "CARGO_PKG_VERSION_MAJOR",
        ] {
            assert!(set_by_cargo_run(name), "{name}");
        }
    }

    /// README: `cargo x demo` builds only the CLI it runs, not the tests' and benchmarks'
    /// targets.
    #[test]
    fn the_demo_builds_the_cli_alone() {
        let justfile = include_str!("../../Justfile");
        let recipe = |name: &str| {
            let head = format!("\n{name}:");
            let at = justfile
                .find(&head)
                .unwrap_or_else(|| panic!("no recipe {name}"))
                + 1;
            let body = &justfile[at..];
            body[..body.find("\n\n").unwrap_or(body.len())].to_string()
        };
        let demo = recipe("demo");
        assert!(demo.starts_with("demo: build-cli\n"), "{demo}");
        let cli = recipe("build-cli");
        assert!(cli.contains("cargo build -p deixis --bin deixis"), "{cli}");
        assert!(
            !cli.contains("--all-targets") && !cli.contains("--workspace"),
            "{cli}"
        );
    }
}
