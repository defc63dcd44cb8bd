//! The hand model performing GestureInstruct's gestures: every label of the dataset (36
//! scenarios, `agents/planner/data/gesture_instruct.json`) as one or two posed hands over the
//! gesture's course, in front of a person.
//!
//! Static shapes are held; the moving gestures the recurrent classifier knows come from
//! [`moving`]; the rest (twisting, squeezing, cutting, smoking, drinking, putting on a beanie,
//! opening a book or a door, drawing, touching) are built here from the same hand.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use deixis_schemas::Handedness;
use nalgebra::{Rotation3, Unit, Vector3};

use crate::gesture_data::moving;
use crate::hand::{Hand, HandShape};

/// Where the person is: the centre of the chest and the horizontal direction they face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stance {
    /// Chest centre, base frame, metres.
    pub chest: Vector3<f64>,
    /// Facing direction (horizontal).
    pub facing: Vector3<f64>,
}

impl Stance {
    /// A person at `chest` facing the robot at the origin.
    pub fn facing_robot(chest: Vector3<f64>) -> Self {
        Self {
            chest,
            facing: Vector3::new(-chest.x, -chest.y, 0.0).normalize(),
        }
    }

    fn right(&self) -> Vector3<f64> {
        self.facing.cross(&Vector3::z()).normalize()
    }

    /// The mouth, metres.
    pub fn mouth(&self) -> Vector3<f64> {
        self.chest + Vector3::z() * 0.28 + self.facing * 0.09
    }

    /// The top of the head, metres.
    pub fn head_top(&self) -> Vector3<f64> {
        self.chest + Vector3::z() * 0.45
    }

    /// Where a hand held out in front rests: a forearm's length ahead, on its side.
    fn front(&self, side: Handedness) -> Vector3<f64> {
        let s = if side == Handedness::Right { 1.0 } else { -1.0 };
        self.chest + self.facing * 0.38 + self.right() * 0.12 * s - Vector3::z() * 0.08
    }

    fn hand(
        &self,
        shape: HandShape,
        side: Handedness,
        forward: Vector3<f64>,
        normal: Vector3<f64>,
    ) -> Hand {
        let f = forward.normalize();
        let n = (normal - f * normal.dot(&f)).normalize();
        Hand {
            wrist: self.front(side),
            forward: f,
            normal: n,
            shape,
            side,
            flex: [0.0; 5],
        }
    }
}

fn turn(v: Vector3<f64>, axis: Vector3<f64>, angle: f64) -> Vector3<f64> {
    Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle) * v
}

/// Whether the model knows how to perform `label` (the dataset's label).
pub fn known(label: &str) -> bool {
    perform(
        label,
        &Stance::facing_robot(Vector3::new(1.2, 0.0, 0.45)),
        0.0,
        None,
    )
    .is_some()
}

