//! Grounding and replay benchmarks (`just bench-grounding`, `just bench-replay`).
//!
//! - referent: the referent-detection experiment of the paper (3 targets; spacing compact /
//!   neutral / sparse from the referent scenes; the person close / neutral / far), many
//!   trials per cell, for the paper's heuristic and the ray-cast method. Each trial draws the
//!   person's aim error (the study config's per-person spread) and the hand agent's held-ray
//!   error (its measured spread), and starts the ray at the fingertip, beside the aim line.
//! - replay: the default study generated once with the whole pipeline, then re-run through
//!   `planner=rules`; the ratio of virtual to wall time.
//!
//! Timing uses the monotonic clock; nothing timed here reaches a recording.
#![allow(clippy::disallowed_methods)]

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use deixis_grounding::referent::{choose, Candidate, Method};
use deixis_participant::hand::gaussian;
use deixis_schemas::{Envelope, Handedness, PointingRay};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};

#[derive(Args, Debug)]
pub struct ReferentBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/referent.json")]
    out: PathBuf,
    /// Trials per cell.
    #[arg(long, default_value_t = 2000)]
    trials: usize,
}

/// Writes a benchmark's JSON result (and prints it).
fn write_result(out: &std::path::Path, result: &serde_json::Value) -> anyhow::Result<ExitCode> {
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    let text = serde_json::to_string_pretty(result)?;
    std::fs::write(out, text.clone() + "\n")?;
    println!("{text}");
    Ok(ExitCode::SUCCESS)
}

/// The held pointing ray's error of the hand agent, per axis (median 3.3 degrees measured by
/// the grounding test `pointing_direction_median_error_is_small`).
const SENSING_STD_RAD: f64 = 0.049;

pub fn run_referent(args: &ReferentBenchArgs) -> anyhow::Result<ExitCode> {
    let spacings = [("compact", 0.06), ("neutral", 0.12), ("sparse", 0.20)];
    let distances = [("close", 0.45), ("neutral", 0.80), ("far", 1.30)];
    let paper = serde_json::json!({
        "compact": {"close": "2/3", "neutral": "2/3", "far": "2/3"},
        "neutral": {"close": "2/3", "neutral": "3/3", "far": "3/3"},
        "sparse": {"close": "3/3", "neutral": "3/3", "far": "3/3"},
    });
    // The people of the default study: their aim spread comes from its config.
    let study = deixis_participant::study::StudyConfig::parse(
        deixis_participant::study::DEFAULT_STUDY,
        "agents/participant/study/giraf.toml",
    )?;
    let (std_min, std_max) = (study.pointing.std_deg_min, study.pointing.std_deg_max);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2023);
    let mut rows = serde_json::Map::new();
    let start = Instant::now();
    for (sname, spacing) in spacings {
        let mut row = serde_json::Map::new();
        for (dname, distance) in distances {
            let candidates: Vec<Candidate> = [-1.0, 0.0, 1.0]
                .iter()
                .enumerate()
                .map(|(i, k)| Candidate {
                    id: format!("cup-{i}"),
                    label: "cup".into(),
                    center: [0.5, k * spacing, 0.045],
                    extent: [0.045, 0.045, 0.09],
                    yaw: 0.0,
                })
                .collect();
            let mut correct = [0_usize; 2];
            for _ in 0..args.trials {
                let target = rng.gen_range(0..3);
                let t = Vector3::from(candidates[target].center);
                // A person of the study, standing across the table.
                let person_std = rng.gen_range(std_min..=std_max).to_radians();
                let shoulder = Vector3::new(0.5 + distance + 0.25, 0.18, 0.65);
                let aim = (t - shoulder).normalize();
                let side = aim.cross(&Vector3::z()).normalize();
                let down = side.cross(&aim).normalize();
                let std = (person_std.powi(2) + SENSING_STD_RAD.powi(2)).sqrt();
                let dir = Rotation3::from_axis_angle(
                    &Unit::new_normalize(down),
                    gaussian(&mut rng) * std,
                ) * Rotation3::from_axis_angle(
                    &Unit::new_normalize(side),
                    gaussian(&mut rng) * std,
                ) * aim;
                // The fingertip: at arm's length along the aim, the index 2.5 cm to the side.
                let tip = shoulder + aim * 0.62 + side * 0.025;
                let ray = PointingRay {
                    envelope: Envelope::default(),
                    handedness: Handedness::Right,
                    frame_stamp_ns: 0,
                    origin_base_m: tip.into(),
                    direction_base: dir.into(),
                    angular_std_rad: SENSING_STD_RAD,
                };
                for (k, method) in [Method::Paper, Method::Raycast].into_iter().enumerate() {
                    if choose(&candidates, &ray, method).is_some_and(|c| c.index == target) {
                        correct[k] += 1;
                    }
                }
            }
            let n = args.trials as f64;
            row.insert(
                dname.into(),
                serde_json::json!({
                    "paper_heuristic": correct[0] as f64 / n,
                    "raycast": correct[1] as f64 / n,
                    "paper_reported": paper[sname][dname],
                }),
            );
        }
        rows.insert(sname.into(), serde_json::Value::Object(row));
    }
    let result = serde_json::json!({
        "command": "just bench-grounding",
        "trials_per_cell": args.trials,
        "sensing_std_deg": SENSING_STD_RAD.to_degrees(),
        "person_std_deg": [std_min, std_max],
        "accuracy": rows,
        "seconds": start.elapsed().as_secs_f64(),
    });
    write_result(&args.out, &result)
}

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

