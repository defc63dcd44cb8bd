//! Gesture classification over 3D landmarks.
//!
//! [`features`] turns a hand into a pose-invariant feature vector (the input of the ONNX
//! classifiers too); [`classify_rules`] is the fixed gesture library of prior work: finger
//! extension from joint angles, the palm's facing, the thumb's direction and the
//! thumb-to-index gap.

use nalgebra::Vector3;

/// Labels the classifiers report (besides `unknown`).
pub const LABELS: [&str; 9] = [
    "pointing",
    "palm_up",
    "stop",
    "fist",
    "thumbs_up",
    "thumbs_down",
    "ok",
    "pinch",
    "none",
];

/// Fingers: landmark indices of (MCP, PIP, DIP, tip) for index, middle, ring, pinky.
const FINGERS: [[usize; 4]; 4] = [
    [5, 6, 7, 8],
    [9, 10, 11, 12],
    [13, 14, 15, 16],
    [17, 18, 19, 20],
];

fn v(p: &[f64; 3]) -> Vector3<f64> {
    Vector3::from(*p)
}

fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let n = a.norm() * b.norm();
    if n < 1e-12 {
        return 0.0;
    }
    (a.dot(b) / n).clamp(-1.0, 1.0).acos()
}

/// How far each finger is folded (radians): the angle between the knuckle-to-tip vector and
/// the palm's direction to that knuckle (wrist to MCP) for index, middle, ring, pinky; for the
/// thumb, between its MCP-to-tip vector and its CMC-to-MCP bone. A straight finger is near 0,
/// a relaxed one near 0.9, a curled one past 2. Measured over whole fingers (not single
/// bones), so a landmark's noise moves it little.
pub fn bends(l: &[[f64; 3]; 21]) -> [f64; 5] {
    let mut out = [0.0; 5];
    let w = v(&l[0]);
    for (k, f) in FINGERS.iter().enumerate() {
        let palm = v(&l[f[0]]) - w;
        let finger = v(&l[f[3]]) - v(&l[f[0]]);
        out[k] = angle(&palm, &finger);
    }
    out[4] = angle(&(v(&l[2]) - v(&l[1])), &(v(&l[4]) - v(&l[2])));
    out
}

/// The palm's normal (out of the palm, toward what the palm faces), from the wrist and the
/// index and pinky knuckles; `right` says which hand.
pub fn palm_normal(l: &[[f64; 3]; 21], right: bool) -> Vector3<f64> {
    let (w, i, p) = (v(&l[0]), v(&l[5]), v(&l[17]));
    let n = (i - w).cross(&(p - w));
    let n = if n.norm() < 1e-12 {
        Vector3::z()
    } else {
        n.normalize()
    };
    // For a right hand, (index - wrist) x (pinky - wrist) leaves the palm; a left hand is the
    // mirror image.
    if right {
        n
    } else {
        -n
    }
}

/// A pose-invariant feature vector: finger bends, tip distances to the wrist relative to palm
/// size, the thumb-index gap, and the palm normal's and thumb's vertical components.
pub fn features(l: &[[f64; 3]; 21], right: bool) -> Vec<f32> {
    let w = v(&l[0]);
    let palm = (v(&l[9]) - w).norm().max(1e-3);
    let mut out: Vec<f32> = bends(l).iter().map(|b| *b as f32).collect();
    for tip in [4, 8, 12, 16, 20] {
        out.push(((v(&l[tip]) - w).norm() / palm) as f32);
    }
    out.push(((v(&l[4]) - v(&l[8])).norm() / palm) as f32);
    out.push(palm_normal(l, right).z as f32);
    let thumb = v(&l[4]) - v(&l[2]);
    out.push(if thumb.norm() > 1e-9 {
        (thumb.z / thumb.norm()) as f32
    } else {
        0.0
    });
    out
}

