//! An articulated hand with MediaPipe's 21 landmarks, posed for each gesture, and what each
//! camera's landmark detector reports of it (with noise and the paper's failure modes).
//!
//! Landmarks: 0 wrist; thumb 1-4 (CMC, MCP, IP, tip); index 5-8, middle 9-12, ring 13-16,
//! pinky 17-20 (MCP, PIP, DIP, tip).

use deixis_schemas::{Hand2D, Handedness, Landmark2D, LANDMARK_COUNT};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::Rng;

use crate::camera::{Body, Camera, Shape};

/// Gestures the hand can make (GestureInstruct's static hand shapes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum HandShape {
    /// Index extended, the others curled.
    Pointing,
    /// All fingers extended, palm facing up.
    PalmUp,
    /// All fingers extended, palm facing the robot (stop).
    PalmOut,
    /// All curled.
    Fist,
    /// Fingers curled, thumb up.
    ThumbsUp,
    /// Fingers curled, thumb down.
    ThumbsDown,
    /// Thumb and index tips meet, the others extended.
    Ok,
    /// Thumb and index nearly meet, the others curled.
    Pinch,
    /// A relaxed, half-open hand (hanging at the side).
    Relaxed,
    /// Index and middle finger straight (a V, scissors, a cigarette held), the others curled.
    Scissors,
    /// Fingers and thumb curved round a cylinder (a cup, a bottle, a door knob).
    Cup,
}

impl HandShape {
    /// The label the gesture classifier reports for this shape.
    pub fn label(self) -> &'static str {
        match self {
            Self::Pointing => "pointing",
            Self::PalmUp => "palm_up",
            Self::PalmOut => "stop",
            Self::Fist => "fist",
            Self::ThumbsUp => "thumbs_up",
            Self::ThumbsDown => "thumbs_down",
            Self::Ok => "ok",
            Self::Pinch => "pinch",
            // Shapes the static classifier has no class for.
            Self::Relaxed | Self::Scissors | Self::Cup => "none",
        }
    }

    /// Flexion (MCP, PIP, DIP) of index, middle, ring, pinky, radians; and thumb flexion.
    fn curls(self) -> ([[f64; 3]; 4], f64) {
        const STRAIGHT: [f64; 3] = [0.0, 0.05, 0.05];
        const CURLED: [f64; 3] = [1.5, 1.7, 1.0];
        const HALF: [f64; 3] = [0.5, 0.6, 0.3];
        match self {
            // The pointing index is held fully straight: sighting along it.
            Self::Pointing => ([[0.0; 3], CURLED, CURLED, CURLED], 0.9),
            Self::PalmUp | Self::PalmOut => ([STRAIGHT; 4], 0.0),
            Self::Fist | Self::ThumbsUp | Self::ThumbsDown => {
                ([CURLED; 4], if self == Self::Fist { 1.0 } else { -0.2 })
            }
            Self::Ok => ([[0.9, 1.0, 0.6], STRAIGHT, STRAIGHT, STRAIGHT], 0.7),
            Self::Pinch => ([[0.7, 0.8, 0.4], CURLED, CURLED, CURLED], 0.6),
            Self::Relaxed => ([HALF; 4], 0.3),
            Self::Scissors => ([STRAIGHT, STRAIGHT, CURLED, CURLED], 1.0),
            Self::Cup => ([[0.7, 0.9, 0.5]; 4], 0.1),
        }
    }
}

/// Bone lengths (metres) of index, middle, ring, pinky: proximal, middle, distal.
const BONES: [[f64; 3]; 4] = [
    [0.040, 0.025, 0.020],
    [0.045, 0.028, 0.021],
    [0.042, 0.027, 0.020],
    [0.033, 0.020, 0.018],
];
/// MCP positions in the palm frame (forward, toward the thumb), metres.
const MCP: [[f64; 2]; 4] = [
    [0.090, 0.025],
    [0.093, 0.003],
    [0.087, -0.017],
    [0.078, -0.035],
];

/// A posed hand.
#[derive(Clone, Debug, PartialEq)]
pub struct Hand {
    /// Wrist position, base frame, metres.
    pub wrist: Vector3<f64>,
    /// Palm frame: forward (wrist to middle finger).
    pub forward: Vector3<f64>,
    /// Palm normal (out of the palm).
    pub normal: Vector3<f64>,
    /// Shape.
    pub shape: HandShape,
    /// Which hand.
    pub side: Handedness,
    /// Extra flexion (radians) of index, middle, ring, pinky and thumb beyond the shape's own:
    /// how one person's gesture differs from another's.
    pub flex: [f64; 5],
}

impl Hand {
    /// The unit vector toward the thumb side of the palm.
    fn thumb_side(&self) -> Vector3<f64> {
        // For a right hand with the palm facing down and fingers forward, the thumb is on the
        // left: n x f for a right hand, the opposite for a left.
        let s = self.normal.cross(&self.forward).normalize();
        if self.side == Handedness::Right {
            -s
        } else {
            s
        }
    }

