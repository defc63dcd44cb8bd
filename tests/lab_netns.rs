//! A live study across machines, on one machine: network namespaces joined by veth pairs, one
//! for the router and one each for the cameras, the robot, the planner and the recorder. Each
//! host runs `deixis up` from one lab file; the test drives the session with `deixis session`
//! and `deixis status`, injects a fault, and reads the recording.
//!
//! Needs root and iproute2 (CI runs as root). Where the machine forbids namespaces, each test
//! says so on stderr and passes without running.

// A test of live processes: its deadlines are on the wall clock; nothing it records comes from it.
#![allow(clippy::disallowed_methods)]

mod common;

use std::fmt::Write as _;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use common::Guard;

/// One namespace session at a time: each is a whole study on 2 cores.
static SERIAL: Mutex<()> = Mutex::new(());

/// The hosts: (lab name, namespace suffix, subnet octet, agents).
const HOSTS: &[(&str, &str, u8)] = &[
    ("cam", "c", 1),
    ("rob", "b", 2),
    ("pln", "p", 3),
    ("rec", "r", 4),
];

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The namespaces of one test, removed when dropped.
struct Net {
    prefix: String,
}

impl Net {
    fn ns(&self, suffix: &str) -> String {
        format!("{}{suffix}", self.prefix)
    }

    /// Builds the star: the router's namespace with a veth pair to each host's.
    fn build(tag: &str) -> Result<Self, String> {
        let net = Self {
            prefix: format!("dx{}{tag}", std::process::id() % 10000),
        };
        let router = net.ns("n");
        ip(&["netns", "add", &router])?;
        ip(&["-n", &router, "link", "set", "lo", "up"])?;
        for (_, suffix, octet) in HOSTS {
            let ns = net.ns(suffix);
            ip(&["netns", "add", &ns])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
            let (outer, inner) = (
                format!("{}r{suffix}", net.prefix),
                format!("{}h{suffix}", net.prefix),
            );
            ip(&[
                "link", "add", &outer, "type", "veth", "peer", "name", &inner,
            ])?;
            ip(&["link", "set", &outer, "netns", &router])?;
            ip(&["link", "set", &inner, "netns", &ns])?;
            // 198.18.0.0/15 is the range set aside for testing network devices (RFC 2544):
            // nothing outside these namespaces has it.
            ip(&[
                "-n",
                &router,
                "addr",
                "add",
                &format!("198.18.{octet}.1/24"),
                "dev",
                &outer,
            ])?;
            ip(&[
                "-n",
                &ns,
                "addr",
                "add",
                &format!("198.18.{octet}.2/24"),
                "dev",
                &inner,
            ])?;
            ip(&["-n", &router, "link", "set", &outer, "up"])?;
            ip(&["-n", &ns, "link", "set", &inner, "up"])?;
        }
        Ok(net)
    }

    /// The host side of a host's link.
    fn host_link(&self, suffix: &str) -> String {
        format!("{}h{suffix}", self.prefix)
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        for suffix in ["n", "c", "b", "p", "r"] {
            let _ = ip(&["netns", "del", &self.ns(suffix)]);
        }
    }
}

/// The namespaces, or why they cannot be had here (then the test is skipped, saying so).
fn net_or_skip(tag: &str) -> Option<Net> {
    match Net::build(tag) {
        Ok(net) => Some(net),
        Err(e) => {
            eprintln!("skipped: network namespaces are not available on this machine ({e}); the multi-host tests need root and iproute2");
            None
        }
    }
}

