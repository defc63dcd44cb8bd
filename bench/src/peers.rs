//! deixis beside its peers (`just bench-peers`): ROS 1's `rosbag record` (Debian's packages, a
//! roscpp publisher), a hand-written Python recorder (the official `eclipse-zenoh` and `mcap`
//! packages), and the ceilings: zenoh's raw subscriber, a bare writer (each payload appended to
//! a file from zenoh's callback), ROS's raw subscriber, and the disk's sequential write rate.
//!
//! Every sink gets the same load on the same machine in the same run: small events (a
//! `robot/say` of about 100 bytes; 100-byte `std_msgs/UInt8MultiArray` for ROS) and camera
//! frames (a 320 x 240 RGB image: 300 KB as deixis's JSON, 230 KB raw for ROS). For each sink
//! and load, a ladder of rates is climbed until a rung loses a message or slows the publisher
//! (zenoh's blocking congestion holds a publisher back rather than drop): the highest rung
//! with neither is the sink's zero-loss rate in that round; then one run as fast as the publisher
//! goes says what is lost past it. Rounds alternate the order of the sinks; the figures are
//! medians over the rounds. A kill -9 of each recorder after a run says what a crash costs,
//! and `play` is timed against `rosbag play` at a subscriber of each.

use std::io::BufRead as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::Args;

use crate::util::{
    bench_exe, cpu_seconds, deixis_exe, free_port, interrupt, median, peak_rss, scratch,
    write_result,
};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct PeersArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/peers.json")]
    out: PathBuf,
    /// Where to write the plot.
    #[arg(long, default_value = "bench/peers.svg")]
    svg: PathBuf,
    /// Rounds (the sinks in a rotated order each round); medians are reported.
    #[arg(long, default_value_t = 5)]
    rounds: usize,
    /// Seconds of publishing per rung of the ladder.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// The ladder for small events, messages a second.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1000,2000,5000,10000,20000,35000,50000,60000,70000,80000,90000,100000,125000,150000,175000,200000,225000,250000,275000,300000,330000,360000,400000,450000,500000,550000,600000,700000,800000,1000000"
    )]
    small_rates: Vec<f64>,
    /// The ladder for frames, frames a second: from 3,000 up in steps of 200 (5 to 7 %), so
    /// a ratio near the target of 0.95 of the bare writer is resolved, not rounded to a rung.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "30,90,180,300,600,1000,1250,1500,1750,2000,2250,2500,2750,3000,3200,3400,3600,3800,4000,4200,4400,4600,4800,5000,5500,6000"
    )]
    frame_rates: Vec<f64>,
    /// Messages of the as-fast-as-possible run, small events.
    #[arg(long, default_value_t = 100_000)]
    burst_small: u64,
    /// Messages of the as-fast-as-possible run, frames.
    #[arg(long, default_value_t = 1_500)]
    burst_frames: u64,
    /// The folder of the compiled ROS helpers (`ros_pub`, `ros_count`).
    #[arg(long)]
    ros_bin: PathBuf,
    #[command(flatten)]
    tools: Tools,
    /// Only these sinks (zenoh_raw, bare_writer, deixis, python, ros_raw, rosbag), and no
    /// kill -9 or playback runs: a part of the benchmark again, a ladder higher, say.
    #[arg(long, value_delimiter = ',')]
    sinks: Vec<String>,
    /// Only these loads (small, frame, sustained).
    #[arg(long, value_delimiter = ',', default_value = "small,frame,sustained")]
    loads: Vec<String>,
    /// Seconds of a sustained rung: long enough to fill the kernel's dirty pages, so the disk
    /// and not the page cache sets the rate. Each rung's file is synced before it counts and
    /// deleted before the next.
    #[arg(long, default_value_t = 60.0)]
    sustained_seconds: f64,
    /// Frames a second of the sustained ladder, climbed by the sinks that write a file.
    #[arg(long, value_delimiter = ',', default_value = "1000,1500,2000,2500")]
    sustained_rates: Vec<f64>,
}

/// The Pythons and scripts the peers' side runs.
#[derive(Args, Debug)]
pub struct Tools {
    /// The venv's Python (eclipse-zenoh and mcap installed).
    #[arg(long)]
    python: PathBuf,
    /// The Python with Debian's ROS modules (python3-rosbag).
    #[arg(long, default_value = "/usr/bin/python3")]
    ros_python: PathBuf,
    /// The folder of the peers' scripts (py_recorder.py, count_bag.py, mcap_summary.py, bag_info.py).
    #[arg(long, default_value = "bench/peers")]
    scripts: PathBuf,
}

/// Who receives the load.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sink {
    /// zenoh's raw subscriber, counting only.
    ZenohRaw,
    /// zenoh's raw subscriber appending each payload to a file.
    BareWriter,
    /// `deixis record`.
    Deixis,
    /// The hand-written Python recorder.
    Python,
    /// roscpp's raw subscriber, counting only.
    RosRaw,
    /// `rosbag record` (its C++ recorder, signalled directly) with `--tcpnodelay` and its
    /// default `--buffsize` of 256 MB.
    Rosbag,
    /// The same with `--buffsize 2048`: the sweep of its one queue setting (its subscriber
    /// queue of 100 is fixed in its source).
    RosbagBuffer,
}

const SINKS: [Sink; 7] = [
    Sink::ZenohRaw,
    Sink::BareWriter,
    Sink::Deixis,
    Sink::Python,
    Sink::RosRaw,
    Sink::Rosbag,
    Sink::RosbagBuffer,
];

/// rosbag record's `--buffsize` (MB) for each of its two sinks.
const ROSBAG_BUFFSIZE_MB: [(Sink, u32); 2] = [(Sink::Rosbag, 256), (Sink::RosbagBuffer, 2048)];

