//! The hand agent: per-camera 2D landmarks lifted to 3D in the robot base frame through the
//! depth image, fused across the cameras that see the hand, classified into a gesture, and the
//! pointing ray.
//!
//! Lifting: each landmark's pixel is de-projected through the nearest depth reading within
//! two pixels (a landmark may fall just off a thin finger), then pushed along the view ray by a
//! finger's radius (the depth is the skin, the landmark the joint's axis). Fusion: per
//! landmark, a weighted mean over cameras (weight: landmark score x hand score x how squarely
//! the camera sees the palm); a camera's point further than 3 cm from the others' median is an
//! outlier (a depth pixel behind the finger, swapped keypoints) and dropped, and with only two
//! cameras that disagree, the one whose point re-projects onto the other camera's 2D landmark
//! wins.

use std::collections::BTreeMap;

use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::{streams, EventKind};
use deixis_schemas::{
    ArrowPrimitive, Calibration, CameraHands, Color, Envelope, FoxgloveDuration, FoxglovePose,
    Gesture, Hand2D, Hand3D, HandState, Handedness, PointingRay, Quaternion, SceneEntity,
    SceneUpdate, LANDMARK_COUNT,
};
use nalgebra::Vector3;

use crate::camera::Camera;
use crate::depth::DepthView;
use crate::gesture::{classify_rules, palm_normal, ImageView, WINDOW};
use crate::learned::OnnxSequenceClassifier;

/// Version of the hand agent's behaviour, part of its build id.
pub const COMPONENT_VERSION: u32 = 2;

/// The radius of a finger: the skin the depth sees lies this far in front of the joint.
const FINGER_RADIUS_M: f64 = 0.009;
/// Landmarks deeper or shallower than this from the hand's median depth are not the hand.
const HAND_DEPTH_SPAN_M: f64 = 0.10;
/// A camera's landmark further than this from the others' is an outlier.
const OUTLIER_M: f64 = 0.03;
/// A triangulated landmark must re-project within this many pixels of every view's.
const MAX_REPROJECTION_PX: f64 = 6.0;
/// Frames a label must hold before it is a gesture.
const STABLE_FRAMES: usize = 3;

/// A classifier of 3D hands: a label and a confidence.
pub trait GestureClassifier: Send {
    /// Name recorded in the build id (`rules`, a model file's hash).
    fn name(&self) -> String;
    /// Classifies one fused hand; `view` is the camera that sees it best (its 2D landmarks).
    fn classify(
        &mut self,
        hand: &Hand3D,
        view: Option<&ImageView>,
    ) -> Result<(String, f32), String>;
}

/// The fixed gesture library ([`classify_rules`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct RulesClassifier;

impl GestureClassifier for RulesClassifier {
    fn name(&self) -> String {
        "rules".into()
    }
    fn classify(
        &mut self,
        hand: &Hand3D,
        _view: Option<&ImageView>,
    ) -> Result<(String, f32), String> {
        let w = Vector3::from(hand.landmarks_base_m[0]);
        let toward = Vector3::new(-w.x, -w.y, 0.0);
        let toward = if toward.norm() > 1e-9 {
            toward.normalize()
        } else {
            Vector3::x()
        };
        let (label, confidence) = classify_rules(
            &hand.landmarks_base_m,
            hand.handedness == Handedness::Right,
            &toward,
        );
        Ok((label.to_string(), confidence))
    }
}

/// Undoes swapped fingertips in one camera's 2D hand (the detector's failure under
/// occlusion): a tip belongs to the finger whose last joint it is nearest. For each pair of
/// neighbouring fingers, if exchanging their tips makes both last bones shorter by a third,
/// the tips were swapped.
pub fn repair_swaps(hand: &mut Hand2D) -> usize {
    let d = |l: &[deixis_schemas::Landmark2D; LANDMARK_COUNT], a: usize, b: usize| {
        f64::from(l[a].x - l[b].x).hypot(f64::from(l[a].y - l[b].y))
    };
    let mut repaired = 0;
    // (tip, last joint before it) of thumb, index, middle, ring, pinky.
    let chains = [(4, 3), (8, 7), (12, 11), (16, 15), (20, 19)];
    for w in chains.windows(2) {
        let ((ta, ja), (tb, jb)) = (w[0], w[1]);
        let l = &hand.landmarks;
        let kept = d(l, ta, ja) + d(l, tb, jb);
        let swapped = d(l, tb, ja) + d(l, ta, jb);
        if swapped < kept * 0.67 {
            hand.landmarks.swap(ta, tb);
            repaired += 1;
        }
    }
    repaired
}

