//! `deixis eval`: the paper's measures over sessions, and the HTML report that compares runs.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use deixis_replay::eval::Evaluation;
use deixis_replay::report::Run;

#[derive(Args, Debug)]
#[command(after_help = "Examples:
  deixis eval out/demo/study
  deixis eval out/demo/study --html report.html
  deixis eval --compare recorded=out/demo/study baseline=out/demo/replay-baseline --html compare.html")]
pub struct EvalArgs {
    /// Session files, or folders of them (one run; or use --compare).
    #[arg(required_unless_present = "compare")]
    inputs: Vec<PathBuf>,
    /// Runs to compare, each NAME=DIR (a folder or file of sessions): the first is the
    /// reference the others' changed trials are measured against.
    #[arg(long, num_args = 1.., value_name = "NAME=DIR", conflicts_with = "inputs")]
    compare: Vec<String>,
    /// Print the evaluation as JSON.
    #[arg(long)]
    json: bool,
    /// The clock that orders each session's messages into its trials: `receive` (the
    /// recorder's) or `corrected` (each message's own stamp less its host's measured offset).
    #[arg(long, default_value = "receive", value_name = "receive|corrected")]
    clock: deixis_replay::clock::ClockMode,
    /// Also write a self-contained HTML report: provenance, success per task, condition and
    /// run, N against M with its interval, causes, changed trials, and every trial with its
    /// frame and timeline.
    #[arg(long, value_name = "REPORT.html")]
    html: Option<PathBuf>,
}

/// Refuses what would be pooled by mistake: two sessions of one name or of one participant,
/// task and condition (two runs of P01 in one folder), or sessions of different replays.
fn check_run(name: &str, e: &Evaluation) -> anyhow::Result<()> {
    let mut seen: BTreeMap<String, &std::path::Path> = BTreeMap::new();
    for p in &e.sessions {
        if let Some(first) = seen.insert(p.session.clone(), &p.file) {
            anyhow::bail!(
                "{name}: {} and {} are both session {:?}: two runs of one session would be pooled (compare them with --compare A=DIR B=DIR)",
                first.display(),
                p.file.display(),
                p.session
            );
        }
    }
    let mut who: BTreeMap<(String, String, String), &std::path::Path> = BTreeMap::new();
    for t in &e.trials {
        let key = (t.participant.clone(), t.task.clone(), t.condition.clone());
        if t.participant.is_empty() {
            continue;
        }
        if let Some(first) = who.insert(key, &t.file) {
            if first != t.file {
                anyhow::bail!(
                    "{name}: {} and {} both hold participant {} in {} {}: two runs of one participant would be pooled (compare them with --compare A=DIR B=DIR)",
                    first.display(),
                    t.file.display(),
                    t.participant,
                    t.task,
                    t.condition
                );
            }
        }
    }
    let swap = |p: &deixis_replay::eval::Provenance| {
        p.replay.get("swapped").cloned().unwrap_or_else(|| {
            if p.replay.is_empty() {
                "none (recorded)".into()
            } else {
                "unknown".into()
            }
        })
    };
    if let Some(first) = e.sessions.first() {
        if let Some(other) = e.sessions.iter().find(|p| swap(p) != swap(first)) {
            anyhow::bail!(
                "{name}: {} (replay: {}) and {} (replay: {}) come from different runs; compare them with --compare A=DIR B=DIR",
                first.file.display(),
                swap(first),
                other.file.display(),
                swap(other)
            );
        }
    }
    Ok(())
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
    let mut specs: Vec<(String, Vec<PathBuf>)> = Vec::new();
    if args.compare.is_empty() {
        specs.push(("evaluated".into(), args.inputs.clone()));
    } else {
        for spec in &args.compare {
            let Some((name, dir)) = spec
                .split_once('=')
                .filter(|(n, d)| !n.is_empty() && !d.is_empty())
            else {
                anyhow::bail!("--compare {spec:?}: expected NAME=DIR (recorded=out/study)");
            };
            anyhow::ensure!(
                !specs.iter().any(|(n, _)| n == name),
                "--compare: two runs named {name:?}"
            );
            specs.push((name.to_string(), vec![PathBuf::from(dir)]));
        }
    }
    let mut runs = Vec::new();
    for (name, inputs) in specs {
        let files = super::replay::session_files(&inputs)?;
        let e = deixis_replay::eval::evaluate_by(&files, args.clock)?;
        if e.trials.is_empty() {
            // An empty table that exits 0 reads as "evaluated, nothing failed".
            anyhow::bail!(
                "{}: no trials in {} session files (a recording without `study/trial` events has nothing to evaluate)",
                inputs
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                files.len()
            );
        }
        check_run(&name, &e)?;
        runs.push(Run {
            name,
            inputs,
            evaluation: e,
        });
    }
    if args.json {
        if args.compare.is_empty() {
            println!("{}", serde_json::to_string_pretty(&runs[0].evaluation)?);
        } else {
            let by_name: serde_json::Map<String, serde_json::Value> = runs
                .iter()
                .map(|r| Ok((r.name.clone(), serde_json::to_value(&r.evaluation)?)))
                .collect::<anyhow::Result<_>>()?;
            println!("{}", serde_json::to_string_pretty(&by_name)?);
        }
    } else {
        for (i, run) in runs.iter().enumerate() {
            if runs.len() > 1 {
                println!("== {} ==", run.name);
            }
            print!("{}", deixis_replay::eval::table(&run.evaluation));
            if i > 0 {
                let changed =
                    deixis_replay::report::changed_trials(&runs[0].evaluation, &run.evaluation);
                let regressions = changed.iter().filter(|c| c.2).count();
                println!(
                    "against {}: {} trials changed outcome, {regressions} regressions, {} improvements",
                    runs[0].name,
                    changed.len(),
                    changed.len() - regressions
                );
            }
        }
    }
    if let Some(path) = &args.html {
        let title = format!(
            "deixis evaluation: {}",
            runs.iter()
                .map(|r| {
                    let inputs = r
                        .inputs
                        .iter()
                        .map(|p| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ");
                    if args.compare.is_empty() {
                        inputs
                    } else {
                        format!("{} ({inputs})", r.name)
                    }
                })
                .collect::<Vec<_>>()
                .join(" against ")
        );
        std::fs::write(path, deixis_replay::report::html(&runs, &title, path))
            .map_err(|err| anyhow::anyhow!("--html {}: {err}", path.display()))?;
        eprintln!("report: {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
