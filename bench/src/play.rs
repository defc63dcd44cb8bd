//! `deixis play` (`just bench-play`): its timing, taken where the messages arrive (a
//! subscriber in another process), and its peak memory for a short and a long session.

use std::io::{BufRead as _, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::Args;
use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions};
use deixis_schemas::{streams, CameraImage, Envelope, EventKind, Key};
use zenoh::Wait as _;

use crate::util::{bench_exe, deixis_exe, free_port, percentile, scratch, write_result, Endpoints};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct PlayBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/play.json")]
    out: PathBuf,
    /// Seconds of 1 kHz messages.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Seconds of 3 cameras' frames at 30 Hz.
    #[arg(long, default_value_t = 5.0)]
    frame_seconds: f64,
    /// Frame width and height of the camera load (RGB, 3 bytes a pixel).
    #[arg(long, default_value_t = 640)]
    frame_width: u32,
    #[arg(long, default_value_t = 480, help = "Frame height of the camera load.")]
    frame_height: u32,
    /// Minutes of the long session of the memory comparison (the short one is a minute).
    #[arg(long, default_value_t = 60)]
    long_minutes: u64,
    /// Gigabytes of the other writer's file whose play is measured for memory (0: none).
    #[arg(long, default_value_t = 10.0)]
    foreign_gigabytes: f64,
}

/// Another writer's file (the mcap crate's writer, its default 768 KiB chunks, uncompressed)
/// of about `bytes`: one camera's 230,400-byte frames at 30 Hz, written in log-time order but
/// with every tenth frame stamped a second late, so its chunks overlap in time and a player must
/// merge them. Returns the messages written.
fn foreign_file(path: &std::path::Path, bytes: u64) -> anyhow::Result<u64> {
    let out = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut writer = mcap::WriteOptions::new().compression(None).create(out)?;
    let channel = writer.add_channel(
        0,
        &Key::topic("bench", "foreign", streams::CAMERA_RGB.of(0).name()),
        "application/octet-stream",
        &std::collections::BTreeMap::new(),
    )?;
    let frame: Vec<u8> = (0..320 * 240 * 3)
        .map(|i: u32| (i.wrapping_mul(2_654_435_761) >> 24) as u8)
        .collect();
    let n = bytes / frame.len() as u64 + 1;
    for k in 0..n {
        let late = if k % 10 == 9 { 1_000_000_000 } else { 0 };
        let at = 1_700_000_000_000_000_000 + k * 33_333_333 + late;
        writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: k as u32,
                log_time: at,
                publish_time: at,
            },
            &frame,
        )?;
    }
    writer.finish()?;
    Ok(n)
}

