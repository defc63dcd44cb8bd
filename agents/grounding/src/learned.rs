//! The learned gesture classifier (the paper's MLP over landmark features), an ONNX model run
//! with ONNX Runtime. `scripts/train_gesture.py` trains and exports it; its labels travel in the
//! model's metadata (`labels`, comma-separated, in output order).

use std::path::Path;

use deixis_schemas::{Hand3D, Handedness};

use crate::gesture::{model_features, LABELS, MODEL_FEATURES};
use crate::hand::GestureClassifier;
use crate::onnx::Model;

/// Below this probability the classifier says `unknown` rather than guess.
pub const DEFAULT_THRESHOLD: f32 = 0.6;

/// A static-gesture classifier loaded from an ONNX file: input `[N, 77]` features
/// ([`model_features`]), output `[N, labels]` probabilities.
pub struct OnnxClassifier {
    model: Model,
    labels: Vec<String>,
    threshold: f32,
}

impl OnnxClassifier {
    /// Loads a model; its shape and labels are checked here, not at the first hand.
    pub fn load(path: &Path) -> Result<Self, String> {
        let model = Model::load(path, &[&[-1, MODEL_FEATURES as i64]], &[&[-1, -1]])?;
        let labels: Vec<String> = model
            .metadata("labels")
            .ok_or_else(|| format!("{}: no `labels` in the model's metadata", path.display()))?
            .split(',')
            .map(|l| l.trim().to_string())
            .collect();
        if let Some(bad) = labels.iter().find(|l| !LABELS.contains(&l.as_str())) {
            return Err(format!(
                "{}: label {bad:?} is not a gesture deixis knows ({})",
                path.display(),
                LABELS.join(", ")
            ));
        }
        let width = model.outputs[0].shape[1];
        if width != -1 && width != labels.len() as i64 {
            return Err(format!(
                "{}: {} outputs per hand but {} labels",
                path.display(),
                width,
                labels.len()
            ));
        }
        Ok(Self {
            model,
            labels,
            threshold: DEFAULT_THRESHOLD,
        })
    }

    /// The same classifier with another `unknown` threshold.
    pub fn with_threshold(mut self, threshold: f32) -> Self {
        self.threshold = threshold;
        self
    }

    /// The labels, in output order.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// The model's build id: the file's hash.
    pub fn hash(&self) -> &str {
        &self.model.hash
    }

    /// Classifies a batch of feature vectors: (label, probability) for each, `unknown` where
    /// the best probability is below the threshold.
    pub fn classify_features(
        &mut self,
        batch: &[[f32; MODEL_FEATURES]],
    ) -> Result<Vec<(String, f32)>, String> {
        if batch.is_empty() {
            return Ok(Vec::new());
        }
        let data: Vec<f32> = batch.iter().flatten().copied().collect();
        let out = self.model.run(vec![(
            vec![batch.len() as i64, MODEL_FEATURES as i64],
            data,
        )])?;
        let (shape, probs) = out
            .into_iter()
            .next()
            .ok_or_else(|| format!("{}: no output", self.model.path.display()))?;
        let width = self.labels.len();
        if shape != [batch.len() as i64, width as i64] {
            return Err(format!(
                "{}: output has shape {shape:?}, expected [{}, {width}]",
                self.model.path.display(),
                batch.len()
            ));
        }
        Ok(probs
            .chunks(width)
            .map(|row| {
                let (best, p) =
                    row.iter()
                        .enumerate()
                        .fold((0, f32::NEG_INFINITY), |acc, (k, p)| {
                            if *p > acc.1 {
                                (k, *p)
                            } else {
                                acc
                            }
                        });
                if p.is_finite() && p >= self.threshold {
                    (self.labels[best].clone(), p)
                } else {
                    ("unknown".to_string(), if p.is_finite() { p } else { 0.0 })
                }
            })
            .collect())
    }
}

impl GestureClassifier for OnnxClassifier {
    fn name(&self) -> String {
        format!("onnx-{}", self.model.hash)
    }

    fn classify(&mut self, hand: &Hand3D) -> Result<(String, f32), String> {
        let f = model_features(
            &hand.landmarks_base_m,
            hand.handedness == Handedness::Right,
            hand.score,
        );
        self.classify_features(&[f])?
            .pop()
            .ok_or_else(|| "no result".to_string())
    }
}
