//! Issue 17: a secured lab on loopback. `deixis certs` makes the lab CA, a certificate and a
//! password per node; the router listens on TLS only, asks every client for a certificate of
//! the lab CA (mutual TLS) and a password, and enforces the access control `deixis acl` prints.
//! While a session runs, rogue clients try what an intruder on the lab network would.

// A test of live processes: its deadlines are on the wall clock; nothing it records comes from it.
#![allow(clippy::disallowed_methods)]

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::{free_port, run, walk, Guard};
use deixis_runtime::{BusConfig, Mode, TlsConfig};
use zenoh::Wait as _;

fn lab_text(port: u16) -> String {
    format!(
        r#"name = "seclab"
study = "sec"

[session]
participant = "P04"
task = "fetch_tools"
condition = "N"

[security]
certs = "certs"
passwords = true

[[router]]
name = "hub"
host = "local"
listen = ["tls/127.0.0.1:{port}"]

[[host]]
name = "local"
connect = ["tls/127.0.0.1:{port}"]

[[agent]]
kind = "participant"
host = "local"
args = ["--width", "160", "--height", "120", "--rate-hz", "15", "--targets", "1", "--first-trial-after-s", "3"]

[[agent]]
kind = "hand"
host = "local"

[[agent]]
kind = "scene"
host = "local"

[[agent]]
kind = "planner"
host = "local"
args = ["--planner", "rules"]

[[agent]]
kind = "panda"
host = "local"

[[agent]]
kind = "recorder"
host = "local"
"#
    )
}

/// A client of the router at `port` holding `name`'s certificate (none: `None`) and the
/// password file `auth`.
fn client(
    port: u16,
    certs: &Path,
    name: Option<&str>,
    auth: Option<PathBuf>,
    scheme: &str,
) -> Result<zenoh::Session, String> {
    let bus = BusConfig {
        mode: Mode::Client,
        connect: vec![format!("{scheme}/127.0.0.1:{port}")],
        connect_timeout_ms: 3000,
        tls: Some(TlsConfig {
            root_ca: certs.join("ca.pem"),
            certificate: name.map(|n| certs.join(format!("{n}.pem"))),
            private_key: name.map(|n| certs.join(format!("{n}.key"))),
            mtls: name.is_some(),
        }),
        auth_file: auth,
        ..BusConfig::default()
    };
    deixis_runtime::open_session(&bus).map_err(|e| e.to_string())
}

fn mode(path: &Path) -> u32 {
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::metadata(path).unwrap().permissions().mode() & 0o777
}

