//! The load a lab puts on the recorder (`just bench-lab-load` → `results/lab-load.json`):
//! three RGB-D cameras at 640 x 480 and 30 Hz with their calibrations and per-camera hand
//! landmarks, the fused hand state, utterances and gestures (`deixis agent fake-sensors`), the
//! simulated Panda's state at 100 Hz with its transforms and 3D scene (`deixis agent panda`)
//! and a 16 kHz microphone in 20 ms chunks, all into one `deixis record` over loopback.
//!
//! Per round: what each publisher sent against what the file holds per stream, the recorder's
//! sequence gaps, whether the cameras kept their rate (a blocked publisher slows instead of
//! losing), and each process's CPU, so the recorder's share of the two cores is known.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::Args;

use crate::util::{
    bench_exe, cpu_seconds, deixis_exe, free_port, interrupt, median, peak_rss, scratch,
    write_result,
};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct LabLoadArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/lab-load.json")]
    out: PathBuf,
    /// Seconds of load per round.
    #[arg(long, default_value_t = 20)]
    seconds: u64,
    /// Rounds (medians are reported).
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Camera image width.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Camera image height.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Camera frame rate, Hz.
    #[arg(long, default_value_t = 30)]
    rate_hz: u32,
    /// The cameras' RGB lane: raw (rgb8 frames) or h264 (video).
    #[arg(long, value_parser = ["raw", "h264"], default_value = "raw")]
    rgb: String,
    /// The cameras' depth lane: raw (16UC1 frames) or rvl (lossless RVL).
    #[arg(long, value_parser = ["raw", "rvl"], default_value = "raw")]
    depth: String,
}

/// Microphone chunks a second (20 ms of 16 kHz mono each).
const AUDIO_CHUNKS_PER_S: u64 = 50;

/// One round's figures.
#[derive(Debug)]
struct Round {
    sensors_published: u64,
    audio_published: u64,
    recorded: BTreeMap<String, u64>,
    gaps: u64,
    sensors_s: f64,
    camera_hz: f64,
    record_span_s: f64,
    payload_bytes: u64,
    cpu: BTreeMap<&'static str, f64>,
    recorder_peak_rss: Option<u64>,
    /// The recorder's image chunks, of which stored uncompressed (it was behind), and the
    /// file's size.
    image_chunks: (u64, u64),
    file_bytes: u64,
}

