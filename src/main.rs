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
            eprintln!("{}", usage_error_line(&e.to_string()));
            return ExitCode::from(2);
        }
    };
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            let mut line = format!("error: {e}");
            for cause in e.chain().skip(1) {
                // An error whose message already ends in its source's (`{path}: {source}`)
                // says it once.
                let cause = cause.to_string();
                if !line.contains(&cause) {
                    line.push_str(": ");
                    line.push_str(&cause);
                }
            }
            eprintln!("{line}");
            ExitCode::FAILURE
        }
    }
}

/// Clap's whole message on one line: what is wrong, the arguments it concerns, the values
/// that are valid and its "did you mean" tip, without the usage block; and the help of the
/// subcommand concerned (`deixis replay --help`) named at the end.
fn usage_error_line(rendered: &str) -> String {
    let mut what = String::new();
    for line in rendered.lines().map(str::trim) {
        if line.starts_with("Usage:") {
            break;
        }
        if line.is_empty() || line.starts_with("For more information") {
            continue;
        }
        if !what.is_empty() {
            what.push_str(if line.starts_with("tip:") { "; " } else { " " });
        }
        what.push_str(line);
    }
    if what.is_empty() {
        what.push_str("error: invalid arguments");
    }
    format!("{what} (see `{} --help`)", subcommand_path())
}

/// The subcommand the command line names (`deixis agent panda`), as far as it goes.
fn subcommand_path() -> String {
    use clap::CommandFactory as _;
    let mut command = cmd::Cli::command();
    let mut path = vec!["deixis".to_string()];
    for arg in std::env::args().skip(1) {
        if arg.starts_with('-') {
            continue;
        }
        let Some(sub) = command.find_subcommand(&arg).cloned() else {
            break;
        };
        path.push(sub.get_name().to_string());
        command = sub;
    }
    path.join(" ")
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
