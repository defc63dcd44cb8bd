//! Benchmark helpers: a raw publisher, a raw counting subscriber (the ceiling), and the suite
//! that runs them against the recorder side by side (`just bench-record`).

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use deixis_recordings::WRITE_PIECE;
use deixis_runtime::wall_clock_ns;
use deixis_schemas::{streams, Envelope, Key, RobotSay, SayKind};
use zenoh::qos::CongestionControl;
use zenoh::Wait as _;

use crate::util::{
    bench_exe, cpu_seconds, deixis_exe, free_port, interrupt, median, peak_rss, scratch,
    write_result, Endpoints,
};

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Size {
    /// A small event (a robot/say of about 100 bytes).
    Small,
    /// A 320x240 RGB camera-like frame (about 300 KB as JSON), a different one each time (16
    /// in turn).
    Frame,
    /// 64 bytes that are not JSON, on a known stream (`speech/words`): a malformed flood.
    Garbage,
    /// 20 ms of 16 kHz mono microphone audio (`audio/mic0`, 640 bytes of samples).
    Audio,
}

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct PublishArgs {
    #[arg(long, value_enum)]
    size: Size,
    #[arg(long)]
    count: u64,
    /// Messages a second, on an absolute schedule (0: as fast as the bus takes them).
    #[arg(long, default_value_t = 0.0)]
    rate: f64,
    #[command(flatten)]
    bus: Endpoints,
}

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct CountArgs {
    #[arg(long, default_value = "deixis/**")]
    key: String,
    /// Stop after this many messages.
    #[arg(long)]
    count: u64,
    /// Also append every payload, as it came, to this file through a queue and a writer thread
    /// of its own, in writes of at most the recorder's size: the least a two-thread recorder
    /// must do (no check, no index, no framing, no compression).
    #[arg(long)]
    write: Option<PathBuf>,
    #[command(flatten)]
    bus: Endpoints,
}

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct SuiteArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/record.json")]
    out: PathBuf,
    /// Messages per small-event run.
    #[arg(long, default_value_t = 200_000)]
    small_count: u64,
    /// Messages per frame run.
    #[arg(long, default_value_t = 3_000)]
    frame_count: u64,
    /// Alternating (raw subscriber, recorder) pairs per size; the median ratio is reported.
    #[arg(long, default_value_t = 9)]
    rounds: u32,
    /// The loads, comma-separated: small (valid ~100-byte events), frame (320x240 RGB),
    /// garbage (64 bytes that are not JSON, on a known stream).
    #[arg(long, value_delimiter = ',', default_value = "small,frame")]
    sizes: Vec<String>,
    /// The recorder's image-lane compression (`[record] image_compression`): zstd, lz4, none.
    #[arg(long, default_value = "zstd")]
    image_compression: String,
    /// The recorder stores image chunks uncompressed while it is behind
    /// (`[record] image_raw_when_behind`).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    image_raw_when_behind: bool,
}

/// Distinct frames the frame load cycles through: 16 of 307 KB are 4.9 MB, farther apart than
/// a chunk (4 MiB) and zstd's window, so no frame is stored as a reference to an earlier one.
const FRAME_POOL: usize = 16;

/// Splits an encoded event into (`{"envelope":`, rest after the envelope object).
fn template(payload: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let text = String::from_utf8_lossy(payload);
    let start = "{\"envelope\":".len();
    let end = text.find("},\"").map_or(text.len() - 1, |i| i + 1);
    (payload[..start].to_vec(), payload[end..].to_vec())
}

impl Size {
    /// The stream [`publish`] puts this size's messages on.
    fn stream(self) -> String {
        match self {
            Size::Small => streams::ROBOT_SAY.name().to_string(),
            Size::Frame => streams::CAMERA_RGB.of(0).name().to_string(),
            Size::Garbage => streams::SPEECH_WORDS.name().to_string(),
            Size::Audio => streams::AUDIO.of("mic0").name().to_string(),
        }
    }

    /// The key [`publish`] puts this size's messages on (study `bench`, session `b1`).
    fn key(self) -> String {
        Key::topic("bench", "b1", &self.stream())
    }
}

