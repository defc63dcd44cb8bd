//! Issue 19: a lab's earlier recordings come in as sessions. A synthetic session with sound is
//! written out as a ROS lab would have recorded it (a ROS 1 bag through Debian's rosbag, a ROS 2
//! MCAP file with CDR messages through mcap-ros2-support; bgr8 images, CameraInfo, stamped
//! audio), imported with `deixis import`, and the imported session replays through MediaPipe
//! and Whisper like a recorded one.

mod common;

use std::path::Path;

use common::{
    generate_study, messages, one_trial_study, run, scratch, stream_of as stream, venv_python,
};
use deixis_schemas::{decode, AudioChunk, CameraImage, SpeechWords};

fn ok(o: &std::process::Output) -> String {
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn import(input: &Path, out: &Path) -> String {
    let mut args = vec!["import".to_string(), input.display().to_string()];
    for c in 0..3 {
        args.extend([
            "--map".into(),
            format!("/cam{c}/image_raw=camera/{c}/rgb"),
            "--map".into(),
            format!("/cam{c}/camera_info=camera/{c}/calibration"),
        ]);
    }
    args.extend(
        [
            "--map",
            "/audio=audio/mic0",
            "--audio-rate-hz",
            "22050",
            "--session",
            "lab-2024-p07",
            "--out",
        ]
        .map(String::from),
    );
    args.push(out.display().to_string());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&run(&args))
}

#[test]
fn a_ros1_bag_and_a_ros2_mcap_import_into_sessions_that_replay() {
    let dir = scratch();
    let study = generate_study(
        dir.path(),
        // Raw frames: what a ROS lab's camera driver publishes (sensor_msgs/Image).
        &one_trial_study("old", 8, "fetch_tools", (320, 240, 2.0), "audio = true\n")
            .replace("[cameras]\n", "[cameras]\nrgb = \"raw\"\ndepth = \"raw\"\n"),
    );
    let original = messages(&study.join("p01-fetch-tools-n.mcap"));
    let frames: Vec<(String, CameraImage)> = original
        .iter()
        .filter(|m| stream(&m.0).ends_with("/rgb"))
        .map(|m| (stream(&m.0).to_string(), decode(&m.3).unwrap()))
        .collect();
    let audio: Vec<AudioChunk> = original
        .iter()
        .filter(|m| stream(&m.0) == "audio/mic0")
        .map(|m| decode(&m.3).unwrap())
        .collect();
    assert!(!frames.is_empty() && !audio.is_empty());

    for kind in ["bag", "ros2"] {
        let ros = dir.path().join(format!("old.{kind}"));
        let status = std::process::Command::new(venv_python())
            .arg(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/tests/py/ros_export.py"
            ))
            .arg(study.join("p01-fetch-tools-n.mcap"))
            .arg(kind)
            .arg(&ros)
            .status()
            .expect("the venv's python runs (just setup)");
        assert!(status.success(), "writing the {kind} failed");
        let session = dir.path().join(format!("{kind}.mcap"));
        let said = import(&ros, &session);
        assert!(
            said.contains(&format!("camera/0/rgb {}", frames.len() / 3)),
            "{said}"
        );

        // The same pixels (bgr8 turned back into rgb8), intrinsics and sound, at their times.
        let imported = messages(&session);
        let got: Vec<(String, CameraImage)> = imported
            .iter()
            .filter(|m| stream(&m.0).ends_with("/rgb"))
            .map(|m| (stream(&m.0).to_string(), decode(&m.3).unwrap()))
            .collect();
        assert_eq!(got.len(), frames.len(), "{kind}");
        for ((s, a), (t, b)) in frames.iter().zip(&got) {
            assert_eq!(s, t);
            assert_eq!(a.data, b.data, "{kind}: {s} pixels");
            assert_eq!(a.timestamp, b.timestamp);
            assert_eq!(a.intrinsics, b.intrinsics);
        }
        let heard: Vec<AudioChunk> = imported
            .iter()
            .filter(|m| stream(&m.0) == "audio/mic0")
            .map(|m| decode(&m.3).unwrap())
            .collect();
        assert_eq!(heard.len(), audio.len());
        assert!(heard.iter().zip(&audio).all(|(a, b)| a.data == b.data
            && a.stamp_ns == b.stamp_ns
            && a.sample_rate_hz == 22050));
        assert!(imported.iter().any(|m| stream(&m.0) == "calibration"));

        // It replays like a recorded session: MediaPipe on its frames, Whisper on its sound,
        // the hand agent, the planner and the simulated Panda after them.
        let out = dir.path().join(format!("{kind}-replayed"));
        ok(&run(&[
            "replay",
            session.to_str().unwrap(),
            "--swap",
            "landmarks=mediapipe",
            "--swap",
            "speech=whisper",
            "--out",
            out.to_str().unwrap(),
        ]));
        let replayed = messages(&out.join(format!("{kind}.mcap")));
        let words: Vec<SpeechWords> = replayed
            .iter()
            .filter(|m| stream(&m.0) == "speech/words")
            .map(|m| decode(&m.3).unwrap())
            .collect();
        // The instruction, then the participant's spoken answers: each heard as an answer.
        assert!(!words.is_empty(), "{kind}: nothing heard");
        for answer in &words[1..] {
            assert!(
                deixis_planner::agent::spoken_answer(&answer.text).is_some(),
                "{kind}: {words:?}"
            );
        }
        let plain: String = words[0]
            .text
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || *c == ' ')
            .collect();
        assert_eq!(plain, "give me that tool");
        let hands = replayed
            .iter()
            .filter(|m| stream(&m.0).ends_with("/hands"))
            .count();
        assert_eq!(
            hands,
            frames.len(),
            "{kind}: MediaPipe answered every frame"
        );
        assert!(replayed.iter().any(|m| stream(&m.0) == "plan/request"));
    }
}

#[test]
fn a_bad_map_or_a_missing_topic_is_one_clear_line() {
    let dir = scratch();
    let bag = dir.path().join("empty.bag");
    std::fs::write(&bag, b"#ROSBAG V2.0\n").unwrap();
    let out = dir.path().join("s.mcap");
    let notes = dir.path().join("notes.txt");
    std::fs::write(&notes, "not a recording").unwrap();
    for (input, map, needle) in [
        (
            &bag,
            "/cam=camera/0/infrared",
            "\"camera/0/infrared\" is not camera/<id>/rgb",
        ),
        (
            &bag,
            "/cam=camera/0/rgb",
            "/cam, which the recording does not hold",
        ),
        (&notes, "/cam=camera/0/rgb", "neither a ROS 1 bag"),
    ] {
        let o = run(&[
            "import",
            input.to_str().unwrap(),
            "--map",
            map,
            "--out",
            out.to_str().unwrap(),
        ]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{map}");
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
        assert!(e.contains(needle), "{e}");
    }
    assert!(!out.exists() && !dir.path().join("s.mcap.partial").exists());
}
