//! The learned gesture classifiers (the paper's MLP over landmark features for static gestures,
//! a recurrent network for moving ones), ONNX models run with ONNX Runtime.
//! `scripts/train_gesture.py` and `scripts/train_motion.py` train and export them; their labels
//! travel in the model's metadata (`labels`, comma-separated, in output order).

use std::path::Path;

use deixis_schemas::{Hand3D, Handedness};

use crate::gesture::{
    model_features, sequence_features, ImageView, DYNAMIC_LABELS, LABELS, MODEL_FEATURES,
    SEQUENCE_FEATURES, WINDOW,
};
use crate::hand::GestureClassifier;
use crate::onnx::{Model, ModelError};

/// Below this probability the classifier says `unknown` rather than guess.
pub const DEFAULT_THRESHOLD: f32 = 0.6;

/// A model whose output is one probability per label: what both classifiers share.
struct Labelled {
    model: Model,
    labels: Vec<String>,
    threshold: f32,
}

impl Labelled {
    /// Loads `path` with input shape `input`, its labels from the metadata, each one of `known`.
    fn load(path: &Path, input: &[i64], known: &[&str]) -> Result<Self, ModelError> {
        let unexpected = |reason: String| ModelError::Unexpected {
            path: path.into(),
            reason,
        };
        let model = Model::load(path, &[input], &[&[-1, -1]])?;
        let labels: Vec<String> = model
            .metadata("labels")
            .ok_or_else(|| unexpected("no `labels` in the model's metadata".into()))?
            .split(',')
            .map(|l| l.trim().to_string())
            .collect();
        if let Some(bad) = labels.iter().find(|l| !known.contains(&l.as_str())) {
            return Err(unexpected(format!(
                "label {bad:?} is not a gesture deixis knows ({})",
                known.join(", ")
            )));
        }
        let width = model.outputs[0].shape[1];
        if width != -1 && width != labels.len() as i64 {
            return Err(unexpected(format!(
                "{} outputs per input but {} labels",
                width,
                labels.len()
            )));
        }
        Ok(Self {
            model,
            labels,
            threshold: DEFAULT_THRESHOLD,
        })
    }

    /// Runs `n` inputs of `shape` (the first dimension being `n`): (label, probability) each,
    /// `unknown` where the best probability is below the threshold.
    fn classify(
        &mut self,
        shape: Vec<i64>,
        data: Vec<f32>,
        n: usize,
    ) -> Result<Vec<(String, f32)>, ModelError> {
        if n == 0 {
            return Ok(Vec::new());
        }
        let (out_shape, probs) = self
            .model
            .run(vec![(shape, data)])?
            .into_iter()
            .next()
            .ok_or_else(|| ModelError::Unexpected {
                path: self.model.path.clone(),
                reason: "no output".into(),
            })?;
        let width = self.labels.len();
        if out_shape != [n as i64, width as i64] {
            return Err(ModelError::Unexpected {
                path: self.model.path.clone(),
                reason: format!("output has shape {out_shape:?}, expected [{n}, {width}]"),
            });
        }
        Ok(probs
            .chunks(width)
            .map(|row| best(row, &self.labels, self.threshold))
            .collect())
    }
}

/// A static-gesture classifier loaded from an ONNX file: input `[N, 140]` features
/// ([`model_features`]: world and image keypoints and scores), output `[N, labels]`
/// probabilities.
pub struct OnnxClassifier(Labelled);

impl OnnxClassifier {
    /// Loads a model; its shape and labels are checked here, not at the first hand.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        Labelled::load(path, &[-1, MODEL_FEATURES as i64], &LABELS).map(Self)
    }

    /// The same classifier with another `unknown` threshold.
    pub fn with_threshold(mut self, threshold: f32) -> Self {
        self.0.threshold = threshold;
        self
    }

    /// The labels, in output order.
    pub fn labels(&self) -> &[String] {
        &self.0.labels
    }

    /// The model's build id: the file's hash.
    pub fn hash(&self) -> &str {
        &self.0.model.hash
    }

    /// Classifies a batch of feature vectors: (label, probability) for each, `unknown` where
    /// the best probability is below the threshold.
    pub fn classify_features(
        &mut self,
        batch: &[[f32; MODEL_FEATURES]],
    ) -> Result<Vec<(String, f32)>, ModelError> {
        let data: Vec<f32> = batch.iter().flatten().copied().collect();
        self.0.classify(
            vec![batch.len() as i64, MODEL_FEATURES as i64],
            data,
            batch.len(),
        )
    }
}

impl GestureClassifier for OnnxClassifier {
    fn name(&self) -> String {
        format!("onnx-{}", self.hash())
    }

    fn classify(
        &mut self,
        hand: &Hand3D,
        view: Option<&ImageView>,
    ) -> Result<(String, f32), String> {
        let f = model_features(
            &hand.landmarks_base_m,
            hand.handedness == Handedness::Right,
            hand.score,
            view,
        );
        self.classify_features(&[f])
            .map_err(|e| e.to_string())?
            .pop()
            .ok_or_else(|| "no result".to_string())
    }
}

/// The dynamic-gesture classifier: a recurrent model over a window of [`WINDOW`] frames
/// ([`sequence_features`]), input `[N, 16, 80]`, output `[N, labels]` probabilities;
/// `scripts/train_motion.py` trains and exports it.
pub struct OnnxSequenceClassifier(Labelled);

/// One window's frames, per frame `SEQUENCE_FEATURES` wide.
pub type Window = Vec<[f32; SEQUENCE_FEATURES]>;

impl OnnxSequenceClassifier {
    /// Loads a model, checking its shape and labels.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        Labelled::load(
            path,
            &[-1, WINDOW as i64, SEQUENCE_FEATURES as i64],
            &DYNAMIC_LABELS,
        )
        .map(Self)
    }

    /// The labels, in output order.
    pub fn labels(&self) -> &[String] {
        &self.0.labels
    }

    /// The model's build id: the file's hash.
    pub fn hash(&self) -> &str {
        &self.0.model.hash
    }

    /// Classifies windows: (label, probability), `unknown` below the threshold.
    pub fn classify_windows(
        &mut self,
        windows: &[Window],
    ) -> Result<Vec<(String, f32)>, ModelError> {
        if let Some(bad) = windows.iter().find(|w| w.len() != WINDOW) {
            return Err(ModelError::Input(format!(
                "a window of {} frames, expected {WINDOW}",
                bad.len()
            )));
        }
        let data: Vec<f32> = windows.iter().flatten().flatten().copied().collect();
        self.0.classify(
            vec![
                windows.len() as i64,
                WINDOW as i64,
                SEQUENCE_FEATURES as i64,
            ],
            data,
            windows.len(),
        )
    }

    /// Classifies one hand's last [`WINDOW`] fused frames.
    pub fn classify_hand(
        &mut self,
        frames: &[[[f64; 3]; 21]],
        right: bool,
        score: f32,
    ) -> Result<(String, f32), ModelError> {
        let window = sequence_features(frames, right, score);
        self.classify_windows(&[window])?
            .pop()
            .ok_or_else(|| ModelError::Input("no result".into()))
    }
}

/// The most probable label, or `unknown` below the threshold (or for a non-finite row).
fn best(row: &[f32], labels: &[String], threshold: f32) -> (String, f32) {
    let (k, p) = row
        .iter()
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |acc, (k, p)| {
            if *p > acc.1 {
                (k, *p)
            } else {
                acc
            }
        });
    if p.is_finite() && p >= threshold {
        (labels[k].clone(), p)
    } else {
        ("unknown".to_string(), if p.is_finite() { p } else { 0.0 })
    }
}
