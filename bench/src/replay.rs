//! Replay (`just bench-replay`): the default study generated once with the whole pipeline,
//! then re-run through `planner=rules`; the ratio of virtual to wall time, and the re-run's
//! peak memory; the same re-run with the files' data-section CRCs as written and with them
//! unstated (so each copied image chunk is decompressed to be checked), in alternating rounds.
//! Then memory against a session's length: a one-minute session and a
//! one-hour one (the same protocol, more targets), each re-run by `deixis replay` in a
//! process of its own, its memory sampled.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use deixis_grounding::referent::Method;

use crate::util::{median, peak_rss, write_result};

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
    /// Leave out the memory measure (a one-minute and a one-hour session).
    #[arg(long)]
    skip_memory: bool,
    /// Rounds of the chunk-check comparison (0 leaves it out).
    #[arg(long, default_value_t = 3)]
    check_rounds: usize,
}

/// Writes each file's data-section CRC as it was written (`stated`) or as 0 (unstated).
fn set_data_crc(files: &[(PathBuf, usize, [u8; 4])], stated: bool) -> anyhow::Result<()> {
    use std::io::{Seek, SeekFrom, Write};
    for (path, at, crc) in files {
        let mut f = std::fs::OpenOptions::new().write(true).open(path)?;
        f.seek(SeekFrom::Start(*at as u64))?;
        f.write_all(if stated { crc } else { &[0; 4] })?;
        f.sync_data()?;
    }
    Ok(())
}

/// The re-run of `files` with their data-section CRCs as written (checked once per file)
/// against the same files with the CRC zeroed, so every copied image chunk is decompressed
/// and checked against its own CRC: `rounds` alternating rounds, medians.
fn chunk_check_cost(
    files: &[PathBuf],
    dir: &std::path::Path,
    swaps: &deixis_replay::Swaps,
    threads: usize,
    rounds: usize,
) -> anyhow::Result<serde_json::Value> {
    let mut crcs = Vec::new();
    for path in files {
        let file = deixis_recordings::MappedFile::open(path)?;
        let bytes = file.bytes();
        let at = deixis_recordings::data_end_at(bytes)
            .ok_or_else(|| anyhow::anyhow!("{}: no Data End record", path.display()))?
            + deixis_recordings::DATA_END_RECORD
            - 4;
        let mut crc = [0; 4];
        crc.copy_from_slice(&bytes[at..at + 4]);
        crcs.push((path.clone(), at, crc));
    }
    let (mut stated, mut unstated) = (Vec::new(), Vec::new());
    let run = |crc: bool| -> anyhow::Result<f64> {
        set_data_crc(&crcs, crc)?;
        let out = dir.join("checked");
        let start = Instant::now();
        deixis_replay::replay_all(files, &out, swaps, threads, |_, _, _| {})?;
        let s = start.elapsed().as_secs_f64();
        let _ = std::fs::remove_dir_all(&out);
        Ok(s)
    };
    for round in 0..rounds {
        eprintln!("bench replay: chunk check, round {round}");
        stated.push(run(true)?);
        unstated.push(run(false)?);
    }
    set_data_crc(&crcs, true)?;
    let (a, b) = (median(&stated), median(&unstated));
    Ok(serde_json::json!({
        "what": "the same re-run (--swap planner=rules) with the files' data-section CRCs as written (one CRC pass per file, image chunks copied unchecked) against the same files with the CRC zeroed (each copied image chunk decompressed and checked), alternating rounds",
        "rounds": rounds,
        "crc_stated_s": stated,
        "crc_zeroed_s": unstated,
        "crc_stated_median_s": a,
        "crc_zeroed_median_s": b,
        "speedup": b / a,
    }))
}

