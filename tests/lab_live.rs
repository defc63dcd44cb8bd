//! A live session from a lab file on loopback: `deixis up` with the router in-process,
//! `deixis session start`, the foot pedal, `deixis status`, `deixis session end`, and what the
//! recording holds of it.

// A test of live processes: its deadlines are on the wall clock; nothing it records comes from it.
#![allow(clippy::disallowed_methods)]

mod common;

use std::fmt::Write as _;

use std::time::{Duration, Instant};

use common::{free_port, run, Guard};

fn lab(port: u16) -> String {
    format!(
        r#"name = "looplab"
study = "loop"

[session]
participant = "P02"
task = "fetch_tools"
condition = "N"

[[router]]
name = "hub"
host = "local"
listen = ["tcp/127.0.0.1:{port}"]

[[host]]
name = "local"
connect = ["tcp/127.0.0.1:{port}"]

[[agent]]
kind = "participant"
host = "local"
args = ["--width", "160", "--height", "120", "--rate-hz", "5", "--targets", "1", "--pedal"]

[[agent]]
kind = "hand"
host = "local"

[[agent]]
kind = "scene"
host = "local"

[[agent]]
kind = "planner"
host = "local"

[[agent]]
kind = "panda"
host = "local"

[[agent]]
kind = "recorder"
host = "local"
"#
    )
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
    let logs = || {
        let mut text = std::fs::read_to_string(dir.path().join("up.log")).unwrap_or_default();
        for agent in [
            "participant",
            "hand",
            "scene",
            "planner",
            "panda",
            "recorder",
        ] {
            let path = dir
                .path()
                .join(format!("logs/p02-fetch-tools-n/{agent}.log"));
            let _ = write!(
                text,
                "--- {agent}\n{}",
                std::fs::read_to_string(path).unwrap_or_default()
            );
        }
        text
    };
    // A session start before the supervisor answers is refused with the fix in one line.
    let deadline = Instant::now() + Duration::from_mins(1);
    loop {
        let out = run(&["session", "start", lab_arg]);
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
    assert!(on("/camera/0/rgb") > 0 && on("/plan/program") > 0 && on("/robot/command") > 0);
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
    assert!(deixis_recordings::info(&file).is_ok());
}