/// One camera's lifted landmarks.
struct Lifted {
    camera: usize,
    points: [Option<Vector3<f64>>; LANDMARK_COUNT],
    weights: [f64; LANDMARK_COUNT],
    hand_score: f32,
}

/// Lifts one camera's 2D hand to 3D through its depth image.
fn lift(
    camera: &Camera,
    depth: &DepthView<'_>,
    hand: &Hand2D,
) -> (
    [Option<Vector3<f64>>; LANDMARK_COUNT],
    [bool; LANDMARK_COUNT],
) {
    let (w, h) = (
        f64::from(camera.intrinsics.width),
        f64::from(camera.intrinsics.height),
    );
    let mut depths = [None; LANDMARK_COUNT];
    for (i, l) in hand.landmarks.iter().enumerate() {
        let (u, v) = (f64::from(l.x) * w, f64::from(l.y) * h);
        if l.x.is_finite() && l.y.is_finite() && camera.contains(u, v) {
            depths[i] = depth.nearest_around(u, v, 2).map(|d| (u, v, d));
        }
    }
    // A reading far from the hand's median depth is an occluder in front of the landmark or
    // the background behind it, not the hand.
    let mut ds: Vec<f64> = depths.iter().flatten().map(|x| x.2).collect();
    ds.sort_by(f64::total_cmp);
    let median = ds.get(ds.len() / 2).copied();
    let mut out = [None; LANDMARK_COUNT];
    let mut estimated = [false; LANDMARK_COUNT];
    for (i, d) in depths.iter().enumerate() {
        let l = &hand.landmarks[i];
        let (u, v) = (f64::from(l.x) * w, f64::from(l.y) * h);
        let good = d.filter(|x| median.is_some_and(|m| (x.2 - m).abs() <= HAND_DEPTH_SPAN_M));
        let z = match (good, median) {
            (Some(x), _) => x.2,
            // No usable depth at this landmark (a thin finger at low resolution, an occluder):
            // the detector's relative depth from the hand's median depth, marked as estimated.
            (None, Some(m)) if l.x.is_finite() && l.y.is_finite() && camera.contains(u, v) => {
                estimated[i] = true;
                m + f64::from(l.z) * w * m / camera.intrinsics.fx
            }
            _ => continue,
        };
        let (_, dir) = camera.ray(u, v);
        out[i] = Some(camera.deproject(u, v, z) + dir * FINGER_RADIUS_M);
    }
    (out, estimated)
}

/// Pixel distance between `p` projected into `camera` and a 2D landmark.
fn reprojection_px(camera: &Camera, p: &Vector3<f64>, l: &deixis_schemas::Landmark2D) -> f64 {
    let (w, h) = (
        f64::from(camera.intrinsics.width),
        f64::from(camera.intrinsics.height),
    );
    camera.project(p).map_or(f64::INFINITY, |(u, v, _)| {
        ((u - f64::from(l.x) * w).powi(2) + (v - f64::from(l.y) * h).powi(2)).sqrt()
    })
}

/// The point nearest the views' rays through landmark `i`, if two or more views see it and
/// it re-projects onto every one of them (with three or more, the best subset leaving one
/// view out is tried too: a swapped keypoint in one view). The depth sees the skin and is
/// quantised; the views' rays meet at the joint.
fn triangulate(
    cameras: &[Camera],
    lifted: &[Lifted],
    seen: &[&Hand2D],
    i: usize,
) -> Option<Vector3<f64>> {
    let views: Vec<usize> = (0..lifted.len())
        .filter(|&k| {
            let l = &seen[k].landmarks[i];
            l.x.is_finite() && l.y.is_finite() && lifted[k].weights[i] > 0.0
        })
        .collect();
    let solve = |set: &[usize]| -> Option<(Vector3<f64>, f64)> {
        let mut a = nalgebra::Matrix3::zeros();
        let mut b = Vector3::zeros();
        for &k in set {
            let cam = &cameras[lifted[k].camera];
            let l = &seen[k].landmarks[i];
            let (u, v) = (
                f64::from(l.x) * f64::from(cam.intrinsics.width),
                f64::from(l.y) * f64::from(cam.intrinsics.height),
            );
            let (o, d) = cam.ray(u, v);
            let m = nalgebra::Matrix3::identity() - d * d.transpose();
            a += m * lifted[k].weights[i];
            b += m * o * lifted[k].weights[i];
        }
        let t = a.try_inverse()? * b;
        let worst = set
            .iter()
            .map(|&k| reprojection_px(&cameras[lifted[k].camera], &t, &seen[k].landmarks[i]))
            .fold(0.0, f64::max);
        (worst <= MAX_REPROJECTION_PX).then_some((t, worst))
    };
    if views.len() < 2 {
        return None;
    }
    if let Some((t, _)) = solve(&views) {
        return Some(t);
    }
    if views.len() >= 3 {
        let mut best: Option<(Vector3<f64>, f64)> = None;
        for skip in 0..views.len() {
            let subset: Vec<usize> = views
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != skip)
                .map(|(_, &k)| k)
                .collect();
            if let Some(found) = solve(&subset) {
                if best.is_none_or(|b| found.1 < b.1) {
                    best = Some(found);
                }
            }
        }
        return best.map(|b| b.0);
    }
    None
}

