//! Issue 20: a malformed flood on a live session's keys. While a lab session on loopback runs
//! a trial, a hostile client publishes on the streams the agents read, at ten times the
//! session's busiest rate (robot/state, 100 Hz): random bytes, events cut short, events with
//! the wrong types, and one 100 MB payload. The trial still runs start to end, the recorder
//! keeps every flood message flagged as unknown and loses nothing legitimate (no sequence
//! gap), robot/state keeps its rate, and every agent that reads a flooded stream says at exit
//! how many inputs it refused, without a restart and without a flood of log lines.

// A test of live processes: its deadlines are on the wall clock; nothing it records comes from it.
#![allow(clippy::disallowed_methods)]

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{free_port, run, Guard};
use deixis_schemas::EventKind;
use zenoh::qos::CongestionControl;
use zenoh::Wait as _;

const PREFIX: &str = "deixis/flood/p02-fetch-tools-n";

/// The streams flooded, and the agent that reads each.
const FLOODED: [(&str, &str); 6] = [
    ("speech/words", "planner"),
    ("hand/gesture", "planner"),
    ("scene/objects", "planner"),
    ("camera/0/hands", "hand"),
    ("robot/command", "panda"),
    ("robot/say", "participant"),
];

fn lab(port: u16) -> String {
    common::loopback_lab(
        "flood",
        port,
        r#"["--width", "160", "--height", "120", "--rate-hz", "5", "--targets", "1", "--pedal"]"#,
        "[]",
    )
}

/// A small deterministic generator for the random bytes.
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

/// The `n`th flood payload on `stream`: random bytes, an event cut short, or an event whose
/// fields have the wrong types. None of them is a valid event of the stream.
fn bad_payload(stream: &str, n: u64, rng: &mut XorShift) -> Vec<u8> {
    let envelope = format!(
        r#"{{"source":"flooder","build":"flood","stream":"{stream}","seq":{n},"stamp_ns":{}}}"#,
        1_000_000 + n
    );
    // Each stream in turn takes every kind (six streams: the kind goes by the round).
    let payload = match (n / FLOODED.len() as u64) % 3 {
        0 => (0..64).map(|_| rng.next() as u8).collect(),
        1 => {
            let whole = format!(
                r#"{{"envelope":{envelope},"utterance":{n},"words":[],"text":"give me the red cup","is_final":true}}"#
            );
            whole.as_bytes()[..whole.len() / 2].to_vec()
        }
        _ => format!(
            r#"{{"envelope":{envelope},"utterance":"not a number","text":7,"command_id":"x","gesture":[1,2]}}"#
        )
        .into_bytes(),
    };
    let kind = EventKind::of_stream(stream).expect("a known stream");
    assert!(
        kind.validate(&payload).is_err(),
        "flood payload {n} on {stream} is a valid event"
    );
    payload
}

