//! Training and test data for the learned gesture classifiers: the participant's hand model
//! posed for every static gesture, at random places and orientations a person would use, with
//! person-to-person variation in how far each finger bends, and the fused landmarks' noise.
//!
//! The label of a sample is the shape the hand was told to make, not what a classifier thinks
//! it looks like: a flat hand is `palm_up` only when its palm faces up and `stop` only when it
//! faces the robot.

use deixis_grounding::camera::Camera;
use deixis_grounding::gesture::{model_features, ImageView, MODEL_FEATURES};
use deixis_schemas::Handedness;
use nalgebra::{Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::hand::{detect, gaussian, DetectorModel, Hand, HandShape};

/// Every static shape, in the order of their class indices.
pub const SHAPES: [HandShape; 9] = [
    HandShape::Pointing,
    HandShape::PalmUp,
    HandShape::PalmOut,
    HandShape::Fist,
    HandShape::ThumbsUp,
    HandShape::ThumbsDown,
    HandShape::Ok,
    HandShape::Pinch,
    HandShape::Relaxed,
];

/// One labelled hand.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// The shape the hand makes.
    pub shape: HandShape,
    /// Which hand.
    pub side: Handedness,
    /// The fused landmarks (with noise), base frame, metres.
    pub landmarks: [[f64; 3]; 21],
    /// The detector's score.
    pub score: f32,
    /// What one of the study's cameras' detectors reports of the hand (None when none of them
    /// sees it).
    pub image: Option<ImageView>,
}

impl Sample {
    /// The classifier input ([`model_features`]).
    pub fn features(&self) -> [f32; MODEL_FEATURES] {
        model_features(
            &self.landmarks,
            self.side == Handedness::Right,
            self.score,
            self.image.as_ref(),
        )
    }
}

fn unit_random(rng: &mut impl Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
        if v.norm() > 1e-6 {
            return v.normalize();
        }
    }
}

/// `v` turned by a random angle of up to `max_deg` about a random axis.
fn wobble(v: Vector3<f64>, max_deg: f64, rng: &mut impl Rng) -> Vector3<f64> {
    let axis = Unit::new_normalize(unit_random(rng));
    let angle = rng.gen_range(-max_deg..max_deg).to_radians();
    Rotation3::from_axis_angle(&axis, angle) * v
}

/// An orthonormal (forward, normal) pair with `forward` near `f`, `normal` near `n`.
fn frame(f: Vector3<f64>, n: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let f = f.normalize();
    let n = n - f * n.dot(&f);
    let n = if n.norm() < 1e-6 {
        f.cross(&Vector3::z()).normalize()
    } else {
        n.normalize()
    };
    (f, n)
}

/// A hand posed as `shape` at a random place and orientation a person would use for it.
pub fn pose(shape: HandShape, side: Handedness, rng: &mut impl Rng) -> Hand {
    let wrist = Vector3::new(
        rng.gen_range(0.45..0.95),
        rng.gen_range(-0.5..0.5),
        rng.gen_range(0.15..0.5),
    );
    // The robot is at the origin: "toward the robot" is horizontal, from the wrist.
    let toward = Vector3::new(-wrist.x, -wrist.y, 0.0).normalize();
    let yaw = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    let horizontal = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let mut flex = [0.0; 5];
    for f in &mut flex {
        *f = gaussian(rng) * 0.12;
    }
    let (forward, normal) = match shape {
        // Down toward the table, the palm facing down or turned to the side.
        HandShape::Pointing => {
            let f = (horizontal + Vector3::z() * -rng.gen_range(0.1..1.2)).normalize();
            let side_v = f.cross(&Vector3::z()).normalize();
            let roll: f64 = rng.gen_range(0.0..1.2);
            let down = -side_v.cross(&f).normalize();
            frame(f, down * roll.cos() + side_v * roll.sin())
        }
        HandShape::PalmUp => frame(
            wobble(horizontal, 25.0, rng),
            wobble(Vector3::z(), 25.0, rng),
        ),
        HandShape::PalmOut => frame(wobble(Vector3::z(), 30.0, rng), wobble(toward, 25.0, rng)),
        // A thumb up or down: the fist tilted and rolled so the thumb points up (or down) as
        // far as it can, then a person's few degrees either way.
        HandShape::ThumbsUp | HandShape::ThumbsDown => {
            let up = if shape == HandShape::ThumbsUp {
                1.0
            } else {
                -1.0
            };
            let across = horizontal.cross(&Vector3::z()).normalize();
            let orient = |elevation: f64, roll: f64| {
                let f = horizontal * elevation.cos() + Vector3::z() * elevation.sin();
                let lift = f.cross(&across).normalize();
                (f, across * roll.cos() + lift * roll.sin())
            };
            let thumb_z = |(f, n): (Vector3<f64>, Vector3<f64>)| {
                let l = Hand {
                    wrist,
                    forward: f,
                    normal: n,
                    shape,
                    side,
                    flex,
                }
                .landmarks();
                (l[4] - l[2]).normalize().z * up
            };
            let mut best = (0.0, 0.0, f64::NEG_INFINITY);
            for e in -12..=8 {
                for r in 0..36 {
                    let (elevation, roll) = (
                        f64::from(e * 5).to_radians(),
                        f64::from(r * 10).to_radians(),
                    );
                    let z = thumb_z(orient(elevation, roll));
                    if z > best.2 {
                        best = (elevation, roll, z);
                    }
                }
            }
            let e = best.0 + rng.gen_range(-12_f64..12.0).to_radians();
            let r = best.1 + rng.gen_range(-12_f64..12.0).to_radians();
            orient(e, r)
        }
        _ => frame(unit_random(rng), unit_random(rng)),
    };
    Hand {
        wrist,
        forward,
        normal,
        shape,
        side,
        flex,
    }
}