/// The lab file; the planner's host joins through `pln_port` on its router address (7447, or
/// a delaying proxy's port).
fn lab_text(targets: u32, pln_port: u16) -> String {
    let mut text = String::from("name = \"nslab\"\nstudy = \"ns\"\nclock_bound_ms = 50\n\n");
    text.push_str(
        "[[router]]\nname = \"hub\"\nhost = \"net\"\nlisten = [\"tcp/0.0.0.0:7447\"]\n\n",
    );
    text.push_str("[[host]]\nname = \"net\"\nconnect = [\"tcp/127.0.0.1:7447\"]\n\n");
    for (name, _, octet) in HOSTS {
        let port = if *name == "pln" { pln_port } else { 7447 };
        let _ = write!(
            text,
            "[[host]]\nname = \"{name}\"\nconnect = [\"tcp/198.18.{octet}.1:{port}\"]\n\n"
        );
    }
    let _ = write!(text, "[[agent]]\nkind = \"participant\"\nhost = \"cam\"\nargs = [\"--width\", \"160\", \"--height\", \"120\", \"--rate-hz\", \"5\", \"--targets\", \"{targets}\", \"--first-trial-after-s\", \"4\"]\n\n");
    for (kind, host, args) in [
        ("hand", "cam", ""),
        ("scene", "cam", ""),
        ("panda", "rob", ""),
        ("planner", "pln", "args = [\"--planner\", \"rules\"]\n"),
        ("recorder", "rec", ""),
    ] {
        let _ = write!(
            text,
            "[[agent]]\nkind = \"{kind}\"\nhost = \"{host}\"\n{args}\n"
        );
    }
    text
}

/// A running lab: the router and one `deixis up` per host, each in its namespace.
struct LiveLab {
    net: Net,
    dir: tempfile::TempDir,
    lab: PathBuf,
    processes: Vec<Guard>,
}

impl LiveLab {
    fn start(net: Net, targets: u32, skew_cam_ms: i64) -> Self {
        Self::start_with(net, targets, skew_cam_ms, 7447)
    }

    fn start_with(net: Net, targets: u32, skew_cam_ms: i64, pln_port: u16) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let lab = dir.path().join("lab.toml");
        std::fs::write(&lab, lab_text(targets, pln_port)).unwrap();
        Self::start_skewed(net, dir, lab, skew_cam_ms)
    }

    fn start_lab(net: Net, dir: tempfile::TempDir, lab: PathBuf) -> Self {
        Self::start_skewed(net, dir, lab, 0)
    }

    fn start_skewed(net: Net, dir: tempfile::TempDir, lab: PathBuf, skew_cam_ms: i64) -> Self {
        let mut me = Self {
            net,
            dir,
            lab,
            processes: Vec::new(),
        };
        let router_ns = me.net.ns("n");
        let log = me.log("router");
        me.processes.push(Guard::spawn(
            Command::new("ip")
                .args([
                    "netns",
                    "exec",
                    &router_ns,
                    env!("CARGO_BIN_EXE_deixis"),
                    "router",
                ])
                .arg(&me.lab)
                .args(["--name", "hub"])
                .stderr(log),
        ));
        for (host, suffix, _) in HOSTS {
            let ns = me.net.ns(suffix);
            let log = me.log(&format!("up-{host}"));
            let mut command = Command::new("ip");
            command
                .args(["netns", "exec", &ns, env!("CARGO_BIN_EXE_deixis"), "up"])
                .arg(&me.lab)
                .args(["--host", host, "--out"])
                .arg(me.dir.path().join("sessions"))
                .arg("--logs")
                .arg(me.dir.path().join("logs"))
                .stderr(log);
            if *host == "cam" && skew_cam_ms != 0 {
                command.arg(format!("--clock-skew-ms={skew_cam_ms}"));
            }
            me.processes.push(Guard::spawn(&mut command));
        }
        me
    }

    fn log(&self, name: &str) -> std::fs::File {
        std::fs::File::create(self.dir.path().join(format!("{name}.log"))).unwrap()
    }

    /// `deixis ARGS` in the recorder's namespace.
    fn deixis(&self, args: &[&str]) -> Output {
        Command::new("ip")
            .args([
                "netns",
                "exec",
                &self.net.ns("r"),
                env!("CARGO_BIN_EXE_deixis"),
            ])
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap()
    }

    fn lab_arg(&self) -> String {
        self.lab.display().to_string()
    }

    fn status(&self) -> serde_json::Value {
        let out = self.deixis(&[
            "status",
            &self.lab_arg(),
            "--host",
            "rec",
            "--window",
            "0.5",
            "--json",
        ]);
        assert!(
            out.status.success(),
            "status: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    }

    fn agent(status: &serde_json::Value, host: &str, name: &str) -> serde_json::Value {
        status["hosts"][host]["agents"]
            .as_array()
            .and_then(|a| a.iter().find(|x| x["name"] == name).cloned())
            .unwrap_or_default()
    }

    fn start_session(&self) {
        let deadline = Instant::now() + Duration::from_mins(1);
        loop {
            let out = self.deixis(&["session", "start", &self.lab_arg(), "--host", "rec"]);
            if out.status.success() {
                return;
            }
            let stderr = String::from_utf8_lossy(&out.stderr).to_string();
            assert!(
                Instant::now() < deadline && stderr.contains("no supervisor answers"),
                "session start: {stderr}\n{}",
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(500));
        }
    }

    /// Waits for the participant to finish its trials, then ends the session; the recording.
    fn finish_session(&self) -> PathBuf {
        let deadline = Instant::now() + Duration::from_mins(4);
        loop {
            let participant = Self::agent(&self.status(), "cam", "participant");
            if participant["running"] == false && participant["last_exit"] == "exit 0" {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "participant never finished: {participant}\n{}",
                self.logs()
            );
            std::thread::sleep(Duration::from_secs(1));
        }
        let out = self.deixis(&["session", "end", &self.lab_arg(), "--host", "rec"]);
        assert!(
            out.status.success(),
            "session end: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let sessions = self.dir.path().join("sessions");
        std::fs::read_dir(&sessions)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|e| e == "mcap"))
            .expect("a session file")
    }

    /// Every log, for a failing assertion.
    fn logs(&self) -> String {
        let mut out = String::new();
        let mut stack = vec![self.dir.path().to_path_buf()];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                } else if path.extension().is_some_and(|e| e == "log") {
                    let text = std::fs::read_to_string(&path).unwrap_or_default();
                    let tail: Vec<&str> = text.lines().rev().take(15).collect();
                    let _ = writeln!(out, "--- {}", path.display());
                    for line in tail.into_iter().rev() {
                        out.push_str(line);
                        out.push('\n');
                    }
                }
            }
        }
        out
    }

    /// What every agent said it published ("<name> published N messages"), summed.
    fn published(&self) -> u64 {
        let mut total = 0;
        let mut stack = vec![self.dir.path().join("logs")];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                    continue;
                }
                for line in std::fs::read_to_string(&path).unwrap_or_default().lines() {
                    let mut words = line.split_whitespace();
                    if let (Some(_), Some("published"), Some(n)) =
                        (words.next(), words.next(), words.next())
                    {
                        total += n.parse::<u64>().unwrap_or(0);
                    }
                }
            }
        }
        total
    }
}