/// Publishes `args.count` messages of one size as fast as the bus takes them.
pub fn publish(args: &PublishArgs) -> anyhow::Result<()> {
    let session = deixis_runtime::open_session(&args.bus.bus())?;
    anyhow::ensure!(
        deixis_runtime::wait_for_role(&session, "recorder", Duration::from_secs(20))?,
        "no subscriber appeared"
    );
    if let Size::Garbage = args.size {
        return publish_garbage(&session, args.count);
    }
    // The payloads cycled through: the frame load's are distinct camera-like frames.
    let samples = match args.size {
        Size::Small => vec![deixis_schemas::encode(&RobotSay {
            envelope: Envelope::default(),
            text: String::new(),
            kind: SayKind::Statement,
        })],
        Size::Frame => {
            let (w, h) = (320_u32, 240_u32);
            crate::util::camera_like_pixels(w, h, FRAME_POOL)
                .into_iter()
                .map(|data| {
                    deixis_schemas::encode(&deixis_schemas::CameraImage {
                        data,
                        ..crate::util::rgb_frame(w, h, "camera_0", Envelope::default())
                    })
                })
                .collect()
        }
        Size::Audio => vec![deixis_schemas::encode(&deixis_schemas::AudioChunk {
            envelope: Envelope::default(),
            stamp_ns: 0,
            sample_rate_hz: 16_000,
            channels: 1,
            data: vec![0; 640],
        })],
        Size::Garbage => unreachable!("published above"),
    };
    let templates: Vec<(Vec<u8>, Vec<u8>)> = samples.iter().map(|s| template(s)).collect();
    let stream = args.size.stream();
    let key = args.size.key();
    let publisher = session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare publisher on {key}: {e}"))?;
    let mut payload = Vec::with_capacity(samples[0].len() + 64);
    let start = std::time::Instant::now();
    for seq in 0..args.count {
        if args.rate > 0.0 {
            let due = start + Duration::from_secs_f64(seq as f64 / args.rate);
            if let Some(wait) = due.checked_duration_since(std::time::Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let envelope = Envelope {
            source: "bench".into(),
            build: "bench/1".into(),
            stream: stream.clone(),
            seq,
            stamp_ns: wall_clock_ns(),
            causes: vec![],
        };
        let (head, tail) = &templates[seq as usize % templates.len()];
        payload.clear();
        payload.extend_from_slice(head);
        serde_json::to_writer(&mut payload, &envelope)?;
        payload.extend_from_slice(tail);
        publisher
            .put(payload.clone())
            .wait()
            .map_err(|e| anyhow::anyhow!("publish failed: {e}"))?;
    }
    // How long publishing took: with blocking congestion, a sink that cannot keep up slows
    // the publisher below its rate instead of losing messages.
    let seconds = start.elapsed().as_secs_f64();
    // Let the last samples leave before the session closes.
    std::thread::sleep(Duration::from_millis(500));
    println!(
        "{}",
        serde_json::json!({"published": args.count, "payload_bytes": payload.len(), "cpu_s": cpu_seconds("self"), "seconds": seconds})
    );
    Ok(())
}

/// `count` payloads of 64 bytes that are not JSON (printable, a different one each time) on
/// `speech/words`, as a hostile or broken publisher would send them.
fn publish_garbage(session: &zenoh::Session, count: u64) -> anyhow::Result<()> {
    let key = Size::Garbage.key();
    let publisher = session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare publisher on {key}: {e}"))?;
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let mut payload = vec![0_u8; 64];
    for _ in 0..count {
        for b in &mut payload {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            *b = b'!' + (state % 90) as u8;
        }
        publisher
            .put(payload.clone())
            .wait()
            .map_err(|e| anyhow::anyhow!("publish failed: {e}"))?;
    }
    std::thread::sleep(Duration::from_millis(500));
    println!(
        "{}",
        serde_json::json!({"published": count, "payload_bytes": payload.len(), "cpu_s": cpu_seconds("self")})
    );
    Ok(())
}

/// The bare writer's queue: zenoh's callback appends each payload's bytes (a copy, as the
/// recorder's queue makes one), waiting while a budget's worth is queued (the recorder's 64 MiB),
/// so a slow disk holds the publisher back as it holds the recorder's back; its writer thread
/// takes everything queued at once.
struct ByteBuffer {
    pending: std::sync::Mutex<(Vec<u8>, bool)>,
    changed: std::sync::Condvar,
    budget: usize,
}

impl ByteBuffer {
    fn push<'p>(&self, parts: impl Iterator<Item = &'p [u8]>) {
        let mut state = self
            .pending
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        while state.0.len() >= self.budget && !state.1 {
            state = self
                .changed
                .wait(state)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
        }
        let was_empty = state.0.is_empty();
        for part in parts {
            state.0.extend_from_slice(part);
        }
        if was_empty {
            self.changed.notify_all();
        }
    }
}

/// A ceiling for a recorder that stores the bytes: its own writer thread, writes of at most
/// the recorder's [`WRITE_PIECE`], the recorder's queue budget; no check, index, framing or
/// compression.
struct BareWriter {
    queue: Arc<ByteBuffer>,
    thread: std::thread::JoinHandle<std::io::Result<()>>,
}

impl BareWriter {
    fn start(mut file: std::fs::File) -> Self {
        use std::io::Write as _;
        let queue = Arc::new(ByteBuffer {
            pending: std::sync::Mutex::new((Vec::new(), false)),
            changed: std::sync::Condvar::new(),
            budget: 64 << 20,
        });
        let q = queue.clone();
        let thread = std::thread::spawn(move || {
            let mut taken = Vec::new();
            loop {
                let done = {
                    let mut state = q
                        .pending
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                    while state.0.is_empty() && !state.1 {
                        state = q
                            .changed
                            .wait(state)
                            .unwrap_or_else(std::sync::PoisonError::into_inner);
                    }
                    std::mem::swap(&mut state.0, &mut taken);
                    q.changed.notify_all();
                    state.1 && taken.is_empty()
                };
                if done {
                    return file.flush();
                }
                for piece in taken.chunks(WRITE_PIECE) {
                    file.write_all(piece)?;
                }
                taken.clear();
            }
        });
        Self { queue, thread }
    }

    /// Writes what is queued, then ends the writer thread.
    fn finish(self) -> std::io::Result<()> {
        self.queue
            .pending
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .1 = true;
        self.queue.changed.notify_all();
        self.thread
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("the bare writer's thread panicked")))
    }
}