impl Sink {
    fn name(self) -> &'static str {
        match self {
            Sink::ZenohRaw => "zenoh raw subscriber (ceiling)",
            Sink::BareWriter => "bare writer (ceiling)",
            Sink::Deixis => "deixis record",
            Sink::Python => "Python recorder (eclipse-zenoh + mcap)",
            Sink::RosRaw => "roscpp raw subscriber (ROS ceiling)",
            Sink::Rosbag => "rosbag record (ROS 1), --tcpnodelay, --buffsize 256",
            Sink::RosbagBuffer => "rosbag record (ROS 1), --tcpnodelay, --buffsize 2048",
        }
    }
    /// The file a sink writes (rosbag names its own `.bag`).
    fn file(self, dir: &Path) -> PathBuf {
        dir.join(match self {
            Sink::Rosbag | Sink::RosbagBuffer => format!("{}.bag", self.key()),
            Sink::Deixis | Sink::Python => format!("{}.mcap", self.key()),
            _ => format!("{}.out", self.key()),
        })
    }
    fn key(self) -> &'static str {
        match self {
            Sink::ZenohRaw => "zenoh_raw",
            Sink::BareWriter => "bare_writer",
            Sink::Deixis => "deixis",
            Sink::Python => "python",
            Sink::RosRaw => "ros_raw",
            Sink::Rosbag => "rosbag",
            Sink::RosbagBuffer => "rosbag_buffsize_2048",
        }
    }
    fn ros(self) -> bool {
        matches!(self, Sink::RosRaw | Sink::Rosbag | Sink::RosbagBuffer)
    }
    fn rosbag(self) -> bool {
        matches!(self, Sink::Rosbag | Sink::RosbagBuffer)
    }
    /// Whether the sink is a recorder (run until stopped, counted from the file it wrote).
    fn recorder(self) -> bool {
        matches!(self, Sink::Deixis | Sink::Python) || self.rosbag()
    }
    /// The settings it runs with beyond its defaults, for the results.
    fn settings(self, load: Load) -> serde_json::Value {
        match self {
            Sink::Deixis => serde_json::json!("the recorder's defaults (zstd 1 events, image chunks uncompressed while behind, 4 MiB chunks, 64 MiB queue, keys declared)"),
            Sink::Python => serde_json::json!({"compression": Python::compression(load), "zstd_level": 1, "chunk_size": "4 MiB", "queue": "64 MiB, blocking", "keys": "declared"}),
            Sink::BareWriter => serde_json::json!("a writer thread, writes of at most 256 KiB, 64 MiB queue, keys declared"),
            Sink::ZenohRaw => serde_json::json!("counts in its callback, keys declared"),
            Sink::RosRaw => serde_json::json!("tcpNoDelay, queue 100,000, a callback queue served as it fills (no polling sleep)"),
            Sink::Rosbag | Sink::RosbagBuffer => {
                let mb = ROSBAG_BUFFSIZE_MB.iter().find(|(s, _)| *s == self).map_or(256, |(_, b)| *b);
                serde_json::json!({"tcpnodelay": true, "buffsize_mb": mb, "subscriber_queue": "100 (fixed in rosbag's recorder)"})
            }
        }
    }
}

/// The Python recorder's settings, as deixis's recorder runs.
struct Python;

impl Python {
    /// deixis stores events with zstd 1 and, at the frame ladder's rates, image chunks
    /// uncompressed: the Python recorder the same.
    fn compression(load: Load) -> &'static str {
        match load {
            Load::Small => "zstd",
            Load::Frame => "none",
        }
    }
}

/// The two loads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Load {
    Small,
    Frame,
}

impl Load {
    fn key(self) -> &'static str {
        match self {
            Load::Small => "small",
            Load::Frame => "frame",
        }
    }
    /// The payload's size for ROS (deixis's is its JSON event, measured).
    fn ros_bytes(self) -> u64 {
        match self {
            Load::Small => 100,
            Load::Frame => 320 * 240 * 3,
        }
    }
}

/// What one run gave.
#[derive(Clone, Debug, Default)]
struct Run {
    /// How long the publisher took to send them.
    publish_s: f64,
    sent: u64,
    received: u64,
    payload_bytes: u64,
    span_ns: u64,
    cpu_s: Option<f64>,
    peak_rss: Option<u64>,
}

impl Run {
    fn lost(&self) -> u64 {
        self.sent.saturating_sub(self.received)
    }

    /// Whether the sink kept up with `rate`: nothing lost, and the publisher was not slowed
    /// by more than 5 % (zenoh's blocking congestion slows a publisher whose sink falls
    /// behind, instead of dropping).
    fn kept_up(&self, rate: f64) -> bool {
        self.lost() == 0 && self.publish_s <= self.sent as f64 / rate * 1.05 + 0.05
    }
}

/// A running ROS master on its own port, stopped when dropped.
struct RosMaster {
    child: Child,
    uri: String,
}

impl RosMaster {
    fn start(dir: &Path) -> anyhow::Result<Self> {
        let port = free_port()?;
        let child = Command::new("rosmaster")
            .args(["--core", "-p", &port.to_string()])
            .env("ROS_HOME", dir.join("ros"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("cannot start rosmaster (run `just bench-peers`, which installs ROS 1)")?;
        std::thread::sleep(Duration::from_secs(2));
        Ok(Self {
            child,
            uri: format!("http://127.0.0.1:{port}"),
        })
    }
}

impl Drop for RosMaster {
    fn drop(&mut self) {
        let _ = interrupt(&self.child);
        let _ = self.child.wait();
    }
}

/// Everything a run needs.
struct Bench<'a> {
    args: &'a PeersArgs,
    deixis: PathBuf,
    helpers: PathBuf,
    dir: PathBuf,
    /// Started only when a ROS sink runs.
    master: Option<RosMaster>,
}

impl Bench<'_> {
    fn ros(&self, program: &Path) -> Command {
        let mut c = Command::new(program);
        let uri = self.master.as_ref().map_or("", |m| m.uri.as_str());
        c.env("ROS_MASTER_URI", uri)
            .env("ROS_HOSTNAME", "127.0.0.1")
            .env("ROS_HOME", self.dir.join("ros"));
        c
    }

    fn json_of(out: &[u8]) -> serde_json::Value {
        String::from_utf8_lossy(out)
            .lines()
            .rev()
            .find_map(|l| serde_json::from_str(l).ok())
            .unwrap_or(serde_json::Value::Null)
    }

