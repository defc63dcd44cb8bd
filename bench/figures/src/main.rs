//! `deixis-figures [--check]`: make every figure the documents quote from bench/results
//! (`just figures`); with `--check`, change nothing and fail when one is stale.

use std::path::Path;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut check = false;
    for arg in std::env::args().skip(1) {
        match arg.as_str() {
            "--check" => check = true,
            "-h" | "--help" => {
                println!("usage: deixis-figures [--check]\nMakes every figure in {} from bench/results; --check changes nothing and fails when one is stale.", deixis_figures::DOCUMENTS.join(", "));
                return ExitCode::SUCCESS;
            }
            other => {
                eprintln!("error: unknown argument `{other}` (usage: deixis-figures [--check])");
                return ExitCode::from(2);
            }
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("bench/figures sits two folders inside the repository");
    match deixis_figures::run(root, check) {
        Ok(changed) if changed.is_empty() => {
            println!("figures: every document agrees with bench/results");
            ExitCode::SUCCESS
        }
        Ok(changed) => {
            println!("figures: made again in {}", changed.join(", "));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
