//! Faces in RGB frames, found and blurred for a dataset release (`deixis export
//! --blur-faces`): MediaPipe's short-range face detector (BlazeFace, Apache-2.0, from the same
//! wheel as the hand models), converted to ONNX by `scripts/setup-mediapipe.sh`, run with ort.
//!
//! The frame is letterboxed to 128 x 128 (values in -1..1); the detector's 896 SSD anchors
//! (strides 8 and 16: 2 and 6 per cell) give boxes and scores; boxes scoring 0.5 or more are
//! kept after non-maximum suppression. A face is hidden by a box blur of its box grown by a
//! quarter each way, three passes with a radius of a sixth of the box: what a face looked
//! like cannot be read back from it.

use std::path::Path;

use deixis_schemas::CameraImage;

use crate::mediapipe::{box_iou, ssd_anchors, Rgb};
use crate::onnx::{Model, ModelError};

const SIZE: usize = 128;
const ANCHORS: usize = 896;

/// A face found in a frame, in pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Face {
    /// Score, 0..1.
    pub score: f32,
    /// Box centre, pixels.
    pub center: [f32; 2],
    /// Box width and height, pixels.
    pub size: [f32; 2],
}

impl Face {
    /// The box as (x0, y0, x1, y1), grown by `grow` of its size each way, within the frame.
    pub fn bounds(&self, grow: f32, width: usize, height: usize) -> (usize, usize, usize, usize) {
        let half = [self.size[0] * (0.5 + grow), self.size[1] * (0.5 + grow)];
        let clamp = |v: f32, max: usize| (v.max(0.0) as usize).min(max);
        (
            clamp(self.center[0] - half[0], width),
            clamp(self.center[1] - half[1], height),
            clamp(self.center[0] + half[0], width),
            clamp(self.center[1] + half[1], height),
        )
    }
}

fn iou(a: &Face, b: &Face) -> f32 {
    box_iou((a.center, a.size), (b.center, b.size))
}

/// MediaPipe's short-range face detector on ONNX Runtime.
pub struct FaceDetector {
    model: Model,
    anchors: Vec<[f32; 2]>,
    /// Faces scoring lower are ignored.
    pub min_score: f32,
}

impl FaceDetector {
    /// Loads `face_detection_short_range.onnx` from `dir` (see [`crate::mediapipe::default_dir`]).
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let model = Model::load(
            &dir.join("face_detection_short_range.onnx"),
            &[&[1, 3, SIZE as i64, SIZE as i64]],
            &[&[1, ANCHORS as i64, 16], &[1, ANCHORS as i64, 1]],
        )?;
        Ok(Self {
            model,
            anchors: ssd_anchors(SIZE),
            min_score: 0.5,
        })
    }

    /// The faces in an `rgb8` frame, best first.
    pub fn detect(&mut self, image: &CameraImage) -> Result<Vec<Face>, ModelError> {
        let rgb = Rgb::new(image)?;
        let (w, h) = (rgb.width as f32, rgb.height as f32);
        let scale = SIZE as f32 / w.max(h);
        let pad = [
            (SIZE as f32 - w * scale) / 2.0,
            (SIZE as f32 - h * scale) / 2.0,
        ];
        let n = SIZE * SIZE;
        let mut input = vec![0.0f32; 3 * n];
        for y in 0..SIZE {
            for x in 0..SIZE {
                let sx = (x as f32 + 0.5 - pad[0]) / scale;
                let sy = (y as f32 + 0.5 - pad[1]) / scale;
                for (c, v) in rgb.sample(sx, sy).iter().enumerate() {
                    input[c * n + y * SIZE + x] = v * 2.0 - 1.0;
                }
            }
        }
        let out = self
            .model
            .run(vec![(vec![1, 3, SIZE as i64, SIZE as i64], input)])?;
        let (boxes, scores) = (&out[0].1, &out[1].1);
        let s = SIZE as f32;
        let back = |x: f32, y: f32| [(x * s - pad[0]) / scale, (y * s - pad[1]) / scale];
        let mut faces = Vec::new();
        for (k, anchor) in self.anchors.iter().enumerate() {
            let score = 1.0 / (1.0 + (-scores[k].clamp(-100.0, 100.0)).exp());
            if !score.is_finite() || score < self.min_score {
                continue;
            }
            let r = &boxes[k * 16..k * 16 + 16];
            faces.push(Face {
                score,
                center: back(r[0] / s + anchor[0], r[1] / s + anchor[1]),
                size: [r[2] / scale, r[3] / scale],
            });
        }
        faces.sort_by(|a, b| b.score.total_cmp(&a.score));
        let mut kept: Vec<Face> = Vec::new();
        for f in faces {
            if kept.iter().all(|k| iou(k, &f) < 0.3) {
                kept.push(f);
            }
        }
        Ok(kept)
    }
}

/// Blurs each face of an `rgb8` frame in place (its box grown by a quarter each way).
pub fn blur(image: &mut CameraImage, faces: &[Face]) {
    let (w, h, step) = (
        image.width as usize,
        image.height as usize,
        image.step as usize,
    );
    if image.encoding != "rgb8" || image.data.len() < step * h {
        return;
    }
    for face in faces {
        let (x0, y0, x1, y1) = face.bounds(0.25, w, h);
        if x1 <= x0 || y1 <= y0 {
            continue;
        }
        let radius = ((face.size[0].max(face.size[1]) / 6.0) as usize).max(2);
        for _ in 0..3 {
            box_pass(&mut image.data, step, (x0, y0, x1, y1), radius, true);
            box_pass(&mut image.data, step, (x0, y0, x1, y1), radius, false);
        }
    }
}

/// One horizontal (or vertical) box-blur pass over a region, clamped at its edges.
fn box_pass(
    data: &mut [u8],
    step: usize,
    (x0, y0, x1, y1): (usize, usize, usize, usize),
    radius: usize,
    horizontal: bool,
) {
    let (outer, inner) = if horizontal {
        ((y0, y1), (x0, x1))
    } else {
        ((x0, x1), (y0, y1))
    };
    let at = |o: usize, i: usize| {
        if horizontal {
            o * step + i * 3
        } else {
            i * step + o * 3
        }
    };
    let len = inner.1 - inner.0;
    let mut line = vec![[0u32; 3]; len];
    for o in outer.0..outer.1 {
        for (k, px) in line.iter_mut().enumerate() {
            let a = at(o, inner.0 + k);
            *px = [
                u32::from(data[a]),
                u32::from(data[a + 1]),
                u32::from(data[a + 2]),
            ];
        }
        for k in 0..len {
            let lo = k.saturating_sub(radius);
            let hi = (k + radius + 1).min(len);
            let mut sum = [0u32; 3];
            for px in &line[lo..hi] {
                for c in 0..3 {
                    sum[c] += px[c];
                }
            }
            let n = (hi - lo) as u32;
            let a = at(o, inner.0 + k);
            for c in 0..3 {
                data[a + c] = (sum[c] / n) as u8;
            }
        }
    }
}