/// Fuses the cameras' lifted landmarks of one hand; `seen[k]` is camera k's 2D hand.
fn fuse(
    cameras: &[Camera],
    lifted: &[Lifted],
    seen: &[&Hand2D],
) -> Option<[[f64; 3]; LANDMARK_COUNT]> {
    let mut out = [[0.0; 3]; LANDMARK_COUNT];
    #[allow(clippy::needless_range_loop)] // i indexes every camera's landmarks too
    for i in 0..LANDMARK_COUNT {
        if let Some(t) = triangulate(cameras, lifted, seen, i) {
            out[i] = t.into();
            continue;
        }
        let mut c: Vec<(usize, Vector3<f64>, f64)> = lifted
            .iter()
            .enumerate()
            .filter_map(|(k, l)| l.points[i].map(|p| (k, p, l.weights[i])))
            .collect();
        if c.is_empty() {
            return None;
        }
        if c.len() >= 3 {
            // Component-wise median, then drop the far ones.
            let mut med = [0.0; 3];
            for (axis, m) in med.iter_mut().enumerate() {
                let mut xs: Vec<f64> = c.iter().map(|x| x.1[axis]).collect();
                xs.sort_by(f64::total_cmp);
                *m = xs[xs.len() / 2];
            }
            let med = Vector3::from(med);
            c.retain(|x| (x.1 - med).norm() <= OUTLIER_M);
        } else if c.len() == 2 && (c[0].1 - c[1].1).norm() > OUTLIER_M {
            // Keep the point the other camera's 2D landmark agrees with.
            let err = |a: usize, b: usize| {
                reprojection_px(
                    &cameras[lifted[c[b].0].camera],
                    &c[a].1,
                    &seen[c[b].0].landmarks[i],
                )
            };
            let keep = usize::from(err(0, 1) > err(1, 0));
            c = vec![c[keep]];
        }
        if c.is_empty() {
            return None;
        }
        let total: f64 = c.iter().map(|x| x.2).sum();
        let p = if total > 0.0 {
            c.iter().map(|x| x.1 * x.2).sum::<Vector3<f64>>() / total
        } else {
            c.iter().map(|x| x.1).sum::<Vector3<f64>>() / c.len() as f64
        };
        out[i] = p.into();
    }
    Some(out)
}

