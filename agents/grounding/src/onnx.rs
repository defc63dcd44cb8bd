//! ONNX models on ONNX Runtime (through `ort` with `load-dynamic`): the gesture classifiers
//! and the hand-landmark detector.
//!
//! The runtime's shared library comes from the `onnxruntime` wheel on PyPI, which `just setup`
//! installs into the project's venv; `ORT_DYLIB_PATH` points elsewhere. A missing library or
//! a model of the wrong shape is an error naming the file, never a panic.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;
use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use ort::value::{Tensor, TensorElementType, ValueType};
use sha2::{Digest, Sha256};

/// What went wrong with an ONNX model or the runtime that runs it; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// ONNX Runtime's library could not be found, loaded or started (said once per process).
    #[error("{0}")]
    Runtime(String),
    /// The model file could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The model file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// ONNX Runtime refused the model or failed while running it.
    #[error("{}: {what}: {source}", path.display())]
    Ort {
        /// The model file.
        path: PathBuf,
        /// What it was doing.
        what: String,
        /// ONNX Runtime's error.
        #[source]
        source: ort::Error,
    },
    /// The model is not what its caller expects (its ports, shapes, labels or outputs).
    #[error("{}: {reason}", path.display())]
    Unexpected {
        /// The model file.
        path: PathBuf,
        /// What does not fit.
        reason: String,
    },
    /// The caller's input does not fit the model.
    #[error("{0}")]
    Input(String),
}

/// Where `just setup` puts ONNX Runtime: the venv's `onnxruntime/capi` folder.
fn default_library() -> Option<PathBuf> {
    let home = std::env::var_os("HOME")?;
    let lib = Path::new(&home).join(".cache/deixis/venv/lib");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&lib)
        .ok()?
        .filter_map(Result::ok)
        .map(|python| python.path().join("site-packages/onnxruntime/capi"))
        .filter_map(|capi| std::fs::read_dir(capi).ok())
        .flatten()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libonnxruntime.so."))
        })
        .collect();
    found.sort();
    found.pop()
}

/// The ONNX Runtime shared library this process uses: `ORT_DYLIB_PATH`, else the venv's.
pub fn runtime_library() -> Result<PathBuf, ModelError> {
    if let Some(path) = std::env::var_os("ORT_DYLIB_PATH") {
        return Ok(PathBuf::from(path));
    }
    default_library().ok_or_else(|| {
        ModelError::Runtime(
            "ONNX Runtime not found: run `just setup` (installs the onnxruntime wheel into \
             ~/.cache/deixis/venv) or set ORT_DYLIB_PATH to libonnxruntime.so"
                .to_string(),
        )
    })
}

static ENVIRONMENT: OnceLock<Result<Environment, String>> = OnceLock::new();

/// The process's ONNX Runtime environment, loaded once.
pub fn environment() -> Result<&'static Environment, ModelError> {
    ENVIRONMENT
        .get_or_init(|| {
            let path = runtime_library().map_err(|e| e.to_string())?;
            if !path.exists() {
                return Err(format!(
                    "{}: ONNX Runtime library does not exist (ORT_DYLIB_PATH)",
                    path.display()
                ));
            }
            ort::init_from(&path)
                .map_err(|e| format!("{}: cannot load ONNX Runtime: {e}", path.display()))?
                .with_name("deixis")
                .build()
                .map_err(|e| format!("{}: cannot start ONNX Runtime: {e}", path.display()))
        })
        .as_ref()
        .map_err(|e| ModelError::Runtime(e.clone()))
}

/// The first 12 hex digits of a file's SHA-256: a model's build id.
pub fn short_hash(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    let mut out = String::new();
    for b in &digest[..6] {
        let _ = write!(out, "{b:02x}");
    }
    out
}

/// A float tensor: shape and data, row-major.
pub type FloatTensor = (Vec<i64>, Vec<f32>);

/// One float tensor input or output: its name and shape (-1 for a free dimension).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Port {
    /// Name in the graph.
    pub name: String,
    /// Dimensions; -1 where the model leaves one free.
    pub shape: Vec<i64>,
}

/// A loaded model: one session, single-threaded (so its outputs do not depend on the
/// machine's load), with its ports checked against what the caller expects.
pub struct Model {
    session: Session,
    /// The file it came from.
    pub path: PathBuf,
    /// [`short_hash`] of the file.
    pub hash: String,
    /// Inputs, in graph order.
    pub inputs: Vec<Port>,
    /// Outputs, in graph order.
    pub outputs: Vec<Port>,
}