/// The memory measure's study: one person opening drawers with pointing, recorded without
/// the robot (so the re-run runs grounding, planner and Panda anew on every frame), 3 cameras
/// at 160 x 120 and 15 Hz (an hour at 320 x 240 would take 10 GB of disk twice). The person
/// waits `wait_s` for the robot in each trial; without one, every trial fails and is tried
/// again, up to `attempts` times. One target, one attempt, 57 s: a minute. The 16 drawers of
/// the highlighted area, 3 attempts, 75 s: about an hour.
fn memory_study(targets: u32, attempts: u32, wait_s: f64) -> String {
    format!(
        "name = \"memory\"\nseed = 7\nparticipants = 1\nnative_speakers = 1\n\
         tasks = [\"open_drawers\"]\nconditions = [\"N\"]\ntargets_per_task = {targets}\n\
         max_trials_per_target = {attempts}\nresponse_timeout_s = {wait_s:.1}\n\
         [cameras]\nwidth = 160\nheight = 120\nrate_hz = 15.0\n\
         [speech]\nasr_error_native = 0.0\nasr_error_non_native = 0.0\n\
         [pointing]\nstd_deg_min = 0.5\nstd_deg_max = 2.0\nvague_fraction = 0.3\n"
    )
}

/// Re-runs a one-minute session and a one-hour one through `planner=rules` in a
/// `deixis replay` process each: its memory beside the session's length.
fn memory_by_length(dir: &std::path::Path) -> anyhow::Result<serde_json::Value> {
    let deixis = crate::util::deixis_exe()?;
    let mut rows = Vec::new();
    for (trials, attempts, wait_s) in [(1, 1, 57.0), (16, 3, 75.0)] {
        let text = memory_study(trials, attempts, wait_s);
        let config = deixis_participant::StudyConfig::parse(&text, "memory study")?;
        let recorded = dir.join(format!("memory-{trials}"));
        let report = deixis_participant::generate_with(
            &config,
            &text,
            &recorded,
            &|_| Vec::new(),
            &mut |_, _, _| {},
        )?;
        let session = report
            .sessions
            .first()
            .ok_or_else(|| anyhow::anyhow!("the memory study made no session"))?;
        let bytes = std::fs::metadata(&session.path)?.len();
        let out = dir.join(format!("memory-{trials}-replayed"));
        let start = Instant::now();
        let peak = crate::util::run_sampling_memory(
            std::process::Command::new(&deixis)
                .arg("replay")
                .arg(&session.path)
                .args(["--swap", "planner=rules", "--threads", "1", "--out"])
                .arg(&out),
        )?;
        let seconds = start.elapsed().as_secs_f64();
        eprintln!(
            "bench replay: {:.0} s session, {bytes} B: re-run peak {} KiB, anonymous {} KiB, in {seconds:.1} s",
            session.duration_s, peak.hwm_kib, peak.anon_kib
        );
        rows.push(serde_json::json!({
            "trials": session.trials,
            "session_s": session.duration_s,
            "messages": session.messages,
            "file_bytes": bytes,
            "replay_s": seconds,
            "peak_rss_kib": peak.hwm_kib,
            "peak_anon_kib": peak.anon_kib,
            "peak_file_kib": peak.file_kib,
        }));
        let _ = std::fs::remove_dir_all(&recorded);
        let _ = std::fs::remove_dir_all(&out);
    }
    Ok(serde_json::json!({
        "command": "just bench-replay",
        "what": "deixis replay SESSION --swap planner=rules --threads 1, a session recorded without the robot (grounding, planner and Panda run anew), 3 cameras at 160 x 120 and 15 Hz; memory sampled every 10 ms from /proc",
        "sessions": rows,
    }))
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
    let rss_before = peak_rss("self");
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
    let replay_peak_rss = peak_rss("self");
    let changed: usize = diffs
        .iter()
        .flat_map(|d| &d.trials)
        .filter(|t| t.program_changed || t.outcome_changed)
        .count();
    let _ = std::fs::remove_dir_all(dir.join("replayed"));
    let check = if args.check_rounds == 0 {
        serde_json::Value::Null
    } else {
        chunk_check_cost(&files, &dir, &swaps, args.threads, args.check_rounds)?
    };
    let _ = std::fs::remove_dir_all(dir.join("recorded"));
    let memory = if args.skip_memory {
        serde_json::Value::Null
    } else {
        memory_by_length(&dir)?
    };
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
        "chunk_check": check,
        "memory_by_session_length": memory,
    });
    write_result(&args.out, &result)
}