/// The pointing ray of a fused hand: origin at the index tip, direction along the index
/// finger, and its angular uncertainty. The direction is the least-squares line through the
/// index MCP, PIP, DIP and tip (the PIP-to-tip segment the paper uses is 4.5 cm long; the
/// whole straight finger is twice that, which halves the error a landmark's noise causes).
pub fn pointing_ray(l: &[[f64; 3]; LANDMARK_COUNT], cameras: usize) -> ([f64; 3], [f64; 3], f64) {
    let mut pts: Vec<Vector3<f64>> = [5, 6, 7, 8].iter().map(|&i| Vector3::from(l[i])).collect();
    // A tip off the line of the other three joints is a swapped or misplaced keypoint (the
    // detector's failure under occlusion): the finger's direction comes from the rest.
    let base = (pts[2] - pts[0]).normalize();
    let off = (pts[3] - pts[0]) - base * (pts[3] - pts[0]).dot(&base);
    if off.norm() > 0.015 || (pts[3] - pts[2]).dot(&base) < 0.0 {
        pts.pop();
    }
    let mean = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let mut cov = nalgebra::Matrix3::zeros();
    for p in &pts {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (imax, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold((0, f64::MIN), |b, (i, &e)| if e > b.1 { (i, e) } else { b });
    let mut dir: Vector3<f64> = eig.eigenvectors.column(imax).into();
    if dir.dot(&(pts[pts.len() - 1] - pts[0])) < 0.0 {
        dir = -dir;
    }
    // Uncertainty: the residual spread across the finger against its length, shrinking with
    // the number of cameras fused.
    let along = eig.eigenvalues[imax].max(1e-12);
    let across: f64 = eig.eigenvalues.iter().sum::<f64>() - along;
    let std = (across.max(0.0) / along).sqrt() / (cameras.max(1) as f64).sqrt();
    (l[8], dir.into(), std.max(0.01))
}

/// Lifts and fuses one frame set: each observation is (camera index, that camera's depth
/// image, a 2D hand it detected). One 3D hand per handedness seen.
pub fn fuse_hands(
    cameras: &[Camera],
    observations: &[(usize, &DepthView<'_>, &Hand2D)],
) -> Vec<Hand3D> {
    let mut by_side: BTreeMap<Handedness, (Vec<Lifted>, Vec<&Hand2D>)> = BTreeMap::new();
    let repaired: Vec<Hand2D> = observations
        .iter()
        .map(|(_, _, h)| {
            let mut h = (*h).clone();
            repair_swaps(&mut h);
            h
        })
        .collect();
    for (&(ci, depth, _), h) in observations.iter().zip(&repaired) {
        let Some(cam) = cameras.get(ci) else {
            continue;
        };
        let (points, estimated) = lift(cam, depth, h);
        let mut weights = [0.0; LANDMARK_COUNT];
        for ((w, l), e) in weights.iter_mut().zip(&h.landmarks).zip(estimated) {
            *w = f64::from(l.score.max(0.0))
                * f64::from(h.score.max(0.0))
                * if e { 0.3 } else { 1.0 };
        }
        let entry = by_side.entry(h.handedness).or_default();
        entry.0.push(Lifted {
            camera: ci,
            points,
            weights,
            hand_score: h.score,
        });
        entry.1.push(h);
    }
    let mut fused = Vec::new();
    for (side, (mut lifted, seen)) in by_side {
        // Weight by how squarely each camera sees the palm, from a first estimate.
        if let Some(first) = fuse(cameras, &lifted, &seen) {
            let n = palm_normal(&first, side == Handedness::Right);
            let wrist = Vector3::from(first[0]);
            for l in &mut lifted {
                let eye = cameras[l.camera].base_from_camera.translation.vector;
                let facing = n.dot(&(eye - wrist).normalize()).abs().max(0.2);
                for w in &mut l.weights {
                    *w *= facing;
                }
            }
        }
        if let Some(points) = fuse(cameras, &lifted, &seen) {
            let mut cams: Vec<String> = lifted
                .iter()
                .map(|l| cameras[l.camera].id.clone())
                .collect();
            cams.sort();
            cams.dedup();
            let score = lifted.iter().map(|l| l.hand_score).fold(0.0_f32, f32::max);
            fused.push(Hand3D {
                handedness: side,
                score,
                landmarks_base_m: points,
                cameras: cams,
            });
        }
    }
    fused
}

/// Steadies a held pointing hand: the mean of the recent fused hands whose wrist stayed
/// within 4 cm of the latest (a hand that moves starts over). Landmark noise is independent
/// from frame to frame, so a hold of n frames divides the direction's error by about sqrt(n).
#[derive(Clone, Debug, Default)]
pub struct Steadier {
    recent: std::collections::VecDeque<[[f64; 3]; LANDMARK_COUNT]>,
}

/// Frames a held hand is averaged over.
pub const STEADY_FRAMES: usize = 10;

impl Steadier {
    /// Adds a fused hand; returns the steadied landmarks and how many frames they average.
    pub fn push(&mut self, l: &[[f64; 3]; LANDMARK_COUNT]) -> ([[f64; 3]; LANDMARK_COUNT], usize) {
        let wrist = Vector3::from(l[0]);
        self.recent
            .retain(|r| (Vector3::from(r[0]) - wrist).norm() <= 0.04);
        self.recent.push_back(*l);
        while self.recent.len() > STEADY_FRAMES {
            self.recent.pop_front();
        }
        let n = self.recent.len();
        let mut out = [[0.0; 3]; LANDMARK_COUNT];
        for r in &self.recent {
            for (o, p) in out.iter_mut().zip(r) {
                for k in 0..3 {
                    o[k] += p[k] / n as f64;
                }
            }
        }
        (out, n)
    }

    /// Forgets the hold.
    pub fn clear(&mut self) {
        self.recent.clear();
    }
}

#[derive(Default)]
struct Track {
    label: String,
    since_ns: u64,
    frames: usize,
    confidence: f32,
    announced: bool,
    last_ns: u64,
    size_m: Option<f64>,
}

/// A hand's recent fused frames, with their stamps.
type FrameWindow = std::collections::VecDeque<(u64, [[f64; 3]; LANDMARK_COUNT])>;

/// The hand agent.
pub struct HandAgent {
    id: String,
    classifier: Box<dyn GestureClassifier>,
    cameras: Vec<Camera>,
    /// Latest depth message per camera, decoded only when the camera sees a hand.
    depth: BTreeMap<String, Incoming>,
    /// 2D hands of the frame set being gathered, per camera.
    pending: BTreeMap<String, CameraHands>,
    tracks: BTreeMap<Handedness, Track>,
    steady: BTreeMap<Handedness, Steadier>,
    /// The recurrent classifier of moving gestures, with each hand's recent fused frames and
    /// the moving gesture it is making (label, start).
    dynamic: Option<OnnxSequenceClassifier>,
    windows: BTreeMap<Handedness, FrameWindow>,
    moving: BTreeMap<Handedness, String>,
    /// Problems seen (for tests and logs): bad images, no calibration.
    pub problems: u64,
}

impl HandAgent {
    /// A hand agent with the rule classifier.
    pub fn new() -> Self {
        Self::with_classifier(Box::new(RulesClassifier))
    }

    /// A hand agent with another gesture classifier (an ONNX model).
    pub fn with_classifier(classifier: Box<dyn GestureClassifier>) -> Self {
        Self {
            id: "hand".into(),
            classifier,
            cameras: Vec::new(),
            depth: BTreeMap::new(),
            pending: BTreeMap::new(),
            tracks: BTreeMap::new(),
            steady: BTreeMap::new(),
            dynamic: None,
            windows: BTreeMap::new(),
            moving: BTreeMap::new(),
            problems: 0,
        }
    }

    /// The same agent also classifying moving gestures over the last second of each hand
    /// (a recurrent ONNX model, `scripts/train_motion.py`).
    pub fn with_dynamic(mut self, classifier: OnnxSequenceClassifier) -> Self {
        self.dynamic = Some(classifier);
        self
    }

    /// Feeds one fused frame of a hand to the dynamic classifier; announces a moving gesture
    /// when one starts (its start is the window's first frame).
    fn track_motion(&mut self, ctx: &mut Context<'_>, hand: &Hand3D, stamp: u64) {
        let Some(classifier) = self.dynamic.as_mut() else {
            return;
        };
        let window = self.windows.entry(hand.handedness).or_default();
        window.push_back((stamp, hand.landmarks_base_m));
        while window.len() > WINDOW {
            window.pop_front();
        }
        if window.len() < WINDOW {
            return;
        }
        let frames: Vec<[[f64; 3]; LANDMARK_COUNT]> = window.iter().map(|(_, l)| *l).collect();
        let start_ns = window.front().map_or(stamp, |(t, _)| *t);
        let (label, p) = classifier
            .classify_hand(&frames, hand.handedness == Handedness::Right, hand.score)
            .unwrap_or_else(|_| ("unknown".to_string(), 0.0));
        if label == "static" || label == "unknown" {
            self.moving.remove(&hand.handedness);
            return;
        }
        if self.moving.get(&hand.handedness) != Some(&label) {
            self.moving.insert(hand.handedness, label.clone());
            ctx.publish(
                streams::HAND_GESTURE,
                Gesture {
                    envelope: Envelope::default(),
                    handedness: hand.handedness,
                    label,
                    confidence: p,
                    start_ns,
                    end_ns: stamp,
                    size_m: None,
                },
            );
        }
    }

    /// Lifts, fuses and publishes the frame set at `stamp`. A depth frame that does not decode
    /// (a corrupt RVL stream, pixels that are not its sizes) is this agent's error, naming the
    /// message; a camera with no depth at this stamp is not lifted.
    fn process(&mut self, ctx: &mut Context<'_>, stamp: u64) -> Result<(), ComponentError> {
        let sets = std::mem::take(&mut self.pending);
        let mut images = Vec::new();
        for (camera_id, hands) in &sets {
            let Some(ci) = self.cameras.iter().position(|c| &c.id == camera_id) else {
                continue;
            };
            if hands.hands.is_empty() {
                continue;
            }
            let Some(message) = self.depth.get(camera_id) else {
                // No depth for this frame: the hand is not lifted from this camera.
                self.problems += 1;
                continue;
            };
            let unusable = |e: String| {
                ComponentError::new(
                    "hand",
                    format!("{} message {}: {e}", message.stream, message.envelope.seq),
                )
            };
            let image = crate::depth::depth_image(message).map_err(unusable)?;
            DepthView::new(&image).map_err(unusable)?;
            if image.timestamp.to_ns() != stamp {
                self.problems += 1;
                continue;
            }
            images.push((ci, image, hands));
        }
        let mut views = Vec::new();
        for (ci, image, hands) in &images {
            // Checked above.
            if let Ok(view) = DepthView::new(image) {
                views.push((*ci, view, *hands));
            }
        }
        let observations: Vec<(usize, &DepthView<'_>, &Hand2D)> = views
            .iter()
            .flat_map(|(ci, view, hands)| hands.hands.iter().map(move |h| (*ci, view, h)))
            .collect();
        let fused = fuse_hands(&self.cameras, &observations);
        // Each hand's best single view: the highest-scoring detection of that hand.
        let best_view = |side: Handedness| {
            observations
                .iter()
                .filter(|(_, _, h)| h.handedness == side)
                .max_by(|a, b| a.2.score.total_cmp(&b.2.score).then(b.0.cmp(&a.0)))
                .map(|(ci, _, h)| {
                    let k = &self.cameras[*ci].intrinsics;
                    ImageView {
                        hand: (*h).clone(),
                        aspect: k.width as f32 / k.height.max(1) as f32,
                    }
                })
        };
        let views: Vec<Option<ImageView>> = fused.iter().map(|h| best_view(h.handedness)).collect();
        ctx.publish(
            streams::HAND_STATE,
            HandState {
                envelope: Envelope::default(),
                frame_stamp_ns: stamp,
                hands: fused.clone(),
            },
        );
        let mut present = Vec::new();
        for (hand, view) in fused.iter().zip(&views) {
            present.push(hand.handedness);
            self.track_motion(ctx, hand, stamp);
            let (steady, frames) = self
                .steady
                .entry(hand.handedness)
                .or_default()
                .push(&hand.landmarks_base_m);
            let held = Hand3D {
                landmarks_base_m: steady,
                ..hand.clone()
            };
            let (label, confidence) = self
                .classifier
                .classify(&held, view.as_ref())
                .unwrap_or_else(|_| {
                    self.problems += 1;
                    ("unknown".to_string(), 0.0)
                });
            if label == "pointing" {
                let (origin, direction, std) = pointing_ray(&steady, hand.cameras.len() * frames);
                ctx.publish(
                    streams::HAND_3D,
                    ray_update(hand.handedness, origin, direction, stamp),
                );
                ctx.publish(
                    streams::HAND_RAY,
                    PointingRay {
                        envelope: Envelope::default(),
                        handedness: hand.handedness,
                        frame_stamp_ns: stamp,
                        origin_base_m: origin,
                        direction_base: direction,
                        angular_std_rad: std,
                    },
                );
            }
            let gap = (Vector3::from(steady[4]) - Vector3::from(steady[8])).norm();
            self.track(ctx, hand.handedness, &label, confidence, stamp, gap);
        }
        let gone: Vec<Handedness> = self
            .tracks
            .keys()
            .filter(|k| !present.contains(k))
            .copied()
            .collect();
        for side in gone {
            if let Some(s) = self.steady.get_mut(&side) {
                s.clear();
            }
            self.windows.remove(&side);
            self.moving.remove(&side);
            self.track(ctx, side, "none", 1.0, stamp, 0.0);
        }
        Ok(())
    }

    /// Follows one hand's label over frames: a label held for [`STABLE_FRAMES`] is announced
    /// as a gesture (start), and again when it ends (with its end time).
    fn track(
        &mut self,
        ctx: &mut Context<'_>,
        side: Handedness,
        label: &str,
        confidence: f32,
        stamp: u64,
        gap_m: f64,
    ) {
        let t = self.tracks.entry(side).or_default();
        if t.label != label {
            let ended = std::mem::take(t);
            if ended.announced && ended.label != "none" {
                publish_gesture(ctx, side, &ended, ended.last_ns);
            }
            *t = Track {
                label: label.to_string(),
                since_ns: stamp,
                ..Track::default()
            };
        }
        t.frames += 1;
        t.last_ns = stamp;
        t.confidence = t.confidence.max(confidence);
        if label == "pinch" || label == "ok" {
            t.size_m = Some(gap_m);
        }
        if !t.announced && t.frames >= STABLE_FRAMES && label != "none" {
            t.announced = true;
            let t = &*t;
            publish_gesture(ctx, side, t, stamp);
        }
    }
}

fn publish_gesture(ctx: &mut Context<'_>, side: Handedness, t: &Track, end_ns: u64) {
    ctx.publish(
        streams::HAND_GESTURE,
        Gesture {
            envelope: Envelope::default(),
            handedness: side,
            label: t.label.clone(),
            confidence: t.confidence,
            start_ns: t.since_ns,
            end_ns,
            size_m: t.size_m,
        },
    );
}

impl Default for HandAgent {
    fn default() -> Self {
        Self::new()
    }
}

impl Component for HandAgent {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self) -> String {
        format!(
            "deixis-grounding/{}+hand+{}{}+c{COMPONENT_VERSION}",
            env!("CARGO_PKG_VERSION"),
            self.classifier.name(),
            self.dynamic
                .as_ref()
                .map_or(String::new(), |d| format!("+onnx-{}", d.hash()))
        )
    }

    fn subscriptions(&self) -> Vec<String> {
        vec![
            streams::CALIBRATION.subscription(),
            streams::CAMERA_DEPTH.subscription(),
            streams::CAMERA_COMPRESSED_DEPTH.subscription(),
            streams::CAMERA_HANDS.subscription(),
        ]
    }

    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let bad = |e: deixis_schemas::DecodeError| {
            ComponentError::new(
                "hand",
                format!("{} message {}: {e}", input.stream, input.envelope.seq),
            )
        };
        if streams::CALIBRATION.is(&input.stream) {
            let c: Calibration = input.decode().map_err(bad)?;
            self.cameras = c.cameras.iter().map(Camera::from_calibration).collect();
            return Ok(());
        }
        let Some((camera, kind)) = EventKind::of_camera_stream(&input.stream) else {
            return Ok(());
        };
        match kind {
            EventKind::DepthImage | EventKind::CompressedDepth => {
                self.depth.insert(camera.to_string(), input.clone());
            }
            EventKind::CameraHands => {
                let hands: CameraHands = input.decode().map_err(bad)?;
                let stamp = hands.frame_stamp_ns;
                // A new frame set: finish the previous one first.
                if self
                    .pending
                    .values()
                    .next()
                    .is_some_and(|h| h.frame_stamp_ns != stamp)
                {
                    let prev = self.pending.values().next().map_or(0, |h| h.frame_stamp_ns);
                    self.process(ctx, prev)?;
                }
                self.pending.insert(camera.to_string(), hands);
                if !self.cameras.is_empty() && self.pending.len() >= self.cameras.len() {
                    self.process(ctx, stamp)?;
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// A pointing ray as Foxglove shows it: an arrow 1.5 m long from the fingertip, shown for
/// 300 ms (so it goes when the hand stops pointing), one entity per hand.
fn ray_update(
    handedness: Handedness,
    origin: [f64; 3],
    direction: [f64; 3],
    stamp: u64,
) -> SceneUpdate {
    let side = match handedness {
        Handedness::Left => "left",
        Handedness::Right => "right",
    };
    let mut e = SceneEntity::new(&format!("ray/{side}"), stamp).with("hand", side);
    e.lifetime = FoxgloveDuration {
        sec: 0,
        nsec: 300_000_000,
    };
    e.arrows.push(ArrowPrimitive {
        pose: FoxglovePose {
            position: origin.into(),
            orientation: Quaternion::x_onto(direction),
        },
        shaft_length: 1.4,
        shaft_diameter: 0.01,
        head_length: 0.1,
        head_diameter: 0.03,
        color: Color::rgb8([255, 80, 60]),
    });
    SceneUpdate {
        envelope: Envelope::default(),
        deletions: Vec::new(),
        entities: vec![e],
    }
}