/// `n` labelled samples, the classes in turn, both hands; the same seed gives the same samples.
/// `noise_m` is the standard deviation of the fused landmarks' error (the hand agent's is a
/// few millimetres).
pub fn samples(n: usize, seed: u64, noise_m: f64) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rig = Camera::study_rig(320, 240);
    let detector = DetectorModel::default();
    (0..n)
        .map(|k| {
            let shape = SHAPES[k % SHAPES.len()];
            let side = if rng.gen_bool(0.8) {
                Handedness::Right
            } else {
                Handedness::Left
            };
            let hand = pose(shape, side, &mut rng);
            let sigma = noise_m * rng.gen_range(0.5..1.5);
            let mut landmarks = [[0.0; 3]; 21];
            for (out, p) in landmarks.iter_mut().zip(hand.landmarks()) {
                for (o, c) in out.iter_mut().zip(p.iter()) {
                    *o = c + gaussian(&mut rng) * sigma;
                }
            }
            // One camera's 2D view, starting from a random one of the rig.
            let first = rng.gen_range(0..rig.len());
            let image = (0..rig.len())
                .map(|k| &rig[(first + k) % rig.len()])
                .find_map(|cam| {
                    detect(cam, &hand, &detector, &|_| false, &mut rng).map(|h| ImageView {
                        hand: h,
                        aspect: 320.0 / 240.0,
                    })
                });
            Sample {
                shape,
                side,
                landmarks,
                score: rng.gen_range(0.6..0.95),
                image,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_reproducible_and_cover_every_class() {
        let a = samples(90, 7, 0.004);
        assert_eq!(a, samples(90, 7, 0.004));
        assert_ne!(a, samples(90, 8, 0.004));
        for shape in SHAPES {
            assert_eq!(a.iter().filter(|s| s.shape == shape).count(), 10);
        }
    }

    #[test]
    fn poses_show_what_their_label_says() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..50 {
            for side in [Handedness::Right, Handedness::Left] {
                let up = pose(HandShape::ThumbsUp, side, &mut rng).landmarks();
                assert!((up[4] - up[2]).normalize().z > 0.5, "{side:?} {up:?}");
                let down = pose(HandShape::ThumbsDown, side, &mut rng).landmarks();
                assert!((down[4] - down[2]).normalize().z < -0.5, "{side:?}");
            }
            let palm = pose(HandShape::PalmUp, Handedness::Left, &mut rng);
            assert!(palm.normal.z > 0.7);
            let point = pose(HandShape::Pointing, Handedness::Right, &mut rng);
            assert!(point.forward.z < 0.0);
        }
    }
}

/// Frames in a dynamic gesture's window, and the dynamic labels (shared with the classifier).
pub use deixis_grounding::gesture::{DYNAMIC_LABELS as DYNAMIC, WINDOW};

/// One labelled window of a moving hand.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    /// Index into [`DYNAMIC`].
    pub label: usize,
    /// Which hand.
    pub side: Handedness,
    /// The fused landmarks (with noise) of each frame, base frame, metres.
    pub frames: Vec<[[f64; 3]; 21]>,
    /// The detector's score.
    pub score: f32,
}

