//! `deixis eval`: the paper's measures over sessions.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Session files, or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Print the evaluation as JSON.
    #[arg(long)]
    json: bool,
    /// The clock that orders each session's messages into its trials: `receive` (the
    /// recorder's) or `corrected` (each message's own stamp less its host's measured offset).
    #[arg(long, default_value = "receive", value_name = "receive|corrected")]
    clock: deixis_replay::clock::ClockMode,
    /// Also write a self-contained HTML report with plots.
    #[arg(long, value_name = "REPORT.html")]
    html: Option<PathBuf>,
}

pub fn run(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    if let Some(path) = &args.html {
        // Checked before the evaluation, which can take a while.
        anyhow::ensure!(
            !path.is_dir(),
            "--html {}: is a folder; give the report's file name (REPORT.html)",
            path.display()
        );
    }
    let files = super::replay::session_files(&args.inputs)?;
    let e = deixis_replay::eval::evaluate_by(&files, args.clock)?;
    if e.trials.is_empty() {
        // An empty table that exits 0 reads as "evaluated, nothing failed".
        anyhow::bail!(
            "{}: no trials in {} session files (a recording without `study/trial` events has nothing to evaluate)",
            args.inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            files.len()
        );
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&e)?);
    } else {
        print!("{}", deixis_replay::eval::table(&e));
    }
    if let Some(path) = &args.html {
        let title = format!(
            "deixis evaluation: {}",
            args.inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
        std::fs::write(path, deixis_replay::eval::html(&e, &title))
            .map_err(|err| anyhow::anyhow!("--html {}: {err}", path.display()))?;
        eprintln!("report: {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