    /// The 21 landmarks in the base frame.
    pub fn landmarks(&self) -> [Vector3<f64>; LANDMARK_COUNT] {
        let f = self.forward.normalize();
        let n = self.normal.normalize();
        let s = self.thumb_side();
        let (mut curls, thumb) = self.shape.curls();
        for (finger, extra) in curls.iter_mut().zip(self.flex) {
            for (k, joint) in finger.iter_mut().enumerate() {
                // Spread over the joints as a finger bends: most at the knuckle.
                *joint = (*joint + extra * [0.5, 0.35, 0.15][k]).max(-0.1);
            }
        }
        let thumb = thumb + self.flex[4];
        let mut out = [self.wrist; LANDMARK_COUNT];
        // Flexion turns a finger from `forward` toward the palm side (-normal).
        let axis = Unit::new_normalize(f.cross(&-n));
        for finger in 0..4 {
            let mut p = self.wrist + f * MCP[finger][0] + s * MCP[finger][1];
            out[5 + finger * 4] = p;
            let mut angle = 0.0;
            for bone in 0..3 {
                angle += curls[finger][bone];
                let dir = Rotation3::from_axis_angle(&axis, angle) * f;
                p += dir * BONES[finger][bone];
                out[5 + finger * 4 + bone + 1] = p;
            }
        }
        // The thumb: out to the side and forward, folding across the palm as it flexes.
        let cmc = self.wrist + f * 0.025 + s * 0.020;
        out[1] = cmc;
        let base_dir = (f * 0.6 + s * 0.8).normalize();
        let fold = Unit::new_normalize(n);
        let flex = if self.side == Handedness::Right {
            -thumb
        } else {
            thumb
        };
        let mut p = cmc;
        for (k, len) in [0.035, 0.030, 0.025].iter().enumerate() {
            let dir = Rotation3::from_axis_angle(&fold, flex * (k as f64 + 1.0) * 0.6) * base_dir;
            let dir = (dir - n * (thumb.max(0.0) * 0.3 * k as f64)).normalize();
            p += dir * *len;
            out[2 + k] = p;
        }
        // OK and pinch: the thumb's tip goes to the index tip (OK: touching; pinch: a gap, as
        // when showing a size with two fingers, wider the less the thumb flexes), bowing out to
        // the thumb side on the way.
        if let Some(gap) = self.thumb_gap_m() {
            let tip = out[8] + s * gap;
            let bow = s * 0.018 - n * 0.008;
            out[2] = cmc + (tip - cmc) * 0.38 + bow;
            out[3] = cmc + (tip - cmc) * 0.70 + bow * 0.6;
            out[4] = tip;
        }
        out
    }

    /// The gap between thumb and index tips for OK and pinch (None for other shapes).
    pub fn thumb_gap_m(&self) -> Option<f64> {
        match self.shape {
            HandShape::Ok => Some((0.008 - self.flex[4] * 0.01).clamp(0.0, 0.015)),
            HandShape::Pinch => Some((0.035 - self.flex[4] * 0.1).clamp(0.012, 0.09)),
            _ => None,
        }
    }

    /// The pointing ray as the hand defines it: origin at the index tip, direction from the
    /// index PIP joint to the tip.
    pub fn pointing_ray(&self) -> (Vector3<f64>, Vector3<f64>) {
        let l = self.landmarks();
        (l[8], (l[8] - l[6]).normalize())
    }

    /// Render bodies: a capsule per bone and a box for the palm.
    pub fn bodies(&self, color: [u8; 3]) -> Vec<Body> {
        let l = self.landmarks();
        let mut out = Vec::with_capacity(24);
        let cap = |a: Vector3<f64>, b: Vector3<f64>, radius| Body {
            shape: Shape::Capsule {
                a: a.into(),
                b: b.into(),
                radius,
            },
            color,
        };
        for finger in 0..5 {
            let base = if finger == 0 { 1 } else { 5 + (finger - 1) * 4 };
            let chain: Vec<usize> = if finger == 0 {
                vec![1, 2, 3, 4]
            } else {
                (base..base + 4).collect()
            };
            for w in chain.windows(2) {
                out.push(cap(l[w[0]], l[w[1]], 0.009));
            }
        }
        // Palm: capsules from the wrist to each MCP.
        for k in [5, 9, 13, 17] {
            out.push(cap(l[0], l[k], 0.014));
        }
        out
    }
}

/// Detector behaviour: noise and the failure modes of the paper.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectorModel {
    /// Pixel noise per landmark (standard deviation), pixels.
    pub noise_px: f64,
    /// Probability of missing a hand seen edge-on (palm plane within 20 degrees of the view).
    pub miss_if_side_on: f64,
    /// Probability of swapping two neighbouring fingertips when the hand is partly occluded.
    pub swap_if_occluded: f64,
}

