//! `deixis play` over Zenoh: a recording played into a second recorder arrives byte for byte,
//! in order, remapped to another session key, filtered by topic; a late joiner is served a
//! latched stream's latest.

// A test of live processes: its deadlines are on the wall clock; nothing it records comes from it.
#![allow(clippy::disallowed_methods)]

mod common;

use std::time::Duration;

use common::{deixis, endpoint, messages, path_in, publisher_session, run, scratch, Guard};
use deixis_runtime::SimDriver;
use deixis_sensors::{FakeSensors, FakeSensorsConfig};
use zenoh::qos::CongestionControl;
use zenoh::Wait as _;

/// A recorded message: topic, log time, publish time, bytes.
type Message = (String, u64, u64, Vec<u8>);

fn recorder(endpoint: &str, file: &std::path::Path) -> Guard {
    Guard::spawn(
        deixis()
            .args(["record", "--json", "--listen", endpoint, "--out"])
            .arg(file)
            .stdout(std::process::Stdio::piped()),
    )
}

fn stop(g: Guard) {
    std::thread::sleep(Duration::from_millis(500));
    g.signal("INT");
    let out = g.wait_output();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Records 20 frame sets of the fake sensors (published as their driver makes them) to
/// `a.mcap` in `dir`; returns its path and its messages.
fn record_fake_sensors(dir: &tempfile::TempDir) -> (std::path::PathBuf, Vec<Message>) {
    let original = path_in(dir, "a.mcap");
    let ep = endpoint();
    let r = recorder(&ep, &original);
    let session = publisher_session(&ep);
    let mut sim = SimDriver::new(3, 1_700_000_000_000_000_000);
    sim.add(Box::new(FakeSensors::new(FakeSensorsConfig {
        width: 32,
        height: 24,
        frames: Some(20),
        ..FakeSensorsConfig::default()
    })))
    .unwrap();
    let mut out = Vec::new();
    sim.run_until(u64::MAX, &mut |m| out.push(m.clone()));
    for m in &out {
        let p = session
            .declare_publisher(format!("deixis/t/s/{}", m.stream))
            .congestion_control(CongestionControl::Block)
            .wait()
            .unwrap();
        p.put(m.payload.clone()).wait().unwrap();
    }
    stop(r);
    drop(session);
    let recorded = messages(&original);
    assert_eq!(recorded.len(), out.len());
    (original, recorded)
}

#[test]
fn play_republishes_byte_for_byte_in_order() {
    let dir = scratch();
    let (original, recorded) = record_fake_sensors(&dir);

    // Played (as fast as possible) into a second recorder, under another session key, with
    // the depth images left out.
    let copy = path_in(&dir, "b.mcap");
    let ep2 = endpoint();
    let r2 = recorder(&ep2, &copy);
    std::thread::sleep(Duration::from_millis(300));
    let played = run(&[
        "play",
        original.to_str().unwrap(),
        "--rate",
        "0",
        "--session",
        "s2",
        "--exclude",
        "/depth$",
        "--connect",
        &ep2,
    ]);
    assert!(
        played.status.success(),
        "{}",
        String::from_utf8_lossy(&played.stderr)
    );
    stop(r2);
    let again = messages(&copy);
    let want: Vec<_> = recorded
        .iter()
        .filter(|m| !m.0.ends_with("/depth"))
        .collect();
    assert_eq!(again.len(), want.len());
    for (got, want) in again.iter().zip(&want) {
        assert_eq!(got.0, want.0.replacen("/s/", "/s2/", 1));
        assert!(got.3 == want.3, "bytes differ on {}", want.0);
    }
}

/// The table latches the calibration: a player serves its latest to a subscriber that joins
/// after it went out, as the live driver does.
#[test]
fn play_serves_a_latched_stream_to_a_late_joiner() {
    // A golden session: 12 s of recorded time, its one calibration at the start.
    let original = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recordings/golden/expected/p01-fetch-tools-m.mcap");
    let key = "deixis/golden/p01-fetch-tools-m/calibration";
    let calibration = messages(&original)
        .into_iter()
        .find(|m| m.0 == key)
        .expect("the golden session holds a calibration")
        .3;
    let ep = endpoint();
    let player = Guard::spawn(
        deixis()
            .args(["play", original.to_str().unwrap(), "--listen"])
            .arg(&ep)
            .stderr(std::process::Stdio::piped()),
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    // Joins once the player listens.
    let late = loop {
        let bus = deixis_runtime::BusConfig {
            connect: vec![ep.clone()],
            connect_timeout_ms: 500,
            ..Default::default()
        };
        match deixis_runtime::open_session(&bus) {
            Ok(session) => break session,
            Err(e) => assert!(std::time::Instant::now() < deadline, "{e}"),
        }
    };
    let served = loop {
        let replies = late
            .get(key)
            .timeout(Duration::from_millis(500))
            .wait()
            .unwrap();
        if let Some(bytes) = replies
            .iter()
            .find_map(|r| r.result().ok().map(|s| s.payload().to_bytes().into_owned()))
        {
            break bytes;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the player never served the calibration"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(served == calibration, "the served calibration differs");
    drop(late);
    player.signal("INT");
    let out = player.wait_output();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn play_refuses_bad_input() {
    let dir = scratch();
    let junk = path_in(&dir, "junk.mcap");
    std::fs::write(&junk, b"nope").unwrap();
    let out = run(&["play", junk.to_str().unwrap(), "--rate", "0"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("junk.mcap") && err.lines().count() == 1,
        "{err}"
    );
    let out = run(&["play", junk.to_str().unwrap(), "--rate=-1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rate"));
}
