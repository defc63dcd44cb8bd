//! Grounding: what the planner reasons about, from raw sensor streams (DESIGN.md, steps 2-3).
//!
//! - [`camera`]: calibrated pinhole cameras (shared with the synthetic cameras that render
//!   them).
//! - [`depth`]: 16-bit depth images and lookups around a pixel.
//! - [`hand`]: the hand agent: per-camera 2D landmarks lifted to 3D through depth, fused across
//!   cameras, the gesture classified, the pointing ray published.
//! - [`face`]: MediaPipe's face detector (ONNX) and the blur that hides faces in a release.
//! - [`gesture`]: the gesture classifier's features and the geometric (rule) classifier.
//! - [`learned`]: the learned (ONNX) static-gesture classifier.
//! - [`mediapipe`]: MediaPipe's palm and hand landmark models (ONNX) on RGB frames.
//! - [`onnx`]: ONNX models on ONNX Runtime (ort, loaded from the onnxruntime wheel).
//! - [`scene`]: the scene agent: table plane removed, points clustered and fused, labelled
//!   from the study's known object list.
//! - [`speech`]: the speech agent: audio cut into utterances, offline Whisper or an HTTP
//!   transcription endpoint, words with times.
//! - [`referent`]: referent detection, the perception API's core: the semantic filter, the
//!   paper's closest-to-the-ray heuristic and a ray-cast variant with a confidence and a
//!   runner-up.

pub mod camera;
pub mod depth;
pub mod face;
pub mod gesture;
pub mod hand;
pub mod learned;
pub mod mediapipe;
pub mod onnx;
pub mod referent;
pub mod scene;
pub mod speech;

pub use hand::HandAgent;
pub use scene::SceneAgent;
pub use speech::SpeechAgent;