/// Runs this benchmark and writes its result to `args.out`.
pub fn run(args: &LabLoadArgs) -> anyhow::Result<()> {
    let deixis = deixis_exe()?;
    let helpers = bench_exe()?;
    let dir = scratch("lab-load")?;
    let mut rounds = Vec::new();
    for round in 0..args.rounds {
        let r = one_round(
            args,
            &deixis,
            &helpers,
            &dir.join(format!("round-{round}.mcap")),
        )?;
        eprintln!("bench lab-load: round {round}: {r:?}");
        rounds.push(r);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let frames_expected = u64::from(args.rate_hz) * args.seconds;
    let camera_frames: Vec<f64> = rounds
        .iter()
        .map(|r| {
            r.recorded
                .iter()
                .filter(|(t, _)| t.ends_with("/rgb") || t.ends_with("/video"))
                .map(|(_, n)| *n)
                .sum::<u64>() as f64
        })
        .collect();
    let lost: Vec<f64> = rounds
        .iter()
        .map(|r| {
            let recorded_sensors: u64 = r
                .recorded
                .iter()
                .filter(|(t, _)| !t.contains("/robot/") && !t.contains("/audio/"))
                .map(|(_, n)| *n)
                .sum();
            let recorded_audio = r
                .recorded
                .iter()
                .filter(|(t, _)| t.contains("/audio/"))
                .map(|(_, n)| *n)
                .sum::<u64>();
            (r.sensors_published.saturating_sub(recorded_sensors)
                + r.audio_published.saturating_sub(recorded_audio)) as f64
        })
        .collect();
    let cpu_share = |who: &str| -> f64 {
        median(
            &rounds
                .iter()
                .map(|r| r.cpu.get(who).copied().unwrap_or(0.0) / r.sensors_s.max(1e-9))
                .collect::<Vec<_>>(),
        )
    };
    let result = serde_json::json!({
        "command": "just bench-lab-load",
        "rgb_lane": args.rgb,
        "depth_lane": args.depth,
        "what": format!(
            "deixis agent fake-sensors (3 RGB-D cameras {}x{} at {} Hz, RGB {}, depth {}, calibrations, hands per camera, hand state, utterances, gestures) + deixis agent panda (robot state 100 Hz, tf, 3D) + a 16 kHz microphone in 20 ms chunks -> deixis record, over loopback, {} s a round",
            args.width, args.height, args.rate_hz, args.rgb, args.depth, args.seconds
        ),
        "rounds": args.rounds,
        "camera_frames_expected_per_camera": frames_expected,
        "camera_frames_recorded_all_cameras_median": median(&camera_frames),
        "camera_rate_at_the_recorder_hz_median": median(
            &rounds.iter().map(|r| r.camera_hz).collect::<Vec<_>>()
        ),
        "lost_median": median(&lost),
        "lost_by_round": lost,
        "recorder_gaps_by_round": rounds.iter().map(|r| r.gaps).collect::<Vec<_>>(),
        "mb_per_s_over_the_recording_median": median(
            &rounds.iter().map(|r| r.payload_bytes as f64 / 1e6 / r.record_span_s.max(1e-9)).collect::<Vec<_>>()
        ),
        "messages_per_s_over_the_recording_median": median(
            &rounds.iter().map(|r| r.recorded.values().sum::<u64>() as f64 / r.record_span_s.max(1e-9)).collect::<Vec<_>>()
        ),
        "cpu_cores_median": {
            "recorder": cpu_share("recorder"),
            "fake_sensors": cpu_share("fake_sensors"),
            "panda": cpu_share("panda"),
            "microphone": cpu_share("microphone"),
        },
        "recorder_peak_rss_mb_median": median(
            &rounds.iter().filter_map(|r| r.recorder_peak_rss).map(|b| b as f64 / 1e6).collect::<Vec<_>>()
        ),
        // Stored uncompressed only while the recorder was behind its cameras.
        "image_chunks_by_round": rounds.iter().map(|r| r.image_chunks.0).collect::<Vec<_>>(),
        "image_chunks_uncompressed_by_round": rounds.iter().map(|r| r.image_chunks.1).collect::<Vec<_>>(),
        "file_of_payload_by_round": rounds.iter().map(|r| r.file_bytes as f64 / r.payload_bytes.max(1) as f64).collect::<Vec<_>>(),
        "recorded_per_stream_round_0": rounds.first().map(|r| r.recorded.clone()),
    });
    write_result(&args.out, &result)
}

fn one_round(
    args: &LabLoadArgs,
    deixis: &std::path::Path,
    helpers: &std::path::Path,
    file: &std::path::Path,
) -> anyhow::Result<Round> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let names = ["--study", "lab", "--session", "s1"];
    let recorder = Command::new(deixis)
        .args([
            "record",
            "--json",
            "--status-secs",
            "0",
            "--key",
            "deixis/**",
        ])
        .args(["--listen", &endpoint, "--out"])
        .arg(file)
        .args(names)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start deixis record")?;
    wait_listening(&endpoint)?;
    let panda = Command::new(deixis)
        .args(["agent", "panda", "--connect", &endpoint])
        .args(["--duration", &(args.seconds + 10).to_string()])
        .args(names)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start deixis agent panda")?;
    let microphone = Command::new(helpers)
        .args(["publish", "--size", "audio", "--connect", &endpoint])
        .args(["--count", &(AUDIO_CHUNKS_PER_S * args.seconds).to_string()])
        .args(["--rate", &AUDIO_CHUNKS_PER_S.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start the microphone")?;
    let frames = u64::from(args.rate_hz) * args.seconds;
    let started = Instant::now();
    let sensors = Command::new(deixis)
        .args(["agent", "fake-sensors", "--connect", &endpoint])
        .args(["--width", &args.width.to_string()])
        .args(["--height", &args.height.to_string()])
        .args(["--rate-hz", &args.rate_hz.to_string()])
        .args(["--rgb", &args.rgb, "--depth", &args.depth])
        .args(["--frames", &frames.to_string(), "--wait-for-recorder", "20"])
        .args(names)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start deixis agent fake-sensors")?;
    let sensors_cpu = wait_cpu(sensors)?;
    let sensors_s = started.elapsed().as_secs_f64();
    let sensors_published = sensors_cpu
        .1
        .split_whitespace()
        .find_map(|w| w.parse::<u64>().ok())
        .context("fake-sensors printed no count")?;
    let microphone_cpu = wait_cpu(microphone)?;
    let audio_published = serde_json::from_str::<serde_json::Value>(microphone_cpu.1.trim())
        .ok()
        .and_then(|v| v["published"].as_u64())
        .context("the microphone printed no count")?;
    // Let the last messages land, then stop the recorder and the Panda as Ctrl-C would.
    std::thread::sleep(Duration::from_secs(1));
    let recorder_pid = recorder.id().to_string();
    let recorder_cpu = cpu_seconds(&recorder_pid).unwrap_or(0.0);
    let recorder_peak_rss = peak_rss(&recorder.id().to_string());
    let panda_cpu = cpu_seconds(&panda.id().to_string()).unwrap_or(0.0);
    interrupt(&panda)?;
    interrupt(&recorder)?;
    let out = recorder.wait_with_output()?;
    let _ = panda.wait_with_output();
    let json: serde_json::Value =
        serde_json::from_slice(&out.stdout).context("deixis record printed no JSON summary")?;
    let info =
        deixis_recordings::info(file).with_context(|| format!("cannot read {}", file.display()))?;
    let recorded = info
        .channels
        .iter()
        .map(|c| (c.topic.clone(), c.messages))
        .collect();
    let camera_hz = camera_rate(file)?;
    let file_bytes = std::fs::metadata(file).map_or(0, |m| m.len());
    let span = json["span"]["end_ns"]
        .as_u64()
        .zip(json["span"]["start_ns"].as_u64())
        .map_or(0.0, |(e, s)| (e - s) as f64 / 1e9);
    let _ = std::fs::remove_file(file);
    Ok(Round {
        sensors_published,
        audio_published,
        recorded,
        gaps: json["gaps"].as_u64().unwrap_or(0),
        sensors_s,
        camera_hz,
        record_span_s: span,
        payload_bytes: json["payload_bytes"].as_u64().unwrap_or(0),
        cpu: BTreeMap::from([
            ("recorder", recorder_cpu),
            ("fake_sensors", sensors_cpu.0),
            ("panda", panda_cpu),
            ("microphone", microphone_cpu.0),
        ]),
        recorder_peak_rss,
        image_chunks: (
            json["image_chunks"].as_u64().unwrap_or(0),
            json["image_chunks_uncompressed"].as_u64().unwrap_or(0),
        ),
        file_bytes,
    })
}

/// Waits for a publisher to end: its CPU seconds (sampled every 50 ms, so at most 50 ms of
/// its work short) and what it printed.
fn wait_cpu(child: std::process::Child) -> anyhow::Result<(f64, String)> {
    let pid = child.id().to_string();
    let mut cpu = 0.0;
    let mut child = child;
    let status = loop {
        if let Some(c) = cpu_seconds(&pid) {
            cpu = c;
        }
        if let Some(status) = child.try_wait()? {
            break status;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut text = String::new();
    if let Some(mut out) = child.stdout.take() {
        use std::io::Read as _;
        out.read_to_string(&mut text)?;
    }
    anyhow::ensure!(status.success(), "a publisher failed: {status}: {text}");
    Ok((cpu, text))
}

/// Waits until something listens on a `tcp/127.0.0.1:PORT` endpoint (the recorder), so the
/// agents that connect to it do not race its start.
fn wait_listening(endpoint: &str) -> anyhow::Result<()> {
    let address = endpoint.trim_start_matches("tcp/");
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(address).is_err() {
        anyhow::ensure!(
            Instant::now() < deadline,
            "nothing listened on {endpoint} within 20 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// Camera 0's frame rate as the recorder received it: frames less one over the span of their
/// receive times (the file's log times).
fn camera_rate(file: &std::path::Path) -> anyhow::Result<f64> {
    let map = deixis_recordings::MappedFile::open(file)
        .with_context(|| format!("cannot open {}", file.display()))?;
    let (mut first, mut last, mut n) = (u64::MAX, 0_u64, 0_u64);
    for message in mcap::MessageStream::new(map.bytes())? {
        let message = message?;
        if message.channel.topic.ends_with("/camera/0/rgb")
            || message.channel.topic.ends_with("/camera/0/video")
        {
            first = first.min(message.log_time);
            last = last.max(message.log_time);
            n += 1;
        }
    }
    anyhow::ensure!(
        n > 1,
        "{}: fewer than two frames of camera 0",
        file.display()
    );
    Ok((n - 1) as f64 / ((last - first) as f64 / 1e9))
}