impl Motion {
    /// The recurrent classifier's input ([`sequence_features`]).
    pub fn features(&self) -> Vec<[f32; deixis_grounding::gesture::SEQUENCE_FEATURES]> {
        deixis_grounding::gesture::sequence_features(
            &self.frames,
            self.side == Handedness::Right,
            self.score,
        )
    }
}

/// The hand at phase `t` (0..1 over the window) of a dynamic gesture that starts as `base`;
/// `cycles` repetitions (for the repeated ones) and `amplitude` metres of motion.
pub fn moving(label: &str, base: &Hand, t: f64, cycles: f64, amplitude: f64) -> Hand {
    let mut h = base.clone();
    let wave = (std::f64::consts::TAU * cycles * t).sin();
    let toward = Vector3::new(-base.wrist.x, -base.wrist.y, 0.0).normalize();
    let across = toward.cross(&Vector3::z());
    let turn = |v: Vector3<f64>, axis: Vector3<f64>, angle: f64| {
        Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle) * v
    };
    match label {
        "beckoning" => {
            h.wrist -=
                toward * (amplitude * 0.5 * (1.0 - (std::f64::consts::TAU * cycles * t).cos()));
            for f in &mut h.flex[..4] {
                *f += 1.2 * wave.abs();
            }
        }
        "circling_horizontal" | "circling_vertical" => {
            let (a, b) = if label == "circling_horizontal" {
                (toward, across)
            } else {
                (Vector3::z(), across)
            };
            let phase = std::f64::consts::TAU * cycles * t;
            h.wrist += (a * phase.cos() + b * phase.sin()) * amplitude * 0.6;
        }
        "pushing" => h.wrist += toward * amplitude * 2.0 * t,
        "lifting" => h.wrist += Vector3::z() * amplitude * 2.0 * t,
        "hammering" => h.wrist += Vector3::z() * amplitude * wave,
        "screwing" => {
            let angle = std::f64::consts::PI * t;
            h.normal = turn(base.normal, base.forward, angle);
        }
        "pick_up" => {
            for f in &mut h.flex[..4] {
                *f += 2.0 * t;
            }
        }
        "release" => {
            for f in &mut h.flex[..4] {
                *f -= 2.4 * t;
            }
        }
        "pinching" => h.flex[4] += 0.35 * t,
        "spreading" => h.flex[4] -= 0.35 * t,
        _ => {
            // Held still: a slow drift of a few millimetres.
            h.wrist += across * 0.004 * wave;
        }
    }
    h
}

/// The shape a dynamic gesture starts from.
fn start_shape(label: &str, rng: &mut impl Rng) -> HandShape {
    match label {
        "circling_horizontal" | "circling_vertical" => HandShape::Pointing,
        "pushing" => HandShape::PalmOut,
        "beckoning" | "lifting" | "pick_up" => HandShape::PalmUp,
        "hammering" | "screwing" | "release" => HandShape::Fist,
        "pinching" | "spreading" => HandShape::Pinch,
        _ => SHAPES[rng.gen_range(0..SHAPES.len())],
    }
}

/// `n` labelled windows, the classes in turn; the same seed gives the same windows.
pub fn motions(n: usize, seed: u64, noise_m: f64) -> Vec<Motion> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|k| {
            let label = k % DYNAMIC.len();
            let side = if rng.gen_bool(0.8) {
                Handedness::Right
            } else {
                Handedness::Left
            };
            let base = pose(start_shape(DYNAMIC[label], &mut rng), side, &mut rng);
            let cycles = rng.gen_range(0.8..1.6);
            let amplitude = rng.gen_range(0.04..0.09);
            // The window catches the gesture at any point of its course.
            let offset = rng.gen_range(0.0..0.25);
            let sigma = noise_m * rng.gen_range(0.5..1.5);
            let frames = (0..WINDOW)
                .map(|f| {
                    let t = (offset + f as f64 / (WINDOW - 1) as f64 * 0.75).min(1.0);
                    let hand = moving(DYNAMIC[label], &base, t, cycles, amplitude);
                    let mut l = [[0.0; 3]; 21];
                    for (out, p) in l.iter_mut().zip(hand.landmarks()) {
                        for (o, c) in out.iter_mut().zip(p.iter()) {
                            *o = c + gaussian(&mut rng) * sigma;
                        }
                    }
                    l
                })
                .collect();
            Motion {
                label,
                side,
                frames,
                score: rng.gen_range(0.6..0.95),
            }
        })
        .collect()
}
