//! The learned gesture classifier: the committed ONNX model (trained by
//! scripts/train_gesture.py) run with ONNX Runtime through ort, on hands it has not seen; its
//! `unknown` threshold; the errors for models it cannot use; and the hand agent running it in a
//! whole synthetic session.

use std::path::PathBuf;

use deixis_grounding::gesture::MODEL_FEATURES;
use deixis_grounding::hand::GestureClassifier;
use deixis_grounding::learned::{OnnxClassifier, OnnxSequenceClassifier, Window};
use deixis_grounding::HandAgent;
use deixis_participant::gesture_data::{motions, moving, samples, Motion, Sample, DYNAMIC, SHAPES};
use deixis_participant::{Participant, Scene};
use deixis_runtime::SimDriver;
use deixis_schemas::{decode, Gesture, Hand3D, PointingRay};

fn model_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/gesture_static.onnx")
}

fn model() -> OnnxClassifier {
    OnnxClassifier::load(&model_path()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn static_gestures_are_recognised_on_unseen_hands() {
    let mut model = model();
    assert_eq!(model.labels().len(), SHAPES.len());
    // Seed 4242: hands the training data (seed 1) never held.
    let hands = samples(2700, 4242, 0.004);
    for shape in SHAPES {
        let features: Vec<[f32; MODEL_FEATURES]> = hands
            .iter()
            .filter(|s| s.shape == shape)
            .map(Sample::features)
            .collect();
        let predicted = model.classify_features(&features).unwrap();
        let right = predicted.iter().filter(|(l, _)| l == shape.label()).count();
        let accuracy = right as f64 / features.len() as f64;
        assert!(
            accuracy >= 0.95,
            "{}: {accuracy:.3} ({:?})",
            shape.label(),
            &predicted[..5]
        );
    }
    // Through the hand agent's interface, one hand at a time.
    let s = &hands[0];
    let hand = Hand3D {
        handedness: s.side,
        score: s.score,
        landmarks_base_m: s.landmarks,
        cameras: vec![],
    };
    let (label, p) = model.classify(&hand, s.image.as_ref()).unwrap();
    assert_eq!(label, s.shape.label());
    assert!(p > 0.6 && p <= 1.0);
    assert!(model.name().starts_with("onnx-"));
}

#[test]
fn below_the_threshold_the_answer_is_unknown() {
    let mut strict = model().with_threshold(1.01);
    let hands = samples(18, 5, 0.004);
    let features: Vec<[f32; MODEL_FEATURES]> = hands.iter().map(Sample::features).collect();
    assert!(strict
        .classify_features(&features)
        .unwrap()
        .iter()
        .all(|(l, _)| l == "unknown"));
    // A hand that is not a hand (NaN features, from a degenerate fusion) is not a gesture.
    let mut m = model();
    let out = m.classify_features(&[[f32::NAN; MODEL_FEATURES]]).unwrap();
    assert_eq!(out[0].0, "unknown");
}

#[test]
fn unusable_models_are_clear_errors() {
    let wrong = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/wrong_input_shape.onnx");
    let e = OnnxClassifier::load(&wrong)
        .err()
        .expect("wrong shape accepted")
        .to_string();
    assert!(
        e.contains("wrong_input_shape.onnx")
            && e.contains("input \"x\" has shape [N, 12], expected [N, 140]"),
        "{e}"
    );
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.onnx");
    std::fs::write(&corrupt, b"\x08\x07not a protobuf at all").unwrap();
    let e = OnnxClassifier::load(&corrupt)
        .err()
        .expect("corrupt accepted")
        .to_string();
    assert!(
        e.contains("corrupt.onnx") && e.contains("not a model"),
        "{e}"
    );
    let missing = dir.path().join("missing.onnx");
    let e = OnnxClassifier::load(&missing)
        .err()
        .expect("missing accepted")
        .to_string();
    assert!(e.contains("missing.onnx"), "{e}");
}

#[test]
fn hand_agent_runs_the_model_in_a_session() {
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(
        Participant::pointing_trial("obj-2", 320, 240, 2.0).unwrap(),
    ))
    .unwrap();
    sim.add(Box::new(HandAgent::with_classifier(Box::new(model()))))
        .unwrap();
    let mut gestures = Vec::new();
    let mut rays = 0;
    sim.run_until(u64::MAX, &mut |m| match m.stream.as_str() {
        "hand/gesture" => gestures.push(decode::<Gesture>(&m.payload).unwrap()),
        "hand/ray" => {
            decode::<PointingRay>(&m.payload).unwrap();
            rays += 1;
        }
        _ => {}
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    assert!(
        gestures
            .iter()
            .any(|g| g.label == "pointing" && g.confidence > 0.6),
        "{gestures:?}"
    );
    assert!(rays > 5, "{rays} rays");
}

fn dynamic_model() -> OnnxSequenceClassifier {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/gesture_dynamic.onnx");
    OnnxSequenceClassifier::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn moving_gestures_are_recognised_on_unseen_windows() {
    let mut model = dynamic_model();
    assert_eq!(model.labels().len(), DYNAMIC.len());
    let windows = motions(1200, 4242, 0.004);
    let features: Vec<Window> = windows.iter().map(Motion::features).collect();
    let predicted = model.classify_windows(&features).unwrap();
    let mut right = vec![0usize; DYNAMIC.len()];
    let mut total = vec![0usize; DYNAMIC.len()];
    for (w, (label, _)) in windows.iter().zip(&predicted) {
        total[w.label] += 1;
        right[w.label] += usize::from(label == DYNAMIC[w.label]);
    }
    let overall = right.iter().sum::<usize>() as f64 / windows.len() as f64;
    assert!(overall >= 0.9, "overall {overall:.3}");
    for (k, name) in DYNAMIC.iter().enumerate().skip(1) {
        let a = right[k] as f64 / total[k] as f64;
        assert!(a >= 0.85, "{name}: {a:.3}");
    }
    // A window of the wrong length is an error, not a guess.
    let short: Window = features[0][..5].to_vec();
    assert!(model
        .classify_windows(&[short])
        .unwrap_err()
        .to_string()
        .contains("5 frames"));
}

/// A fist hammering in front of the three cameras, seen through the whole pipeline (rendered
/// depth, the detector's 2D landmarks, lifting and fusion): the hand agent announces
/// `hammering`.
#[test]
fn hand_agent_announces_a_moving_gesture() {
    use deixis_participant::camera::Renderer;
    use deixis_participant::hand::{detect, DetectorModel, Hand, HandShape};
    use deixis_participant::participant::static_bodies;
    use deixis_schemas::{encode, CameraHands, CameraImage, Envelope, FoxgloveTime, Handedness};
    use nalgebra::Vector3;
    use rand::SeedableRng;

    let scene = Scene::built_in("fetch_tools").unwrap();
    let statics = static_bodies(&scene, &scene.world());
    let cameras = deixis_grounding::camera::Camera::study_rig(320, 240);
    let renderers: Vec<Renderer> = cameras
        .iter()
        .map(|c| Renderer::new(c.clone(), &statics))
        .collect();
    let base = Hand {
        wrist: Vector3::new(0.8, -0.15, 0.3),
        forward: Vector3::new(-1.0, 0.1, 0.0).normalize(),
        normal: Vector3::new(0.0, 0.0, -1.0),
        shape: HandShape::Fist,
        side: Handedness::Right,
        flex: [0.0; 5],
    };
    let envelope = |stream: &str, seq: u64, stamp_ns: u64| Envelope {
        source: "test".into(),
        build: "t".into(),
        stream: stream.into(),
        seq,
        stamp_ns,
        causes: vec![],
    };
    let mut sim = SimDriver::new(1, 0);
    sim.add(Box::new(
        HandAgent::with_classifier(Box::new(model())).with_dynamic(dynamic_model()),
    ))
    .unwrap();
    let calibration = deixis_schemas::Calibration {
        envelope: envelope("calibration", 0, 0),
        cameras: cameras
            .iter()
            .map(deixis_grounding::camera::Camera::calibration)
            .collect(),
    };
    sim.inject("calibration", encode(&calibration), 0).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for k in 0..28u64 {
        let stamp = 100_000_000 + k * 66_666_667;
        let t = (k as f64 / 20.0).min(1.0);
        let hand = moving("hammering", &base, t, 1.3, 0.07);
        let bodies = hand.bodies([224, 172, 140]);
        for (i, (cam, r)) in cameras.iter().zip(&renderers).enumerate() {
            let frame = r.render(&bodies);
            let depth = CameraImage {
                envelope: envelope(&format!("camera/{}/depth", cam.id), k, stamp),
                timestamp: FoxgloveTime::from_ns(stamp),
                frame_id: format!("camera_{}", cam.id),
                width: 320,
                height: 240,
                encoding: "16UC1".into(),
                step: 640,
                data: frame
                    .depth_mm
                    .iter()
                    .flat_map(|d| d.to_le_bytes())
                    .collect(),
                intrinsics: cam.intrinsics,
            };
            let occluded = |p: &Vector3<f64>| renderers[i].occluded(p, &statics);
            let seen = detect(cam, &hand, &DetectorModel::default(), &occluded, &mut rng);
            let hands = CameraHands {
                envelope: envelope(&format!("camera/{}/hands", cam.id), k, stamp),
                camera_id: cam.id.clone(),
                frame_stamp_ns: stamp,
                hands: seen.into_iter().collect(),
            };
            sim.inject(&format!("camera/{}/depth", cam.id), encode(&depth), stamp)
                .unwrap();
            sim.inject(
                &format!("camera/{}/hands", cam.id),
                encode(&hands),
                stamp + 1,
            )
            .unwrap();
        }
    }
    let mut gestures = Vec::new();
    sim.run_until(u64::MAX, &mut |m| {
        if m.stream == "hand/gesture" {
            gestures.push(decode::<Gesture>(&m.payload).unwrap());
        }
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    let hammering: Vec<&Gesture> = gestures.iter().filter(|g| g.label == "hammering").collect();
    assert!(!hammering.is_empty(), "{gestures:?}");
    assert!(hammering[0].start_ns < hammering[0].end_ns);
    assert!(
        gestures
            .iter()
            .all(|g| g.label != "pushing" && g.label != "lifting"),
        "{gestures:?}"
    );
}
