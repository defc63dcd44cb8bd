//! A real hand-landmark detector for RGB frames: MediaPipe's palm detection and hand landmark
//! models (Apache-2.0), converted to ONNX by `scripts/setup-mediapipe.sh`, run with ort.
//!
//! The pipeline is MediaPipe's: the frame letterboxed to 192 x 192 for palm detection (SSD
//! anchors, sigmoid scores, non-maximum suppression), each palm turned into a rotated square
//! region (wrist to middle knuckle upright, 2.6 x the palm box, shifted toward the fingers),
//! that region resampled to 224 x 224 for the landmark model, and its 21 landmarks mapped back
//! to the frame. [`LandmarkAgent`] publishes them as `camera/<id>/hands`, so the hand agent
//! runs the same on real cameras as on the synthetic ones.

use std::path::{Path, PathBuf};

use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::streams;
use deixis_schemas::{
    CameraHands, CameraImage, Envelope, EventKind, Hand2D, Handedness, Landmark2D,
};

use crate::onnx::{Model, ModelError};

/// Version of the landmark agent's behaviour, part of its build id.
pub const COMPONENT_VERSION: u32 = 1;

const PALM_SIZE: usize = 192;
const LANDMARK_SIZE: usize = 224;
const ANCHORS: usize = 2016;

/// Where `just setup` puts the converted models (or `DEIXIS_MEDIAPIPE`).
pub fn default_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("DEIXIS_MEDIAPIPE") {
        return PathBuf::from(dir);
    }
    let home = std::env::var_os("HOME").unwrap_or_default();
    Path::new(&home).join(".cache/deixis/models/mediapipe")
}

/// SSD anchor centres of MediaPipe's detectors (the 192 x 192 palm model, the 128 x 128 face
/// model): strides 8, 16, 16, 16, two anchors per layer and cell, layers of one stride sharing
/// a grid.
pub(crate) fn ssd_anchors(size: usize) -> Vec<[f32; 2]> {
    let mut out = Vec::new();
    for (stride, per_cell) in [(8usize, 2usize), (16, 6)] {
        let cells = size / stride;
        for y in 0..cells {
            for x in 0..cells {
                for _ in 0..per_cell {
                    out.push([
                        (x as f32 + 0.5) / cells as f32,
                        (y as f32 + 0.5) / cells as f32,
                    ]);
                }
            }
        }
    }
    out
}

fn anchors() -> Vec<[f32; 2]> {
    ssd_anchors(PALM_SIZE)
}

/// Intersection over union of two boxes given by centre and size.
pub(crate) fn box_iou(a: ([f32; 2], [f32; 2]), b: ([f32; 2], [f32; 2])) -> f32 {
    let lo = |(c, s): ([f32; 2], [f32; 2]), k: usize| c[k] - s[k] / 2.0;
    let hi = |(c, s): ([f32; 2], [f32; 2]), k: usize| c[k] + s[k] / 2.0;
    let w = (hi(a, 0).min(hi(b, 0)) - lo(a, 0).max(lo(b, 0))).max(0.0);
    let h = (hi(a, 1).min(hi(b, 1)) - lo(a, 1).max(lo(b, 1))).max(0.0);
    let inter = w * h;
    let union = a.1[0] * a.1[1] + b.1[0] * b.1[1] - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// A palm found by the detector, in frame pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Palm {
    /// Score, 0..1.
    pub score: f32,
    /// Box centre and size, pixels.
    pub center: [f32; 2],
    /// Box width and height, pixels.
    pub size: [f32; 2],
    /// The 7 palm keypoints (0 wrist, 2 middle-finger knuckle), pixels.
    pub keypoints: [[f32; 2]; 7],
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x.clamp(-100.0, 100.0)).exp())
}

fn iou(a: &Palm, b: &Palm) -> f32 {
    box_iou((a.center, a.size), (b.center, b.size))
}

/// An RGB frame as floats in [0, 1], with bilinear lookups (0 outside).
pub(crate) struct Rgb<'a> {
    pub(crate) width: usize,
    pub(crate) height: usize,
    step: usize,
    data: &'a [u8],
}

