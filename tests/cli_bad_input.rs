//! Bad input gives one clear error line and a non-zero exit, never a panic.

mod common;

use common::{path_in, run, scratch};

fn assert_one_line_error(output: &std::process::Output, needle: &str) {
    assert!(!output.status.success(), "expected failure");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "one line expected, got: {stderr}"
    );
    assert!(stderr.contains(needle), "`{needle}` not in: {stderr}");
}

/// A config error: one line that says what and where (file, line, column), then the line of
/// the file with a caret under the offending text, on lines of their own.
fn assert_toml_error(output: &std::process::Output, needle: &str, line: &str) {
    assert!(!output.status.success(), "expected failure");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    let lines: Vec<&str> = stderr.trim_end().lines().collect();
    assert_eq!(
        lines.len(),
        4,
        "the error and a three-line drawing: {stderr}"
    );
    assert!(
        lines[0].starts_with("error: ") && lines[0].contains(needle),
        "{stderr}"
    );
    assert!(lines[0].contains(", column "), "no place in: {stderr}");
    assert!(lines[2].ends_with(&format!("| {line}")), "{stderr}");
    let caret = lines[3].find('^').expect("a caret");
    let text = lines[2].find(line).unwrap();
    assert!(caret >= text, "the caret points into the line: {stderr}");
}

#[test]
fn info_on_a_file_that_is_not_mcap() {
    let dir = scratch();
    let file = path_in(&dir, "notes.mcap");
    std::fs::write(&file, "these are my notes, not a recording").unwrap();
    assert_one_line_error(&run(&["info", file.to_str().unwrap()]), "not an MCAP file");
    assert_one_line_error(
        &run(&["recover", file.to_str().unwrap(), "--out", "/dev/null/x"]),
        "not an MCAP file",
    );
}

#[test]
fn info_on_an_empty_file() {
    let dir = scratch();
    let file = path_in(&dir, "empty.mcap");
    std::fs::write(&file, "").unwrap();
    assert_one_line_error(&run(&["info", file.to_str().unwrap()]), "empty file");
}

#[test]
fn info_on_a_missing_file() {
    let o = run(&["info", "/nonexistent/session.mcap"]);
    assert_one_line_error(&o, "/nonexistent/session.mcap");
    // The cause once, not once per layer of the error.
    let said = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        said.matches("No such file or directory").count(),
        1,
        "{said}"
    );
}

