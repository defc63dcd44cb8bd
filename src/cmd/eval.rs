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
}

pub fn run(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    let files = super::replay::session_files(&args.inputs)?;
    let e = deixis_replay::eval::evaluate(&files)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&e)?);
    } else {
        print!("{}", deixis_replay::eval::table(&e));
    }
    Ok(ExitCode::SUCCESS)
}