/// A synthetic session of `minutes`: robot states at 100 Hz (about 400 B each) in the event
/// lane and one camera's 64 x 48 RGB frames at 10 Hz (9 KB each) in the image lane.
fn session_of(path: &std::path::Path, minutes: u64) -> anyhow::Result<u64> {
    use deixis_schemas::RobotState;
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
            &Key::topic("bench", "memory", streams::ROBOT_STATE.name()),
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
            let envelope = Envelope {
                source: "bench".into(),
                seq: k / 10,
                stamp_ns: at,
                ..Envelope::default()
            };
            let image = CameraImage {
                data,
                ..crate::util::rgb_frame(width, height, "camera_0", envelope)
            };
            w.write(
                &Key::topic("bench", "memory", streams::CAMERA_RGB.of(0).name()),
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

/// One memory measurement's figures: the file played and play's peak.
fn peak_row(
    messages: u64,
    bytes: u64,
    peak: &crate::util::MemoryPeak,
) -> serde_json::Map<String, serde_json::Value> {
    let mut row = serde_json::Map::new();
    row.insert("messages".into(), messages.into());
    row.insert("file_bytes".into(), bytes.into());
    row.insert("play_peak_rss_kib".into(), peak.hwm_kib.into());
    row.insert("play_peak_anon_kib".into(), peak.anon_kib.into());
    row.insert("play_peak_file_kib".into(), peak.file_kib.into());
    row
}

/// Memory of `deixis play FILE --rate 0` (as fast as it goes) at its peak.
fn play_peak(file: &std::path::Path) -> anyhow::Result<crate::util::MemoryPeak> {
    crate::util::run_sampling_memory(
        std::process::Command::new(deixis_exe()?)
            .arg("play")
            .arg(file)
            .args(["--rate", "0"]),
    )
}

/// The flags of the arrival-taking subscriber (`deixis-bench arrivals`).
#[derive(Args, Debug)]
pub struct ArrivalsArgs {
    /// What to subscribe to.
    #[arg(long, default_value = "deixis/**")]
    key: String,
    /// Stop after this many messages (or 3 s after the last one).
    #[arg(long)]
    count: u64,
    /// Where to write `seq arrival_ns` per message (arrival on this process's monotonic
    /// clock, from its start).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    bus: Endpoints,
}

/// A subscriber that takes each message's arrival time in zenoh's callback, where the message
/// arrives: the playback error a user's subscriber sees. Prints `ready` once subscribed.
pub fn arrivals(args: &ArrivalsArgs) -> anyhow::Result<()> {
    let session = deixis_runtime::open_session(&args.bus.bus())?;
    let start = Instant::now();
    let seen: Arc<Mutex<Vec<(u64, u64)>>> = Arc::new(Mutex::new(Vec::with_capacity(
        usize::try_from(args.count).unwrap_or(0),
    )));
    let sink = Arc::clone(&seen);
    let _subscriber = session
        .declare_subscriber(&args.key)
        .callback(move |sample| {
            let at = start.elapsed().as_nanos() as u64;
            let payload = sample.payload().to_bytes();
            if let Ok(envelope) = deixis_schemas::decode_envelope(&payload) {
                sink.lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .push((envelope.seq, at));
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot subscribe to {}: {e}", args.key))?;
    println!("ready");
    std::io::stdout().flush()?;
    let (mut last_len, mut idle_since) = (0, Instant::now());
    loop {
        std::thread::sleep(Duration::from_millis(20));
        let len = seen
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .len();
        if len as u64 >= args.count {
            break;
        }
        if len != last_len {
            (last_len, idle_since) = (len, Instant::now());
        } else if idle_since.elapsed() > Duration::from_secs(if len == 0 { 30 } else { 3 }) {
            break;
        }
    }
    let text = seen
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .iter()
        .fold(String::new(), |mut s, (seq, at)| {
            use std::fmt::Write as _;
            let _ = writeln!(s, "{seq} {at}");
            s
        });
    std::fs::write(&args.out, text).with_context(|| format!("cannot write {}", args.out.display()))
}

/// A session of one load to play: `streams` topics, each a message every `period_ns` for
/// `seconds`, with `payload(stream, seq, at)` as its payload. Returns the recorded time of
/// each (stream, seq).
fn load_file(
    path: &Path,
    streams: &[(&str, EventKind)],
    period_ns: u64,
    seconds: f64,
    payload: &dyn Fn(usize, u64, u64) -> Vec<u8>,
) -> anyhow::Result<Vec<u64>> {
    let mut w = SessionWriter::create(path, WriteOptions::default())?;
    let n = (seconds * 1e9 / period_ns as f64) as u64;
    let t0 = 1_700_000_000_000_000_000_u64;
    let mut times = Vec::new();
    for i in 0..n {
        let at = t0 + i * period_ns;
        for (k, (topic, kind)) in streams.iter().enumerate() {
            // Sequence numbers are unique across streams: i * streams + k.
            let seq = i * streams.len() as u64 + k as u64;
            w.write(
                topic,
                ChannelClass::Known(*kind),
                &payload(k, seq, at),
                at,
                at,
                seq,
            )?;
            times.push(at);
        }
        w.tick(at)?;
    }
    w.finish()?;
    Ok(times)
}

/// Timing errors at the subscriber, µs: each message's lateness against the most punctual
/// one (arrival minus recorded time, less the least of these), and the error of each
/// inter-arrival time against the recorded one (consecutive messages of the whole load).
pub(crate) fn timing(recorded: &[u64], arrivals: &[(u64, u64)], warmup: u64) -> serde_json::Value {
    let mut got: Vec<(u64, u64)> = arrivals
        .iter()
        .filter(|(seq, _)| *seq >= warmup && (*seq as usize) < recorded.len())
        .copied()
        .collect();
    got.sort_unstable();
    got.dedup_by_key(|(seq, _)| *seq);
    let expected = recorded.len() as u64 - warmup.min(recorded.len() as u64);
    let delay: Vec<i64> = got
        .iter()
        .map(|(seq, at)| *at as i64 - (recorded[*seq as usize] - recorded[0]) as i64)
        .collect();
    let least = delay.iter().copied().min().unwrap_or(0);
    let mut late: Vec<f64> = delay.iter().map(|d| (d - least) as f64 / 1e3).collect();
    late.sort_by(f64::total_cmp);
    let mut gap_error: Vec<f64> = got
        .windows(2)
        .filter(|w| w[1].0 == w[0].0 + 1)
        .map(|w| {
            let arrived = w[1].1 as i64 - w[0].1 as i64;
            let due = recorded[w[1].0 as usize] as i64 - recorded[w[0].0 as usize] as i64;
            (arrived - due).abs() as f64 / 1e3
        })
        .collect();
    gap_error.sort_by(f64::total_cmp);
    serde_json::json!({
        "expected": expected,
        "received": got.len(),
        "lost": expected.saturating_sub(got.len() as u64),
        "lateness_us": {"p50": percentile(&late, 0.5), "p99": percentile(&late, 0.99), "max": percentile(&late, 1.0)},
        "inter_arrival_error_us": {"p50": percentile(&gap_error, 0.5), "p99": percentile(&gap_error, 0.99), "max": percentile(&gap_error, 1.0)},
    })
}

/// Each message's (sequence, arrival ns) at the subscriber.
pub(crate) type Arrivals = Vec<(u64, u64)>;

/// Plays `file` at `rate` (0: as fast as it goes) with `deixis play` to a subscriber process
/// of this benchmark and returns its arrivals and `deixis play`'s CPU seconds over the run.
pub(crate) fn play_to_subscriber(
    file: &Path,
    count: u64,
    dir: &Path,
    rate: f64,
) -> anyhow::Result<(Arrivals, Option<f64>)> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let out = dir.join("arrivals.txt");
    let mut subscriber = Command::new(bench_exe()?)
        .args([
            "arrivals",
            "--key",
            "deixis/bench/**",
            "--listen",
            &endpoint,
            "--count",
        ])
        .arg(count.to_string())
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .spawn()
        .context("cannot start the subscriber")?;
    let mut ready = String::new();
    if let Some(stdout) = subscriber.stdout.take() {
        std::io::BufReader::new(stdout).read_line(&mut ready)?;
    }
    anyhow::ensure!(ready.trim() == "ready", "the subscriber did not start");
    let player = Command::new(deixis_exe()?)
        .arg("play")
        .arg(file)
        .args(["--rate", &rate.to_string(), "--connect", &endpoint])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot run deixis play")?;
    let (status, cpu_s, _) = crate::util::wait_measured(player)?;
    anyhow::ensure!(status.success(), "deixis play {} failed", file.display());
    anyhow::ensure!(subscriber.wait()?.success(), "the subscriber failed");
    Ok((crate::util::read_arrivals(&out)?, cpu_s))
}

/// A 1 kHz stream of small events (`robot/say`) for `seconds`; the recorded time of each.
pub(crate) fn small_file(file: &Path, seconds: f64) -> anyhow::Result<Vec<u64>> {
    use deixis_schemas::{RobotSay, SayKind};
    load_file(
        file,
        &[(
            &Key::topic("bench", "play", streams::ROBOT_SAY.name()),
            EventKind::RobotSay,
        )],
        1_000_000,
        seconds,
        &|_, seq, at| {
            deixis_schemas::encode(&RobotSay {
                envelope: Envelope {
                    source: "bench".into(),
                    seq,
                    stamp_ns: at,
                    ..Envelope::default()
                },
                text: format!("message {seq}"),
                kind: SayKind::Statement,
            })
        },
    )
}

/// `play` timing where the messages arrive, against the recorded times: a 1 kHz stream of
/// small events, and 3 cameras' RGB frames at 30 Hz; each played at rate 1 by a `deixis play`
/// process to a subscriber in another. The first 0.5 s of each (while the subscriber's
/// interest reaches the player) is left out.
pub fn run(args: &PlayBenchArgs) -> anyhow::Result<()> {
    let dir = scratch("play")?;
    let file = dir.join("khz.mcap");
    let small = small_file(&file, args.seconds)?;
    let (arrived, _) = play_to_subscriber(&file, small.len() as u64, &dir, 1.0)?;
    let small_timing = timing(&small, &arrived, 500);
    eprintln!("bench play: 1 kHz small events: {small_timing}");
    let _ = std::fs::remove_file(&file);

    let (w, h) = (args.frame_width, args.frame_height);
    let file = dir.join("frames.mcap");
    let topics: Vec<String> = (0..3)
        .map(|c| Key::topic("bench", "play", streams::CAMERA_RGB.of(c).name()))
        .collect();
    let cameras: Vec<(&str, EventKind)> = topics
        .iter()
        .map(|t| (t.as_str(), EventKind::CameraImage))
        .collect();
    let frame = |k: usize, seq: u64, at: u64| {
        let envelope = Envelope {
            source: "bench".into(),
            seq,
            stamp_ns: at,
            ..Envelope::default()
        };
        deixis_schemas::encode(&crate::util::rgb_frame(
            w,
            h,
            &format!("camera_{k}"),
            envelope,
        ))
    };
    let frames = load_file(&file, &cameras, 33_333_333, args.frame_seconds, &frame)?;
    let (arrived, _) = play_to_subscriber(&file, frames.len() as u64, &dir, 1.0)?;
    // 0.5 s of 3 cameras at 30 Hz.
    let frame_timing = timing(&frames, &arrived, 45);
    eprintln!("bench play: 3 cameras at 30 Hz: {frame_timing}");
    let _ = std::fs::remove_file(&file);

    // Memory: a one-minute session beside a long one, played as fast as play goes.
    let mut memory = Vec::new();
    for minutes in [1, args.long_minutes] {
        let file = dir.join(format!("session-{minutes}min.mcap"));
        let messages = session_of(&file, minutes)?;
        let bytes = std::fs::metadata(&file)?.len();
        let peak = play_peak(&file)?;
        eprintln!(
            "bench play: {minutes} min, {messages} messages, {bytes} B: peak {} KiB ({} KiB anonymous)",
            peak.hwm_kib, peak.anon_kib
        );
        let mut row = peak_row(messages, bytes, &peak);
        row.insert("minutes".into(), minutes.into());
        memory.push(serde_json::Value::Object(row));
        let _ = std::fs::remove_file(&file);
    }
    let mut foreign = serde_json::Value::Null;
    if args.foreign_gigabytes > 0.0 {
        let file = dir.join("foreign.mcap");
        let messages = foreign_file(&file, (args.foreign_gigabytes * 1e9) as u64)?;
        let bytes = std::fs::metadata(&file)?.len();
        let peak = play_peak(&file)?;
        eprintln!(
            "bench play: another writer's {bytes} B file, {messages} messages: peak {} KiB ({} KiB anonymous)",
            peak.hwm_kib, peak.anon_kib
        );
        let mut row = peak_row(messages, bytes, &peak);
        row.insert("what".into(), "deixis play --rate 0 of another writer's file (the mcap crate's writer, 768 KiB uncompressed chunks overlapping in time), streamed through its chunk index".into());
        foreign = serde_json::Value::Object(row);
        let _ = std::fs::remove_file(&file);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let ms = |v: &serde_json::Value| {
        serde_json::json!({
            "p50": v["p50"].as_f64().unwrap_or(0.0) / 1e3,
            "p99": v["p99"].as_f64().unwrap_or(0.0) / 1e3,
            "max": v["max"].as_f64().unwrap_or(0.0) / 1e3,
        })
    };
    let result = serde_json::json!({
        "command": "just bench-play",
        "measured": "at a subscriber in another process, in its zenoh callback",
        "messages": small_timing["received"],
        "rate_hz": 1000,
        "lateness_ms": ms(&small_timing["lateness_us"]),
        "small_1khz": small_timing,
        "frames_3_cameras_30hz": {
            "width": w,
            "height": h,
            "payload_bytes": frame(0, 0, 0).len(),
            "timing": frame_timing,
        },
        "memory": memory,
        "memory_other_writer": foreign,
    });
    write_result(&args.out, &result)
}
