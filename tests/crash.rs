//! kill -9 at seeded random points: 100 live recordings, each recovered and checked against
//! what the publisher itself sent (an exact prefix of each lane, missing at most the lane's
//! last second); and study generation and replay, which must never leave a half-written file
//! under a finished file's name.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use common::{deixis, endpoint, messages, path_in, publisher_session, run, scratch, Guard};
use deixis_runtime::{Outgoing, SimDriver};
use deixis_sensors::{FakeSensors, FakeSensorsConfig};
use rand::{Rng as _, SeedableRng as _};
use zenoh::qos::CongestionControl;
use zenoh::Wait as _;

/// Live recordings killed.
const RUNS: usize = 100;
/// What a lane may lose: its open chunk (flushed at the latest every `chunk_max_age_ms`, 1 s)
/// plus scheduling on a loaded 2-core machine.
const BOUND_NS: u64 = 1_600_000_000;

fn sensor_messages(frames: u64) -> Vec<Outgoing> {
    let mut sim = SimDriver::new(3, 1_700_000_000_000_000_000);
    sim.add(Box::new(FakeSensors::new(FakeSensorsConfig {
        width: 32,
        height: 24,
        frames: Some(frames),
        ..FakeSensorsConfig::default()
    })))
    .unwrap();
    let mut out = Vec::new();
    sim.run_until(u64::MAX, &mut |m| out.push(m.clone()));
    out
}

fn image(stream: &str) -> bool {
    stream.ends_with("/rgb") || stream.ends_with("/depth")
}

/// One recording killed `kill_after_ms` after the publisher starts. Returns a line describing
/// what was lost, or why the run failed.
fn killed_recording(
    run_no: usize,
    kill_after_ms: u64,
    expected: &[Outgoing],
) -> Result<String, String> {
    let dir = scratch();
    let file = path_in(&dir, "killed.mcap");
    let fixed = path_in(&dir, "fixed.mcap");
    let ep = endpoint();
    let recorder = Guard::spawn(&mut common::recorder_command(
        &ep,
        &file,
        std::process::Stdio::null(),
        std::process::Stdio::null(),
    ));
    let session = publisher_session(&ep);
    let stop = Arc::new(AtomicBool::new(false));
    let publisher = {
        let stop = stop.clone();
        let expected = expected.to_vec();
        std::thread::spawn(move || {
            let mut publishers = std::collections::BTreeMap::new();
            // (index of the message, wall time just before its put), per message sent.
            let mut sent = Vec::new();
            for (i, m) in expected.iter().enumerate() {
                if stop.load(Ordering::SeqCst) {
                    break;
                }
                let key = format!("deixis/t/s/{}", m.stream);
                let publisher = publishers.entry(key.clone()).or_insert_with(|| {
                    session
                        .declare_publisher(key)
                        .congestion_control(CongestionControl::Block)
                        .wait()
                        .unwrap()
                });
                sent.push((i, deixis_runtime::wall_clock_ns()));
                publisher.put(m.payload.clone()).wait().unwrap();
                std::thread::sleep(Duration::from_micros(600));
            }
            sent
        })
    };
    std::thread::sleep(Duration::from_millis(kill_after_ms));
    let killed_ns = deixis_runtime::wall_clock_ns();
    let status = std::process::Command::new("kill")
        .args(["-9", &recorder.pid().to_string()])
        .status()
        .map_err(|e| e.to_string())?;
    if !status.success() {
        return Err(format!("run {run_no}: kill failed"));
    }
    stop.store(true, Ordering::SeqCst);
    let sent = publisher
        .join()
        .map_err(|_| "publisher panicked".to_string())?;
    drop(recorder);
    // Killed before its first write reached the file: nothing was saved, and recover says so.
    if std::fs::metadata(&file).map_or(true, |m| m.len() == 0) {
        let must = sent
            .iter()
            .filter(|(_, at)| *at + BOUND_NS < killed_ns)
            .count();
        if must > 0 {
            return Err(format!(
                "run {run_no} (kill at {kill_after_ms} ms): an empty file, but {must} messages were sent more than {} ms before the kill",
                BOUND_NS / 1_000_000
            ));
        }
        let out = run(&[
            "recover",
            file.to_str().unwrap(),
            "--out",
            fixed.to_str().unwrap(),
        ]);
        let said = String::from_utf8_lossy(&out.stderr);
        if out.status.success() || !said.contains("empty file") {
            return Err(format!("run {run_no}: recover of an empty file: {said}"));
        }
        return Ok(format!(
            "kill at {kill_after_ms} ms: nothing written yet ({} sent)",
            sent.len()
        ));
    }
    let out = run(&[
        "recover",
        "--json",
        file.to_str().unwrap(),
        "--out",
        fixed.to_str().unwrap(),
    ]);
    if !out.status.success() {
        return Err(format!(
            "run {run_no} (kill at {kill_after_ms} ms): recover failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let saved = messages(&fixed);
    let mut lines = Vec::new();
    for lane in [true, false] {
        let got: Vec<&(String, u64, u64, Vec<u8>)> =
            saved.iter().filter(|m| image(&m.0) == lane).collect();
        let want: Vec<(usize, u64)> = sent
            .iter()
            .copied()
            .filter(|(i, _)| image(&expected[*i].stream) == lane)
            .collect();
        // What was saved is exactly the start of what was sent on the lane.
        if got.len() > want.len() {
            return Err(format!(
                "run {run_no}: {} saved, {} sent",
                got.len(),
                want.len()
            ));
        }
        for (g, (i, _)) in got.iter().zip(&want) {
            let m = &expected[*i];
            if g.0 != format!("deixis/t/s/{}", m.stream) || g.3 != m.payload {
                return Err(format!(
                    "run {run_no}: saved message differs from sent #{i} ({})",
                    m.stream
                ));
            }
        }
        // Everything sent more than the bound before the kill was saved.
        let must = want
            .iter()
            .filter(|(_, at)| *at + BOUND_NS < killed_ns)
            .count();
        if got.len() < must {
            return Err(format!(
                "run {run_no} (kill at {kill_after_ms} ms, images: {lane}): {} of the {must} messages sent more than {} ms before the kill were saved",
                got.len(),
                BOUND_NS / 1_000_000
            ));
        }
        // How far back from the kill the lane's loss reaches: the first lost message's age.
        let lost_ms = want
            .get(got.len())
            .map_or(0, |(_, at)| killed_ns.saturating_sub(*at) / 1_000_000);
        lines.push(format!(
            "{}/{} (lost the last {lost_ms} ms)",
            got.len(),
            want.len()
        ));
    }
    Ok(format!(
        "kill at {kill_after_ms} ms: saved {} (images) and {} (events)",
        lines[0], lines[1]
    ))
}

#[test]
fn a_hundred_recordings_killed_at_seeded_points_recover_within_the_bound() {
    let expected = sensor_messages(150);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20);
    let kills: Vec<u64> = (0..RUNS).map(|_| rng.gen_range(50..3000)).collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    // Two at a time (a machine of 2 cores): each run has its own port, folder and recorder.
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= RUNS {
                    return;
                }
                let r = killed_recording(i, kills[i], &expected);
                results.lock().unwrap().push((i, r));
            });
        }
    });
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|(i, _)| *i);
    let failures: Vec<&String> = results
        .iter()
        .filter_map(|(_, r)| r.as_ref().err())
        .collect();
    for (i, r) in &results {
        if let Ok(line) = r {
            eprintln!("run {i}: {line}");
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {RUNS} runs failed: {failures:#?}",
        failures.len()
    );
}

/// kill -9, whether or not the process has already finished.
fn kill9(child: &Guard) {
    let _ = std::process::Command::new("kill")
        .args(["-9", &child.pid().to_string()])
        .stderr(std::process::Stdio::null())
        .status();
}

/// Every file in `dir` named as finished reads whole; everything else is a `.partial`.
fn no_half_written_output(dir: &std::path::Path, what: &str) -> usize {
    let mut finished = 0;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    for e in entries {
        let path = e.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".partial") || name == "register.toml" {
            continue;
        }
        assert!(
            path.extension().is_some_and(|e| e == "mcap"),
            "{what}: unexpected {name}"
        );
        let info = run(&["info", path.to_str().unwrap()]);
        assert!(
            info.status.success(),
            "{what}: {name} is named as finished but does not read: {}",
            String::from_utf8_lossy(&info.stderr)
        );
        finished += 1;
    }
    finished
}

