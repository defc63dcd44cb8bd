//! Replay: recorded sessions run again through new versions of their components.
//!
//! - [`pipeline`]: the agents of a session (grounding, planner, simulated Panda) for a scene,
//!   shared by the study generator and the re-run.
//! - [`rerun`]: the deterministic re-run of one session through swapped components, written
//!   to a new session file with its provenance, and compared with the recording per trial.
//! - [`eval`]: the paper's measures over sessions.
//! - [`clock`]: the clock that orders a recording's messages (receive or corrected source
//!   time).

pub mod clock;
pub mod eval;
pub mod pipeline;
pub mod rerun;
mod source;

pub use pipeline::{PlannerImpl, Swaps};
pub use rerun::{replay_session, ReplayError, SessionDiff, TrialDiff};