#[test]
fn certs_and_acl_are_made_from_the_lab_file() {
    let dir = common::scratch();
    let lab = dir.path().join("lab.toml");
    std::fs::write(&lab, lab_text(7447)).unwrap();
    let certs = dir.path().join("certs");
    let lab_arg = lab.to_str().unwrap();
    let out = run(&["certs", "--out", certs.to_str().unwrap(), lab_arg]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for name in [
        "hub",
        "local",
        "participant",
        "hand",
        "scene",
        "planner",
        "panda",
        "recorder",
        "experimenter",
    ] {
        assert_eq!(
            mode(&certs.join(format!("{name}.key"))),
            0o600,
            "{name}.key"
        );
        assert_eq!(
            mode(&certs.join(format!("{name}.pwd"))),
            0o600,
            "{name}.pwd"
        );
        assert!(certs.join(format!("{name}.pem")).is_file());
    }
    assert_eq!(mode(&certs.join("ca.key")), 0o600);
    assert_eq!(mode(&certs.join("routers.pwd")), 0o600);
    // Re-running keeps the CA; --new-ca replaces it.
    let ca = std::fs::read(certs.join("ca.pem")).unwrap();
    let again = run(&["certs", "--out", certs.to_str().unwrap(), lab_arg]);
    assert!(String::from_utf8_lossy(&again.stdout).starts_with("kept the lab CA"));
    assert_eq!(std::fs::read(certs.join("ca.pem")).unwrap(), ca);
    let renewed = run(&[
        "certs",
        "--new-ca",
        "--out",
        certs.to_str().unwrap(),
        lab_arg,
    ]);
    assert!(renewed.status.success());
    assert_ne!(std::fs::read(certs.join("ca.pem")).unwrap(), ca);

    // The access control: deny by default; the planner receives no camera stream; only the
    // recorder subscribes to everything.
    let out = run(&["acl", lab_arg]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let acl: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(acl["default_permission"], "deny");
    let rules = acl["rules"].as_array().unwrap();
    let keys_of = |id: &str| -> Vec<String> {
        rules
            .iter()
            .find(|r| r["id"] == id)
            .map(|r| {
                r["key_exprs"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|k| k.as_str().unwrap().to_string())
                    .collect()
            })
            .unwrap_or_default()
    };
    assert!(keys_of("planner-receive")
        .iter()
        .all(|k| !k.contains("camera")));
    assert!(keys_of("hand-receive").contains(&"deixis/sec/*/camera/*/depth".to_string()));
    assert!(keys_of("hand-receive").contains(&"deixis/sec/*/camera/*/compressed_depth".to_string()));
    assert_eq!(keys_of("recorder-record"), vec!["deixis/**"]);
    let everything = rules
        .iter()
        .filter(|r| {
            r["key_exprs"]
                .as_array()
                .unwrap()
                .iter()
                .any(|k| k == "deixis/**" || k == "**")
                && r["messages"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|m| m == "declare_subscriber")
                && r["flows"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|f| f == "ingress")
        })
        .map(|r| r["id"].as_str().unwrap().to_string())
        .collect::<Vec<_>>();
    assert_eq!(everything, vec!["hub-all", "recorder-record"]);
}

#[test]
fn rogue_clients_are_kept_out_of_a_secured_session() {
    let dir = common::scratch();
    let port = free_port();
    let lab = dir.path().join("lab.toml");
    std::fs::write(&lab, lab_text(port)).unwrap();
    let lab_arg = lab.to_str().unwrap();
    let certs = dir.path().join("certs");
    let out = run(&[
        "certs",
        "--out",
        certs.to_str().unwrap(),
        lab_arg,
        "--name",
        "visitor",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sessions = dir.path().join("sessions");
    let logs = dir.path().join("logs");
    let up_log = std::fs::File::create(dir.path().join("up.log")).unwrap();
    let _up = Guard::spawn(
        common::deixis()
            .args(["up", lab_arg, "--host", "local", "--with-routers", "--out"])
            .arg(&sessions)
            .arg("--logs")
            .arg(&logs)
            .stderr(up_log),
    );
    let up_log = || std::fs::read_to_string(dir.path().join("up.log")).unwrap_or_default();
    let deadline = Instant::now() + Duration::from_mins(1);
    loop {
        let out = run(&["session", "start", lab_arg]);
        if out.status.success() {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "{}\n{}",
            String::from_utf8_lossy(&out.stderr),
            up_log()
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    let started = Instant::now();
    let prefix = "deixis/sec/p04-fetch-tools-n";

    // No certificate: the mutual-TLS handshake fails.
    let e = client(port, &certs, None, Some(certs.join("hand.pwd")), "tls").unwrap_err();
    assert!(!e.is_empty());
    // Plain TCP to the TLS-only router: nothing answers.
    assert!(client(
        port,
        &certs,
        Some("hand"),
        Some(certs.join("hand.pwd")),
        "tcp"
    )
    .is_err());
    // The hand's certificate with a wrong password: refused.
    let wrong = dir.path().join("wrong.pwd");
    std::fs::write(&wrong, "hand:not-the-password\n").unwrap();
    assert!(client(port, &certs, Some("hand"), Some(wrong), "tls").is_err());

    // A certificate and password of the lab for a name the lab file does not know: it gets
    // in, but no policy names it, so it is denied everything.
    let visitor = client(
        port,
        &certs,
        Some("visitor"),
        Some(certs.join("visitor.pwd")),
        "tls",
    );
    let visitor_frames = visitor
        .as_ref()
        .map(|v| {
            v.declare_subscriber(format!("{prefix}/camera/0/rgb"))
                .wait()
                .unwrap()
        })
        .expect("a certificate and password of the lab connect");
    let alive_key = "deixis/@lab/seclab/alive/**";
    // How many liveliness tokens under `key` a session sees.
    let replies = |session: &zenoh::Session, key: &str| -> usize {
        session
            .liveliness()
            .get(key)
            .timeout(Duration::from_secs(2))
            .wait()
            .map_or(0, |r| {
                r.iter().filter(|reply| reply.result().is_ok()).count()
            })
    };
    let tokens_seen = |session: &zenoh::Session| replies(session, alive_key);
    // What it may see of the lab: no liveliness token (zenoh issue 1562 reported tokens
    // passing a deny-all policy; with zenoh 1.10.2 a liveliness query of a subject with no
    // policy gets none), while a node of the lab sees every agent's.
    let visitor = visitor.expect("a certificate and password of the lab connect");
    assert_eq!(
        tokens_seen(&visitor),
        0,
        "the visitor saw liveliness tokens"
    );

    // The planner's stolen credentials: it may not read the cameras nor put what it does not
    // own (the robot's results, camera frames); the hand's may not command the robot.
    let planner = client(
        port,
        &certs,
        Some("planner"),
        Some(certs.join("planner.pwd")),
        "tls",
    )
    .expect("the planner's own credentials connect");
    // Its certificate claims a recorder listens, a host's supervisor and an agent are alive:
    // tokens only a recorder, that host and that agent may declare.
    let forged = [
        "deixis/@recorder/forged",
        "deixis/@lab/seclab/host/ghost",
        "deixis/@lab/seclab/alive/local/ghost",
    ];
    let _forged_tokens: Vec<_> = forged
        .iter()
        .map(|key| planner.liveliness().declare_token(*key).wait().unwrap())
        .collect();
    let frames = planner
        .declare_subscriber(format!("{prefix}/camera/0/rgb"))
        .wait()
        .unwrap();
    let plans = planner
        .declare_subscriber(format!("{prefix}/scene/objects"))
        .wait()
        .unwrap();
    let hand = client(
        port,
        &certs,
        Some("hand"),
        Some(certs.join("hand.pwd")),
        "tls",
    )
    .expect("the hand's own credentials connect");
    let rogue = |stream: &str| deixis_schemas::Envelope {
        source: "rogue".into(),
        stream: stream.into(),
        ..Default::default()
    };
    let command = deixis_schemas::RobotCommand {
        envelope: rogue("robot/command"),
        command_id: 4242,
        primitive: deixis_schemas::Primitive::PointAtPos {
            pos_m: [0.4, 0.0, 0.1],
        },
    };
    let result = deixis_schemas::RobotResult {
        envelope: rogue("robot/result"),
        command_id: 4242,
        ok: true,
        detail: String::new(),
        failure: None,
    };
    for _ in 0..10 {
        hand.put(
            format!("{prefix}/robot/command"),
            deixis_schemas::encode(&command),
        )
        .wait()
        .unwrap();
        planner
            .put(
                format!("{prefix}/robot/result"),
                deixis_schemas::encode(&result),
            )
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_millis(300));
    }
    // The session runs on, at least 22 s and until its trial has ended (the cameras' 15 frame
    // sets a second load a debug build on 2 cores: the trial may take longer), watched with
    // the recorder's credentials; the planner's credentials still get what the planner
    // consumes.
    let watcher = client(
        port,
        &certs,
        Some("recorder"),
        Some(certs.join("recorder.pwd")),
        "tls",
    )
    .expect("the recorder's credentials connect");
    let trials = watcher
        .declare_subscriber(format!("{prefix}/study/trial"))
        .wait()
        .unwrap();
    let deadline = started + Duration::from_secs(90);
    let mut ended = false;
    while !ended && Instant::now() < deadline {
        if let Ok(Some(sample)) = trials.recv_timeout(Duration::from_millis(500)) {
            let text = String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned();
            ended = text.contains("\"phase\":\"end\"");
        }
    }
    std::thread::sleep(Duration::from_secs(22).saturating_sub(started.elapsed()));
    drop((trials, watcher));
    assert!(
        frames.try_recv().unwrap().is_none(),
        "the planner's certificate read a camera frame"
    );
    assert!(
        plans.try_recv().unwrap().is_some(),
        "the planner's certificate received no scene objects: the test shows nothing"
    );
    assert!(
        tokens_seen(&hand) > 0,
        "a node of the lab sees the agents alive"
    );
    for key in forged {
        assert_eq!(
            replies(&hand, key),
            0,
            "the planner's certificate declared {key}"
        );
    }
    // The lab's own tokens pass: the test would show nothing if no token did.
    for key in ["deixis/@recorder/*", "deixis/@lab/seclab/host/local"] {
        assert!(replies(&hand, key) > 0, "no node sees {key}");
    }
    assert!(
        visitor_frames.try_recv().unwrap().is_none(),
        "a certificate the lab does not name read a camera frame"
    );
    drop((frames, plans, planner, hand, visitor_frames, visitor));
    let out = run(&["session", "end", lab_arg]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let file = sessions.join("p04-fetch-tools-n.mcap");
    let messages = common::messages(&file);
    let from_rogue: Vec<&String> = messages
        .iter()
        .filter(|(_, _, _, data)| {
            deixis_schemas::decode_envelope(data).is_ok_and(|e| e.source == "rogue")
        })
        .map(|(topic, ..)| topic)
        .collect();
    assert!(from_rogue.is_empty(), "the recording holds {from_rogue:?}");
    // The live agents publish what places the session in Foxglove's 3D panel, as the
    // simulated ones do (tests/foxglove_3d.rs checks its contents).
    for stream in [
        "camera/0/calibration",
        "camera/tf",
        "robot/tf",
        "robot/3d",
        "scene/3d",
    ] {
        assert!(
            messages.iter().any(|(t, ..)| t
                .strip_prefix(prefix)
                .is_some_and(|s| s == format!("/{stream}"))),
            "the live session has no {stream}"
        );
    }
    // The legitimate session is whole: its trial ended, the robot did what the planner said,
    // nothing was lost.
    let ends = messages
        .iter()
        .filter(|(t, _, _, d)| {
            t.ends_with("/study/trial") && String::from_utf8_lossy(d).contains("\"phase\":\"end\"")
        })
        .count();
    assert!(ends >= 1, "no trial ended\n{}", up_log());
    let results = messages
        .iter()
        .filter(|(t, ..)| t.ends_with("/robot/result"))
        .count();
    let commands = messages
        .iter()
        .filter(|(t, ..)| t.ends_with("/robot/command"))
        .count();
    // The session ends on a timer: the last command may still be running then.
    assert!(
        commands > 0 && results + 1 >= commands,
        "{commands} commands, {results} results"
    );
    let info = deixis_recordings::info(&file).unwrap();
    let meta = |name: &str| {
        info.metadata
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, m)| m.clone())
            .unwrap()
    };
    // The rogue clients cost the session nothing: not one message is missing. (Before deixis
    // patched zenoh-link-tls, zenoh issue 2557, the router's TLS link to the participant was
    // closed every few seconds under this load, 15 frame sets a second, and each reconnect
    // lost a frame set; `RUST_LOG=zenoh_transport=debug` showed "TX task failed: handshake
    // not complete".)
    let recorder_meta = meta(deixis_recordings::RECORDER_METADATA);
    let errors: Vec<String> = walk(&logs)
        .iter()
        .flat_map(|log| {
            std::fs::read_to_string(log)
                .unwrap_or_default()
                .lines()
                .filter(|l| l.contains("ERROR"))
                .map(|l| format!("{}: {l}", log.display()))
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(
        recorder_meta["gaps"], "0",
        "messages lost: {recorder_meta:?}\nzenoh errors in the agents' logs: {errors:#?}"
    );
    assert!(
        recorder_meta["messages"].parse::<u64>().unwrap() > 2000,
        "{recorder_meta:?}"
    );
    let session = meta(deixis_recordings::SESSION_METADATA);
    assert_eq!(session["security"], "mtls+usrpwd+acl");
    assert_eq!(session["tls/ca_sha256"].len(), 64);

    // No key or password in the recording, any log or any process's command line.
    let mut secrets = Vec::new();
    for entry in std::fs::read_dir(&certs).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        match path.extension().and_then(|e| e.to_str()) {
            Some("pwd") => secrets.extend(
                text.lines()
                    .filter_map(|l| l.split_once(':').map(|(_, p)| p.to_string())),
            ),
            // A line from the middle of the key's base64.
            Some("key") => secrets.extend(text.lines().nth(2).map(str::to_string)),
            _ => {}
        }
    }
    assert!(secrets.len() > 10);
    let mut haystacks: Vec<(String, Vec<u8>)> =
        vec![("recording".into(), std::fs::read(&file).unwrap())];
    haystacks.push(("up.log".into(), up_log().into_bytes()));
    for entry in walk(&logs) {
        haystacks.push((entry.display().to_string(), std::fs::read(&entry).unwrap()));
    }
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        if let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) {
            haystacks.push((entry.path().display().to_string(), cmdline));
        }
    }
    for secret in &secrets {
        for (name, bytes) in &haystacks {
            assert!(
                !bytes.windows(secret.len()).any(|w| w == secret.as_bytes()),
                "a secret from {} is in {name}",
                certs.display()
            );
        }
    }
}