#[test]
fn a_folder_where_a_file_is_expected_is_named_as_such() {
    let dir = scratch();
    let folder = dir.path().to_str().unwrap();
    for args in [
        vec!["info", folder],
        vec!["frame", folder, "--out", "x.png"],
        vec!["recover", folder, "--out", "x.mcap"],
    ] {
        let o = run(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert_one_line_error(&o, &format!("{folder}: is a folder, not a recording"));
    }
    let golden = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/golden/input");
    let o = run(&["eval", golden, "--html", folder]);
    assert_one_line_error(&o, &format!("--html {folder}: is a folder"));
    // Nothing is evaluated (or printed) before the bad argument is found.
    assert!(o.stdout.is_empty());
    // export checks the study before it makes a release key.
    let out = path_in(&dir, "out/release");
    let key = path_in(&dir, "release.key");
    let o = run(&[
        "export",
        "/nonexistent/study",
        "--out",
        out.to_str().unwrap(),
        "--new-key",
        key.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "/nonexistent/study");
    assert!(
        !path_in(&dir, "release.key").exists(),
        "a key was made for nothing"
    );
}

#[test]
fn info_on_a_damaged_summary() {
    let dir = scratch();
    let good = path_in(&dir, "good.mcap");
    write_small_recording(&good);
    let mut bytes = std::fs::read(&good).unwrap();
    // Keep the footer and closing magic but scribble over the summary section before them.
    let len = bytes.len();
    for b in &mut bytes[len - 120..len - 40] {
        *b = 0xff;
    }
    let bad = path_in(&dir, "bad-summary.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    assert_one_line_error(&run(&["info", bad.to_str().unwrap()]), "recover");
    // Cut inside the summary: the footer is gone.
    let cut = path_in(&dir, "cut-summary.mcap");
    std::fs::write(&cut, &std::fs::read(&good).unwrap()[..len - 60]).unwrap();
    assert_one_line_error(&run(&["info", cut.to_str().unwrap()]), "truncated");
    // And recover saves every message from it.
    let fixed = path_in(&dir, "fixed.mcap");
    let out = run(&[
        "recover",
        "--json",
        cut.to_str().unwrap(),
        "--out",
        fixed.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["messages"], 20);
}

#[test]
fn unknown_flags_and_bad_values() {
    assert_one_line_error(&run(&["info", "--bogus", "x"]), "--bogus");
    assert_one_line_error(&run(&["frobnicate"]), "frobnicate");
    assert_one_line_error(
        &run(&["record", "--out", "x.mcap", "--duration", "soon"]),
        "--duration",
    );
    let status = run(&["info", "--bogus", "x"]).status.code();
    assert_eq!(status, Some(2), "usage errors exit 2");
    // Clap's whole message on the line: which argument is missing, the tip for a near miss,
    // the valid values, and the help of the subcommand concerned.
    let o = run(&["replay", "x.mcap"]);
    assert_one_line_error(
        &o,
        "the following required arguments were not provided: --out <OUT>",
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("(see `deixis replay --help`)"));
    let o = run(&["replay", "x.mcap", "--out", "o", "--swaps", "planner=rules"]);
    assert_one_line_error(&o, "tip: a similar argument exists: '--swap'");
    let o = run(&["agent", "panda", "--task", "kitchen"]);
    assert_one_line_error(&o, "[possible values: fetch_tools, open_drawers]");
    assert!(String::from_utf8_lossy(&o.stderr).contains("(see `deixis agent panda --help`)"));
    // Both spellings of a task are the same task everywhere.
    for task in ["fetch-tools", "fetch_tools"] {
        let o = run(&["agent", "panda", "--task", task, "--bogus"]);
        assert_one_line_error(&o, "--bogus");
    }
}

#[test]
fn bad_config_file() {
    let dir = scratch();
    let config = path_in(&dir, "study.toml");
    std::fs::write(&config, "[bus]\nmode = \"peer\"\nlisen = []\n").unwrap();
    let out = run(&[
        "record",
        "--out",
        path_in(&dir, "x.mcap").to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    assert_toml_error(&out, "lisen", "lisen = []");
    assert!(String::from_utf8_lossy(&out.stderr).contains("study.toml: unknown field"));
}

#[test]
fn unreachable_endpoint() {
    let dir = scratch();
    let file = path_in(&dir, "x.mcap");
    let port = common::free_port();
    let out = run(&[
        "record",
        "--out",
        file.to_str().unwrap(),
        "--duration",
        "1",
        "--connect",
        &format!("tcp/127.0.0.1:{port}"),
        "--config",
        write_fast_timeout(&dir).to_str().unwrap(),
    ]);
    assert_one_line_error(&out, &format!("127.0.0.1:{port}"));
    assert!(!file.exists(), "nothing half-written");
    let out = run(&["agent", "fake-sensors", "--connect", "not-an-endpoint"]);
    assert_one_line_error(&out, "not-an-endpoint");
}

fn write_fast_timeout(dir: &tempfile::TempDir) -> std::path::PathBuf {
    let path = path_in(dir, "fast.toml");
    std::fs::write(&path, "[bus]\nconnect_timeout_ms = 1000\n").unwrap();
    path
}

/// Twenty robot/say messages written by the recordings library.
pub fn write_small_recording(path: &std::path::Path) {
    use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions};
    use deixis_schemas::{encode, Envelope, EventKind, RobotSay, SayKind};
    let mut writer = SessionWriter::create(
        path,
        WriteOptions {
            chunk_bytes: 512,
            ..WriteOptions::default()
        },
    )
    .unwrap();
    for seq in 0..20 {
        let say = RobotSay {
            envelope: Envelope {
                source: "r".into(),
                build: "b".into(),
                stream: "robot/say".into(),
                seq,
                stamp_ns: seq * 10,
                causes: vec![],
            },
            text: format!("message {seq}"),
            kind: SayKind::Statement,
        };
        writer
            .write(
                "deixis/a/b/robot/say",
                ChannelClass::Known(EventKind::RobotSay),
                &encode(&say),
                seq * 10,
                seq * 10,
                seq,
            )
            .unwrap();
    }
    writer.finish().unwrap();
}

#[test]
fn study_generate_with_a_bad_config_writes_nothing() {
    let dir = scratch();
    let config = path_in(&dir, "study.toml");
    let out = path_in(&dir, "out");
    let text = String::from_utf8(run(&["study", "default-config"]).stdout).unwrap();
    std::fs::write(
        &config,
        text.replace("seed = 2023", "seed = 2023\nseeed = 4"),
    )
    .unwrap();
    let result = run(&[
        "study",
        "generate",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_toml_error(&result, "seeed", "seeed = 4");
    assert!(!out.exists(), "nothing written");
    // A scene file with overlapping objects: named with the scene's path.
    let scene = path_in(&dir, "bad_scene.toml");
    std::fs::write(&scene, "name = \"x\"\ntask = \"fetch_tools\"\n[person]\nstanding_m = [1.3, 0.0]\nshoulder_height_m = 0.65\nhand = \"right\"\n[[objects]]\nid = \"a\"\nlabel = \"cup\"\ndescription = \"a cup\"\nxy_m = [0.5, 0.0]\nsize_m = [0.1, 0.1, 0.1]\nyaw_rad = 0.0\ncolor = [1, 2, 3]\n[[objects]]\nid = \"b\"\nlabel = \"cup\"\ndescription = \"a cup\"\nxy_m = [0.55, 0.0]\nsize_m = [0.1, 0.1, 0.1]\nyaw_rad = 0.0\ncolor = [1, 2, 3]\n").unwrap();
    std::fs::write(
        &config,
        text.replace(
            "tasks = [\"open_drawers\", \"fetch_tools\"]",
            "tasks = [\"bad_scene.toml\"]",
        )
        .replace("targets_per_task = 3", "targets_per_task = 1"),
    )
    .unwrap();
    let result = run(&[
        "study",
        "generate",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(&result, "overlaps a");
    assert!(!out.exists(), "nothing written");
}

/// `replay --swap`'s help, its error for an unknown component and the README list the same
/// components and implementations.
#[test]
fn the_swap_lists_agree() {
    let list = "planner=rules|language-baseline|llm|recorded|recorded+PLANNER, referent=paper|raycast, hand=rules|FILE.onnx, scene=depth, landmarks=mediapipe[:MODELS_DIR], speech=whisper|http:URL|recorded";
    let help = String::from_utf8_lossy(&run(&["replay", "--help"]).stdout).replace('\n', " ");
    let squeezed: String = help.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(squeezed.contains(list), "{help}");
    let golden = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/golden/input");
    let o = run(&[
        "replay",
        golden,
        "--out",
        "/nonexistent/o",
        "--swap",
        "arm=ur5",
    ]);
    assert_one_line_error(&o, list);
    let o = run(&[
        "replay",
        golden,
        "--out",
        "/nonexistent/o",
        "--swap",
        "planner=gpt",
    ]);
    assert_one_line_error(&o, list);
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    assert!(
        readme.contains(&list.replace('|', "\\|")),
        "README's replay row lists other swaps"
    );
}

/// The sensor swaps check what they need before anything runs: the models' folder, the
/// endpoint's URL, and audio in the recording.
#[test]
fn sensor_swaps_name_what_is_missing() {
    let golden = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/golden/input");
    let swap = |s: &str| run(&["replay", golden, "--out", "/nonexistent/o", "--swap", s]);
    assert_one_line_error(
        &swap("landmarks=mediapipe:/nonexistent/models"),
        "swap \"landmarks=mediapipe:/nonexistent/models\": /nonexistent/models",
    );
    assert_one_line_error(
        &swap("landmarks=openpose"),
        "unknown landmark detector \"openpose\"",
    );
    assert_one_line_error(&swap("speech=http:localhost"), "expected speech=http:URL");
    assert_one_line_error(
        &swap("speech=vosk"),
        "unknown recogniser \"vosk\" (whisper, http:URL or recorded)",
    );
    // The golden study has no microphone.
    let dir = scratch();
    let out = dir.path().join("o");
    let o = run(&[
        "replay",
        golden,
        "--out",
        out.to_str().unwrap(),
        "--swap",
        "speech=http:http://127.0.0.1:9/v1",
    ]);
    assert_one_line_error(
        &o,
        "--swap speech=http:http://127.0.0.1:9/v1: the recording holds no microphone audio",
    );
    assert!(!out.join("p01-open-drawers-m.mcap").exists());
}

#[test]
fn frame_of_a_missing_camera_is_an_error() {
    assert_one_line_error(
        &run(&["frame", "/nonexistent.mcap", "--out", "/tmp/x.png"]),
        "/nonexistent.mcap",
    );
    let dir = scratch();
    let golden = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/golden/input/p01-fetch-tools-m.mcap"
    );
    let png = path_in(&dir, "f.png");
    let png = png.to_str().unwrap();
    // A camera that is not there: the ones that are, listed.
    let o = run(&["frame", golden, "--camera", "5", "--out", png]);
    assert_one_line_error(&o, "no camera \"5\" (cameras: 0, 1, 2)");
    // PNG bytes are not written to a .jpg.
    let o = run(&[
        "frame",
        golden,
        "--out",
        path_in(&dir, "f.jpg").to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "give a name ending in .png");
    assert!(!path_in(&dir, "f.jpg").exists());
    // Past the last frame: how many there are.
    let o = run(&["frame", golden, "--index", "99", "--out", png]);
    assert_one_line_error(&o, "no frame 99 on camera/0/video (16 frames, 0 to 15)");
    let o = run(&["frame", golden, "--trial", "7", "--out", png]);
    assert_one_line_error(&o, "no trial 7 (trials: 0)");
    // By time and by trial: the frame is the one at that moment (2 Hz cameras from 0.5 s:
    // 4.6 s into the session is frame 9, at 5.0 s).
    let o = run(&[
        "frame", golden, "--camera", "1", "--time", "4.6", "--out", png,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains("camera/1/video, frame 9, at 5.000 s"),
        "{said}"
    );
    assert!(std::fs::read(png).unwrap().starts_with(b"\x89PNG"));
    let o = run(&["frame", golden, "--trial", "0", "--out", png]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("camera/0/video"));
}

#[test]
fn replay_and_eval_refuse_bad_input() {
    let dir = scratch();
    let junk = path_in(&dir, "junk.mcap");
    std::fs::write(&junk, "not a recording").unwrap();
    let out = path_in(&dir, "out");
    let o = run(&[
        "replay",
        junk.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert_one_line_error(&o, "not an MCAP file");
    assert!(!out.join("junk.mcap").exists() && !out.join("junk.mcap.partial").exists());
    let o = run(&[
        "replay",
        junk.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--swap",
        "arm=ur5",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_one_line_error(&o, "unknown component");
    let o = run(&[
        "replay",
        junk.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--swap",
        "planner=llm",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_one_line_error(&o, "--llm FILE");
    let o = run(&["eval", junk.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert_one_line_error(&o, "not an MCAP file");
    let o = run(&[
        "replay",
        path_in(&dir, "nowhere").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "no such file or folder");
    // A cut recording: the error offers recover; nothing is written.
    let golden = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/golden/input/p01-open-drawers-m.mcap"
    ))
    .unwrap();
    let cut = path_in(&dir, "cut.mcap");
    std::fs::write(&cut, &golden[..golden.len() / 2]).unwrap();
    let o = run(&[
        "replay",
        cut.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "deixis recover");
    assert!(!out.join("cut.mcap").exists());
    // Two inputs of one file name would be replayed into one output by two workers at once:
    // refused before anything runs, naming both.
    let (a, b) = (path_in(&dir, "a"), path_in(&dir, "b"));
    for d in [&a, &b] {
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(d.join("s.mcap"), &golden).unwrap();
    }
    let o = run(&[
        "replay",
        a.join("s.mcap").to_str().unwrap(),
        b.join("s.mcap").to_str().unwrap(),
        "--threads",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "would both be replayed into");
    assert!(String::from_utf8_lossy(&o.stderr).contains("b/s.mcap"));
    assert!(!out.join("s.mcap").exists());
    let o = run(&["gesture-instruct", "--planner", "llm"]);
    assert_eq!(o.status.code(), Some(2));
    assert_one_line_error(&o, "--llm FILE");
}

#[test]
fn gesture_perform_refuses_unknown_gestures_and_sizes() {
    let dir = scratch();
    let out = path_in(&dir, "g.csv");
    let o = run(&[
        "gesture",
        "perform",
        "juggling",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_one_line_error(&o, "\"juggling\" is not a GestureInstruct gesture");
    let o = run(&[
        "gesture",
        "perform",
        "measuring with two fingers",
        "--size-m",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "--size-m 5");
    assert!(!out.exists());
    // A known one writes a header and a row per hand per frame.
    let o = run(&[
        "gesture",
        "perform",
        "opening a book",
        "--frames",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.lines().count(), 1 + 5 * 2);
}

/// A reader that went away (`deixis info FILE | head`) ends the command quietly, with the
/// status SIGPIPE gives, not with a panic.
#[test]
fn closed_stdout_is_not_a_panic() {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let golden = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/golden/input/p01-fetch-tools-m.mcap"
    );
    let out = common::deixis()
        .args(["info", golden])
        .stdin(std::process::Stdio::null())
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(141), "{stderr}");
}

#[test]
fn lab_commands_name_the_bad_line_of_a_lab_file() {
    let dir = scratch();
    let lab = path_in(&dir, "lab.toml");
    std::fs::write(
        &lab,
        "name = \"l\"\nstudy = \"s\"\n[[host]]\nname = \"a\"\nconnect = [\"tcp/127.0.0.1:1\"]\n[[agent]]\nkind = \"cameraz\"\nhost = \"a\"\n",
    )
    .unwrap();
    let lab = lab.to_str().unwrap();
    for args in [
        vec!["up", lab, "--host", "a"],
        vec!["status", lab],
        vec!["session", "start", lab],
        vec!["router", lab, "--name", "hub"],
    ] {
        assert_one_line_error(&run(&args), "lab.toml:6: unknown agent kind \"cameraz\"");
    }
    std::fs::write(
        path_in(&dir, "lab.toml"),
        "name = \"l\"\nstudy = \"s\"\n[[host]]\nname = \"a\"\nconnect = [\"tcp/127.0.0.1:1\"]\n",
    )
    .unwrap();
    assert_one_line_error(&run(&["up", lab, "--host", "b"]), "no host \"b\"");
    assert_one_line_error(&run(&["router", lab, "--name", "hub"]), "no router \"hub\"");
    assert_one_line_error(
        &run(&["session", "start", lab, "--condition", "X"]),
        "--condition X",
    );
}

#[test]
fn security_mistakes_are_one_clear_line() {
    let dir = scratch();
    let lab = path_in(&dir, "lab.toml");
    std::fs::write(
        &lab,
        "name = \"l\"\nstudy = \"s\"\n[security]\ncerts = \"missing\"\n[[router]]\nname = \"hub\"\nhost = \"a\"\nlisten = [\"tls/127.0.0.1:1\"]\n[[host]]\nname = \"a\"\nconnect = [\"tls/127.0.0.1:1\"]\n",
    )
    .unwrap();
    let lab = lab.to_str().unwrap();
    // The certificates were never made: the router names the file it lacks.
    assert_one_line_error(&run(&["router", lab, "--name", "hub"]), "tls.root_ca: ");
    assert_one_line_error(&run(&["certs", "--out", "unused"]), "nothing to certify");
    // A password file that is not `user:password` names the file, never its contents.
    let pwd = path_in(&dir, "bad.pwd");
    std::fs::write(&pwd, "s3cret-without-a-user\n").unwrap();
    let out = run(&[
        "agent",
        "hand",
        "--mode",
        "client",
        "--connect",
        "tcp/127.0.0.1:1",
        "--auth-file",
        pwd.to_str().unwrap(),
    ]);
    assert_one_line_error(&out, "expected one line user:password");
    assert!(!String::from_utf8_lossy(&out.stderr).contains("s3cret"));
}

#[test]
fn replay_counts_recorded_inputs_that_do_not_decode() {
    use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions, SESSION_METADATA};
    let dir = scratch();
    let golden = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/golden/input/p01-fetch-tools-m.mcap"
    );
    let info = deixis_recordings::info(std::path::Path::new(golden)).unwrap();
    let meta = info
        .metadata
        .iter()
        .find(|(n, _)| n == SESSION_METADATA)
        .map(|(_, m)| m.clone())
        .unwrap();
    let prefix = format!("deixis/{}/{}/", meta["study"], meta["session"]);
    let bad = path_in(&dir, "bad.mcap");
    let mut writer = SessionWriter::create(&bad, WriteOptions::default()).unwrap();
    writer.metadata(SESSION_METADATA, &meta).unwrap();
    let mut spoiled = 0;
    for (topic, log, publish, data) in common::messages(std::path::Path::new(golden)) {
        let stream = topic.strip_prefix(&prefix).unwrap();
        let kind = deixis_schemas::EventKind::of_stream(stream).unwrap();
        // The recorded words, on their known channel, in bytes that are no event.
        let data = if stream == "speech/words" && spoiled == 0 {
            spoiled += 1;
            b"{\"not\": \"an event\"}".to_vec()
        } else {
            data
        };
        writer
            .write(&topic, ChannelClass::Known(kind), &data, log, publish, 0)
            .unwrap();
    }
    writer.finish().unwrap();
    assert_eq!(spoiled, 1);
    let out = path_in(&dir, "out");
    let o = run(&[
        "replay",
        bad.to_str().unwrap(),
        "--swap",
        "planner=rules",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let diffs: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(diffs[0]["rejected_inputs"], 1, "{diffs}");
    let o = run(&[
        "replay",
        bad.to_str().unwrap(),
        "--swap",
        "planner=rules",
        "--out",
        path_in(&dir, "out2").to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("1 recorded inputs did not decode"));
}

/// Issue 24: a recording without trials is not an evaluation with nothing wrong in it.
#[test]
fn eval_of_recordings_without_trials_fails() {
    use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions};
    let dir = scratch();
    let file = path_in(&dir, "no-trials.mcap");
    let mut writer = SessionWriter::create(&file, WriteOptions::default()).unwrap();
    let words = deixis_schemas::SpeechWords {
        envelope: deixis_schemas::Envelope {
            source: "speech".into(),
            stream: "speech/words".into(),
            ..Default::default()
        },
        utterance: 0,
        words: Vec::new(),
        text: "hello".into(),
        is_final: true,
    };
    writer
        .write(
            "deixis/s/p01/speech/words",
            ChannelClass::Known(deixis_schemas::EventKind::SpeechWords),
            &deixis_schemas::encode(&words),
            1,
            1,
            0,
        )
        .unwrap();
    writer.finish().unwrap();
    let o = run(&["eval", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert_one_line_error(&o, "no trials in 1 session files");
}

/// A deixis file whose chunk index points outside the file (its summary CRC zeroed, so the
/// reader takes it): replay refuses it in one line that points at recover, and writes nothing.
/// (Read in file order instead, its two lanes would not be in time order.)
#[test]
fn replay_refuses_a_two_lane_file_without_a_usable_chunk_index() {
    let dir = scratch();
    let mut bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/golden/input/p01-fetch-tools-m.mcap"
    ))
    .unwrap();
    let len = bytes.len();
    let footer = len - 8 - (1 + 8 + 8 + 8 + 4);
    assert_eq!(bytes[footer], 0x02, "the footer record");
    let summary_start =
        u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().unwrap()) as usize;
    bytes[len - 12..len - 8].fill(0);
    let mut at = summary_start;
    let mut moved = 0;
    while at < footer {
        let opcode = bytes[at];
        let body = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if opcode == 0x08 {
            // ChunkIndex: start time, end time, then the chunk's offset.
            bytes[at + 9 + 16..at + 9 + 24].copy_from_slice(&(1_u64 << 40).to_le_bytes());
            moved += 1;
        }
        at += 9 + body;
    }
    assert!(moved > 0);
    let bad = path_in(&dir, "bad-index.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let out = path_in(&dir, "out");
    let o = run(&[
        "replay",
        bad.to_str().unwrap(),
        "--swap",
        "planner=language-baseline",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert_one_line_error(&o, "rebuild it with `deixis recover");
    assert!(!out.join("bad-index.mcap").exists());
}