/// The hands at phase `t` (0..1 over the gesture) of GestureInstruct's gesture `label` (as
/// the dataset spells it: "thumbs up", "measuring with two fingers", "pointing (object)");
/// `size_m` is the size a measuring gesture shows. `None` for a label the model does not know.
pub fn perform(label: &str, stance: &Stance, t: f64, size_m: Option<f64>) -> Option<Vec<Hand>> {
    let t = t.clamp(0.0, 1.0);
    let right = Handedness::Right;
    let f = stance.facing;
    let down = -Vector3::z();
    let across = stance.right();
    // Fingers ahead and a little down: where most one-handed gestures are made.
    let ahead = (f - Vector3::z() * 0.3).normalize();
    let with = |shape: HandShape, forward: Vector3<f64>, normal: Vector3<f64>| {
        stance.hand(shape, right, forward, normal)
    };
    // The moving gestures the recurrent classifier knows, at a person's size.
    let classifier = |name: &str, shape: HandShape, forward: Vector3<f64>, normal: Vector3<f64>| {
        moving(name, &with(shape, forward, normal), t, 1.0, 0.06)
    };
    let one = |h: Hand| Some(vec![h]);
    match label.to_lowercase().as_str() {
        "thumbs up" | "thumbs down" => {
            let shape = if label.contains("up") {
                HandShape::ThumbsUp
            } else {
                HandShape::ThumbsDown
            };
            // A fist on its side, the thumb on top (or below).
            let normal = if shape == HandShape::ThumbsUp {
                -across
            } else {
                across
            };
            one(with(shape, f, normal))
        }
        "ok" => one(with(HandShape::Ok, Vector3::z(), f)),
        "stop" => one(with(HandShape::PalmOut, Vector3::z(), f)),
        "fist" => one(with(HandShape::Fist, f, down)),
        "handover" => one(with(HandShape::PalmUp, f, Vector3::z())),
        "beckoning" => one(classifier("beckoning", HandShape::PalmUp, f, Vector3::z())),
        "pick up" => one(classifier("pick_up", HandShape::PalmUp, f, Vector3::z())),
        "release" => one(classifier("release", HandShape::Fist, ahead, down)),
        "pinching" => one(classifier("pinching", HandShape::Pinch, ahead, down)),
        "spreading" => one(classifier("spreading", HandShape::Pinch, ahead, down)),
        "pushing" => one(classifier("pushing", HandShape::PalmOut, Vector3::z(), f)),
        "lifting" => one(classifier("lifting", HandShape::PalmUp, f, Vector3::z())),
        "hammering" => one(classifier("hammering", HandShape::Fist, ahead, -across)),
        "screwing" => one(classifier("screwing", HandShape::Fist, f, down)),
        "circling horizontally" | "circling (dynamic pointing)" => one(classifier(
            "circling_horizontal",
            HandShape::Pointing,
            ahead,
            down,
        )),
        "circling vertically" | "circle" => one(classifier(
            "circling_vertical",
            HandShape::Pointing,
            f,
            down,
        )),
        "pointing (object)" | "pointing (location)" | "pointing (direction)" => {
            one(with(HandShape::Pointing, ahead, down))
        }
        "pointing (multiple objects)" => {
            // Three objects in turn: the arm sweeps from one to the next.
            let k = (t * 3.0).floor().min(2.0) - 1.0;
            one(with(
                HandShape::Pointing,
                turn(ahead, Vector3::z(), k * 0.35),
                down,
            ))
        }
        "measuring with two fingers" => {
            // Thumb and index apart by the size shown (the pinch's gap).
            let mut h = with(HandShape::Pinch, f, -across);
            let gap = size_m.unwrap_or(0.06).clamp(0.012, 0.09);
            h.flex[4] = (0.035 - gap) / 0.1;
            one(h)
        }
        "twisting" => {
            // A hand round a cap, turning it half a turn and back.
            let mut h = with(HandShape::Cup, down, f);
            h.wrist += Vector3::z() * 0.08;
            h.normal = turn(h.normal, h.forward, FRAC_PI_2 * (PI * t).sin());
            one(h)
        }
        "squeezing" => {
            // Round a lemon, closing twice.
            let mut h = with(HandShape::Cup, f, -across);
            let squeeze = (TAU * t).sin().abs();
            for k in &mut h.flex[..4] {
                *k += 0.8 * squeeze;
            }
            h.flex[4] += 0.4 * squeeze;
            one(h)
        }
        "cutting" => {
            // Two straight fingers closing on each other and opening again, twice.
            let mut h = with(HandShape::Scissors, f, -across);
            let cut = (TAU * 2.0 * t).sin();
            h.flex[0] += 0.4 * cut;
            h.flex[1] -= 0.4 * cut;
            one(h)
        }
        "smoking" => {
            // The V to the mouth and away again.
            let mut h = with(HandShape::Scissors, Vector3::z(), -f);
            let near = (PI * t).sin();
            let start = h.wrist;
            let at_mouth = stance.mouth() - Vector3::z() * 0.10 + across * 0.02;
            h.wrist = start + (at_mouth - start) * near;
            one(h)
        }
        "drinking" => {
            // A hand round a cup, lifted to the mouth and tilted.
            let mut h = with(HandShape::Cup, f, -across);
            let lift = (PI * t).sin();
            let start = h.wrist;
            let at_mouth = stance.mouth() - f * 0.10 - Vector3::z() * 0.05;
            h.wrist = start + (at_mouth - start) * lift;
            h.forward = turn(f, across, 0.9 * lift);
            h.normal = turn(-across, across, 0.9 * lift);
            one(h)
        }
        "putting on a beanie" => {
            // Both hands above the head, palms down and in, pulling down over it.
            let top = stance.head_top();
            let pull = t;
            Some(
                [Handedness::Left, Handedness::Right]
                    .into_iter()
                    .map(|side| {
                        let s = if side == Handedness::Right { 1.0 } else { -1.0 };
                        let inward = -across * s;
                        Hand {
                            wrist: top + across * 0.13 * s + Vector3::z() * (0.10 - 0.14 * pull),
                            forward: (Vector3::z() * 0.3 + inward).normalize(),
                            normal: ((inward + down) * 0.5).normalize(),
                            shape: HandShape::Cup,
                            side,
                            flex: [0.0; 5],
                        }
                    })
                    .collect(),
            )
        }
        "opening a book" => {
            // Palms pressed together, then opening out to face up, like a book's covers.
            let open = FRAC_PI_2 * t;
            Some(
                [Handedness::Left, Handedness::Right]
                    .into_iter()
                    .map(|side| {
                        let s = if side == Handedness::Right { 1.0 } else { -1.0 };
                        // Facing the other hand (across), turning about `forward` to face up.
                        let normal = turn(-across * s, f, open * s);
                        Hand {
                            wrist: stance.chest + f * 0.32 - Vector3::z() * 0.05
                                + across * s * 0.012,
                            forward: f,
                            normal,
                            shape: HandShape::PalmUp,
                            side,
                            flex: [0.0; 5],
                        }
                    })
                    .collect(),
            )
        }
        "opening a door" => {
            // Round a knob: a quarter turn, then a pull towards the body.
            let mut h = with(HandShape::Cup, f, -across);
            let twist = (t / 0.5).min(1.0);
            h.normal = turn(h.normal, f, -FRAC_PI_2 * twist);
            if t > 0.5 {
                h.wrist -= f * 0.15 * ((t - 0.5) / 0.5);
            }
            one(h)
        }
        "drawing" => {
            // The index tracing a square in the air.
            let mut h = with(HandShape::Pointing, f, down);
            let side_len = 0.10;
            let s = (t * 4.0).min(3.999_999);
            let edge = s.floor();
            let along = s - edge;
            let corners = [
                Vector3::zeros(),
                across * side_len,
                across * side_len + Vector3::z() * side_len,
                Vector3::z() * side_len,
            ];
            let from = corners[edge as usize];
            let to = corners[(edge as usize + 1) % 4];
            h.wrist += from + (to - from) * along;
            one(h)
        }
        "touching an object" => {
            // Reaching down to the object with the index and resting on it.
            let mut h = with(HandShape::Pointing, ahead, down);
            let reach = (t / 0.6).min(1.0);
            h.wrist += (f * 0.10 - Vector3::z() * 0.12) * reach;
            one(h)
        }
        _ => None,
    }
}