/// (stream, payload) of every message of a session file.
fn streams(path: &Path) -> Vec<(String, Vec<u8>)> {
    common::messages(path)
        .into_iter()
        .map(|(topic, _, _, data)| (topic.splitn(4, '/').nth(3).unwrap_or("").to_string(), data))
        .collect()
}

fn recorder_meta(path: &Path) -> std::collections::BTreeMap<String, String> {
    let info = deixis_recordings::info(path).unwrap();
    info.metadata
        .into_iter()
        .find(|(n, _)| n == deixis_recordings::RECORDER_METADATA)
        .map(|(_, m)| m)
        .unwrap_or_default()
}

fn trial_ends(messages: &[(String, Vec<u8>)]) -> usize {
    messages
        .iter()
        .filter(|(s, d)| {
            s == "study/trial" && String::from_utf8_lossy(d).contains("\"phase\":\"end\"")
        })
        .count()
}

/// Nothing lost: what the publishers sent less what the file holds is what the gap report says.
fn assert_accounted(lab: &LiveLab, file: &Path) {
    let messages = streams(file);
    let in_file = messages
        .iter()
        .filter(|(s, _)| !s.starts_with("lab/"))
        .count() as u64;
    let gaps: u64 = recorder_meta(file)["gaps"].parse().unwrap();
    let published = lab.published();
    assert!(
        published > 0,
        "no agent said what it published\n{}",
        lab.logs()
    );
    assert_eq!(
        published - in_file,
        gaps,
        "published {published}, in file {in_file}, gap report {gaps}"
    );
}

