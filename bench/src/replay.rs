//! Replay (`just bench-replay`): the default study generated once with the whole pipeline,
//! then re-run through `planner=rules`; the ratio of virtual to wall time, and the re-run's
//! peak memory.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use deixis_grounding::referent::Method;

use crate::util::{peak_rss, write_result};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct ReplayBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/replay.json")]
    out: PathBuf,
    /// Study config (the default study when omitted).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Worker threads for the re-run.
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

/// Runs this benchmark and writes its result to `args.out`.
pub fn run(args: &ReplayBenchArgs) -> anyhow::Result<()> {
    let text = match &args.config {
        Some(p) => std::fs::read_to_string(p)?,
        None => deixis_participant::study::DEFAULT_STUDY.to_string(),
    };
    let config = deixis_participant::StudyConfig::parse(&text, "study")?;
    let dir = std::env::temp_dir().join(format!("deixis-bench-replay-{}", std::process::id()));
    let recorded = dir.join("recorded");
    let start = Instant::now();
    let extra = |scene: &deixis_participant::Scene| {
        deixis_replay::pipeline::components(scene, deixis_replay::PlannerImpl::Rules, Method::Paper)
    };
    let report =
        deixis_participant::generate_with(&config, &text, &recorded, &extra, &mut |d, t, s| {
            eprintln!("bench replay: generated [{d}/{t}] {}", s.session);
        })?;
    let generate_s = start.elapsed().as_secs_f64();
    let virtual_s: f64 = report.sessions.iter().map(|s| s.duration_s).sum();
    let files: Vec<PathBuf> = report.sessions.iter().map(|s| s.path.clone()).collect();
    let bytes: u64 = files
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let mut swaps = deixis_replay::Swaps::default();
    swaps.add("planner=rules").map_err(|e| anyhow::anyhow!(e))?;
    // Peak memory of the re-run alone: reset this process's high-water mark (Linux: writing
    // 5 to clear_refs), then read VmHWM after.
    let rss_before = peak_rss(std::process::id());
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let start = Instant::now();
    let diffs = deixis_replay::replay_all(
        &files,
        &dir.join("replayed"),
        &swaps,
        args.threads,
        |_, _, _| {},
    )?;
    let replay_s = start.elapsed().as_secs_f64();
    let replay_peak_rss = peak_rss(std::process::id());
    let changed: usize = diffs
        .iter()
        .flat_map(|d| &d.trials)
        .filter(|t| t.program_changed || t.outcome_changed)
        .count();
    let _ = std::fs::remove_dir_all(&dir);
    let result = serde_json::json!({
        "command": "just bench-replay",
        "profile": if cfg!(debug_assertions) { "debug" } else { "release" },
        "sessions": files.len(),
        "bytes": bytes,
        "virtual_s": virtual_s,
        "generate_with_pipeline_s": generate_s,
        "replay_planner_rules_s": replay_s,
        "replay_threads": args.threads,
        "realtime_factor": virtual_s / replay_s,
        "trials_changed": changed,
        "generate_peak_rss_mb": rss_before.map(|b| b as f64 / 1e6),
        "replay_peak_rss_mb": if reset { replay_peak_rss.map(|b| b as f64 / 1e6) } else { None },
    });
    write_result(&args.out, &result)
}
