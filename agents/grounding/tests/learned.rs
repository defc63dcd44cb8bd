//! The learned gesture classifier: the committed ONNX model (trained by
//! scripts/train_gesture.py) run with ONNX Runtime through ort, on hands it has not seen; its
//! `unknown` threshold; the errors for models it cannot use; and the hand agent running it in a
//! whole synthetic session.

use std::path::PathBuf;

use deixis_grounding::gesture::MODEL_FEATURES;
use deixis_grounding::hand::GestureClassifier;
use deixis_grounding::learned::OnnxClassifier;
use deixis_grounding::HandAgent;
use deixis_participant::gesture_data::{samples, Sample, SHAPES};
use deixis_participant::{Participant, Person, Protocol, Scene};
use deixis_runtime::SimDriver;
use deixis_schemas::{decode, Gesture, Hand3D, PointingRay, Target};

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
    let (label, p) = model.classify(&hand).unwrap();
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
        .expect("wrong shape accepted");
    assert!(
        e.contains("wrong_input_shape.onnx")
            && e.contains("input \"x\" has shape [N, 12], expected [N, 77]"),
        "{e}"
    );
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.onnx");
    std::fs::write(&corrupt, b"\x08\x07not a protobuf at all").unwrap();
    let e = OnnxClassifier::load(&corrupt)
        .err()
        .expect("corrupt accepted");
    assert!(
        e.contains("corrupt.onnx") && e.contains("not a model"),
        "{e}"
    );
    let missing = dir.path().join("missing.onnx");
    let e = OnnxClassifier::load(&missing)
        .err()
        .expect("missing accepted");
    assert!(e.contains("missing.onnx"), "{e}");
}

#[test]
fn hand_agent_runs_the_model_in_a_session() {
    let scene = Scene::built_in("fetch_tools").unwrap();
    let protocol = Protocol::pointing_at(
        Target::Object {
            id: "obj-2".into(),
            label: "cross_screwdriver".into(),
        },
        2.0,
    );
    let person = Person::steady("P01");
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(Participant::new(
        scene,
        person,
        protocol,
        deixis_grounding::camera::Camera::study_rig(320, 240),
    )))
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
