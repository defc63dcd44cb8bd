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
    quiet_on_closed_stdout();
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

/// `deixis info FILE | head`: once the reader has gone, printing fails with a broken pipe,
/// which std reports as a panic. Exit quietly instead, with the status a shell gives a process
/// that SIGPIPE ended (128 + 13); every other panic goes to the default hook.
fn quiet_on_closed_stdout() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if message.starts_with("failed printing to stdout") && message.contains("Broken pipe") {
            std::process::exit(141);
        }
        default(info);
    }));
}
