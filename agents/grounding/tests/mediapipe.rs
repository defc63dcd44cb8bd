//! MediaPipe's hand models converted to ONNX (scripts/setup-mediapipe.sh): ort's outputs
//! against LiteRT's on the TFLite originals (the reference the setup script writes), the
//! detector on frames without hands and on frames it cannot read, and models of the wrong
//! shape.

use deixis_grounding::mediapipe::{default_dir, LandmarkAgent, MediaPipeHands};
use deixis_participant::Participant;
use deixis_runtime::SimDriver;
use deixis_schemas::{decode, encode, CameraHands, CameraImage, Envelope, FoxgloveTime};

fn detector() -> MediaPipeHands {
    MediaPipeHands::load(&default_dir()).unwrap_or_else(|e| panic!("{e} (run `just setup`)"))
}

fn frame(width: u32, height: u32, fill: impl Fn(u32, u32) -> [u8; 3]) -> CameraImage {
    let mut data = Vec::with_capacity((width * height * 3) as usize);
    for y in 0..height {
        for x in 0..width {
            data.extend_from_slice(&fill(x, y));
        }
    }
    CameraImage {
        envelope: Envelope::default(),
        timestamp: FoxgloveTime::from_ns(1_000_000_000),
        frame_id: "camera_0".into(),
        width,
        height,
        encoding: "rgb8".into(),
        step: width * 3,
        data,
        intrinsics: deixis_grounding::camera::Camera::study_rig(width, height)
            .remove(0)
            .intrinsics,
    }
}

#[test]
fn onnx_outputs_match_the_tflite_reference() {
    let text = std::fs::read_to_string(default_dir().join("reference.json"))
        .expect("reference.json (written by scripts/setup-mediapipe.sh)");
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut d = detector();
    for (name, landmark) in [("palm_detection_full", false), ("hand_landmark_full", true)] {
        let case = &reference[name];
        let shape: Vec<usize> = serde_json::from_value(case["input_shape"].clone()).unwrap();
        let nhwc: Vec<f32> = serde_json::from_value(case["input"].clone()).unwrap();
        // LiteRT takes NHWC; the converted model takes NCHW.
        let (h, w) = (shape[1], shape[2]);
        let mut nchw = vec![0.0f32; nhwc.len()];
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    nchw[c * h * w + y * w + x] = nhwc[(y * w + x) * 3 + c];
                }
            }
        }
        let outputs = d.run_raw(landmark, nchw).unwrap();
        let mut names: Vec<&String> = case["outputs"].as_object().unwrap().keys().collect();
        names.sort();
        assert_eq!(outputs.len(), names.len());
        for (got, key) in outputs.iter().zip(names) {
            let want: Vec<f32> = serde_json::from_value(case["outputs"][key].clone()).unwrap();
            assert_eq!(got.len(), want.len(), "{name} {key}");
            let worst = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst <= 1e-3, "{name} {key}: max |ort - tflite| = {worst}");
        }
    }
}

#[test]
fn no_hands_in_frames_without_hands_and_clear_errors_for_bad_frames() {
    let mut d = detector();
    let black = frame(320, 240, |_, _| [0, 0, 0]);
    assert!(d.detect(&black).unwrap().is_empty());
    let table = frame(320, 240, |x, y| {
        [(90 + x / 8) as u8, (80 + y / 8) as u8, 70]
    });
    assert!(d.detect(&table).unwrap().is_empty());
    let mut cut = black.clone();
    cut.data.truncate(1000);
    let e = d.detect(&cut).unwrap_err().to_string();
    assert!(
        e.contains("camera_0") && e.contains("needs 230400 bytes, has 1000"),
        "{e}"
    );
    let mut depth = black;
    depth.encoding = "16UC1".into();
    assert!(d
        .detect(&depth)
        .unwrap_err()
        .to_string()
        .contains("expected rgb8"));
}

#[test]
fn the_landmark_agent_reports_a_bad_frame_and_keeps_going() {
    let mut sim = SimDriver::new(1, 0);
    sim.add(Box::new(LandmarkAgent::new(detector()))).unwrap();
    let mut bad = frame(64, 48, |_, _| [0, 0, 0]);
    bad.data.truncate(10);
    sim.inject("camera/0/rgb", encode(&bad), 1_000).unwrap();
    assert!(sim
        .inject("camera/0/rgb", b"{garbage".to_vec(), 2_000)
        .is_err());
    sim.inject(
        "camera/0/rgb",
        encode(&frame(64, 48, |_, _| [0, 0, 0])),
        3_000,
    )
    .unwrap();
    let mut out = Vec::new();
    sim.run_until(u64::MAX, &mut |m| {
        if m.stream == "camera/0/hands" {
            out.push(deixis_schemas::decode::<CameraHands>(&m.payload).unwrap());
        }
    });
    assert_eq!(out.len(), 2, "a hands message for each image message");
    assert!(out.iter().all(|h| h.hands.is_empty()));
    assert_eq!(sim.errors().len(), 1, "{:?}", sim.errors());
    assert!(sim.errors()[0].to_string().contains("has 10"));
}

#[test]
fn models_of_the_wrong_shape_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // The gesture model where the palm detector should be.
    let gesture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/gesture_static.onnx"
    );
    std::fs::copy(gesture, dir.path().join("palm_detection_full.onnx")).unwrap();
    let e = MediaPipeHands::load(dir.path())
        .err()
        .expect("accepted")
        .to_string();
    assert!(
        e.contains("palm_detection_full.onnx") && e.contains("expected [1, 3, 192, 192]"),
        "{e}"
    );
}

/// The real detector on the synthetic cameras' RGB (640 x 480): it finds the participant's
/// hand, and where it does, its wrist lies near the hand model's own.
#[test]
fn mediapipe_finds_the_synthetic_participants_hand() {
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(
        Participant::pointing_trial("obj-2", 640, 480, 1.0).unwrap(),
    ))
    .unwrap();
    let (mut frames, mut truth) = (Vec::new(), Vec::new());
    sim.run_until(u64::MAX, &mut |m| {
        if m.stream.ends_with("/rgb") {
            frames.push((m.stream.clone(), decode::<CameraImage>(&m.payload).unwrap()));
        } else if m.stream.ends_with("/hands") {
            truth.push((
                m.stream.replace("/hands", "/rgb"),
                decode::<CameraHands>(&m.payload).unwrap(),
            ));
        }
    });
    let mut d = detector();
    // Capsule fingers look less like a hand than a hand does: palms are scored lower.
    d.min_palm_score = 0.3;
    let (mut close, mut far) = (0, 0);
    for (stream, f) in frames.iter().step_by(6) {
        let Some(seen) = truth
            .iter()
            .find(|(s, h)| s == stream && h.frame_stamp_ns == f.timestamp.to_ns())
            .and_then(|(_, h)| h.hands.first())
        else {
            continue;
        };
        for hand in d.detect(f).unwrap() {
            let dx = hand.landmarks[0].x - seen.landmarks[0].x;
            let dy = hand.landmarks[0].y - seen.landmarks[0].y;
            if dx.hypot(dy) < 0.05 {
                close += 1;
            } else {
                far += 1;
            }
        }
    }
    assert!(close >= 5, "{close} close, {far} far");
    assert!(far <= close / 4, "{close} close, {far} far");
}