impl<'a> Rgb<'a> {
    pub(crate) fn new(image: &'a CameraImage) -> Result<Self, ModelError> {
        if image.encoding != "rgb8" {
            return Err(ModelError::Input(format!(
                "{}: encoding {:?}, expected rgb8",
                image.frame_id, image.encoding
            )));
        }
        let (width, height, step) = (
            image.width as usize,
            image.height as usize,
            image.step as usize,
        );
        if width == 0 || height == 0 || step < width * 3 || image.data.len() < step * height {
            return Err(ModelError::Input(format!(
                "{}: {}x{} rgb8 with step {} needs {} bytes, has {}",
                image.frame_id,
                width,
                height,
                step,
                step * height,
                image.data.len()
            )));
        }
        Ok(Self {
            width,
            height,
            step,
            data: &image.data,
        })
    }

    pub(crate) fn sample(&self, x: f32, y: f32) -> [f32; 3] {
        // Pixel centres at integer + 0.5.
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (ax, ay) = (fx - x0, fy - y0);
        let mut out = [0.0; 3];
        for (dy, wy) in [(0, 1.0 - ay), (1, ay)] {
            for (dx, wx) in [(0, 1.0 - ax), (1, ax)] {
                let (px, py) = (x0 as i64 + dx, y0 as i64 + dy);
                if px < 0 || py < 0 || px >= self.width as i64 || py >= self.height as i64 {
                    continue;
                }
                let at = py as usize * self.step + px as usize * 3;
                for (c, o) in out.iter_mut().enumerate() {
                    *o += wx * wy * f32::from(self.data[at + c]) / 255.0;
                }
            }
        }
        out
    }
}

/// A square region of the frame, turned by `rotation` (radians), in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    /// Centre, pixels.
    pub center: [f32; 2],
    /// Side, pixels.
    pub side: f32,
    /// Rotation, radians.
    pub rotation: f32,
}

impl Region {
    /// Frame pixel of a point given in the region's own unit square (0..1 each way).
    fn to_frame(self, u: f32, v: f32) -> [f32; 2] {
        let (a, b) = ((u - 0.5) * self.side, (v - 0.5) * self.side);
        let (s, c) = self.rotation.sin_cos();
        [
            self.center[0] + a * c - b * s,
            self.center[1] + a * s + b * c,
        ]
    }

    /// MediaPipe's hand region from a palm: upright from wrist to middle knuckle, 2.6 x the
    /// box's long side, shifted half a box toward the fingers.
    fn of_palm(p: &Palm) -> Self {
        let [x0, y0] = p.keypoints[0];
        let [x1, y1] = p.keypoints[2];
        let mut rotation = std::f32::consts::FRAC_PI_2 - (-(y1 - y0)).atan2(x1 - x0);
        rotation -= std::f32::consts::TAU
            * ((rotation + std::f32::consts::PI) / std::f32::consts::TAU).floor();
        let (s, c) = rotation.sin_cos();
        let h = p.size[1];
        let center = [p.center[0] + 0.5 * h * s, p.center[1] - 0.5 * h * c];
        Self {
            center,
            side: p.size[0].max(p.size[1]) * 2.6,
            rotation,
        }
    }
}

/// MediaPipe's palm detector and hand landmark model on ONNX Runtime.
pub struct MediaPipeHands {
    palm: Model,
    landmark: Model,
    anchors: Vec<[f32; 2]>,
    /// Palms scoring lower are ignored.
    pub min_palm_score: f32,
    /// Hands whose landmark model's presence score is lower are dropped.
    pub min_presence: f32,
    /// At most this many hands per frame.
    pub max_hands: usize,
}

