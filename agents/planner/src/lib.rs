//! The planner: programs written for an instruction run in a sandboxed interpreter
//! ([`lang`]) whose only effects are the perception and motion API; the agent ([`agent`])
//! drives the robot and the confirmation protocol; [`perception`] answers the perception API
//! from the grounding streams. Backends: the language-only baseline ([`baseline`]), the fixed
//! gesture library ([`rules`]), and program sources such as an LLM.

pub mod agent;
pub mod baseline;
pub mod gesture_instruct;
pub mod lang;
pub mod llm;
pub mod perception;
pub mod rules;

pub use agent::{Backend, PlannerAgent, ProgramSource};
