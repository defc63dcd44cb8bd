//! Synthetic user studies: scenes shared with the simulated Panda, three calibrated RGB-D
//! cameras rendered by ray casting, an articulated hand with MediaPipe's landmarks and the
//! detector's failure modes, the participant agent, and the study generator.

pub mod camera;
pub mod failure;
pub mod gesture_data;
pub mod hand;
pub mod participant;
pub mod performance;
pub mod responder;
pub mod scene;
pub mod study;
pub mod voice;

pub use participant::{LanguageModel, Participant, Person, Protocol};
pub use scene::{Scene, SceneError, Task};
pub use study::{
    generate, generate_with, session_participant, StudyConfig, StudyError, StudyReport,
};
