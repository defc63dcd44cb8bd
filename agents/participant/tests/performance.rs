//! The hand model performs every gesture of GestureInstruct: each of the dataset's labels gives
//! one or two anatomically consistent hands in front of the person, moving where the gesture
//! moves and held where it is held, with the shape the gesture shows.

use deixis_participant::performance::{known, perform, Stance};
use nalgebra::Vector3;

fn labels() -> Vec<String> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../planner/data/gesture_instruct.json"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let data: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut out: Vec<String> = data["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["label"].as_str().unwrap().to_string())
        .collect();
    out.sort();
    out.dedup();
    out
}

/// Bone lengths that a rigid hand keeps whatever it does (wrist to each knuckle, each finger's
/// proximal bone).
fn bones(l: &[Vector3<f64>; 21]) -> Vec<f64> {
    [
        (0, 5),
        (0, 9),
        (0, 13),
        (0, 17),
        (5, 6),
        (9, 10),
        (13, 14),
        (17, 18),
    ]
    .iter()
    .map(|&(a, b)| (l[a] - l[b]).norm())
    .collect()
}

const STILL: [&str; 11] = [
    "thumbs up",
    "thumbs down",
    "ok",
    "stop",
    "fist",
    "handover",
    "measuring with two fingers",
    "pointing (object)",
    "pointing (location)",
    "pointing (direction)",
    "pointing (multiple objects)",
];

#[test]
fn every_gesture_instruct_label_is_performed() {
    let stance = Stance::facing_robot(Vector3::new(1.25, 0.1, 0.45));
    let all = labels();
    assert!(all.len() >= 30, "{all:?}");
    for label in &all {
        assert!(known(label), "the hand model cannot perform {label:?}");
        let frames: Vec<_> = (0..=20)
            .map(|k| perform(label, &stance, f64::from(k) / 20.0, Some(0.05)).unwrap())
            .collect();
        let hands = frames[0].len();
        assert!(hands == 1 || hands == 2, "{label}: {hands} hands");
        let rest = bones(&frames[0][0].landmarks());
        let mut travel: f64 = 0.0;
        for frame in &frames {
            assert_eq!(frame.len(), hands, "{label}");
            for (i, hand) in frame.iter().enumerate() {
                let l = hand.landmarks();
                for p in &l {
                    assert!(p.iter().all(|v| v.is_finite()), "{label}");
                    assert!(
                        (p - stance.chest).norm() < 0.75,
                        "{label}: a landmark {p:?} is out of reach"
                    );
                }
                for (a, b) in bones(&l).iter().zip(&rest) {
                    assert!((a - b).abs() < 1e-9, "{label}: the hand is not rigid");
                }
                let first = frames[0][i].landmarks();
                for k in 0..21 {
                    travel = travel.max((l[k] - first[k]).norm());
                }
            }
        }
        // A held gesture holds (the multiple-objects sweep moves between three holds); every
        // other one moves by at least a couple of centimetres somewhere.
        let lower = label.to_lowercase();
        if STILL.contains(&lower.as_str()) && lower != "pointing (multiple objects)" {
            assert!(travel < 1e-9, "{label} moved {travel} m");
        } else {
            assert!(travel > 0.02, "{label} moved only {travel} m");
        }
    }
    assert!(!known("juggling"));
}

#[test]
fn gestures_show_what_they_mean() {
    let stance = Stance::facing_robot(Vector3::new(1.25, 0.0, 0.45));
    let at = |label: &str, t: f64| perform(label, &stance, t, Some(0.06)).unwrap();
    // Measuring: thumb and index tips as far apart as the size shown.
    for size in [0.03, 0.06] {
        let l =
            perform("measuring with two fingers", &stance, 0.0, Some(size)).unwrap()[0].landmarks();
        assert!(
            ((l[4] - l[8]).norm() - size).abs() < 0.005,
            "{}",
            (l[4] - l[8]).norm()
        );
    }
    // Smoking and drinking bring the hand to the mouth half way through.
    for label in ["smoking", "drinking"] {
        let start = (at(label, 0.0)[0].landmarks()[9] - stance.mouth()).norm();
        let half = (at(label, 0.5)[0].landmarks()[9] - stance.mouth()).norm();
        assert!(
            half < 0.15 && half < start - 0.15,
            "{label}: {start} -> {half}"
        );
    }
    // Opening a book: two palms facing each other, then facing up.
    let closed = at("opening a book", 0.0);
    assert!(closed[0].normal.dot(&closed[1].normal) < -0.9);
    let open = at("opening a book", 1.0);
    assert!(open.iter().all(|h| h.normal.z > 0.9));
    // A beanie: both hands above the head, then pulled down to it.
    let over = at("putting on a beanie", 0.0);
    assert!(over.iter().all(|h| h.wrist.z > stance.head_top().z));
    // Twisting turns the hand about its axis and back; touching ends lower than it starts.
    let twist = at("twisting", 0.5)[0]
        .normal
        .dot(&at("twisting", 0.0)[0].normal);
    assert!(twist.abs() < 0.2, "{twist}");
    assert!(
        at("touching an object", 1.0)[0].wrist.z < at("touching an object", 0.0)[0].wrist.z - 0.08
    );
}