impl MediaPipeHands {
    /// Loads `palm_detection_full.onnx` and `hand_landmark_full.onnx` from `dir`.
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let palm = Model::load(
            &dir.join("palm_detection_full.onnx"),
            &[&[1, 3, PALM_SIZE as i64, PALM_SIZE as i64]],
            &[&[1, ANCHORS as i64, 18], &[1, ANCHORS as i64, 1]],
        )?;
        let landmark = Model::load(
            &dir.join("hand_landmark_full.onnx"),
            &[&[1, 3, LANDMARK_SIZE as i64, LANDMARK_SIZE as i64]],
            &[&[1, 63], &[1, 1], &[1, 1], &[1, 63]],
        )?;
        Ok(Self {
            palm,
            landmark,
            anchors: anchors(),
            min_palm_score: 0.5,
            min_presence: 0.5,
            max_hands: 2,
        })
    }

    /// The models' build id: both files' hashes.
    pub fn hash(&self) -> String {
        format!("{}-{}", self.palm.hash, self.landmark.hash)
    }

    /// Runs a model on raw input data (for checks against the TFLite reference).
    pub fn run_raw(
        &mut self,
        landmark: bool,
        input: Vec<f32>,
    ) -> Result<Vec<Vec<f32>>, ModelError> {
        let (model, size) = if landmark {
            (&mut self.landmark, LANDMARK_SIZE)
        } else {
            (&mut self.palm, PALM_SIZE)
        };
        Ok(model
            .run(vec![(vec![1, 3, size as i64, size as i64], input)])?
            .into_iter()
            .map(|(_, d)| d)
            .collect())
    }

    /// Palms in a frame.
    pub fn palms(&mut self, image: &CameraImage) -> Result<Vec<Palm>, ModelError> {
        let rgb = Rgb::new(image)?;
        let (w, h) = (rgb.width as f32, rgb.height as f32);
        let scale = PALM_SIZE as f32 / w.max(h);
        let pad = [
            (PALM_SIZE as f32 - w * scale) / 2.0,
            (PALM_SIZE as f32 - h * scale) / 2.0,
        ];
        let n = PALM_SIZE * PALM_SIZE;
        let mut input = vec![0.0f32; 3 * n];
        for y in 0..PALM_SIZE {
            for x in 0..PALM_SIZE {
                let sx = (x as f32 + 0.5 - pad[0]) / scale;
                let sy = (y as f32 + 0.5 - pad[1]) / scale;
                let px = rgb.sample(sx, sy);
                for (c, v) in px.iter().enumerate() {
                    input[c * n + y * PALM_SIZE + x] = *v;
                }
            }
        }
        let out = self.palm.run(vec![(vec![1, 3, 192, 192], input)])?;
        let (boxes, scores) = (&out[0].1, &out[1].1);
        let s = PALM_SIZE as f32;
        // Model pixels back to frame pixels.
        let back = |x: f32, y: f32| [(x * s - pad[0]) / scale, (y * s - pad[1]) / scale];
        let mut palms: Vec<Palm> = Vec::new();
        for (k, anchor) in self.anchors.iter().enumerate() {
            let score = sigmoid(scores[k]);
            if !score.is_finite() || score < self.min_palm_score {
                continue;
            }
            let r = &boxes[k * 18..k * 18 + 18];
            let mut keypoints = [[0.0; 2]; 7];
            for (j, kp) in keypoints.iter_mut().enumerate() {
                *kp = back(r[4 + 2 * j] / s + anchor[0], r[5 + 2 * j] / s + anchor[1]);
            }
            palms.push(Palm {
                score,
                center: back(r[0] / s + anchor[0], r[1] / s + anchor[1]),
                size: [r[2] / scale, r[3] / scale],
                keypoints,
            });
        }
        palms.sort_by(|a, b| b.score.total_cmp(&a.score));
        let mut kept: Vec<Palm> = Vec::new();
        for p in palms {
            if kept.iter().all(|k| iou(k, &p) < 0.3) {
                kept.push(p);
            }
            if kept.len() == self.max_hands {
                break;
            }
        }
        Ok(kept)
    }

    /// The hands in a frame: landmarks normalised to the frame, with scores.
    pub fn detect(&mut self, image: &CameraImage) -> Result<Vec<Hand2D>, ModelError> {
        let palms = self.palms(image)?;
        let rgb = Rgb::new(image)?;
        let (w, h) = (rgb.width as f32, rgb.height as f32);
        let n = LANDMARK_SIZE * LANDMARK_SIZE;
        let mut hands = Vec::new();
        for palm in &palms {
            let region = Region::of_palm(palm);
            let mut input = vec![0.0f32; 3 * n];
            for y in 0..LANDMARK_SIZE {
                for x in 0..LANDMARK_SIZE {
                    let [sx, sy] = region.to_frame(
                        (x as f32 + 0.5) / LANDMARK_SIZE as f32,
                        (y as f32 + 0.5) / LANDMARK_SIZE as f32,
                    );
                    let px = rgb.sample(sx, sy);
                    for (c, v) in px.iter().enumerate() {
                        input[c * n + y * LANDMARK_SIZE + x] = *v;
                    }
                }
            }
            let out = self.landmark.run(vec![(vec![1, 3, 224, 224], input)])?;
            let (points, presence, right) = (&out[0].1, out[1].1[0], out[2].1[0]);
            if !presence.is_finite() || presence < self.min_presence {
                continue;
            }
            let mut landmarks = [Landmark2D::default(); 21];
            for (j, l) in landmarks.iter_mut().enumerate() {
                let s = LANDMARK_SIZE as f32;
                let [fx, fy] = region.to_frame(points[3 * j] / s, points[3 * j + 1] / s);
                *l = Landmark2D {
                    x: fx / w,
                    y: fy / h,
                    z: points[3 * j + 2] / s * region.side / w,
                    score: presence,
                };
            }
            hands.push(Hand2D {
                // MediaPipe's handedness assumes a mirrored (selfie) image; a world camera's
                // image is not mirrored, so its "right" is the person's left.
                handedness: if right > 0.5 {
                    Handedness::Left
                } else {
                    Handedness::Right
                },
                score: presence * palm.score,
                landmarks,
            });
        }
        Ok(hands)
    }
}

