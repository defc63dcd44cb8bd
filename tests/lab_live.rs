//! A live session from a lab file on loopback: `deixis up` with the router in-process,
//! `deixis session start`, the foot pedal, `deixis status`, `deixis session end`, and what the
//! recording holds of it.

// A test of live processes: its deadlines are on the wall clock; nothing it records comes from it.
#![allow(clippy::disallowed_methods)]

mod common;

use std::time::{Duration, Instant};

use std::process::Command;

use common::{free_port, run, Guard};

fn lab(port: u16) -> String {
    lab_with(
        port,
        r#"["--width", "160", "--height", "120", "--rate-hz", "5", "--targets", "1", "--pedal"]"#,
        "[]",
    )
}

/// The loopback lab with the participant's and the planner's arguments.
fn lab_with(port: u16, participant_args: &str, planner_args: &str) -> String {
    common::loopback_lab("loop", port, participant_args, planner_args)
}

#[test]
fn a_pedal_driven_session_on_loopback_is_recorded_with_its_supervision() {
    let dir = common::scratch();
    let lab_path = dir.path().join("lab.toml");
    std::fs::write(&lab_path, lab(free_port())).unwrap();
    let lab_arg = lab_path.to_str().unwrap();
    let sessions = dir.path().join("sessions");
    let up_log = std::fs::File::create(dir.path().join("up.log")).unwrap();
    let up = Guard::spawn(
        common::deixis()
            .args(["up", lab_arg, "--host", "local", "--with-routers", "--out"])
            .arg(&sessions)
            .arg("--logs")
            .arg(dir.path().join("logs"))
            .stderr(up_log),
    );
    let logs = || common::lab_logs(dir.path());
    // A session start before the supervisor answers is refused with the fix in one line.
    let deadline = Instant::now() + Duration::from_mins(1);
    loop {
        let out = run(&[
            "session",
            "start",
            lab_arg,
            "--consent",
            "video,depth,hand,robot",
        ]);
        if out.status.success() {
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(
                stdout.contains("session p02-fetch-tools-n started"),
                "{stdout}"
            );
            break;
        }
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(Instant::now() < deadline, "{stderr}\n{}", logs());
        std::thread::sleep(Duration::from_millis(300));
    }
    // A second start of another session is refused while this one runs.
    let out = run(&["session", "start", lab_arg, "--participant", "P03"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("end it first"));

    // Agents join within seconds; status shows each one's process and liveliness token.
    let deadline = Instant::now() + Duration::from_mins(1);
    let status = loop {
        let out = run(&["status", lab_arg, "--window", "1", "--json"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let status: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(status["session"]["name"], "p02-fetch-tools-n", "{status}");
        let agents = status["hosts"]["local"]["agents"]
            .as_array()
            .unwrap()
            .clone();
        assert_eq!(agents.len(), 6, "{status}");
        let state_flowing = status["streams"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["stream"] == "robot/state" && s["rate_hz"].as_f64().unwrap() > 20.0);
        if agents
            .iter()
            .all(|a| a["running"] == true && a["alive"] == true)
            && state_flowing
        {
            break status;
        }
        assert!(Instant::now() < deadline, "{status}\n{}", logs());
        std::thread::sleep(Duration::from_millis(500));
    };
    let streams = status["streams"].as_array().unwrap();
    assert!(
        streams
            .iter()
            .any(|s| s["stream"] == "robot/state" && s["rate_hz"].as_f64().unwrap() > 20.0),
        "{status}"
    );

    // Nothing happens until the pedal: then one trial, start to end.
    let out = run(&["session", "trial", lab_arg, "--wait", "--timeout-s", "90"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        logs()
    );
    assert!(
        stdout.contains("trial 0 started") && stdout.contains("trial 0 ended"),
        "{stdout}"
    );

    let out = run(&["session", "end", lab_arg]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let file = sessions.join("p02-fetch-tools-n.mcap");
    let messages = common::messages(&file);
    let on = |stream: &str| {
        messages
            .iter()
            .filter(|(topic, ..)| topic.ends_with(stream))
            .count()
    };
    assert_eq!(on("/study/pedal"), 1);
    assert_eq!(on("/study/trial"), 2, "one trial: its start and end");
    // The trial's outcome may go either way (a first attempt often misses the pointing hold);
    // either way the planner planned and the robot answered.
    assert!(on("/camera/0/video") > 0 && on("/plan/request") > 0 && on("/robot/command") > 0);
    // Every agent's start is recorded (the recorder's own too: it was listening by then).
    let starts: Vec<String> = messages
        .iter()
        .filter(|(topic, ..)| topic.ends_with("/lab/local/agent"))
        .map(|(.., data)| serde_json::from_slice::<serde_json::Value>(data).unwrap())
        .filter(|e| e["change"] == "start")
        .map(|e| e["agent"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(starts.len(), 6, "{starts:?}");
    // The same session is never recorded over.
    let out = run(&["session", "start", lab_arg]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("never overwritten"));
    drop(up);
    let info = deixis_recordings::info(&file).unwrap();
    // The consent given at the start is the session's, and the export keeps to it: no
    // transcript (nor the plan requests that quote it), none of the lab's own streams.
    let meta = &info
        .metadata
        .iter()
        .find(|(n, _)| n == deixis_recordings::SESSION_METADATA)
        .unwrap()
        .1;
    assert_eq!(meta["consent/video"], "true");
    assert_eq!(meta["consent/transcript"], "false");
    let release = dir.path().join("out/release");
    let key = dir.path().join("release.key");
    let out = run(&[
        "export",
        sessions.to_str().unwrap(),
        "--out",
        release.to_str().unwrap(),
        "--new-key",
        key.to_str().unwrap(),
        "--no-register",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let released = common::walk(&release.join("sessions"));
    assert_eq!(released.len(), 1);
    let topics: std::collections::BTreeSet<String> = common::messages(&released[0])
        .into_iter()
        .map(|(topic, ..)| topic.splitn(4, '/').nth(3).unwrap().to_string())
        .collect();
    assert!(
        topics.contains("camera/0/video") && topics.contains("robot/state"),
        "{topics:?}"
    );
    // A robot command can be words for the person (`say`, quoting what was said): without
    // transcript consent none is released.
    for gone in [
        "speech/words",
        "plan/request",
        "robot/command",
        "lab/local/agent",
        "lab/local/clock",
    ] {
        assert!(!topics.contains(gone), "{gone} released: {topics:?}");
    }
    let out = run(&["validate", release.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Issue 16: agents never stall the bus. The planner asks an LLM endpoint that answers
/// nothing for 30 s; meanwhile the robot's state and the cameras keep their rates in the
/// recording, a stop command from the experimenter is carried out at once, and the planner
/// itself, its LLM request offloaded, plans a new instruction while the first is unanswered.
#[test]
fn a_stalled_llm_holds_up_no_other_agent() {
    use zenoh::Wait as _;
    let dir = common::scratch();
    let llm_port = free_port();
    let python = std::env::var("DEIXIS_PYTHON").unwrap_or_else(|_| "python3".into());
    let _llm = Guard::spawn(Command::new(&python).args([
        concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/stall_llm.py"),
        &llm_port.to_string(),
        "30",
    ]));
    let llm_file = dir.path().join("llm.toml");
    std::fs::write(
        &llm_file,
        format!("base_url = \"http://127.0.0.1:{llm_port}/v1\"\nmodel = \"stall\"\ntimeout_s = 40.0\nretries = 0\n"),
    )
    .unwrap();
    let port = free_port();
    let lab_path = dir.path().join("lab.toml");
    std::fs::write(
        &lab_path,
        lab_with(
            port,
            r#"["--width", "160", "--height", "120", "--rate-hz", "5", "--targets", "1", "--first-trial-after-s", "2"]"#,
            &format!("[\"--planner\", \"llm\", \"--llm\", {:?}]", llm_file.to_str().unwrap()),
        ),
    )
    .unwrap();
    let lab_arg = lab_path.to_str().unwrap();
    let sessions = dir.path().join("sessions");
    let _up = Guard::spawn(
        common::deixis()
            .args(["up", lab_arg, "--host", "local", "--with-routers", "--out"])
            .arg(&sessions)
            .arg("--logs")
            .arg(dir.path().join("logs")),
    );
    let deadline = Instant::now() + Duration::from_mins(1);
    while !run(&["session", "start", lab_arg]).status.success() {
        assert!(Instant::now() < deadline, "the session never started");
        std::thread::sleep(Duration::from_millis(300));
    }
    let started = Instant::now();
    // The experimenter's stop, well inside the stall (the instruction ends about 4 s in, the
    // planner asks 0.8 s later and waits 30 s).
    let bus = deixis_runtime::open_session(&deixis_runtime::BusConfig {
        mode: deixis_runtime::Mode::Client,
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        ..Default::default()
    })
    .unwrap();
    let prefix = "deixis/loop/p02-fetch-tools-n";
    let results = bus
        .declare_subscriber(format!("{prefix}/robot/result"))
        .wait()
        .unwrap();
    let requests = bus
        .declare_subscriber(format!("{prefix}/plan/request"))
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_secs(14).saturating_sub(started.elapsed()));
    let stop = deixis_schemas::RobotCommand {
        envelope: deixis_schemas::Envelope {
            source: "experimenter".into(),
            stream: "robot/command".into(),
            ..Default::default()
        },
        command_id: 9001,
        primitive: deixis_schemas::Primitive::Stop,
    };
    let sent = Instant::now();
    bus.put(
        format!("{prefix}/robot/command"),
        deixis_schemas::encode(&stop),
    )
    .wait()
    .unwrap();
    let answered = loop {
        let sample = results
            .recv_timeout(Duration::from_secs(5))
            .unwrap()
            .expect("the robot answered the stop");
        let result: deixis_schemas::RobotResult =
            deixis_schemas::decode(&sample.payload().to_bytes()).unwrap();
        if result.command_id == 9001 {
            break sent.elapsed();
        }
    };
    assert!(
        answered < Duration::from_millis(500),
        "stop answered after {answered:?}"
    );
    // A second instruction during the stall: the planner asks for its program 0.8 s after
    // the words, as it would with no LLM outstanding (its event loop is not the LLM's).
    let words = deixis_schemas::SpeechWords {
        envelope: deixis_schemas::Envelope {
            source: "test-speech".into(),
            stream: "speech/words".into(),
            ..Default::default()
        },
        utterance: 1,
        words: Vec::new(),
        text: "give me the red cup".into(),
        is_final: true,
    };
    let said = Instant::now();
    bus.put(
        format!("{prefix}/speech/words"),
        deixis_schemas::encode(&words),
    )
    .wait()
    .unwrap();
    let planned = loop {
        let sample = requests
            .recv_timeout(Duration::from_secs(5))
            .unwrap()
            .expect("the planner asked for the second instruction's program");
        let request: deixis_schemas::PlanRequest =
            deixis_schemas::decode(&sample.payload().to_bytes()).unwrap();
        if request.instruction == words.text {
            break said.elapsed();
        }
    };
    assert!(
        planned < Duration::from_secs(3),
        "the second instruction was planned after {planned:?}"
    );
    std::thread::sleep(Duration::from_secs(20).saturating_sub(started.elapsed()));
    let out = run(&["session", "end", lab_arg]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    drop(bus);

    let messages = common::messages(&sessions.join("p02-fetch-tools-n.mcap"));
    let words_ns = messages
        .iter()
        .find(|(t, ..)| t.ends_with("/speech/words"))
        .map(|(_, log, ..)| *log)
        .expect("the participant spoke");
    // The planner asks the LLM 0.8 s after the words; from 1 s after that it is stalled.
    let (from, to) = (words_ns + 1_800_000_000, words_ns + 11_800_000_000);
    assert!(
        !messages
            .iter()
            .any(|(t, log, ..)| t.ends_with("/llm/exchange") && *log < to),
        "the LLM answered during the window: no stall"
    );
    // A held-up agent leaves a gap as long as the stall (10 s here). A loaded 2-core CI
    // machine slows the rates somewhat (robot/state was seen at 76 Hz of 100), so the test
    // asserts what a stall would break: no gap over a second, and at least half the rate.
    let (rate, gap) = (
        |stream: &str| {
            let n = messages
                .iter()
                .filter(|(t, log, ..)| t.ends_with(stream) && (from..to).contains(log))
                .count();
            n as f64 / ((to - from) as f64 / 1e9)
        },
        |stream: &str| {
            let mut last = from;
            let mut widest = 0;
            for (_, log, ..) in messages
                .iter()
                .filter(|(t, log, ..)| t.ends_with(stream) && (from..to).contains(log))
            {
                widest = widest.max(log - last);
                last = *log;
            }
            Duration::from_nanos(widest.max(to - last))
        },
    );
    assert!(
        rate("/robot/state") > 50.0 && gap("/robot/state") < Duration::from_secs(1),
        "robot/state at {} Hz, widest gap {:?}",
        rate("/robot/state"),
        gap("/robot/state")
    );
    for camera in 0..3 {
        let stream = format!("/camera/{camera}/video");
        assert!(
            rate(&stream) > 2.5 && gap(&stream) < Duration::from_secs(1),
            "{stream} at {} Hz, widest gap {:?}",
            rate(&stream),
            gap(&stream)
        );
    }
}