#[test]
fn killed_study_generation_and_replay_leave_no_half_written_file() {
    let dir = scratch();
    let config = path_in(&dir, "study.toml");
    std::fs::write(
        &config,
        "participants = 2\nnative_speakers = 1\ntasks = [\"fetch_tools\"]\nconditions = [\"M\", \"N\"]\ntargets_per_task = 1\nmax_trials_per_target = 1\n\n[cameras]\nwidth = 32\nheight = 24\nrate_hz = 2.0\n",
    )
    .unwrap();
    let full = path_in(&dir, "full");
    let o = run(&[
        "study",
        "generate",
        "--config",
        config.to_str().unwrap(),
        "--out",
        full.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    for round in 0..6 {
        let kill_after = rng.gen_range(100..2500);
        // Generation.
        let out = path_in(&dir, &format!("gen-{round}"));
        let child = Guard::spawn(
            deixis()
                .args([
                    "study",
                    "generate",
                    "--config",
                    config.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                ])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null()),
        );
        std::thread::sleep(Duration::from_millis(kill_after));
        kill9(&child);
        drop(child);
        let finished = no_half_written_output(&out, &format!("generate killed at {kill_after} ms"));
        // A finished session is the same bytes a whole run wrote.
        for e in std::fs::read_dir(&out).into_iter().flatten() {
            let path = e.unwrap().path();
            if path.extension().is_some_and(|x| x == "mcap") {
                let name = path.file_name().unwrap();
                assert_eq!(
                    std::fs::read(&path).unwrap(),
                    std::fs::read(full.join(name)).unwrap()
                );
            }
        }
        // Replay.
        let out = path_in(&dir, &format!("replay-{round}"));
        let child = Guard::spawn(
            deixis()
                .args([
                    "replay",
                    full.to_str().unwrap(),
                    "--swap",
                    "planner=language-baseline",
                    "--out",
                    out.to_str().unwrap(),
                ])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null()),
        );
        std::thread::sleep(Duration::from_millis(kill_after));
        kill9(&child);
        drop(child);
        let replayed = no_half_written_output(&out, &format!("replay killed at {kill_after} ms"));
        eprintln!("round {round}: killed at {kill_after} ms: {finished} sessions generated, {replayed} replayed");
    }
}