    /// Starts a sink; returns it and the file it writes (if any).
    fn start_sink(
        &self,
        sink: Sink,
        load: Load,
        endpoint: &str,
        count: u64,
    ) -> anyhow::Result<Child> {
        let file = sink.file(&self.dir);
        let _ = std::fs::remove_file(&file);
        let _ = std::fs::remove_file(format!("{}.active", file.display()));
        let mut command = match sink {
            Sink::ZenohRaw | Sink::BareWriter => {
                let mut c = Command::new(&self.helpers);
                c.args(["count", "--key", "deixis/bench/**", "--listen", endpoint]);
                c.args(["--count", &count.to_string()]);
                if sink == Sink::BareWriter {
                    c.arg("--write").arg(&file);
                }
                c
            }
            Sink::Deixis => {
                let mut c = Command::new(&self.deixis);
                c.args(["record", "--json", "--key", "deixis/bench/**", "--listen"]);
                c.arg(endpoint).arg("--out").arg(&file);
                c
            }
            Sink::Python => {
                let mut c = Command::new(&self.args.tools.python);
                c.arg(self.args.tools.scripts.join("py_recorder.py"));
                c.args(["--key", "deixis/bench/**", "--listen", endpoint, "--out"]);
                c.arg(&file);
                c.args([
                    "--compression",
                    Python::compression(load),
                    "--zstd-level",
                    "1",
                ]);
                c.args(["--chunk-size", &(4 << 20).to_string()]);
                c.args(["--queue-bytes", &(64 << 20).to_string()]);
                c
            }
            Sink::RosRaw => {
                let mut c = self.ros(&self.args.ros_bin.join("ros_count"));
                c.args(["/deixis_bench", &count.to_string()]).arg(&file);
                c
            }
            Sink::Rosbag | Sink::RosbagBuffer => {
                let mb = ROSBAG_BUFFSIZE_MB
                    .iter()
                    .find(|(s, _)| *s == sink)
                    .map_or(256, |(_, b)| *b);
                let mut c = self.ros(Path::new("/usr/lib/rosbag/record"));
                c.args(["--tcpnodelay", "--buffsize", &mb.to_string()]);
                c.arg("-O").arg(&file).arg("/deixis_bench");
                c
            }
        };
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .with_context(|| format!("cannot start {}", sink.name()))?;
        if sink == Sink::RosRaw {
            let mut ready = String::new();
            if let Some(out) = child.stdout.as_mut() {
                std::io::BufReader::new(out).read_line(&mut ready)?;
            }
        }
        Ok(child)
    }

    /// Runs the publisher for a sink (deixis-bench's zenoh publisher or the roscpp one);
    /// returns how long publishing took, seconds, as the publisher measured it.
    fn publish(
        &self,
        sink: Sink,
        load: Load,
        endpoint: &str,
        count: u64,
        rate: f64,
    ) -> anyhow::Result<f64> {
        let out = if sink.ros() {
            self.ros(&self.args.ros_bin.join("ros_pub"))
                .arg("/deixis_bench")
                .arg(count.to_string())
                .arg(load.ros_bytes().to_string())
                .arg(rate.to_string())
                .arg("1")
                .stderr(Stdio::null())
                .output()
        } else {
            Command::new(&self.helpers)
                .args(["publish", "--size", load.key(), "--connect", endpoint])
                .args(["--count", &count.to_string(), "--rate", &rate.to_string()])
                .stderr(Stdio::null())
                .output()
        }
        .context("cannot run the publisher")?;
        anyhow::ensure!(
            out.status.success(),
            "the publisher for {} failed",
            sink.name()
        );
        Ok(Self::json_of(&out.stdout)["seconds"]
            .as_f64()
            .unwrap_or(0.0))
    }

    /// How many messages a recorder's file holds: every MCAP writer's by the same reader (the
    /// mcap crate's message stream, read up to a cut), rosbag's by rosbag's own.
    fn count_file(&self, sink: Sink) -> anyhow::Result<u64> {
        let file = sink.file(&self.dir);
        let out = match sink {
            Sink::Deixis | Sink::Python => return crate::util::count_mcap_messages(&file),
            Sink::Rosbag | Sink::RosbagBuffer => {
                let active = PathBuf::from(format!("{}.active", file.display()));
                let path = if file.exists() { file } else { active };
                Command::new(&self.args.tools.ros_python)
                    .arg(self.args.tools.scripts.join("count_bag.py"))
                    .arg(&path)
                    .output()?
            }
            _ => anyhow::bail!("{} writes no file", sink.name()),
        };
        Ok(Self::json_of(&out.stdout)["messages"].as_u64().unwrap_or(0))
    }

    /// One run: the sink, then `count` messages at `rate` (0: as fast as it goes).
    fn run(&self, sink: Sink, load: Load, count: u64, rate: f64) -> anyhow::Result<Run> {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
        let child = self.start_sink(sink, load, &endpoint, count)?;
        if sink.rosbag() {
            // rosbag subscribes once it has asked the master; the publisher waits for it too.
            std::thread::sleep(Duration::from_millis(500));
        }
        let published = self.publish(sink, load, &endpoint, count, rate);
        let recorder = sink.recorder();
        // A recorder runs until it is stopped: its CPU and peak are read from /proc first. A
        // counting sink (zenoh's raw subscriber, the bare writer, roscpp's) exits once the
        // count is in, before the publisher returns: it reports its own.
        let measured = recorder.then(|| {
            let pid = child.id().to_string();
            (cpu_seconds(&pid), peak_rss(&pid))
        });
        if recorder {
            interrupt(&child)?;
        }
        let output = child.wait_with_output()?;
        let publish_s = published?;
        let json = Self::json_of(&output.stdout);
        // Every recorder is counted from the file it wrote, not by its own report.
        let received = match sink {
            _ if recorder => self.count_file(sink)?,
            _ => json
                .get("messages")
                .or(json.get("received"))
                .and_then(serde_json::Value::as_u64)
                .unwrap_or(0),
        };
        let payload_bytes = json["payload_bytes"]
            .as_u64()
            .unwrap_or_else(|| received * load.ros_bytes());
        let span_ns = json["span"]["end_ns"]
            .as_u64()
            .zip(json["span"]["start_ns"].as_u64())
            .map(|(e, s)| e - s)
            .or(json["span_ns"].as_u64())
            // rosbag says nothing of its timing: the publisher's time stands for the span.
            .unwrap_or((publish_s * 1e9) as u64);
        let (cpu_s, peak_rss) =
            measured.unwrap_or_else(|| (json["cpu_s"].as_f64(), json["peak_rss"].as_u64()));
        Ok(Run {
            publish_s,
            sent: count,
            received,
            payload_bytes,
            span_ns,
            cpu_s,
            peak_rss,
        })
    }