/// Counts (and, with `--write`, appends) what arrives until `args.count` have come or the bus is idle for 5 s; prints the figures as JSON.
pub fn count(args: &CountArgs) -> anyhow::Result<()> {
    let session = deixis_runtime::open_session(&args.bus.bus())?;
    // The publisher's keys, declared before anything arrives: `deixis record` declares each key
    // once it has seen it, so zenoh routes the key's messages by a cached route instead of
    // matching each against every subscription again; a ceiling gets it from the start.
    let _declared = Size::value_variants()
        .iter()
        .map(|size| {
            let key = size.key();
            session
                .declare_keyexpr(key.clone())
                .wait()
                .map_err(|e| anyhow::anyhow!("cannot declare {key}: {e}"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let received = Arc::new(AtomicU64::new(0));
    let bytes = Arc::new(AtomicU64::new(0));
    let first = Arc::new(AtomicU64::new(0));
    let last = Arc::new(AtomicU64::new(0));
    let (r, b, f, l) = (received.clone(), bytes.clone(), first.clone(), last.clone());
    let writer = match &args.write {
        Some(path) => Some(BareWriter::start(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?,
        )),
        None => None,
    };
    let queue = writer.as_ref().map(|w| w.queue.clone());
    let _subscriber = session
        .declare_subscriber(&args.key)
        .callback(move |sample| {
            if let Some(queue) = &queue {
                queue.push(sample.payload().slices());
            }
            let now = wall_clock_ns();
            let _ = f.compare_exchange(0, now, Ordering::SeqCst, Ordering::SeqCst);
            l.store(now, Ordering::SeqCst);
            b.fetch_add(sample.payload().len() as u64, Ordering::Relaxed);
            r.fetch_add(1, Ordering::SeqCst);
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot subscribe: {e}"))?;
    let _token = deixis_runtime::announce(&session, "recorder")?;
    let mut idle_since = wall_clock_ns();
    let mut seen = 0;
    while received.load(Ordering::SeqCst) < args.count {
        std::thread::sleep(Duration::from_millis(20));
        let now_seen = received.load(Ordering::SeqCst);
        if now_seen != seen {
            seen = now_seen;
            idle_since = wall_clock_ns();
        } else if seen > 0 && wall_clock_ns() - idle_since > 5_000_000_000 {
            break;
        }
    }
    let span = last
        .load(Ordering::SeqCst)
        .saturating_sub(first.load(Ordering::SeqCst));
    if let Some(writer) = writer {
        writer.finish().context("cannot write the bench file")?;
    }
    println!(
        "{}",
        serde_json::json!({"received": received.load(Ordering::SeqCst), "payload_bytes": bytes.load(Ordering::SeqCst), "span_ns": span, "cpu_s": cpu_seconds("self"), "peak_rss": peak_rss("self")})
    );
    Ok(())
}

struct Run {
    messages: u64,
    bytes: u64,
    span_ns: u64,
    lost: u64,
    peak_rss: u64,
    /// CPU seconds of the sink (the recorder's read before it is stopped: its receiving and
    /// writing, not its closing) and of the publisher.
    sink_cpu_s: f64,
    publisher_cpu_s: f64,
    /// The recorder's image chunks and how many of them it stored uncompressed; its file's
    /// size.
    image_chunks: (u64, u64),
    file_bytes: u64,
}

impl Run {
    fn rate(&self) -> f64 {
        self.messages as f64 / (self.span_ns.max(1) as f64 / 1e9)
    }
    fn mb_s(&self) -> f64 {
        self.bytes as f64 / 1e6 / (self.span_ns.max(1) as f64 / 1e9)
    }
    /// Sink and publisher CPU, µs per message.
    fn cpu_us(&self) -> (f64, f64) {
        let per = |s: f64| s * 1e6 / self.messages.max(1) as f64;
        (per(self.sink_cpu_s), per(self.publisher_cpu_s))
    }
    /// Cores kept busy by the sink and the publisher over the run's span (of the machine's 2).
    fn cores_busy(&self) -> f64 {
        (self.sink_cpu_s + self.publisher_cpu_s) / (self.span_ns.max(1) as f64 / 1e9)
    }
    fn json(&self) -> serde_json::Value {
        let (sink, publisher) = self.cpu_us();
        serde_json::json!({
            "msgs_per_s": self.rate(),
            "mb_per_s": self.mb_s(),
            "lost": self.lost,
            "peak_rss_mb": self.peak_rss as f64 / 1e6,
            "sink_cpu_us_per_msg": sink,
            "publisher_cpu_us_per_msg": publisher,
            "image_chunks": self.image_chunks.0,
            "image_chunks_uncompressed": self.image_chunks.1,
            "file_mb": self.file_bytes as f64 / 1e6,
            "cores_busy": self.cores_busy(),
        })
    }
}

/// What a run's sink is.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Sink {
    /// A raw subscriber that only counts: the ceiling.
    Ceiling,
    /// A raw subscriber that appends each payload to a file from zenoh's callback: the least
    /// any recorder must do.
    Bare,
    /// `deixis record`.
    Recorder,
}

fn spawn_sink(
    exes: &Exes,
    sink: Sink,
    endpoint: &str,
    count: u64,
    file: &std::path::Path,
) -> anyhow::Result<std::process::Child> {
    let config = file.with_extension("toml");
    let mut command = Command::new(if sink == Sink::Recorder {
        &exes.deixis
    } else {
        &exes.bench
    });
    if sink == Sink::Recorder {
        command
            .args([
                "record",
                "--json",
                "--key",
                "deixis/bench/**",
                "--listen",
                endpoint,
                "--out",
            ])
            .arg(file);
        let compression = exes.image_compression.as_deref().unwrap_or("zstd");
        std::fs::write(
            &config,
            format!(
                "[record]\nimage_compression = {compression:?}\nimage_raw_when_behind = {}\n",
                exes.image_raw_when_behind
            ),
        )?;
        command.arg("--config").arg(&config);
    } else {
        command.args([
            "count",
            "--key",
            "deixis/bench/**",
            "--listen",
            endpoint,
            "--count",
            &count.to_string(),
        ]);
        if sink == Sink::Bare {
            command.arg("--write").arg(file);
        }
    }
    command
        .stdout(Stdio::piped())
        .spawn()
        .context("cannot start the sink")
}

/// The two binaries a run starts: `deixis record` and `deixis info`, and this benchmark's own
/// publisher and counting subscriber.
struct Exes {
    deixis: std::path::PathBuf,
    bench: std::path::PathBuf,
    /// The recorder's image compression when it is not the default.
    image_compression: Option<String>,
    /// `[record] image_raw_when_behind`.
    image_raw_when_behind: bool,
}

/// One publisher against one sink; the recorder is stopped with SIGINT once the publisher is done.
fn one_run(
    exes: &Exes,
    kind: Sink,
    size: &str,
    count: u64,
    dir: &std::path::Path,
) -> anyhow::Result<Run> {
    let recorder = kind == Sink::Recorder;
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let file = dir.join(format!("bench-{size}.mcap"));
    let sink = spawn_sink(exes, kind, &endpoint, count, &file)?;
    let publisher = Command::new(&exes.bench)
        .args([
            "publish",
            "--size",
            size,
            "--count",
            &count.to_string(),
            "--connect",
            &endpoint,
        ])
        .output()
        .context("cannot run the publisher")?;
    anyhow::ensure!(publisher.status.success(), "bench publisher failed");
    let published: serde_json::Value =
        serde_json::from_slice(&publisher.stdout).context("the publisher printed no JSON")?;
    let mut peak = peak_rss(&sink.id().to_string()).unwrap_or(0);
    let mut sink_cpu_s = 0.0;
    if recorder {
        std::thread::sleep(Duration::from_millis(500));
        sink_cpu_s = cpu_seconds(&sink.id().to_string()).unwrap_or(0.0);
        interrupt(&sink)?;
    }
    let output = sink.wait_with_output()?;
    anyhow::ensure!(output.status.success(), "sink failed");
    let json: serde_json::Value =
        serde_json::from_slice(&output.stdout).context("sink printed no JSON")?;
    let messages = json
        .get("messages")
        .or(json.get("received"))
        .and_then(serde_json::Value::as_u64)
        .unwrap_or(0);
    let span_ns = if recorder {
        json["span"]["end_ns"].as_u64().unwrap_or(0)
            - json["span"]["start_ns"].as_u64().unwrap_or(0)
    } else {
        json["span_ns"].as_u64().unwrap_or(0)
    };
    if !recorder {
        // A counting sink exits once the count is in: it reports its own CPU and peak.
        sink_cpu_s = json["cpu_s"].as_f64().unwrap_or(0.0);
        peak = json["peak_rss"].as_u64().unwrap_or(peak);
    }
    let file_bytes = std::fs::metadata(&file).map_or(0, |m| m.len());
    if !(recorder && size == "frame") {
        let _ = std::fs::remove_file(&file);
    }
    Ok(Run {
        messages,
        bytes: json["payload_bytes"].as_u64().unwrap_or(0),
        span_ns,
        lost: count.saturating_sub(messages),
        peak_rss: peak,
        sink_cpu_s,
        publisher_cpu_s: published["cpu_s"].as_f64().unwrap_or(0.0),
        image_chunks: (
            json["image_chunks"].as_u64().unwrap_or(0),
            json["image_chunks_uncompressed"].as_u64().unwrap_or(0),
        ),
        file_bytes,
    })
}

/// The recorder against the raw subscriber and the bare writer, alternating rounds; writes `args.out`.
pub fn suite(args: &SuiteArgs) -> anyhow::Result<()> {
    let exes = Exes {
        deixis: deixis_exe()?,
        bench: bench_exe()?,
        image_compression: (args.image_compression != "zstd")
            .then(|| args.image_compression.clone()),
        image_raw_when_behind: args.image_raw_when_behind,
    };
    let dir = scratch("record")?;
    let mut rows = Vec::new();
    for size in &args.sizes {
        let (size, count) = match size.as_str() {
            "small" => ("small", args.small_count),
            "garbage" => ("garbage", args.small_count),
            "frame" => ("frame", args.frame_count),
            other => anyhow::bail!("--sizes {other}: expected small, frame or garbage"),
        };
        // Loopback throughput on a shared 2-core machine swings by half from one run to the
        // next, so the sinks run in alternating rounds (ceiling, bare writer, recorder) and
        // each round gives ratios to its ceiling; the figures reported are the round with the
        // recorder's median ratio, beside every round's.
        let mut rounds = Vec::new();
        let mut lost = 0;
        for round in 0..args.rounds.max(1) {
            eprintln!("bench: {size} events x {count}, round {round}: raw subscriber");
            let ceiling = one_run(&exes, Sink::Ceiling, size, count, &dir)?;
            eprintln!("bench: {size} events x {count}, round {round}: bare writer");
            let bare = one_run(&exes, Sink::Bare, size, count, &dir)?;
            eprintln!("bench: {size} events x {count}, round {round}: recorder");
            let recorder = one_run(&exes, Sink::Recorder, size, count, &dir)?;
            lost += ceiling.lost + bare.lost + recorder.lost;
            let of_ceiling = |r: &Run| r.rate() / ceiling.rate().max(1e-9);
            rounds.push((of_ceiling(&recorder), of_ceiling(&bare), ceiling, recorder));
        }
        let ratios: Vec<f64> = rounds.iter().map(|p| p.0).collect();
        let bare_ratios: Vec<f64> = rounds.iter().map(|p| p.1).collect();
        let peak = rounds.iter().map(|p| p.3.peak_rss).max().unwrap_or(0);
        rounds.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (ratio, _, ceiling, recorder) = &rounds[rounds.len() / 2];
        rows.push(serde_json::json!({
            "size": size,
            "payload_bytes": ceiling.bytes / ceiling.messages.max(1),
            "count": count,
            "ceiling": ceiling.json(),
            "recorder": recorder.json(),
            "ratio": ratio,
            // What the recorder's checking, compressing and writing cost beyond receiving.
            "recorder_extra_cpu_us_per_msg": recorder.cpu_us().0 - ceiling.cpu_us().0,
            "ratios_by_round": ratios,
            // A sink that only appends each payload to a file: what storing the bytes costs.
            "bare_writer_median_ratio": median(&bare_ratios),
            "bare_writer_ratios_by_round": bare_ratios,
            "lost_all_rounds": lost,
            "recorder_peak_rss_mb_all_rounds": peak as f64 / 1e6,
        }));
    }
    // `deixis info` on the largest file (the frame run's recording): it reads only the summary.
    let big = dir.join("bench-frame.mcap");
    let info = if big.exists() {
        info_on(&exes.deixis, &big)?
    } else {
        serde_json::Value::Null
    };
    let result = serde_json::json!({
        "command": if args.sizes.iter().any(|s| s == "garbage") { "just bench-flood" } else { "just bench-record" },
        "info": info,
        "image_compression": args.image_compression,
        "image_raw_when_behind": args.image_raw_when_behind,
        "machine": format!("{} cores", std::thread::available_parallelism().map_or(0, std::num::NonZero::get)),
        "runs": rows,
    });
    let _ = std::fs::remove_dir_all(&dir);
    write_result(&args.out, &result)
}

/// `deixis info` on a big file, 7 times: it reads only the summary.
fn info_on(exe: &std::path::Path, big: &std::path::Path) -> anyhow::Result<serde_json::Value> {
    let big_bytes = std::fs::metadata(big).map_or(0, |m| m.len());
    let mut info_ms = Vec::new();
    for _ in 0..7 {
        let start = wall_clock_ns();
        let status = Command::new(exe)
            .arg("info")
            .arg(big)
            .stdout(Stdio::null())
            .status()
            .context("cannot run deixis info")?;
        anyhow::ensure!(status.success(), "deixis info failed on {}", big.display());
        info_ms.push((wall_clock_ns() - start) as f64 / 1e6);
    }
    info_ms.sort_by(f64::total_cmp);
    Ok(serde_json::json!({
        "file_mb": big_bytes as f64 / 1e6,
        "median_ms": info_ms[info_ms.len() / 2],
        "max_ms": info_ms[info_ms.len() - 1],
        "note": "whole process: start, map the file, read the summary, print",
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bare writer's file is every payload, in order, byte for byte, however the writer
    /// thread's takes fall (payloads larger and smaller than a write, more than a budget
    /// queued while the writer is behind).
    #[test]
    fn the_bare_writer_writes_every_payload_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bare.out");
        let writer = BareWriter::start(std::fs::File::create(&path).unwrap());
        let mut expected = Vec::new();
        for k in 0..300_u32 {
            let len = [17, WRITE_PIECE + 5, 300 << 10, 1][k as usize % 4];
            let payload: Vec<u8> = (0..len).map(|i| (i as u32 ^ k) as u8).collect();
            let (a, b) = payload.split_at(len / 2);
            writer.queue.push([a, b].into_iter());
            expected.extend_from_slice(&payload);
        }
        writer.finish().unwrap();
        assert!(std::fs::read(&path).unwrap() == expected);
    }
}
