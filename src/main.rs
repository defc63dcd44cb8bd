//! `deixis`: record, replay and evaluate human-robot interaction studies.
//!
//! A thin binary: parse arguments, call the libraries, print one line per error, map errors to
//! exit codes (0 ok, 1 failure, 2 usage).

mod bus;
mod cmd;
mod config;

use std::process::ExitCode;

use clap::Parser as _;

fn main() -> ExitCode {
    let cli = match cmd::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            if matches!(
                e.kind(),
                clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
            ) {
                print!("{e}");
                return ExitCode::SUCCESS;
            }
            let rendered = e.to_string();
            let first = rendered
                .lines()
                .next()
                .unwrap_or("error: invalid arguments");
            eprintln!("{first} (see `deixis --help`)");
            return ExitCode::from(2);
        }
    };
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            let mut line = format!("error: {e}");
            for cause in e.chain().skip(1) {
                use std::fmt::Write as _;
                let _ = write!(line, ": {cause}");
            }
            eprintln!("{}", line.replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}