    /// What a kill -9 right after the last message costs a recorder: the messages its file
    /// holds then (deixis's after `deixis recover`, rosbag's after a reindex).
    fn killed(&self, sink: Sink, count: u64, rate: f64) -> anyhow::Result<serde_json::Value> {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
        let mut child = self.start_sink(sink, Load::Small, &endpoint, count)?;
        if sink.rosbag() {
            std::thread::sleep(Duration::from_millis(500));
        }
        let published = self.publish(sink, Load::Small, &endpoint, count, rate);
        child.kill()?;
        child.wait()?;
        published?;
        let readable = if sink == Sink::Deixis {
            let file = Sink::Deixis.file(&self.dir);
            let fixed = self.dir.join("deixis-recovered.mcap");
            let status = Command::new(&self.deixis)
                .arg("recover")
                .arg(&file)
                .arg("--out")
                .arg(&fixed)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()?;
            anyhow::ensure!(status.success(), "deixis recover failed");
            std::fs::rename(&fixed, &file)?;
            self.count_file(sink)?
        } else {
            self.count_file(sink)?
        };
        Ok(serde_json::json!({
            "sent": count,
            "readable_after_kill_9": readable,
            "lost": count.saturating_sub(readable),
        }))
    }
}

/// The disk's sequential write rate: 1 GiB through dd with fdatasync, MB/s; with dd's CPU
/// seconds and peak RSS (bytes), read from /proc while it runs and once it has exited (a
/// zombie still shows its CPU time until it is reaped).
fn disk_rate(dir: &Path) -> anyhow::Result<(f64, Option<f64>, Option<u64>)> {
    let file = dir.join("dd.bin");
    let mut child = Command::new("dd")
        .args(["if=/dev/zero", "bs=1M", "count=1024", "conv=fdatasync"])
        .arg(format!("of={}", file.display()))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .context("cannot run dd")?;
    let mut stderr = child.stderr.take();
    let (status, cpu, peak) = crate::util::wait_measured(child)?;
    anyhow::ensure!(status.success(), "dd failed");
    let mut err = Vec::new();
    if let Some(e) = stderr.as_mut() {
        std::io::Read::read_to_end(e, &mut err).context("cannot read dd's report")?;
    }
    let _ = std::fs::remove_file(&file);
    let text = String::from_utf8_lossy(&err);
    // "1073741824 bytes (1.1 GB, 1.0 GiB) copied, 2.1 s, 511 MB/s"
    let rate = text
        .rsplit(", ")
        .next()
        .and_then(|r| {
            let (v, unit) = r.trim().split_once(' ')?;
            let v: f64 = v.parse().ok()?;
            Some(match unit {
                u if u.starts_with("GB") => v * 1e3,
                u if u.starts_with("kB") => v / 1e3,
                _ => v,
            })
        })
        .ok_or_else(|| anyhow::anyhow!("dd printed no rate: {}", text.trim()))?;
    Ok((rate, cpu, peak))
}

/// `rosbag play` and `deixis play` of a 1 kHz stream, each timed at a subscriber of its own
/// bus in another process (ROS: roscpp's; deixis: zenoh's).
fn playback(bench: &Bench<'_>, seconds: f64) -> anyhow::Result<serde_json::Value> {
    let n = (seconds * 1000.0) as u64;
    let bag = bench.dir.join("khz.bag");
    let status = Command::new(&bench.args.tools.ros_python)
        .arg(bench.args.tools.scripts.join("write_bag.py"))
        .arg(&bag)
        .arg(n.to_string())
        .status()
        .context("cannot write the bag")?;
    anyhow::ensure!(status.success(), "write_bag.py failed");
    let recorded: Vec<u64> = (0..n).map(|i| i * 1_000_000).collect();
    let mut rounds = Vec::new();
    for immediate in [false, true] {
        let arrivals = bench.dir.join("ros-arrivals.txt");
        let mut counter = bench
            .ros(&bench.args.ros_bin.join("ros_count"))
            .args(["/deixis_bench", &n.to_string()])
            .arg(&arrivals)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()?;
        let mut ready = String::new();
        if let Some(out) = counter.stdout.as_mut() {
            std::io::BufReader::new(out).read_line(&mut ready)?;
        }
        let start = Instant::now();
        let mut play = bench.ros(Path::new("/usr/lib/rosbag/play"));
        // `-q` is quiet; `--queue` is its outgoing queue (100 by default, which drops most of
        // an `--immediate` run): large enough for the whole stream.
        play.arg("--wait-for-subscribers")
            .arg("-q")
            .args(["--queue", &n.to_string()]);
        if immediate {
            play.arg("--immediate");
        }
        let player = play
            .arg(&bag)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()?;
        let (status, cpu_s, _) = crate::util::wait_measured(player)?;
        let wall = start.elapsed().as_secs_f64();
        anyhow::ensure!(status.success(), "rosbag play failed");
        counter.wait()?;
        let got = crate::util::read_arrivals(&arrivals)?;
        rounds.push((immediate, wall, got, cpu_s));
    }
    let (_, _, ros_timed, ros_cpu_s) = &rounds[0];
    let ros_timing = crate::play::timing(&recorded, ros_timed, 500);
    let (_, ros_fast_wall, ros_fast, _) = &rounds[1];
    // deixis play of the same stream: the play benchmark's file and subscriber.
    let file = bench.dir.join("khz.mcap");
    let deixis_recorded = crate::play::small_file(&file, seconds)?;
    let (arrived, deixis_cpu_s) = crate::play::play_to_subscriber(&file, n, &bench.dir, 1.0)?;
    let deixis_timing = crate::play::timing(&deixis_recorded, &arrived, 500);
    let start = Instant::now();
    let (fast, _) = crate::play::play_to_subscriber(&file, n, &bench.dir, 0.0)?;
    let deixis_fast_wall = start.elapsed().as_secs_f64();
    Ok(serde_json::json!({
        "messages": n,
        "rate_hz": 1000,
        "rosbag_play": {"timing": ros_timing, "cpu_s": ros_cpu_s, "queue": n, "immediate": {"received": ros_fast.len(), "wall_s": ros_fast_wall, "note": "rosbag play --immediate --queue N, wall time of the whole process"}},
        "deixis_play": {"timing": deixis_timing, "cpu_s": deixis_cpu_s, "as_fast_as_possible": {"received": fast.len(), "wall_s": deixis_fast_wall, "note": "deixis play --rate 0 with its subscriber, wall time of the whole run"}},
        "cpu_note": "each player's CPU seconds over its whole timed run (start-up, the 5 s stream, exit), read from /proc; deixis play spins for the last 200 us before each deadline",
    }))
}