impl Default for DetectorModel {
    fn default() -> Self {
        Self {
            noise_px: 1.5,
            miss_if_side_on: 0.85,
            swap_if_occluded: 0.5,
        }
    }
}

/// A standard normal draw (Box-Muller).
pub fn gaussian(rng: &mut impl Rng) -> f64 {
    // Box-Muller.
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// What one camera's detector reports of a hand; `occluded(p)` says whether static geometry
/// hides a point from this camera.
pub fn detect(
    camera: &Camera,
    hand: &Hand,
    model: &DetectorModel,
    occluded: &dyn Fn(&Vector3<f64>) -> bool,
    rng: &mut impl Rng,
) -> Option<Hand2D> {
    let l = hand.landmarks();
    let view = (l[9] - camera.base_from_camera.translation.vector).normalize();
    let projected: Vec<(f64, f64, f64)> = l
        .iter()
        .map(|p| camera.project(p))
        .collect::<Option<Vec<_>>>()?;
    if !projected.iter().all(|&(u, v, _)| camera.contains(u, v)) {
        return None;
    }
    // The camera sees the side of the hand.
    let side_on = hand.normal.normalize().dot(&view).abs() < 20_f64.to_radians().sin();
    // Draw every random number the same way whatever happens, so a change in one test does
    // not shift the stream for the next frame.
    let miss_draw: f64 = rng.gen_range(0.0..1.0);
    let swap_draw: f64 = rng.gen_range(0.0..1.0);
    let noise: Vec<(f64, f64)> = (0..LANDMARK_COUNT)
        .map(|_| (gaussian(rng), gaussian(rng)))
        .collect();
    if side_on && miss_draw < model.miss_if_side_on {
        return None;
    }
    let hidden = [0, 5, 9, 13, 17, 8]
        .iter()
        .filter(|&&i| occluded(&l[i]))
        .count();
    if hidden >= 4 {
        return None;
    }
    let (w, h) = (
        f64::from(camera.intrinsics.width),
        f64::from(camera.intrinsics.height),
    );
    let wrist_z = projected[0].2;
    let mut landmarks = [Landmark2D::default(); LANDMARK_COUNT];
    for (i, (&(u, v, z), (nu, nv))) in projected.iter().zip(noise).enumerate() {
        landmarks[i] = Landmark2D {
            x: ((u + nu * model.noise_px) / w) as f32,
            y: ((v + nv * model.noise_px) / h) as f32,
            // MediaPipe's z: depth relative to the wrist, on roughly the scale of x.
            z: ((z - wrist_z) * camera.intrinsics.fx / w / wrist_z) as f32,
            score: 0.9,
        };
    }
    if hidden > 0 && swap_draw < model.swap_if_occluded {
        landmarks.swap(8, 12);
    }
    let score = if hidden > 0 { 0.6 } else { 0.92 };
    Some(Hand2D {
        handedness: hand.side,
        score,
        landmarks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pointing() -> Hand {
        Hand {
            wrist: Vector3::new(0.9, -0.1, 0.3),
            forward: Vector3::new(-1.0, 0.0, -0.2),
            normal: Vector3::new(0.0, 0.0, -1.0),
            shape: HandShape::Pointing,
            side: Handedness::Right,
            flex: [0.0; 5],
        }
    }

    #[test]
    fn pointing_ray_follows_the_forearm_direction() {
        let (origin, dir) = pointing().pointing_ray();
        let f = Vector3::new(-1.0, 0.0, -0.2).normalize();
        assert!(dir.dot(&f) > 0.99, "{dir}");
        assert!((origin - Vector3::new(0.9, -0.1, 0.3)).norm() > 0.15);
    }

    #[test]
    fn shapes_differ_in_the_fingertips() {
        let mut h = pointing();
        let point = h.landmarks();
        h.shape = HandShape::Fist;
        let fist = h.landmarks();
        // The index tip is far from the wrist when pointing, near it in a fist.
        assert!((point[8] - point[0]).norm() > 0.15);
        assert!((fist[8] - fist[0]).norm() < 0.11);
        // The middle finger is curled in both.
        assert!((point[12] - fist[12]).norm() < 1e-9);
    }

    #[test]
    fn landmarks_project_where_the_camera_sees_them() {
        use rand::SeedableRng;
        let cam = crate::camera::Camera::study_rig(320, 240).remove(0);
        let hand = pointing();
        let model = DetectorModel {
            noise_px: 0.0,
            ..DetectorModel::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let seen = detect(&cam, &hand, &model, &|_| false, &mut rng).expect("in view");
        for (l, p) in seen.landmarks.iter().zip(hand.landmarks()) {
            let (u, v, _) = cam.project(&p).unwrap();
            assert!(
                (f64::from(l.x) * 320.0 - u).abs() < 1e-3
                    && (f64::from(l.y) * 240.0 - v).abs() < 1e-3
            );
        }
        // Hidden behind geometry: no detection.
        assert!(detect(&cam, &hand, &model, &|_| true, &mut rng).is_none());
    }
}