/// The rule classifier: a label and a confidence in [0, 1] for one hand. `toward_robot` is the
/// horizontal unit direction from the hand to the robot (a raised palm facing it is "stop").
pub fn classify_rules(
    l: &[[f64; 3]; 21],
    right: bool,
    toward_robot: &Vector3<f64>,
) -> (&'static str, f32) {
    let b = bends(l);
    let straight = |x: f64| x < 0.5;
    let curled = |x: f64| x > 1.7;
    let w = v(&l[0]);
    let palm = (v(&l[9]) - w).norm().max(1e-3);
    let gap = (v(&l[4]) - v(&l[8])).norm() / palm;
    let n = palm_normal(l, right);
    let thumb = v(&l[4]) - v(&l[2]);
    let thumb_up = if thumb.norm() > 1e-9 {
        thumb.z / thumb.norm()
    } else {
        0.0
    };
    let others_curled = curled(b[1]) && curled(b[2]) && curled(b[3]);
    let others_straight = straight(b[1]) && straight(b[2]) && straight(b[3]);
    // A hand whose knuckles hang below the wrist rests at the person's side: whatever its
    // fingers seem to do (seen end-on from above they are the least reliable), it is no sign.
    let axis = v(&l[9]) - w;
    let hanging = axis.z < -0.85 * axis.norm();
    // Margins: how far the deciding quantities are from their thresholds, for a confidence.
    let label = if straight(b[0]) && others_curled {
        "pointing"
    } else if hanging {
        "none"
    } else if straight(b[0]) && others_straight {
        if n.z > 0.6 {
            "palm_up"
        } else if n.dot(toward_robot) > 0.6 {
            "stop"
        } else {
            "none"
        }
    } else if gap < 0.35 && others_straight {
        "ok"
    } else if gap < 0.6 && others_curled && !curled(b[0]) {
        "pinch"
    } else if curled(b[0]) && others_curled {
        if thumb_up > 0.5 && straight(b[4]) {
            "thumbs_up"
        } else if thumb_up < -0.5 && straight(b[4]) {
            "thumbs_down"
        } else {
            "fist"
        }
    } else {
        "none"
    };
    let margin = b[..4]
        .iter()
        .map(|x| (x - 0.5).abs().min((x - 1.7).abs()))
        .fold(f64::INFINITY, f64::min);
    (label, (0.5 + margin).min(1.0) as f32)
}

/// Length of [`world_features`].
pub const WORLD_FEATURES: usize = 77;

/// Length of [`image_features`].
pub const IMAGE_FEATURES: usize = 63;

/// Length of [`model_features`]: the input width of the static ONNX gesture classifier.
pub const MODEL_FEATURES: usize = WORLD_FEATURES + IMAGE_FEATURES;

/// One camera's view of a hand: its 2D landmarks and the image's width over height.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageView {
    /// The detector's landmarks (normalised image coordinates) and scores.
    pub hand: deixis_schemas::Hand2D,
    /// Image width / height (normalised x and y are not in the same units).
    pub aspect: f32,
}

/// The image keypoints of one view: each landmark relative to the wrist in units of the 2D
/// palm length, turned in the image plane so wrist-to-middle-knuckle points up, a left hand
/// mirrored; then each landmark's score. All zeros where no camera saw the hand.
pub fn image_features(view: Option<&ImageView>, right: bool) -> [f32; IMAGE_FEATURES] {
    let mut out = [0.0f32; IMAGE_FEATURES];
    let Some(view) = view else {
        return out;
    };
    let l = &view.hand.landmarks;
    let p = |k: usize| (l[k].x * view.aspect, l[k].y);
    let (wx, wy) = p(0);
    let (mx, my) = p(9);
    let (dx, dy) = (mx - wx, my - wy);
    let len = dx.hypot(dy).max(1e-4);
    // Rotate (dx, dy) onto (0, -1): image up.
    let angle = (-1.0f32).atan2(0.0) - dy.atan2(dx);
    let (s, c) = angle.sin_cos();
    let mirror = if right { 1.0 } else { -1.0 };
    for k in 0..21 {
        let (x, y) = p(k);
        let (rx, ry) = ((x - wx) / len, (y - wy) / len);
        out[2 * k] = (c * rx - s * ry) * mirror;
        out[2 * k + 1] = s * rx + c * ry;
        out[42 + k] = l[k].score;
    }
    out
}