/// Free bytes on the file system that holds `dir` (`df`).
fn free_bytes(dir: &Path) -> anyhow::Result<u64> {
    let out = Command::new("df")
        .args(["--output=avail", "-B1"])
        .arg(dir)
        .output()
        .context("cannot run df")?;
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .nth(1)
        .and_then(|l| l.trim().parse().ok())
        .ok_or_else(|| anyhow::anyhow!("df printed no free space for {}", dir.display()))
}

/// The sustained ladder: each sink that writes a file takes frames for `sustained_seconds` a
/// rung, its file synced (fdatasync) once it has stopped, and keeps up only if nothing was
/// lost and publishing plus the sync took at most 5 % longer than the rung. One round: a rung
/// at the disk's rate writes tens of gigabytes.
fn sustained(bench: &Bench<'_>, disk_mb_s: f64) -> anyhow::Result<serde_json::Value> {
    let args = bench.args;
    let mut rows = serde_json::Map::new();
    for sink in [Sink::BareWriter, Sink::Deixis, Sink::Python, Sink::Rosbag] {
        if !args.sinks.is_empty() && !args.sinks.iter().any(|k| k == sink.key()) {
            continue;
        }
        let mut rungs = Vec::new();
        let mut best: Option<(f64, f64)> = None;
        for &rate in &args.sustained_rates {
            let count = (rate * args.sustained_seconds) as u64;
            // A frame is about 307 KB as deixis's JSON (230 KB for ROS): room for it and a margin.
            let need = count * 320 * 1024 + (2 << 30);
            let free = free_bytes(&bench.dir)?;
            if free < need {
                eprintln!(
                    "bench peers: sustained {} {rate} /s skipped: {} GB free, {} GB needed",
                    sink.key(),
                    free / 1_000_000_000,
                    need / 1_000_000_000
                );
                rungs.push(serde_json::json!({"rate_per_s": rate, "skipped": format!("{free} bytes free, {need} needed")}));
                break;
            }
            let r = bench.run(sink, Load::Frame, count, rate)?;
            let file = sink.file(&bench.dir);
            let synced = Instant::now();
            std::fs::File::open(&file)
                .and_then(|f| f.sync_data())
                .with_context(|| format!("cannot sync {}", file.display()))?;
            let sync_s = synced.elapsed().as_secs_f64();
            let bytes = std::fs::metadata(&file).map_or(0, |m| m.len());
            let _ = std::fs::remove_file(&file);
            let kept = r.lost() == 0 && r.publish_s + sync_s <= r.sent as f64 / rate * 1.05 + 0.05;
            eprintln!(
                "bench peers: sustained {} {rate} /s for {} s -> {} of {} ({} lost), published in {:.1} s, synced in {:.1} s",
                sink.key(),
                args.sustained_seconds,
                r.received,
                r.sent,
                r.lost(),
                r.publish_s,
                sync_s
            );
            let per = r.payload_bytes as f64 / r.received.max(1) as f64;
            rungs.push(serde_json::json!({
                "rate_per_s": rate, "sent": r.sent, "received": r.received, "lost": r.lost(),
                "publish_s": r.publish_s, "sync_s": sync_s, "file_bytes": bytes,
                "cpu_cores": r.cpu_s.map(|c| c / (r.span_ns.max(1) as f64 / 1e9)),
                "kept_up": kept,
            }));
            if !kept {
                break;
            }
            best = Some((rate, rate * per / 1e6));
        }
        rows.insert(
            sink.key().into(),
            serde_json::json!({
                "name": sink.name(),
                "settings": sink.settings(Load::Frame),
                "sustained_zero_loss_msgs_per_s": best.map(|b| b.0),
                "sustained_zero_loss_mb_per_s": best.map(|b| b.1),
                "of_the_disk": best.map(|b| b.1 / disk_mb_s),
                "rungs": rungs,
            }),
        );
    }
    let rate = |k: &str| {
        rows.get(k)
            .and_then(|r| r["sustained_zero_loss_msgs_per_s"].as_f64())
    };
    let ratio = |a: &str, b: &str| {
        let (a, b) = (rate(a)?, rate(b)?);
        (b > 0.0).then(|| a / b)
    };
    Ok(serde_json::json!({
        "seconds_per_rung": args.sustained_seconds,
        "ladder_per_s": args.sustained_rates,
        "disk_mb_per_s": disk_mb_s,
        "sinks": rows,
        "ratios_of_sustained_rates": {
            "deixis_over_bare_writer": ratio("deixis", "bare_writer"),
            "deixis_over_python": ratio("deixis", "python"),
            "deixis_over_rosbag": ratio("deixis", "rosbag"),
        },
        "what": "frames for the rung's length, the file synced once the sink stopped; kept up when nothing was lost and publishing plus the sync took at most 5 % longer than the rung",
    }))
}

/// One sink's figures for one load over the rounds.
#[derive(Default)]
struct Figures {
    zero_loss_rates: Vec<f64>,
    zero_loss_mb_s: Vec<f64>,
    burst_rates: Vec<f64>,
    burst_lost: Vec<u64>,
    cpu_share: Vec<f64>,
    peak_rss_mb: Vec<f64>,
}