pub fn run_replay(args: &ReplayBenchArgs) -> anyhow::Result<ExitCode> {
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
    let rss_before = super::bench::peak_rss(std::process::id());
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let start = Instant::now();
    let diffs = super::replay::replay_all(&files, &dir.join("replayed"), &swaps, args.threads)?;
    let replay_s = start.elapsed().as_secs_f64();
    let replay_peak_rss = super::bench::peak_rss(std::process::id());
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

#[derive(Args, Debug)]
pub struct PlayBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/play.json")]
    out: PathBuf,
    /// Seconds of 1 kHz messages.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Minutes of the long session of the memory comparison (the short one is a minute).
    #[arg(long, default_value_t = 60)]
    long_minutes: u64,
}

/// A synthetic session of `minutes`: robot states at 100 Hz (about 400 B each) in the event
/// lane and one camera's 64 x 48 RGB frames at 10 Hz (9 KB each) in the image lane.
fn session_of(path: &std::path::Path, minutes: u64) -> anyhow::Result<u64> {
    use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions};
    use deixis_schemas::{CameraImage, EventKind, FoxgloveTime, Intrinsics, RobotState};
    let mut w = SessionWriter::create(path, WriteOptions::default())?;
    let t0 = 1_700_000_000_000_000_000_u64;
    let (width, height) = (64_u32, 48_u32);
    let mut n = 0;
    for k in 0..minutes * 60 * 100 {
        let at = t0 + k * 10_000_000;
        let state = RobotState {
            envelope: Envelope {
                source: "bench".into(),
                seq: k,
                stamp_ns: at,
                ..Envelope::default()
            },
            joint_pos_rad: std::array::from_fn(|i| (k as f64 * 1e-3 + i as f64).sin()),
            tcp_pos_base_m: [0.3, (k as f64 * 1e-3).cos() * 0.1, 0.4],
            tcp_rot_base_xyzw: [1.0, 0.0, 0.0, 0.0],
            gripper_width_m: 0.08,
            held_object: None,
            active_command: None,
        };
        let payload = deixis_schemas::encode(&state);
        w.write(
            "deixis/bench/memory/robot/state",
            ChannelClass::Known(EventKind::RobotState),
            &payload,
            at,
            at,
            k,
        )?;
        n += 1;
        if k % 10 == 0 {
            let data: Vec<u8> = (0..width * height * 3)
                .map(|i| ((i as u64).wrapping_mul(2_654_435_761).wrapping_add(k) >> 13) as u8)
                .collect();
            let image = CameraImage {
                envelope: Envelope {
                    source: "bench".into(),
                    seq: k / 10,
                    stamp_ns: at,
                    ..Envelope::default()
                },
                timestamp: FoxgloveTime::default(),
                frame_id: "camera_0".into(),
                width,
                height,
                encoding: "rgb8".into(),
                step: width * 3,
                data,
                intrinsics: Intrinsics {
                    width,
                    height,
                    fx: 58.0,
                    fy: 58.0,
                    cx: 32.0,
                    cy: 24.0,
                },
            };
            w.write(
                "deixis/bench/memory/camera/0/rgb",
                ChannelClass::Known(EventKind::CameraImage),
                &deixis_schemas::encode(&image),
                at,
                at,
                k / 10,
            )?;
            n += 1;
        }
        w.tick(at)?;
    }
    w.finish()?;
    Ok(n)
}

