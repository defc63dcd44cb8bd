//! `deixis view --save`: a session becomes an .rrd file for the rerun viewer.

mod common;

use common::{path_in, run, scratch};

#[test]
fn view_saves_an_rrd_of_a_session() {
    let dir = scratch();
    let rrd = path_in(&dir, "s.rrd");
    let session = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/golden/input/p01-fetch-tools-m.mcap"
    );
    let out = run(&["view", session, "--save", rrd.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&rrd).unwrap();
    assert!(bytes.starts_with(b"RRF2"), "not an rrd file");
    let said = String::from_utf8_lossy(&out.stdout);
    let number_before = |word: &str| -> usize {
        said.split(word)
            .next()
            .and_then(|s| s.rsplit([' ', '(']).next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no count before {word:?} in {said}"))
    };
    let (entities, calls) = (number_before(" entities"), number_before(" log calls"));
    assert!(calls > 1000, "{said}");
    // Read back through rerun's own SDK: the summary counts the file's entities, and each
    // camera is a Pinhole under a Transform3D where the recording placed it, its images below.
    let check = std::process::Command::new(common::venv_python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/check_rrd.py"))
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let back: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
    let in_file = back["entities"].as_object().unwrap();
    let ours: Vec<&String> = in_file.keys().filter(|e| *e != "/__properties").collect();
    assert_eq!(ours.len(), entities, "{said} but the file has {ours:?}");
    let recorded = common::messages(std::path::Path::new(session));
    let payload = |suffix: &str| {
        recorded
            .iter()
            .find(|(topic, ..)| topic.ends_with(suffix))
            .map_or_else(
                || panic!("no {suffix} in the session"),
                |(.., data)| data.clone(),
            )
    };
    let tf: deixis_schemas::FrameTransforms =
        deixis_schemas::decode(&payload("/camera/tf")).unwrap();
    assert_eq!(tf.transforms.len(), 3);
    for t in &tf.transforms {
        let cam = format!("/world/cameras/{}", t.child_frame_id);
        let kinds = |e: &str| in_file[e].as_array().unwrap().clone();
        assert!(
            kinds(&cam).contains(&"Pinhole".into()),
            "{cam}: {:?}",
            kinds(&cam)
        );
        assert!(kinds(&cam).contains(&"Transform3D".into()));
        // The RGB is the recorded H.264, as rerun's VideoStream: every frame a sample, byte for
        // byte, the keyframes marked, the codec H.264 (rerun's 0x61766331, "avc1").
        let rgb = format!("{cam}/rgb");
        assert!(
            kinds(&rgb).contains(&"VideoStream".into()),
            "{rgb}: {:?}",
            kinds(&rgb)
        );
        let id = t.child_frame_id.trim_start_matches("camera_");
        let frames: Vec<deixis_schemas::CompressedVideo> = recorded
            .iter()
            .filter(|(topic, ..)| topic.ends_with(&format!("/camera/{id}/video")))
            .map(|(.., data)| deixis_schemas::decode(data).unwrap())
            .collect();
        let video = &back["video"][&rgb];
        assert_eq!(
            video["samples"].as_u64(),
            Some(frames.len() as u64),
            "{video}"
        );
        let keyframes = frames
            .iter()
            .filter(|f| deixis_video::is_keyframe(&f.data))
            .count();
        assert!(keyframes >= 2, "{keyframes} keyframes");
        assert_eq!(
            video["keyframes"].as_u64(),
            Some(keyframes as u64),
            "{video}"
        );
        assert_eq!(video["codec"].as_u64(), Some(0x6176_6331), "{video}");
        assert_eq!(
            video["sha256"].as_str(),
            Some(sha256(frames.iter().map(|f| f.data.as_slice())).as_str()),
            "{video}"
        );
        // The depth is the recorded RVL, as rerun's EncodedDepthImage: every frame a blob,
        // byte for byte, its media type RVL's.
        let depth = format!("{cam}/depth");
        assert!(
            kinds(&depth).contains(&"EncodedDepthImage".into()),
            "{depth}: {:?}",
            kinds(&depth)
        );
        let blobs: Vec<deixis_schemas::CompressedImage> = recorded
            .iter()
            .filter(|(topic, ..)| topic.ends_with(&format!("/camera/{id}/compressed_depth")))
            .map(|(.., data)| deixis_schemas::decode(data).unwrap())
            .collect();
        let encoded = &back["depth"][&depth];
        assert_eq!(
            encoded["blobs"].as_u64(),
            Some(blobs.len() as u64),
            "{encoded}"
        );
        assert!(!blobs.is_empty());
        assert_eq!(
            encoded["media_types"],
            serde_json::json!(["application/rvl"]),
            "{encoded}"
        );
        assert_eq!(
            encoded["sha256"].as_str(),
            Some(sha256(blobs.iter().map(|b| b.data.as_slice())).as_str()),
            "{encoded}"
        );
        let values = &back["cameras"][&cam];
        let at: Vec<f64> = values["Transform3D:translation"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let want = [t.translation.x, t.translation.y, t.translation.z];
        assert!(
            at.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-5),
            "{cam} placed at {at:?}, recorded at {want:?}"
        );
        let calibration: deixis_schemas::FoxgloveCalibration =
            deixis_schemas::decode(&payload(&format!("/camera/{id}/calibration"))).unwrap();
        // rerun's matrix is column-major: its first column starts with fx, its last with cx.
        let matrix = &values["Pinhole:image_from_camera"];
        let fx = matrix[0].as_f64().unwrap();
        let cx = matrix[6].as_f64().unwrap();
        assert!(
            (fx - calibration.k[0]).abs() < 1e-3,
            "{cam}: fx {fx} vs {:?}",
            calibration.k
        );
        assert!(
            (cx - calibration.k[2]).abs() < 1e-3,
            "{cam}: cx {cx} vs {:?}",
            calibration.k
        );
    }
    // Bad input: one line, exit 1; no sink: usage, exit 2.
    let junk = path_in(&dir, "junk.mcap");
    std::fs::write(&junk, "nope").unwrap();
    let out = run(&[
        "view",
        junk.to_str().unwrap(),
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&out.stderr)
            .trim_end()
            .lines()
            .count(),
        1
    );
    let out = run(&["view", session]);
    assert_eq!(out.status.code(), Some(2));
}

/// The SHA-256 of these byte strings one after another, in hex.
fn sha256<'a>(parts: impl Iterator<Item = &'a [u8]>) -> String {
    let mut hash = <sha2::Sha256 as sha2::Digest>::new();
    for part in parts {
        sha2::Digest::update(&mut hash, part);
    }
    sha2::Digest::finalize(hash)
        .iter()
        .fold(String::new(), |mut out, b| {
            use std::fmt::Write as _;
            let _ = write!(out, "{b:02x}");
            out
        })
}

/// An outside review's find: a frame whose sizes say 4 Gi x 4 Gi panicked rerun's image
/// constructor. Frames whose pixels are not what their sizes say are left out and counted.
#[test]
fn view_leaves_out_frames_whose_pixels_do_not_fit_their_sizes() {
    use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions};
    use deixis_schemas::{CameraImage, Envelope, EventKind, FoxgloveTime, Intrinsics};
    let dir = scratch();
    let file = path_in(&dir, "hostile.mcap");
    let rrd = path_in(&dir, "hostile.rrd");
    let frame = |width: u32, height: u32, step: u32, data: Vec<u8>| CameraImage {
        envelope: Envelope {
            stream: "camera/0/rgb".into(),
            ..Envelope::default()
        },
        timestamp: FoxgloveTime::default(),
        frame_id: "camera_0".into(),
        width,
        height,
        encoding: "rgb8".into(),
        step,
        data,
        intrinsics: Intrinsics::default(),
    };
    let mut writer = SessionWriter::create(&file, WriteOptions::default()).unwrap();
    for (i, image) in [
        frame(u32::MAX, u32::MAX, u32::MAX, vec![0; 12]),
        frame(4, 4, 12, vec![0; 5]),
        frame(2, 2, 6, vec![7; 12]),
    ]
    .iter()
    .enumerate()
    {
        let at = 1_000 + i as u64;
        writer
            .write(
                "deixis/t/s/camera/0/rgb",
                ChannelClass::Known(EventKind::CameraImage),
                &deixis_schemas::encode(image),
                at,
                at,
                i as u64,
            )
            .unwrap();
    }
    writer.finish().unwrap();
    let out = run(&[
        "view",
        file.to_str().unwrap(),
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("2 camera frames left out"), "{err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("3 messages"));
}