/// Runs the benchmark and writes `args.out` and `args.svg`.
pub fn run(args: &PeersArgs) -> anyhow::Result<()> {
    let dir = scratch("peers")?;
    let sinks: Vec<Sink> = SINKS
        .iter()
        .copied()
        .filter(|s| args.sinks.is_empty() || args.sinks.iter().any(|k| k == s.key()))
        .collect();
    let whole = args.sinks.is_empty();
    let bench = Bench {
        args,
        deixis: deixis_exe()?,
        helpers: bench_exe()?,
        master: if whole || sinks.iter().any(|s| s.ros()) {
            Some(RosMaster::start(&dir)?)
        } else {
            None
        },
        dir: dir.clone(),
    };
    let (disk_mb_s, disk_cpu_s, disk_peak) = disk_rate(&dir)?;
    eprintln!("bench peers: disk {disk_mb_s:.0} MB/s (dd, 1 GiB, fdatasync)");
    let mut results = serde_json::Map::new();
    for load in [Load::Small, Load::Frame] {
        if !args.loads.iter().any(|l| l == load.key()) {
            continue;
        }
        let (ladder, burst) = match load {
            Load::Small => (&args.small_rates, args.burst_small),
            Load::Frame => (&args.frame_rates, args.burst_frames),
        };
        let mut figures: Vec<Figures> = sinks.iter().map(|_| Figures::default()).collect();
        for round in 0..args.rounds.max(1) {
            for k in 0..sinks.len() {
                let i = (k + round) % sinks.len();
                let sink = sinks[i];
                let mut best = (0.0, 0.0);
                let mut at_best: Option<Run> = None;
                for &rate in ladder {
                    let count = ((rate * args.seconds) as u64).max(10);
                    let r = bench.run(sink, load, count, rate)?;
                    eprintln!(
                        "bench peers: {} {} round {round}: {rate} /s -> {} of {} ({} lost), published in {:.2} s",
                        load.key(),
                        sink.key(),
                        r.received,
                        r.sent,
                        r.lost(),
                        r.publish_s
                    );
                    if !r.kept_up(rate) {
                        break;
                    }
                    let per = r.payload_bytes as f64 / r.received.max(1) as f64;
                    best = (rate, rate * per / 1e6);
                    at_best = Some(r);
                }
                let f = &mut figures[i];
                f.zero_loss_rates.push(best.0);
                f.zero_loss_mb_s.push(best.1);
                if let Some(r) = at_best {
                    if let Some(cpu) = r.cpu_s {
                        f.cpu_share.push(cpu / (r.span_ns.max(1) as f64 / 1e9));
                    }
                    if let Some(peak) = r.peak_rss {
                        f.peak_rss_mb.push(peak as f64 / 1e6);
                    }
                }
                let r = bench.run(sink, load, burst, 0.0)?;
                eprintln!(
                    "bench peers: {} {} round {round}: as fast as it goes -> {} of {}",
                    load.key(),
                    sink.key(),
                    r.received,
                    r.sent
                );
                f.burst_rates
                    .push(r.received as f64 / (r.span_ns.max(1) as f64 / 1e9));
                f.burst_lost.push(r.lost());
            }
        }
        let mut rows = serde_json::Map::new();
        for (sink, f) in sinks.iter().zip(&figures) {
            let lost: Vec<f64> = f.burst_lost.iter().map(|l| *l as f64).collect();
            rows.insert(
                sink.key().into(),
                serde_json::json!({
                    "name": sink.name(),
                    "settings": sink.settings(load),
                    "zero_loss_msgs_per_s": median(&f.zero_loss_rates),
                    "zero_loss_mb_per_s": median(&f.zero_loss_mb_s),
                    "zero_loss_by_round": f.zero_loss_rates,
                    "burst": {"messages": burst, "received_per_s": median(&f.burst_rates), "lost": median(&lost), "lost_by_round": f.burst_lost},
                    "cpu_cores_at_zero_loss_rate": (!f.cpu_share.is_empty()).then(|| median(&f.cpu_share)),
                    "peak_rss_mb_at_zero_loss_rate": (!f.peak_rss_mb.is_empty()).then(|| median(&f.peak_rss_mb)),
                }),
            );
        }
        // A ratio only where both sinks ran (a part run, `--sinks`, leaves some out).
        let rate = |k: &str| rows.get(k).and_then(|r| r["zero_loss_msgs_per_s"].as_f64());
        let ratio = |a: &str, b: &str| {
            let (a, b) = (rate(a)?, rate(b)?);
            (b > 0.0).then(|| a / b)
        };
        // rosbag at its best of the two buffer sizes.
        let best_rosbag = [rate("rosbag"), rate("rosbag_buffsize_2048")]
            .into_iter()
            .flatten()
            .reduce(f64::max);
        let ratios = serde_json::json!({
            "deixis_over_rosbag": rate("deixis").zip(best_rosbag).and_then(|(a, b)| (b > 0.0).then(|| a / b)),
            "deixis_over_rosbag_default_buffsize": ratio("deixis", "rosbag"),
            "deixis_over_python": ratio("deixis", "python"),
            "deixis_over_bare_writer": ratio("deixis", "bare_writer"),
            "deixis_over_zenoh_raw": ratio("deixis", "zenoh_raw"),
            "rosbag_over_ros_raw": ratio("rosbag", "ros_raw"),
        });
        results.insert(
            load.key().into(),
            serde_json::json!({"sinks": rows, "ratios_of_zero_loss_rates": ratios, "ladder_per_s": ladder, "seconds_per_rung": args.seconds}),
        );
    }
    if args.loads.iter().any(|l| l == "sustained") {
        let s = sustained(&bench, disk_mb_s)?;
        eprintln!("bench peers: sustained {s}");
        results.insert("sustained".into(), s);
    }
    let whole = whole && results.len() == 3;
    let mut killed = serde_json::Map::new();
    let mut played = serde_json::Value::Null;
    if whole {
        for sink in [Sink::Deixis, Sink::Python, Sink::Rosbag] {
            let k = bench.killed(sink, 6_000, 2_000.0)?;
            eprintln!("bench peers: kill -9 {}: {k}", sink.key());
            killed.insert(sink.key().into(), k);
        }
        played = playback(&bench, 5.0)?;
        eprintln!("bench peers: playback {played}");
    }
    let command_line = std::env::args().skip(1).collect::<Vec<_>>().join(" ");
    // A part run (some sinks or loads) is not what `just bench-peers` runs: name its flags.
    let command = if whole {
        "just bench-peers".to_owned()
    } else {
        format!("deixis-bench {command_line}")
    };
    let result = serde_json::json!({
        "command": command,
        "machine": format!("{} cores", std::thread::available_parallelism().map_or(0, std::num::NonZero::get)),
        "rounds": args.rounds,
        "disk_sequential_write_mb_per_s": disk_mb_s,
        "disk_dd": {"cpu_s": disk_cpu_s, "peak_rss_mb": disk_peak.map(|p| p as f64 / 1e6)},
        "loads": results,
        "sinks_run": sinks.iter().map(|s| s.key()).collect::<Vec<_>>(),
        "command_line": command_line,
        "kill_9_after_6000_small_events_at_2000_per_s": killed,
        "playback_1khz": played,
    });
    if whole {
        std::fs::write(&args.svg, svg(&result))
            .with_context(|| format!("cannot write {}", args.svg.display()))?;
    }
    let _ = std::fs::remove_dir_all(&dir);
    write_result(&args.out, &result)
}