/// Publishes `camera/<id>/hands` from `camera/<id>/rgb` with the MediaPipe models: the hand
/// agent's input on real cameras.
pub struct LandmarkAgent {
    detector: MediaPipeHands,
    video: deixis_video::VideoFrames,
}

impl LandmarkAgent {
    /// The agent with loaded models.
    pub fn new(detector: MediaPipeHands) -> Self {
        Self {
            detector,
            video: deixis_video::VideoFrames::new(),
        }
    }

    /// What it subscribes to (known without loading the models): each camera's RGB, raw or
    /// as video.
    pub fn streams() -> Vec<String> {
        vec![
            streams::CAMERA_RGB.subscription(),
            streams::CAMERA_VIDEO.subscription(),
        ]
    }
}

impl Component for LandmarkAgent {
    fn id(&self) -> &'static str {
        "landmarks"
    }

    fn build(&self) -> String {
        format!(
            "deixis-grounding/{}+mediapipe+{}+c{COMPONENT_VERSION}",
            env!("CARGO_PKG_VERSION"),
            self.detector.hash()
        )
    }

    fn subscriptions(&self) -> Vec<String> {
        Self::streams()
    }

    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let bad = |e: &dyn std::fmt::Display| {
            ComponentError::new("landmarks", format!("{}: {e}", input.stream))
        };
        let image: CameraImage = if let Some(camera) = streams::CAMERA_VIDEO.id_of(&input.stream) {
            let frame: deixis_schemas::CompressedVideo = input.decode().map_err(|e| bad(&e))?;
            // A frame lost to a gap before it in its group has no picture: no hands are
            // reported for it (not "none seen").
            match self.video.push(camera, &frame).map_err(|e| bad(&e))? {
                Some(image) => image,
                None => return Ok(()),
            }
        } else if streams::CAMERA_RGB.id_of(&input.stream).is_some() {
            input.decode().map_err(|e| bad(&e))?
        } else {
            return Ok(());
        };
        let Some(camera) = EventKind::of_camera_stream(&input.stream).map(|(id, _)| id.to_string())
        else {
            return Ok(());
        };
        let stamp = image.timestamp.to_ns();
        // A frame it cannot read gets no hands (not made-up ones) and an error.
        let result = self.detector.detect(&image);
        let hands = result.as_ref().map_or_else(|_| Vec::new(), Clone::clone);
        ctx.publish(
            streams::CAMERA_HANDS.of(&camera),
            CameraHands {
                envelope: Envelope::default(),
                camera_id: camera.clone(),
                frame_stamp_ns: stamp,
                hands,
            },
        );
        result
            .map(|_| ())
            .map_err(|e| ComponentError::new("landmarks", format!("{}: {e}", input.stream)))
    }
}
