//! The recorder as a real process on loopback Zenoh: lossless, byte for byte, and recoverable
//! after kill -9.

mod common;

use std::time::Duration;

use common::{deixis, endpoint, messages, path_in, publisher_session, run, scratch, Guard};
use deixis_runtime::{Outgoing, SimDriver};
use deixis_sensors::{FakeSensors, FakeSensorsConfig};
use zenoh::qos::CongestionControl;
use zenoh::Wait as _;

/// Deterministic sensor messages (small images) to publish from the test.
fn sensor_messages(frames: u64) -> Vec<Outgoing> {
    sensor_messages_at(64, 48, frames)
}

/// Deterministic sensor messages with `width` x `height` images.
fn sensor_messages_at(width: u32, height: u32, frames: u64) -> Vec<Outgoing> {
    let mut sim = SimDriver::new(3, 1_700_000_000_000_000_000);
    let config = FakeSensorsConfig {
        width,
        height,
        frames: Some(frames),
        ..FakeSensorsConfig::default()
    };
    sim.add(Box::new(FakeSensors::new(config))).unwrap();
    let mut out = Vec::new();
    sim.run_until(u64::MAX, &mut |m| out.push(m.clone()));
    out
}

fn start_recorder(endpoint: &str, file: &std::path::Path) -> Guard {
    Guard::spawn(
        common::recorder_command(
            endpoint,
            file,
            std::process::Stdio::piped(),
            std::process::Stdio::inherit(),
        )
        .arg("--json"),
    )
}

fn publish_all(session: &zenoh::Session, messages: &[Outgoing], pace: Option<Duration>) {
    let mut publishers = std::collections::BTreeMap::new();
    for message in messages {
        let key = format!("deixis/t/s/{}", message.stream);
        let publisher = publishers.entry(key.clone()).or_insert_with(|| {
            session
                .declare_publisher(key)
                .congestion_control(CongestionControl::Block)
                .wait()
                .unwrap()
        });
        publisher.put(message.payload.clone()).wait().unwrap();
        if let Some(pace) = pace {
            std::thread::sleep(pace);
        }
    }
}

