//! The planner: programs written for an instruction run in a sandboxed interpreter
//! ([`lang`]) whose only effects are the perception and motion API; the agent ([`agent`])
//! drives the robot and the confirmation protocol. The backend so far is the deterministic,
//! language-only baseline ([`baseline`]).

pub mod agent;
pub mod baseline;
pub mod lang;

pub use agent::PlannerAgent;