/// The plot: each sink's zero-loss rate for each load, as bars on a log scale.
fn svg(result: &serde_json::Value) -> String {
    use std::fmt::Write as _;
    let (w, row, left) = (860.0, 22.0, 330.0);
    let mut out = String::new();
    let loads = [
        ("small", "small events (~100 B), messages/s"),
        ("frame", "320x240 RGB frames, frames/s"),
    ];
    let height = 60.0 + loads.len() as f64 * (SINKS.len() as f64 * row + 50.0);
    let _ = write!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(
        out,
        r#"<text x="10" y="22" font-size="15" font-weight="bold">Zero-loss rate, median of rounds (just bench-peers; log scale)</text>"#
    );
    let mut y = 50.0;
    for (load, title) in loads {
        let _ = write!(
            out,
            r#"<text x="10" y="{y}" font-weight="bold">{title}</text>"#
        );
        y += 10.0;
        let rates: Vec<f64> = SINKS
            .iter()
            .map(|s| {
                result["loads"][load]["sinks"][s.key()]["zero_loss_msgs_per_s"]
                    .as_f64()
                    .unwrap_or(0.0)
            })
            .collect();
        let top = rates
            .iter()
            .copied()
            .fold(1.0_f64, f64::max)
            .log10()
            .ceil()
            .max(1.0);
        for (sink, rate) in SINKS.iter().zip(&rates) {
            let len = if *rate >= 1.0 {
                (rate.log10() / top) * (w - left - 90.0)
            } else {
                0.0
            };
            let colour = match sink {
                Sink::Deixis => "#2b6cb0",
                Sink::ZenohRaw | Sink::BareWriter | Sink::RosRaw => "#a0aec0",
                _ => "#dd6b20",
            };
            let _ = write!(
                out,
                r#"<text x="10" y="{}">{}</text><rect x="{left}" y="{}" width="{len:.1}" height="{}" fill="{colour}"/><text x="{:.1}" y="{}">{}</text>"#,
                y + 14.0,
                sink.name(),
                y + 3.0,
                row - 6.0,
                left + len + 6.0,
                y + 14.0,
                if *rate > 0.0 {
                    format!("{rate:.0}")
                } else {
                    "below the ladder".into()
                }
            );
            y += row;
        }
        y += 40.0;
    }
    out.push_str("</svg>\n");
    out
}

/// The flags of `deixis-bench peers-info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/info-5gb.json")]
    out: PathBuf,
    /// The files' size, GB.
    #[arg(long, default_value_t = 5.0)]
    gigabytes: f64,
    /// Runs of each reader; the median is reported.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    #[command(flatten)]
    tools: Tools,
}

/// The median wall time of `runs` runs of a command, seconds.
fn timed(runs: usize, command: &mut dyn FnMut() -> Command) -> anyhow::Result<f64> {
    let mut times = Vec::new();
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        let out = command()
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .output()
            .context("cannot run the reader")?;
        anyhow::ensure!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("failed")
        );
        times.push(start.elapsed().as_secs_f64());
    }
    Ok(median(&times))
}

/// The median time of `runs` calls of `f`, seconds: a reader's work in its own process,
/// without a process's start-up.
fn timed_in_process(runs: usize, f: &mut dyn FnMut() -> anyhow::Result<()>) -> anyhow::Result<f64> {
    let mut times = Vec::new();
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        f()?;
        times.push(start.elapsed().as_secs_f64());
    }
    Ok(median(&times))
}

/// A Python script's own in-process median (it prints `{"median_s": ...}` after timing the
/// call `runs` times past its imports).
fn python_in_process(
    python: &Path,
    script: &Path,
    file: &Path,
    runs: usize,
) -> anyhow::Result<f64> {
    let out = Command::new(python)
        .arg(script)
        .arg(file)
        .args(["--runs", &runs.to_string()])
        .stderr(Stdio::piped())
        .output()
        .with_context(|| format!("cannot run {}", script.display()))?;
    anyhow::ensure!(
        out.status.success(),
        "{}: {}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
            .lines()
            .last()
            .unwrap_or("failed")
    );
    Bench::json_of(&out.stdout)["median_s"]
        .as_f64()
        .ok_or_else(|| anyhow::anyhow!("{} printed no median_s", script.display()))
}

/// Every reader of one MCAP file and one bag, in-process and as a whole process.
fn readers(args: &InfoArgs, mcap_file: &Path, bag: &Path) -> anyhow::Result<serde_json::Value> {
    let deixis = deixis_exe()?;
    let deixis_process_s = timed(args.runs, &mut || {
        let mut c = Command::new(&deixis);
        c.arg("info").arg(mcap_file);
        c
    })?;
    let deixis_s = timed_in_process(args.runs, &mut || {
        deixis_recordings::info(mcap_file)?;
        Ok(())
    })?;
    let mcap_crate_s = timed_in_process(args.runs, &mut || {
        let map = deixis_recordings::MappedFile::open(mcap_file)?;
        anyhow::ensure!(mcap::Summary::read(map.bytes())?.is_some(), "no summary");
        Ok(())
    })?;
    let summary = args.tools.scripts.join("mcap_summary.py");
    let python_process_s = timed(args.runs, &mut || {
        let mut c = Command::new(&args.tools.python);
        c.arg(&summary).arg(mcap_file);
        c
    })?;
    let python_s = python_in_process(&args.tools.python, &summary, mcap_file, args.runs)?;
    let rosbag_process_s = timed(args.runs, &mut || {
        let mut c = Command::new("rosbag");
        c.arg("info").arg(bag);
        c
    })?;
    let rosbag_s = python_in_process(
        &args.tools.ros_python,
        &args.tools.scripts.join("bag_info.py"),
        bag,
        args.runs,
    )?;
    let gb = |p: &Path| std::fs::metadata(p).map_or(0.0, |m| m.len() as f64 / 1e9);
    let map = deixis_recordings::MappedFile::open(mcap_file)?;
    let chunks = mcap::Summary::read(map.bytes())?.map_or(0, |s| s.chunk_indexes.len());
    Ok(serde_json::json!({
        "mcap_file_gb": gb(mcap_file),
        "mcap_chunks": chunks,
        "bag_gb": gb(bag),
        "in_process_median_s": {
            "deixis_info": deixis_s,
            "mcap_crate_summary": mcap_crate_s,
            "python_mcap_summary": python_s,
            "rosbag_bag_info": rosbag_s,
        },
        "whole_process_median_s": {
            "deixis_info": deixis_process_s,
            "python_mcap_summary": python_process_s,
            "rosbag_info": rosbag_process_s,
        },
    }))
}