/// Peak resident memory of `deixis play FILE --rate 0` (as fast as it goes), KiB, from
/// `/usr/bin/time`.
fn play_peak_kib(file: &std::path::Path) -> anyhow::Result<u64> {
    let exe = std::env::current_exe()?;
    let out = std::process::Command::new("/usr/bin/time")
        .args(["-f", "peak-kib %M"])
        .arg(exe)
        .arg("play")
        .arg(file)
        .args(["--rate", "0"])
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| anyhow::anyhow!("/usr/bin/time: {e}"))?;
    anyhow::ensure!(
        out.status.success(),
        "deixis play {}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stderr)
        .lines()
        .filter_map(|l| l.strip_prefix("peak-kib "))
        .find_map(|v| v.trim().parse().ok())
        .ok_or_else(|| anyhow::anyhow!("/usr/bin/time printed no peak"))
}

/// `play` timing against the recorded inter-message times: a 1 kHz stream of small events
/// played at rate 1 by the `deixis play` process; each message's lateness against its due time.
pub fn run_play(args: &PlayBenchArgs) -> anyhow::Result<ExitCode> {
    use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions};
    use deixis_schemas::{EventKind, RobotSay, SayKind};
    let dir = std::env::temp_dir().join(format!("deixis-bench-play-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let file = dir.join("khz.mcap");
    let mut w = SessionWriter::create(&file, WriteOptions::default())?;
    let n = (args.seconds * 1000.0) as u64;
    let t0 = 1_700_000_000_000_000_000_u64;
    for i in 0..n {
        let at = t0 + i * 1_000_000;
        let payload = deixis_schemas::encode(&RobotSay {
            envelope: Envelope {
                source: "bench".into(),
                seq: i,
                stamp_ns: at,
                ..Envelope::default()
            },
            text: format!("message {i}"),
            kind: SayKind::Statement,
        });
        w.write(
            "deixis/bench/play/robot/say",
            ChannelClass::Known(EventKind::RobotSay),
            &payload,
            at,
            at,
            i,
        )?;
        w.tick(at)?;
    }
    w.finish()?;
    let timing = dir.join("timing.txt");
    let exe = std::env::current_exe()?;
    let status = std::process::Command::new(exe)
        .arg("play")
        .arg(&file)
        .args(["--rate", "1", "--timing-out"])
        .arg(&timing)
        .stdin(std::process::Stdio::null())
        .status()?;
    anyhow::ensure!(status.success(), "deixis play failed");
    let mut late: Vec<f64> = std::fs::read_to_string(&timing)?
        .lines()
        .filter_map(|l| l.parse::<f64>().ok())
        .map(|ns| ns / 1e6)
        .collect();
    late.sort_by(f64::total_cmp);
    let q = |p: f64| late[((late.len() as f64 - 1.0) * p).round() as usize];
    // Memory: a one-minute session beside a long one, played as fast as play goes.
    let mut memory = Vec::new();
    for minutes in [1, args.long_minutes] {
        let file = dir.join(format!("session-{minutes}min.mcap"));
        let messages = session_of(&file, minutes)?;
        let bytes = std::fs::metadata(&file)?.len();
        let peak = play_peak_kib(&file)?;
        eprintln!("bench play: {minutes} min, {messages} messages, {bytes} B: peak {peak} KiB");
        memory.push(serde_json::json!({
            "minutes": minutes,
            "messages": messages,
            "file_bytes": bytes,
            "play_peak_rss_kib": peak,
        }));
        let _ = std::fs::remove_file(&file);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let result = serde_json::json!({
        "command": "just bench-play",
        "messages": late.len(),
        "rate_hz": 1000,
        "lateness_ms": {"p50": q(0.5), "p99": q(0.99), "max": q(1.0)},
        "memory": memory,
    });
    write_result(&args.out, &result)
}