#[test]
fn kill_9_an_agent_mid_session_it_is_back_within_2_s_and_the_trial_completes() {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let Some(net) = net_or_skip("k") else { return };
    let lab = LiveLab::start(net, 1, 0);
    lab.start_session();
    // Mid-session: the first trial opens 4 s after the participant starts.
    std::thread::sleep(Duration::from_secs(5));
    let hand = LiveLab::agent(&lab.status(), "cam", "hand");
    let pid = hand["pid"]
        .as_u64()
        .unwrap_or_else(|| panic!("hand not running: {hand}\n{}", lab.logs()));
    let killed = Instant::now();
    assert!(Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap()
        .success());
    let back = loop {
        let hand = LiveLab::agent(&lab.status(), "cam", "hand");
        if hand["restarts"] == 1 && hand["running"] == true && hand["alive"] == true {
            break killed.elapsed();
        }
        assert!(
            killed.elapsed() < Duration::from_secs(10),
            "hand not back: {hand}\n{}",
            lab.logs()
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    // status itself takes a moment; what counts is that the restart is not late
    assert!(back < Duration::from_secs(5), "back after {back:?}");
    let file = lab.finish_session();
    let messages = streams(&file);
    let events: Vec<serde_json::Value> = messages
        .iter()
        .filter(|(s, _)| s == "lab/cam/agent")
        .map(|(_, d)| serde_json::from_slice(d).unwrap())
        .collect();
    let exit = events
        .iter()
        .find(|e| e["agent"] == "hand" && e["change"] == "exit")
        .unwrap_or_else(|| panic!("no exit event: {events:?}"));
    assert_eq!(exit["signal"], 9, "{exit}");
    assert_eq!(exit["backoff_ms"], 100, "{exit}");
    let restart = events
        .iter()
        .find(|e| e["agent"] == "hand" && e["change"] == "restart")
        .unwrap_or_else(|| panic!("no restart event: {events:?}"));
    let gap_ns = restart["envelope"]["stamp_ns"].as_u64().unwrap()
        - exit["envelope"]["stamp_ns"].as_u64().unwrap();
    assert!(
        gap_ns < 2_000_000_000,
        "restarted {gap_ns} ns after the exit"
    );
    assert!(
        trial_ends(&messages) >= 1,
        "no trial completed\n{}",
        lab.logs()
    );
}

#[test]
fn the_camera_hosts_link_down_for_2_s_loses_nothing_unaccounted() {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let Some(net) = net_or_skip("l") else { return };
    let lab = LiveLab::start(net, 1, 0);
    lab.start_session();
    std::thread::sleep(Duration::from_secs(5));
    let (ns, link) = (lab.net.ns("c"), lab.net.host_link("c"));
    ip(&["-n", &ns, "link", "set", &link, "down"]).unwrap();
    std::thread::sleep(Duration::from_secs(2));
    ip(&["-n", &ns, "link", "set", &link, "up"]).unwrap();
    let file = lab.finish_session();
    let messages = streams(&file);
    assert!(
        trial_ends(&messages) >= 1,
        "no trial completed\n{}",
        lab.logs()
    );
    assert!(messages.iter().any(|(s, _)| s == "camera/0/video"));
    assert_accounted(&lab, &file);
}

/// Issue 42's lab at an eighth of real camera settings across an eighth of a 1 Gbit/s link:
/// the camera host's three cameras at 320 x 240 and 15 Hz (RGB as H.264, depth raw) with the
/// hand and scene agents beside them, the recorder, planner and Panda on other hosts, and the
/// camera host's only link shaped to 125 Mbit/s (a token bucket, as a real link's rate). For
/// 20 s nothing is lost at the recorder (every published message is in the file, no gap), and
/// the cameras hold their rate there. Raw RGB would not fit: 3 cameras of 320 x 240 x 3 bytes
/// at 15 Hz are 83 Mbit/s, with their depth 138 Mbit/s.
#[test]
fn the_cameras_cross_a_125_mbit_link_at_15_hz_with_nothing_lost() {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let Some(net) = net_or_skip("s") else { return };
    let (ns, link) = (net.ns("c"), net.host_link("c"));
    let tc = |args: &[&str]| {
        let out = Command::new("ip")
            .args(["netns", "exec", &ns, "tc"])
            .args(args)
            .output()
            .expect("tc runs");
        assert!(
            out.status.success(),
            "tc {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    tc(&[
        "qdisc", "add", "dev", &link, "root", "tbf", "rate", "125mbit", "burst", "128kb",
        "latency", "100ms",
    ]);
    let dir = tempfile::tempdir().unwrap();
    let lab = dir.path().join("lab.toml");
    let text = lab_text(1, 7447).replace(
        "args = [\"--width\", \"160\", \"--height\", \"120\", \"--rate-hz\", \"5\", \"--targets\", \"1\", \"--first-trial-after-s\", \"4\"]",
        "args = [\"--width\", \"320\", \"--height\", \"240\", \"--rate-hz\", \"15\", \"--targets\", \"1\", \"--first-trial-after-s\", \"12\", \"--duration\", \"40\"]",
    );
    assert!(
        text.contains("\"320\""),
        "the participant's arguments were not replaced"
    );
    std::fs::write(&lab, text).unwrap();
    let lab = LiveLab::start_lab(net, dir, lab);
    lab.start_session();
    let file = lab.finish_session();
    let messages = common::messages(&file);
    let gaps: u64 = recorder_meta(&file)["gaps"].parse().unwrap();
    assert_eq!(gaps, 0, "frames lost across the link\n{}", lab.logs());
    assert_accounted(&lab, &file);
    let sent = tc(&["-s", "qdisc", "show", "dev", &link]);
    let sent_bytes: u64 = sent
        .split_whitespace()
        .skip_while(|w| *w != "Sent")
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no byte count in {sent}"));
    for camera in 0..3 {
        for lane in ["video", "compressed_depth"] {
            let stamps: Vec<u64> = messages
                .iter()
                .filter(|(t, ..)| t.ends_with(&format!("/camera/{camera}/{lane}")))
                .map(|(_, log, ..)| *log)
                .collect();
            let span_s = (stamps[stamps.len() - 1] - stamps[0]) as f64 / 1e9;
            let rate = (stamps.len() - 1) as f64 / span_s;
            let widest = stamps.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
            eprintln!(
                "camera/{camera}/{lane}: {} frames in {span_s:.1} s ({rate:.1} Hz), widest gap {:.0} ms",
                stamps.len(),
                widest as f64 / 1e6
            );
            assert!(
                span_s > 12.0,
                "camera/{camera}/{lane} for {span_s:.1} s only"
            );
            assert!(
                rate > 14.0,
                "camera/{camera}/{lane} at {rate:.1} Hz across the link\n{}",
                lab.logs()
            );
        }
    }
    eprintln!(
        "the camera host's link carried {:.1} MB, {:.1} Mbit/s over the session's {:.0} s",
        sent_bytes as f64 / 1e6,
        sent_bytes as f64 * 8.0 / 1e6 / session_seconds(&messages),
        session_seconds(&messages)
    );
}

/// Seconds from a session file's first message to its last.
fn session_seconds(messages: &[(String, u64, u64, Vec<u8>)]) -> f64 {
    let first = messages.iter().map(|m| m.1).min().unwrap_or(0);
    let last = messages.iter().map(|m| m.1).max().unwrap_or(0);
    (last - first) as f64 / 1e9
}

#[test]
fn a_host_2_s_ahead_is_detected_recorded_and_loses_nothing() {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let Some(net) = net_or_skip("s") else { return };
    let lab = LiveLab::start(net, 1, 2000);
    lab.start_session();
    std::thread::sleep(Duration::from_secs(3));
    let status = lab.status();
    let warnings = status["warnings"].to_string();
    assert!(warnings.contains("host cam's clock is +"), "{status}");
    let file = lab.finish_session();
    let messages = streams(&file);
    let samples: Vec<serde_json::Value> = messages
        .iter()
        .filter(|(s, _)| s == "lab/cam/clock")
        .map(|(_, d)| serde_json::from_slice(d).unwrap())
        .collect();
    assert!(!samples.is_empty(), "no clock samples of cam");
    for sample in &samples {
        let offset_ms = sample["offset_ns"].as_i64().unwrap() as f64 / 1e6;
        assert!((offset_ms - 2000.0).abs() < 50.0, "{sample}");
        assert_eq!(sample["over_bound"], true);
    }
    let rob: Vec<serde_json::Value> = messages
        .iter()
        .filter(|(s, _)| s == "lab/rob/clock")
        .map(|(_, d)| serde_json::from_slice(d).unwrap())
        .collect();
    assert!(rob.iter().all(|s| s["over_bound"] == false), "{rob:?}");
    let meta = recorder_meta(&file);
    assert_eq!(meta["clock/cam/over_bound"], "true", "{meta:?}");
    // Corrected source times: the camera host's stamps, 2 s ahead of when the recorder got
    // them, come back onto the recorder's time line.
    let info = deixis_recordings::info(&file).unwrap();
    let session = info
        .metadata
        .iter()
        .find(|(n, _)| n == deixis_recordings::SESSION_METADATA)
        .map(|(_, m)| m.clone())
        .unwrap();
    assert_eq!(
        session.get("host/participant").map(String::as_str),
        Some("cam"),
        "{session:?}"
    );
    let all = common::messages(&file);
    let mut correction =
        deixis_replay::clock::Correction::new(deixis_replay::clock::ClockMode::Corrected, &session);
    for (topic, _, _, data) in &all {
        correction.see(topic.splitn(4, '/').nth(3).unwrap_or(""), data);
    }
    let (mut raw, mut corrected) = (Vec::new(), Vec::new());
    for (topic, log, _, data) in &all {
        if !topic.ends_with("/study/trial") {
            continue;
        }
        let stamp = deixis_schemas::decode_envelope(data).unwrap().stamp_ns;
        raw.push(stamp as f64 / 1e6 - *log as f64 / 1e6);
        corrected.push(correction.time(data, *log) as f64 / 1e6 - *log as f64 / 1e6);
    }
    assert!(!raw.is_empty());
    assert!(
        raw.iter().all(|d| (d - 2000.0).abs() < 300.0),
        "raw {raw:?}"
    );
    assert!(
        corrected.iter().all(|d| d.abs() < 300.0),
        "corrected {corrected:?}"
    );
    // And eval and replay take the corrected clock: the same trials as by receive time.
    let eval = |clock: &str| {
        let out = common::deixis()
            .args(["eval", "--json", "--clock", clock])
            .arg(&file)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v["trials"].as_array().unwrap().len()
    };
    assert_eq!(eval("corrected"), eval("receive"));
    let replayed = lab.dir.path().join("replayed");
    let out = common::deixis()
        .args(["replay", "--clock", "corrected", "--out"])
        .arg(&replayed)
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        trial_ends(&messages) >= 1,
        "no trial completed\n{}",
        lab.logs()
    );
    assert_accounted(&lab, &file);
}

fn nft(ns: &str, rules: &[&str]) -> Result<(), String> {
    for rule in rules {
        let out = Command::new("ip")
            .args(["netns", "exec", ns, "nft"])
            .args(rule.split(' '))
            .output()
            .map_err(|e| format!("nft: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "nft {rule}: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
    }
    Ok(())
}

#[test]
fn a_planner_link_with_50_ms_delay_and_1_percent_loss_still_runs_the_session() {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let Some(net) = net_or_skip("d") else { return };
    // 1 % of the packets on the planner's link dropped, both ways (nftables' numgen); TCP
    // retransmits them.
    let loss = [
        "add table inet loss",
        "add chain inet loss out { type filter hook output priority 0 ; }",
        "add rule inet loss out numgen random mod 100 < 1 drop",
    ];
    nft(&net.ns("p"), &loss).unwrap_or_else(|e| panic!("{e} (just setup installs nftables)"));
    let router_loss = [
        "add table inet loss",
        "add chain inet loss out { type filter hook output priority 0 ; }",
    ];
    nft(&net.ns("n"), &router_loss).unwrap();
    let rule = format!(
        "add rule inet loss out oifname {}rp numgen random mod 100 < 1 drop",
        net.prefix
    );
    nft(&net.ns("n"), &[rule.as_str()]).unwrap();
    // 50 ms each way through a userspace proxy in the router's namespace.
    let python = std::env::var("DEIXIS_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/delay_proxy.py");
    let _proxy = Guard::spawn(
        Command::new("ip")
            .args(["netns", "exec", &net.ns("n"), &python, script])
            .args(["198.18.3.1:7448", "127.0.0.1:7447", "50"]),
    );
    let lab = LiveLab::start_with(net, 1, 0, 7448);
    lab.start_session();
    let file = lab.finish_session();
    let messages = streams(&file);
    assert!(
        messages.iter().any(|(s, _)| s == "plan/request"),
        "the planner planned across the impaired link"
    );
    assert!(
        messages.iter().any(|(s, _)| s == "robot/command"),
        "and its commands"
    );
    assert!(
        trial_ends(&messages) >= 1,
        "no trial completed\n{}",
        lab.logs()
    );
    assert_accounted(&lab, &file);
}

/// `just bench-lab`: across the namespaces, through the router, 3 RGB-D cameras at 30 Hz with
/// hands and speech (fake-sensors on the camera host) into the recorder on its own host: the
/// time from `deixis up` to every agent alive, each frame's latency from its source stamp to
/// the recorder's receive time (the namespaces share one clock), and the throughput.
/// Writes bench/results/lab.json.
#[test]
#[ignore = "a benchmark: just bench-lab"]
fn bench_lab_across_namespaces() {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let Some(net) = net_or_skip("x") else { return };
    let seconds = 10.0;
    let dir = tempfile::tempdir().unwrap();
    let lab_path = dir.path().join("lab.toml");
    let mut text = lab_text(1, 7447);
    let cut = text.find("[[agent]]").unwrap();
    text.truncate(cut);
    let _ = write!(text, "[[agent]]\nkind = \"fake-sensors\"\nhost = \"cam\"\nargs = [\"--duration\", \"{seconds}\"]\n\n[[agent]]\nkind = \"recorder\"\nhost = \"rec\"\n");
    std::fs::write(&lab_path, text).unwrap();
    let started = Instant::now();
    let lab = LiveLab::start_lab(net, dir, lab_path);
    lab.start_session();
    let all_alive = loop {
        let status = lab.status();
        let sensors = LiveLab::agent(&status, "cam", "fake-sensors");
        let recorder = LiveLab::agent(&status, "rec", "recorder");
        if sensors["alive"] == true && recorder["alive"] == true {
            break started.elapsed();
        }
        assert!(started.elapsed() < Duration::from_mins(2), "{status}");
    };
    // fake-sensors exits 0 after its duration; then the session ends.
    let deadline = Instant::now() + Duration::from_mins(2);
    loop {
        let sensors = LiveLab::agent(&lab.status(), "cam", "fake-sensors");
        if sensors["running"] == false && sensors["last_exit"] == "exit 0" {
            break;
        }
        assert!(Instant::now() < deadline, "{sensors}");
        std::thread::sleep(Duration::from_millis(500));
    }
    let out = lab.deixis(&["session", "end", &lab.lab_arg(), "--host", "rec"]);
    assert!(out.status.success());
    let file = std::fs::read_dir(lab.dir.path().join("sessions"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    let all = common::messages(&file);
    let mut latency_ms: Vec<f64> = all
        .iter()
        .filter(|(topic, ..)| topic.ends_with("/rgb") || topic.ends_with("/depth"))
        .map(|(_, log, publish, _)| (*log as f64 - *publish as f64) / 1e6)
        .collect();
    latency_ms.sort_by(f64::total_cmp);
    let pick = |q: f64| latency_ms[((latency_ms.len() - 1) as f64 * q).round() as usize];
    let sensor_messages: Vec<_> = all.iter().filter(|(t, ..)| !t.contains("/lab/")).collect();
    let bytes: usize = sensor_messages.iter().map(|(.., d)| d.len()).sum();
    let span_s = (sensor_messages.last().unwrap().1 - sensor_messages[0].1) as f64 / 1e9;
    let published = lab.published();
    let result = serde_json::json!({
        "command": if cfg!(debug_assertions) {
            "cargo test --workspace --test lab_netns -- --ignored --nocapture bench_lab (debug profile)"
        } else {
            "just bench-lab (release profile)"
        },
        "what": "fake-sensors (3 RGB-D cameras 320x240 at 30 Hz, hands, speech) in one namespace -> router namespace -> recorder namespace, over veth pairs",
        "up_to_every_agent_alive_s": all_alive.as_secs_f64(),
        "frames": latency_ms.len(),
        "frame_latency_source_stamp_to_recorder_receive_ms": {"p50": pick(0.5), "p99": pick(0.99), "max": pick(1.0)},
        "published": published,
        "recorded": sensor_messages.len(),
        "gaps": recorder_meta(&file)["gaps"],
        "throughput_mb_s": bytes as f64 / 1e6 / span_s,
        "messages_per_s": sensor_messages.len() as f64 / span_s,
    });
    println!("{result:#}");
    let out = concat!(env!("CARGO_MANIFEST_DIR"), "/bench/results/lab.json");
    std::fs::write(out, format!("{result:#}\n")).unwrap();
}