#[test]
fn a_malformed_flood_loses_nothing_and_stops_no_agent() {
    let dir = common::scratch();
    let port = free_port();
    let lab_path = dir.path().join("lab.toml");
    std::fs::write(&lab_path, lab(port)).unwrap();
    let lab_arg = lab_path.to_str().unwrap();
    let sessions = dir.path().join("sessions");
    let logs_dir = dir.path().join("logs");
    let up_log = std::fs::File::create(dir.path().join("up.log")).unwrap();
    let up = Guard::spawn(
        common::deixis()
            .args(["up", lab_arg, "--host", "local", "--with-routers", "--out"])
            .arg(&sessions)
            .arg("--logs")
            .arg(&logs_dir)
            .stderr(up_log),
    );
    let log_of = |agent: &str| {
        std::fs::read_to_string(logs_dir.join(format!("p02-fetch-tools-n/{agent}.log")))
            .unwrap_or_default()
    };
    let logs = || common::lab_logs(dir.path());
    let deadline = Instant::now() + Duration::from_mins(1);
    while !run(&["session", "start", lab_arg]).status.success() {
        assert!(
            Instant::now() < deadline,
            "the session never started\n{}",
            logs()
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    // Every agent up and robot/state flowing before the flood.
    let deadline = Instant::now() + Duration::from_mins(1);
    loop {
        let out = run(&["status", lab_arg, "--window", "1", "--json"]);
        let status: serde_json::Value =
            serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
        let agents = status["hosts"]["local"]["agents"]
            .as_array()
            .cloned()
            .unwrap_or_default();
        let state_flowing = status["streams"].as_array().is_some_and(|s| {
            s.iter()
                .any(|s| s["stream"] == "robot/state" && s["rate_hz"].as_f64().unwrap() > 20.0)
        });
        if agents.len() == 6
            && agents
                .iter()
                .all(|a| a["running"] == true && a["alive"] == true)
            && state_flowing
        {
            break;
        }
        assert!(Instant::now() < deadline, "{status}\n{}", logs());
        std::thread::sleep(Duration::from_millis(500));
    }

    let bus = deixis_runtime::open_session(&deixis_runtime::BusConfig {
        mode: deixis_runtime::Mode::Client,
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        ..Default::default()
    })
    .unwrap();
    let publishers: Vec<_> = FLOODED
        .iter()
        .map(|(stream, _)| {
            let publisher = bus
                .declare_publisher(format!("{PREFIX}/{stream}"))
                .congestion_control(CongestionControl::Block)
                .wait()
                .unwrap();
            (*stream, publisher)
        })
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let flooder = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
            let mut sent = 0_u64;
            let start = Instant::now();
            while !stop.load(Ordering::Relaxed) {
                // 1,000 a second, spread over the streams.
                let due = start + Duration::from_millis(sent);
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
                let (stream, publisher) = &publishers[(sent % FLOODED.len() as u64) as usize];
                let payload = if sent == 2_000 {
                    vec![b'Z'; 100 * 1024 * 1024]
                } else {
                    bad_payload(stream, sent, &mut rng)
                };
                publisher.put(payload).wait().unwrap();
                sent += 1;
            }
            (sent, start.elapsed())
        })
    };

    // One trial, start to end, under the flood.
    let out = run(&["session", "trial", lab_arg, "--wait", "--timeout-s", "120"]);
    stop.store(true, Ordering::Relaxed);
    let (sent, flooded_for) = flooder.join().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("trial 0 ended"),
        "{stdout}{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        logs()
    );
    assert!(sent > 2_000, "the flood sent only {sent} messages");
    // Let the recorder take the last of the flood before the session ends.
    std::thread::sleep(Duration::from_secs(2));
    let out = run(&["session", "end", lab_arg]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    drop(bus);
    drop(up);

    let file = sessions.join("p02-fetch-tools-n.mcap");
    let info = deixis_recordings::info(&file).unwrap();
    let recorder = &info
        .metadata
        .iter()
        .find(|(n, _)| n == deixis_recordings::RECORDER_METADATA)
        .expect("the recorder's closing counts")
        .1;
    // Nothing legitimate lost, and every flood message kept, flagged.
    assert_eq!(recorder["gaps"], "0", "{recorder:?}");
    let unknown: u64 = recorder["unknown"].parse().unwrap();
    assert_eq!(unknown, sent, "flood messages kept flagged: {recorder:?}");
    let bytes = std::fs::read(&file).unwrap();
    let mut flagged = 0_u64;
    let mut states = Vec::new();
    let mut trial_events = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        if message
            .channel
            .metadata
            .contains_key(deixis_recordings::UNKNOWN_KEY)
        {
            flagged += 1;
        } else if message.channel.topic.ends_with("/robot/state") {
            states.push(message.log_time);
        } else if message.channel.topic.ends_with("/study/trial") {
            trial_events += 1;
        }
    }
    assert_eq!(flagged, sent);
    eprintln!(
        "flood: {sent} messages in {:.1} s (one of 100 MB), all {flagged} recorded flagged as \
         unknown; recorder: {recorder:?}",
        flooded_for.as_secs_f64()
    );
    assert_eq!(trial_events, 2, "one trial: its start and end");
    // robot/state kept its rate while the flood ran (100 Hz nominal).
    states.sort_unstable();
    let worst_gap = states.windows(2).map(|w| w[1] - w[0]).max().unwrap();
    assert!(
        worst_gap < 1_000_000_000,
        "robot/state stopped for {} ms",
        worst_gap / 1_000_000
    );
    let rate = states.len() as f64 / ((states[states.len() - 1] - states[0]) as f64 / 1e9);
    assert!(rate > 50.0, "robot/state at {rate:.0} Hz");
    eprintln!(
        "robot/state: {rate:.1} Hz over the session, longest gap {} ms",
        worst_gap / 1_000_000
    );

    // No agent restarted, each flooded one counted what it refused, and the warnings were
    // rate-limited: at most a few lines a second of flood, however many messages came.
    let messages = common::messages(&file);
    let starts = messages
        .iter()
        .filter(|(topic, ..)| topic.ends_with("/lab/local/agent"))
        .filter_map(|(.., data)| serde_json::from_slice::<serde_json::Value>(data).ok())
        .filter(|e| e["change"] == "start")
        .count();
    assert_eq!(starts, 6, "an agent restarted\n{}", logs());
    let line_bound = 12 * (flooded_for.as_secs() as usize + 2) + 20;
    for agent in ["planner", "hand", "panda", "participant"] {
        let log = log_of(agent);
        let summary = log
            .lines()
            .find(|l| l.starts_with(&format!("{agent} published")))
            .unwrap_or_else(|| panic!("{agent} did not say what it did\n{log}"));
        let count = |after: &str| -> u64 {
            let rest = &summary
                [summary.find(after).unwrap_or_else(|| panic!("{summary}")) + after.len()..];
            rest.split(|c: char| !c.is_ascii_digit())
                .next()
                .unwrap()
                .parse()
                .unwrap()
        };
        eprintln!("{summary} [{} log lines]", log.lines().count());
        let dropped = count("(dropped ");
        let errors = count("events; ");
        let streams = FLOODED.iter().filter(|(_, a)| *a == agent).count() as u64;
        let expected = sent / FLOODED.len() as u64 * streams;
        // Random bytes and cut events do not decode as an envelope; wrong types do, and the
        // agent refuses them. Most of each is counted (a little of the flood arrives after
        // the agent stops).
        assert!(
            dropped + errors >= expected / 2 && dropped > 0 && errors > 0,
            "{agent}: {summary} (about {expected} sent to it)"
        );
        assert!(
            log.lines().count() < line_bound,
            "{agent} logged {} lines for {} s of flood",
            log.lines().count(),
            flooded_for.as_secs()
        );
    }
}
