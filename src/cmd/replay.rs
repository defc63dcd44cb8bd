//! `deixis replay`: re-run recorded sessions through swapped components; diff and check.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use deixis_replay::{replay_all, Swaps};

static SWAP_HELP: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
    format!(
        "Run a component anew with another implementation (one per flag; everything downstream runs anew too): {}",
        deixis_replay::pipeline::SWAPPABLE
    )
});

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// Session files, or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output folder (one file per session, same names).
    #[arg(long)]
    out: PathBuf,
    /// Run a component anew with another implementation (one per flag; everything downstream
    /// runs anew too).
    #[arg(long = "swap", value_name = "COMPONENT=IMPL", long_help = SWAP_HELP.as_str())]
    swaps: Vec<String>,
    /// The LLM endpoint for `--swap planner=llm` (TOML: base_url, model, api_key_file, api,
    /// temperature, max_tokens, stop, timeout_s, retries).
    #[arg(long, value_name = "FILE")]
    llm: Option<PathBuf>,
    /// The clock that orders the recorded inputs: `receive` (the recorder's, the file's order)
    /// or `corrected` (each message's own stamp less its host's measured clock offset, for
    /// sessions recorded across hosts with `--lab`).
    #[arg(long, default_value = "receive", value_name = "receive|corrected")]
    clock: deixis_replay::clock::ClockMode,
    /// Worker threads (sessions run in parallel; each session is single-threaded); the output
    /// is byte-identical at any count. Default: the machine's cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Exit 1 when a trial that succeeded in the recording fails now.
    #[arg(long)]
    check: bool,
    /// Print the per-trial diff as JSON.
    #[arg(long)]
    json: bool,
}

/// Session files named by the inputs (folders are listed, sorted).
pub(crate) fn session_files(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("{}", input.display()))?
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                .collect();
            found.sort();
            if found.is_empty() {
                anyhow::bail!("{}: no .mcap files in this folder", input.display());
            }
            files.extend(found);
        } else if input.exists() {
            files.push(input.clone());
        } else {
            anyhow::bail!("{}: no such file or folder", input.display());
        }
    }
    Ok(files)
}

fn yes(v: Option<bool>) -> &'static str {
    match v {
        Some(true) => "ok",
        Some(false) => "fail",
        None => "-",
    }
}

pub fn run(args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let mut swaps = Swaps {
        clock: args.clock,
        ..Swaps::default()
    };
    if let Some(path) = &args.llm {
        swaps.llm = Some(deixis_planner::llm::LlmConfig::load(path).map_err(anyhow::Error::msg)?);
    }
    for s in &args.swaps {
        if let Err(e) = swaps.add(s) {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    }
    let files = session_files(&args.inputs)?;
    let diffs = replay_all(
        &files,
        &args.out,
        &swaps,
        threads(args.threads),
        |done, total, d| {
            eprintln!("[{done}/{total}] {}: {} trials", d.session, d.trials.len());
        },
    )?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&diffs)?);
    }
    let (mut regressions, mut improvements, mut changed) = (Vec::new(), Vec::new(), 0);
    for d in &diffs {
        for t in &d.trials {
            if t.program_changed || t.referent_changed || t.outcome_changed {
                changed += 1;
            }
            if t.regressed() {
                regressions.push((d, t));
            } else if t.improved() {
                improvements.push((d, t));
            }
        }
    }
    let trials: usize = diffs.iter().map(|d| d.trials.len()).sum();
    if !args.json {
        for d in &diffs {
            let c = d
                .trials
                .iter()
                .filter(|t| t.program_changed || t.referent_changed || t.outcome_changed)
                .count();
            println!(
                "{}: {} trials, {c} changed -> {}",
                d.session,
                d.trials.len(),
                d.output.display()
            );
            if d.rejected_inputs > 0 {
                eprintln!(
                    "warning: {}: {} recorded inputs did not decode and were not fed to the \
                     components (copied as recorded)",
                    d.input.display(),
                    d.rejected_inputs
                );
            }
            if let Some(first) = &d.first_divergence {
                println!(
                    "  first divergence: {} at {} s, caused by [{}]",
                    first.stream,
                    super::secs(first.stamp_ns),
                    first.causes.join(", ")
                );
            }
        }
        println!(
            "{} sessions, {trials} trials: {changed} changed, {} regressions, {} improvements",
            diffs.len(),
            regressions.len(),
            improvements.len()
        );
        if !regressions.is_empty() || !improvements.is_empty() {
            println!(
                "{:<40} {:>5} {:>9} {:>9}",
                "session trial", "", "recorded", "replayed"
            );
            for (kind, list) in [("regression", &regressions), ("improvement", &improvements)] {
                for (d, t) in list {
                    println!(
                        "{:<40} {:>5} {:>4}/{:<4} {:>4}/{:<4}  {kind}",
                        format!("{} #{}", d.session, t.trial),
                        "",
                        yes(t.recorded.planning_ok),
                        yes(t.recorded.execution_ok),
                        yes(t.replayed.planning_ok),
                        yes(t.replayed.execution_ok)
                    );
                }
            }
        }
    }
    if args.check && !regressions.is_empty() {
        eprintln!(
            "check failed: {} trials that succeeded in the recording fail now",
            regressions.len()
        );
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

/// `--threads`, or the machine's cores; at least one.
fn threads(asked: Option<usize>) -> usize {
    asked
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get))
        .max(1)
}

#[cfg(test)]
mod tests {
    /// README: `--threads` defaults to the machine's cores, and never to none.
    #[test]
    fn threads_default_to_the_cores() {
        let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
        assert_eq!(super::threads(None), cores);
        assert_eq!(super::threads(Some(3)), 3);
        assert_eq!(super::threads(Some(0)), 1);
    }
}