fn ports(outlets: &[ort::value::Outlet], path: &Path) -> Result<Vec<Port>, ModelError> {
    outlets
        .iter()
        .map(|o| match o.dtype() {
            ValueType::Tensor {
                ty: TensorElementType::Float32,
                shape,
                ..
            } => Ok(Port {
                name: o.name().to_string(),
                shape: shape.to_vec(),
            }),
            other => Err(ModelError::Unexpected {
                path: path.into(),
                reason: format!("{:?} is {other:?}, expected a float32 tensor", o.name()),
            }),
        })
        .collect()
}

/// Whether `actual` fits `expected` (where either says -1, any size fits).
fn fits(actual: &[i64], expected: &[i64]) -> bool {
    actual.len() == expected.len()
        && actual
            .iter()
            .zip(expected)
            .all(|(a, e)| *a == -1 || *e == -1 || a == e)
}

fn shape_text(shape: &[i64]) -> String {
    let dims: Vec<String> = shape
        .iter()
        .map(|d| if *d < 0 { "N".into() } else { d.to_string() })
        .collect();
    format!("[{}]", dims.join(", "))
}

impl Model {
    /// Loads `path`, checking that its inputs and outputs have the given shapes.
    pub fn load(path: &Path, inputs: &[&[i64]], outputs: &[&[i64]]) -> Result<Self, ModelError> {
        let bytes = std::fs::read(path).map_err(|source| ModelError::Read {
            path: path.into(),
            source,
        })?;
        let env = environment()?;
        let session = Session::builder(env)
            .and_then(|b| {
                b.with_intra_threads(1)
                    .map_err(Into::into)
                    .and_then(|b| b.with_inter_threads(1).map_err(Into::into))
                    .and_then(|b| {
                        b.with_optimization_level(GraphOptimizationLevel::Level3)
                            .map_err(Into::into)
                    })
            })
            .and_then(|mut b| b.commit_from_memory(&bytes))
            .map_err(|source| ModelError::Ort {
                path: path.into(),
                what: "not a model ONNX Runtime can run".into(),
                source,
            })?;
        let model = Self {
            inputs: ports(session.inputs(), path)?,
            outputs: ports(session.outputs(), path)?,
            session,
            path: path.to_path_buf(),
            hash: short_hash(&bytes),
        };
        for (what, have, want) in [
            ("input", &model.inputs, inputs),
            ("output", &model.outputs, outputs),
        ] {
            if have.len() != want.len() {
                return Err(ModelError::Unexpected {
                    path: path.into(),
                    reason: format!("has {} {what}s, expected {}", have.len(), want.len()),
                });
            }
            for (port, shape) in have.iter().zip(want) {
                if !fits(&port.shape, shape) {
                    return Err(ModelError::Unexpected {
                        path: path.into(),
                        reason: format!(
                            "{what} {:?} has shape {}, expected {}",
                            port.name,
                            shape_text(&port.shape),
                            shape_text(shape)
                        ),
                    });
                }
            }
        }
        Ok(model)
    }

    /// A custom metadata value of the model (`labels`, say).
    pub fn metadata(&self, key: &str) -> Option<String> {
        self.session.metadata().ok()?.custom(key)
    }

    /// Runs the model on float inputs (shape, data) and returns every output's shape and data.
    pub fn run(&mut self, inputs: Vec<FloatTensor>) -> Result<Vec<FloatTensor>, ModelError> {
        let path = &self.path;
        let ort = |what: String| {
            move |source| ModelError::Ort {
                path: path.clone(),
                what,
                source,
            }
        };
        let mut values = Vec::with_capacity(inputs.len());
        for (port, (shape, data)) in self.inputs.iter().zip(inputs) {
            let tensor =
                Tensor::from_array((shape, data)).map_err(ort(format!("input {:?}", port.name)))?;
            values.push((port.name.clone(), tensor.upcast()));
        }
        let outputs = self
            .session
            .run(values)
            .map_err(ort("inference failed".into()))?;
        let mut out = Vec::new();
        for (_, value) in &outputs {
            let (shape, data) = value
                .try_extract_tensor::<f32>()
                .map_err(ort("output".into()))?;
            out.push((shape.to_vec(), data.to_vec()));
        }
        Ok(out)
    }
}
