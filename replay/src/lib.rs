//! Replay: recorded sessions run again through new versions of their components.
//!
//! - [`pipeline`]: the agents of a session (grounding, planner, simulated Panda) for a scene,
//!   shared by the study generator and the re-run.
//! - [`rerun`]: the deterministic re-run of one session through swapped components, written
//!   to a new session file with its provenance, and compared with the recording per trial.
//! - [`eval`]: the paper's measures over sessions; [`stats`]: N against M over participants
//!   (bootstrap interval, paired test); [`report`]: the HTML report of one or several runs;
//!   [`frames`]: camera frames of a session (by index, time or trial).
//! - [`clock`]: the clock that orders a recording's messages (receive or corrected source
//!   time).

pub mod clock;
pub mod eval;
pub mod frames;
pub mod pipeline;
pub mod report;
pub mod rerun;
pub mod source;
pub mod stats;

pub use pipeline::{PlannerImpl, Swaps};
pub use rerun::{replay_all, replay_session, ReplayError, SessionDiff, TrialDiff};
