//! `deixis recover`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use super::secs;

#[derive(Args, Debug)]
pub struct RecoverArgs {
    /// The damaged recording.
    input: PathBuf,
    /// Where to write the rebuilt file.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &RecoverArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.input != args.out,
        "--out must differ from the input {}",
        args.input.display()
    );
    let report = deixis_recordings::recover(&args.input, &args.out)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let span = match (report.start_ns, report.end_ns) {
            (Some(a), Some(b)) => format!("{} s ({a} .. {b})", secs(b - a)),
            _ => "nothing".into(),
        };
        let state = if report.input_complete {
            "the input was complete"
        } else {
            "the input was cut short"
        };
        println!(
            "saved {} messages, {} metadata, {} attachments spanning {span} into {} ({state}{})",
            report.messages,
            report.metadata,
            report.attachments,
            args.out.display(),
            report
                .stopped_because
                .as_ref()
                .map(|r| format!("; stopped at: {r}"))
                .unwrap_or_default()
        );
    }
    Ok(ExitCode::SUCCESS)
}