#[test]
fn records_every_message_byte_for_byte() {
    let dir = scratch();
    let file = path_in(&dir, "session.mcap");
    let ep = endpoint();
    let recorder = start_recorder(&ep, &file);
    let session = publisher_session(&ep);
    let expected = sensor_messages(90);
    publish_all(&session, &expected, None);
    // An unknown payload on a known stream and a message off the deixis layout.
    session
        .put("deixis/t/s/robot/state", "not an event")
        .wait()
        .unwrap();
    session.put("deixis/t/s/unheard/of", "{}").wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    recorder.signal("INT");
    let output = recorder.wait_output();
    assert!(
        output.status.success(),
        "recorder failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(report["messages"], expected.len() as u64 + 2);
    assert_eq!(report["unknown"], 2);
    assert_eq!(report["gaps"], 0);
    // 4 MB of small frames never put the writer a quarter of its 64 MB queue behind: every
    // image chunk is compressed.
    assert!(report["image_chunks"].as_u64().unwrap() >= 1, "{report}");
    assert_eq!(report["image_chunks_uncompressed"], 0, "{report}");

    let recorded = messages(&file);
    let known: Vec<_> = recorded
        .iter()
        .filter(|m| !m.0.ends_with("unheard/of") && m.3 != b"not an event")
        .collect();
    assert_eq!(known.len(), expected.len());
    for (got, want) in known.iter().zip(&expected) {
        assert_eq!(got.0, format!("deixis/t/s/{}", want.stream));
        assert_eq!(got.2, want.stamp_ns, "publish time is the source stamp");
        assert!(got.3 == want.payload, "bytes differ on {}", want.stream);
    }

    let info = run(&["info", "--json", file.to_str().unwrap()]);
    assert!(info.status.success());
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(info["from_summary"], true);
    assert_eq!(info["messages"], expected.len() as u64 + 2);
    assert_eq!(info["unknown_messages"], 2);
    assert_eq!(info["gaps"], 0);
    assert_eq!(info["library"], deixis_recordings::LIBRARY);
    let attachments = info["attachments"].as_array().unwrap();
    assert!(
        attachments.iter().any(|a| a["name"] == "calibration.json"),
        "calibration attached: {attachments:?}"
    );
    let metadata = info["metadata"].as_array().unwrap();
    assert!(metadata
        .iter()
        .any(|m| m[0] == "deixis.session" && m[1]["study"] == "t"));
}

/// Behind its cameras, the recorder stores image chunks uncompressed rather than hold them
/// back: with a queue of 64 KB, any batch holding a 320 x 240 frame (307 KB) is a quarter of
/// it, so the chunks that fill during the burst are stored as they are. Every frame still
/// arrives byte for byte, the file names each chunk's compression, and the recorder's closing
/// metadata counts them.
#[test]
fn behind_the_cameras_image_chunks_are_stored_uncompressed() {
    let dir = scratch();
    let file = path_in(&dir, "behind.mcap");
    let config = path_in(&dir, "small-queue.toml");
    std::fs::write(&config, "[record]\nqueue_bytes = 65536\n").unwrap();
    let ep = endpoint();
    let recorder = Guard::spawn(
        common::recorder_command(
            &ep,
            &file,
            std::process::Stdio::piped(),
            std::process::Stdio::inherit(),
        )
        .arg("--json")
        .arg("--config")
        .arg(&config),
    );
    let session = publisher_session(&ep);
    let expected = sensor_messages_at(320, 240, 20);
    publish_all(&session, &expected, None);
    std::thread::sleep(Duration::from_millis(500));
    recorder.signal("INT");
    let output = recorder.wait_output();
    assert!(output.status.success());
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(report["messages"], expected.len() as u64);
    let raw = report["image_chunks_uncompressed"].as_u64().unwrap();
    assert!(raw >= 2, "{report}");
    let recorded = messages(&file);
    assert_eq!(recorded.len(), expected.len());
    for (got, want) in recorded.iter().zip(&expected) {
        assert!(got.3 == want.payload, "bytes differ on {}", want.stream);
    }
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let uncompressed = summary
        .chunk_indexes
        .iter()
        .filter(|c| c.compression.is_empty())
        .count() as u64;
    assert_eq!(uncompressed, raw);
    let info = run(&["info", "--json", file.to_str().unwrap()]);
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    let metadata = info["metadata"].as_array().unwrap();
    assert!(
        metadata.iter().any(|m| m[0] == "deixis.recorder"
            && m[1]["image_chunks_uncompressed"]
                .as_str()
                .and_then(|v| v.parse::<u64>().ok())
                == Some(raw)),
        "{metadata:?}"
    );
}

#[test]
fn counts_sequence_gaps_per_publisher() {
    let dir = scratch();
    let file = path_in(&dir, "gaps.mcap");
    let ep = endpoint();
    let recorder = start_recorder(&ep, &file);
    let session = publisher_session(&ep);
    let mut messages = sensor_messages(10);
    // Drop two RGB frames of camera 0 (seq 3 and 4) as a lossy link would.
    messages.retain(|m| !(m.stream == "camera/0/rgb" && (m.id.seq == 3 || m.id.seq == 4)));
    publish_all(&session, &messages, None);
    std::thread::sleep(Duration::from_millis(500));
    recorder.signal("TERM");
    let output = recorder.wait_output();
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(report["gaps"], 2);
    assert_eq!(report["gaps_by_publisher"]["fake-sensors camera/0/rgb"], 2);
}

#[test]
fn kill_9_then_recover_loses_at_most_the_chunk_bound() {
    let dir = scratch();
    let file = path_in(&dir, "killed.mcap");
    let fixed = path_in(&dir, "fixed.mcap");
    let ep = endpoint();
    let recorder = start_recorder(&ep, &file);
    let session = publisher_session(&ep);
    let expected = sensor_messages(150);
    let start = deixis_runtime::wall_clock_ns();
    // About 3.5 s of traffic at 1500 messages/s, then kill -9 while it still flows.
    let killer = {
        let pid = recorder.pid();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(2500));
            let killed_ns = deixis_runtime::wall_clock_ns();
            std::process::Command::new("kill")
                .args(["-9", &pid.to_string()])
                .status()
                .unwrap();
            killed_ns
        })
    };
    publish_all(&session, &expected, Some(Duration::from_micros(600)));
    let killed_ns = killer.join().unwrap();
    assert!(
        killed_ns < deixis_runtime::wall_clock_ns(),
        "publishing outlasted the kill"
    );
    drop(recorder);

    let info = run(&["info", file.to_str().unwrap()]);
    assert!(!info.status.success());
    let stderr = String::from_utf8_lossy(&info.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("truncated") && stderr.contains("recover"),
        "{stderr}"
    );

    let out = run(&[
        "recover",
        "--json",
        file.to_str().unwrap(),
        "--out",
        fixed.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["input_complete"], false);
    assert_eq!(report["gaps"], 0);
    let saved = messages(&fixed);
    assert!(!saved.is_empty());
    // Camera images and the other events are chunked apart (two lanes), so a crash cuts each
    // lane on its own: what was saved of a lane is exactly the start of what was published on
    // it, and each lane loses at most the chunk bound.
    let image = |stream: &str| stream.ends_with("/rgb") || stream.ends_with("/depth");
    for lane in [true, false] {
        let got: Vec<_> = saved.iter().filter(|m| image(&m.0) == lane).collect();
        let want: Vec<_> = expected
            .iter()
            .filter(|m| image(&m.stream) == lane)
            .collect();
        assert!(
            !got.is_empty(),
            "nothing saved of the lane (images: {lane})"
        );
        for (got, want) in got.iter().zip(&want) {
            assert_eq!(got.0, format!("deixis/t/s/{}", want.stream));
            assert!(got.3 == want.payload, "bytes differ on {}", want.stream);
        }
        let last_log_ns = got.last().unwrap().1;
        let lost_ns = killed_ns.saturating_sub(last_log_ns);
        assert!(
            lost_ns < 1_600_000_000,
            "lost {} ms of data (images: {lane}; bound 1000 ms + scheduling)",
            lost_ns / 1_000_000
        );
    }
    assert!(saved.last().unwrap().1 > start);
}