/// The static classifier's input: [`world_features`] of the fused hand, then
/// [`image_features`] of the camera that sees it best.
pub fn model_features(
    l: &[[f64; 3]; 21],
    right: bool,
    score: f32,
    view: Option<&ImageView>,
) -> [f32; MODEL_FEATURES] {
    let mut out = [0.0f32; MODEL_FEATURES];
    out[..WORLD_FEATURES].copy_from_slice(&world_features(l, right, score));
    out[WORLD_FEATURES..].copy_from_slice(&image_features(view, right));
    out
}

/// The world keypoints' part of the classifiers' input for one hand: [`features`] (13), then the 21 landmarks
/// relative to the wrist in units of palm length, in a frame turned about the vertical so the
/// wrist-to-middle-knuckle direction points along +x (a left hand mirrored onto a right one),
/// then the detector's score. Vertical stays vertical, so "thumbs up" and "thumbs down", or a
/// palm up and one facing the robot, remain apart.
pub fn world_features(l: &[[f64; 3]; 21], right: bool, score: f32) -> [f32; WORLD_FEATURES] {
    let mut out = [0.0f32; WORLD_FEATURES];
    let base = features(l, right);
    out[..base.len()].copy_from_slice(&base);
    let w = v(&l[0]);
    let palm = (v(&l[9]) - w).norm().max(1e-3);
    let ahead = v(&l[9]) - w;
    let yaw = ahead.y.atan2(ahead.x);
    let (s, c) = (-yaw).sin_cos();
    let mirror = if right { 1.0 } else { -1.0 };
    for (k, p) in l.iter().enumerate() {
        let d = (v(p) - w) / palm;
        let x = c * d.x - s * d.y;
        let y = (s * d.x + c * d.y) * mirror;
        let at = base.len() + 3 * k;
        out[at] = x as f32;
        out[at + 1] = y as f32;
        out[at + 2] = d.z as f32;
    }
    out[WORLD_FEATURES - 1] = score;
    out
}

/// Labels of the dynamic (moving) gestures the recurrent classifier knows, and `static` (a
/// hand held still, whatever its shape).
pub const DYNAMIC_LABELS: [&str; 12] = [
    "static",
    "beckoning",
    "circling_horizontal",
    "circling_vertical",
    "pushing",
    "lifting",
    "hammering",
    "screwing",
    "pick_up",
    "release",
    "pinching",
    "spreading",
];

/// Frames in the recurrent classifier's window (15 Hz: about a second).
pub const WINDOW: usize = 16;

/// Width of one frame of [`sequence_features`].
pub const SEQUENCE_FEATURES: usize = WORLD_FEATURES + 3;

/// The recurrent classifier's input for a window of frames of one hand: each frame's
/// [`world_features`] and the wrist's displacement from the window's first frame, in palm
/// lengths, in the first frame's turned frame (so motion toward the robot reads the same
/// wherever the person stands, and up stays up).
pub fn sequence_features(
    frames: &[[[f64; 3]; 21]],
    right: bool,
    score: f32,
) -> Vec<[f32; SEQUENCE_FEATURES]> {
    let Some(first) = frames.first() else {
        return Vec::new();
    };
    let w0 = v(&first[0]);
    let palm = (v(&first[9]) - w0).norm().max(1e-3);
    let ahead = v(&first[9]) - w0;
    let yaw = ahead.y.atan2(ahead.x);
    let (s, c) = (-yaw).sin_cos();
    let mirror = if right { 1.0 } else { -1.0 };
    frames
        .iter()
        .map(|l| {
            let mut out = [0.0f32; SEQUENCE_FEATURES];
            out[..WORLD_FEATURES].copy_from_slice(&world_features(l, right, score));
            let d = (v(&l[0]) - w0) / palm;
            out[WORLD_FEATURES] = (c * d.x - s * d.y) as f32;
            out[WORLD_FEATURES + 1] = ((s * d.x + c * d.y) * mirror) as f32;
            out[WORLD_FEATURES + 2] = d.z as f32;
            out
        })
        .collect()
}