/// A ROS 1 bag written by `write_big_bag.py`: `bytes` of frames of `frame_bytes`, chunks of
/// `chunk` bytes.
fn write_bag(
    args: &InfoArgs,
    bag: &Path,
    bytes: u64,
    frame_bytes: u64,
    chunk: u64,
) -> anyhow::Result<()> {
    let status = Command::new(&args.tools.ros_python)
        .arg(args.tools.scripts.join("write_big_bag.py"))
        .arg(bag)
        .arg(bytes.to_string())
        .args([
            "--frame-bytes",
            &frame_bytes.to_string(),
            "--chunk-bytes",
            &chunk.to_string(),
        ])
        .stdout(Stdio::null())
        .status()
        .context("cannot write the bag")?;
    anyhow::ensure!(status.success(), "write_big_bag.py failed");
    Ok(())
}

/// `info` on a big file and on a file with an hour of a lab's chunks: deixis's own summary
/// read, the mcap crate's, the official Python reader's and rosbag's, each timed in its own
/// process past its start-up (the format's cost) and as a whole process (what a user waits).
pub fn info(args: &InfoArgs) -> anyhow::Result<()> {
    use deixis_recordings::{ChannelClass, ImageCompression, SessionWriter, WriteOptions};
    use deixis_schemas::{Envelope, EventKind, Key};
    let dir = scratch("info")?;
    let bytes = (args.gigabytes * 1e9) as u64;
    let camera = Key::topic(
        "bench",
        "big",
        deixis_schemas::streams::CAMERA_RGB.of(0).name(),
    );
    // A deixis session of 320 x 240 RGB frames at 30 Hz (stored uncompressed, so the file is
    // as big as its frames).
    let file = dir.join("big.mcap");
    let payload = deixis_schemas::encode(&crate::util::rgb_frame(
        320,
        240,
        "camera_0",
        Envelope::default(),
    ));
    let mut writer = SessionWriter::create(
        &file,
        WriteOptions {
            image_compression: ImageCompression::None,
            ..WriteOptions::default()
        },
    )?;
    let frames = bytes / payload.len() as u64 + 1;
    for k in 0..frames {
        let at = 1_700_000_000_000_000_000 + k * 33_333_333;
        writer.write(
            &camera,
            ChannelClass::Known(EventKind::CameraImage),
            &payload,
            at,
            at,
            k,
        )?;
    }
    writer.finish()?;
    let bag = dir.join("big.bag");
    write_bag(args, &bag, bytes, 320 * 240 * 3, 768 * 1024)?;
    let big = readers(args, &file, &bag)?;
    let _ = std::fs::remove_file(&file);
    let _ = std::fs::remove_file(&bag);
    // An hour of the lab load's chunks (`just bench-lab-load`: 36 image chunks a second, 720 in
    // a 20 s round, and the event lane's chunk each second): 133,200 chunks, each image chunk
    // closed by size around one small frame so the file stays small; what `info` reads grows
    // with the chunk count, not the bytes.
    let hour = dir.join("hour.mcap");
    let small = deixis_schemas::encode(&crate::util::rgb_frame(
        32,
        32,
        "camera_0",
        Envelope::default(),
    ));
    let say = Key::topic("bench", "big", deixis_schemas::streams::ROBOT_SAY.name());
    let event = deixis_schemas::encode(&deixis_schemas::RobotSay {
        envelope: Envelope::default(),
        text: "ok".into(),
        kind: deixis_schemas::SayKind::Statement,
    });
    let mut writer = SessionWriter::create(
        &hour,
        WriteOptions {
            chunk_bytes: small.len() as u64,
            image_compression: ImageCompression::None,
            ..WriteOptions::default()
        },
    )?;
    let mut seq = 0;
    for second in 0..3600_u64 {
        let base = 1_700_000_000_000_000_000 + second * 1_000_000_000;
        for k in 0..36_u64 {
            let at = base + k * 27_000_000;
            writer.write(
                &camera,
                ChannelClass::Known(EventKind::CameraImage),
                &small,
                at,
                at,
                seq,
            )?;
            seq += 1;
        }
        writer.write(
            &say,
            ChannelClass::Known(EventKind::RobotSay),
            &event,
            base,
            base,
            seq,
        )?;
        seq += 1;
    }
    writer.finish()?;
    let hour_bag = dir.join("hour.bag");
    write_bag(args, &hour_bag, 3600 * 37 * 3072, 3072, 3072)?;
    let hour_figures = readers(args, &hour, &hour_bag)?;
    let _ = std::fs::remove_dir_all(&dir);
    let whole = &big["whole_process_median_s"];
    let result = serde_json::json!({
        "command": "just bench-peers (deixis-bench peers-info)",
        "runs": args.runs,
        "deixis_info": {"file_gb": big["mcap_file_gb"], "median_s": whole["deixis_info"]},
        "python_mcap_summary": {"file_gb": big["mcap_file_gb"], "median_s": whole["python_mcap_summary"], "note": "the same file, mcap.reader.make_reader(f).get_summary()"},
        "rosbag_info": {"file_gb": big["bag_gb"], "median_s": whole["rosbag_info"]},
        "note": "deixis_info, python_mcap_summary and rosbag_info: each a whole process (start, open, read the summary or index, print); big and hour_of_lab_load_chunks give each reader in-process too, timed past its start-up and imports",
        "big": big,
        "hour_of_lab_load_chunks": hour_figures,
    });
    write_result(&args.out, &result)
}