#[test]
fn fake_sensors_process_to_recorder_process() {
    let dir = scratch();
    let file = path_in(&dir, "live.mcap");
    let ep = endpoint();
    let recorder = start_recorder(&ep, &file);
    let sensors = deixis()
        .args([
            "agent",
            "fake-sensors",
            "--study",
            "t",
            "--session",
            "s",
            "--width",
            "80",
            "--height",
            "60",
        ])
        .args([
            "--frames",
            "45",
            "--wait-for-recorder",
            "20",
            "--connect",
            &ep,
        ])
        .output()
        .unwrap();
    assert!(
        sensors.status.success(),
        "{}",
        String::from_utf8_lossy(&sensors.stderr)
    );
    std::thread::sleep(Duration::from_millis(500));
    recorder.signal("INT");
    let output = recorder.wait_output();
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    // calibration + 45 frame sets of (3 cameras x rgb, depth, hands + hand state).
    assert_eq!(report["messages"], 1 + 45 * 10);
    assert_eq!(report["gaps"], 0);
    assert_eq!(report["unknown"], 0);
}

/// While it records, the recorder prints a status line to stderr at the interval asked for,
/// and warns instead once nothing has arrived for that long.
#[test]
fn status_lines_show_progress_and_silence() {
    let dir = scratch();
    let file = path_in(&dir, "status.mcap");
    let ep = endpoint();
    let recorder = Guard::spawn(
        deixis()
            .args([
                "record",
                "--json",
                "--status-secs",
                "0.4",
                "--duration",
                "4",
            ])
            .args(["--listen", &ep, "--out"])
            .arg(&file)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped()),
    );
    let session = publisher_session(&ep);
    let expected = sensor_messages(5);
    publish_all(&session, &expected, Some(Duration::from_millis(2)));
    let output = recorder.wait_output();
    assert!(output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    assert!(
        lines.iter().all(|l| l.starts_with("recording ")),
        "{stderr}"
    );
    // Counting while messages come, then warning once they stop (the count stays).
    let counting = lines
        .iter()
        .position(|l| !l.contains("nothing received") && !l.contains(": 0 messages"))
        .unwrap_or_else(|| panic!("no status line with messages: {stderr}"));
    let total = format!("{} messages", expected.len());
    let silent = lines[counting..]
        .iter()
        .find(|l| l.contains("nothing received"))
        .unwrap_or_else(|| panic!("no warning after the messages stopped: {stderr}"));
    assert!(silent.contains(&total), "{silent}");
    assert!(
        lines.len() >= 6,
        "{} status lines in 4 s at 0.4 s",
        lines.len()
    );
}
