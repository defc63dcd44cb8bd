//! The study protocol: trial markers (ground truth) and participant answers.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::envelope::impl_event;
use crate::Envelope;

/// Study condition.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
pub enum Condition {
    /// Language only (the paper's baseline condition).
    M,
    /// Language and pointing (GIRAF).
    N,
}

/// The participant's intended target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Target {
    /// A drawer of the cabinet, by 0-based row and column (a person says row 0 as "one").
    Drawer {
        /// Row, 0 = top.
        row: u32,
        /// Column, 0 = left.
        col: u32,
    },
    /// An object of the scene.
    Object {
        /// Object id.
        id: String,
        /// Object label.
        label: String,
    },
}

/// Where in a trial a marker stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TrialPhase {
    /// The trial opens (the foot pedal).
    Start,
    /// The trial ends.
    End,
}

/// A trial marker (stream `study/trial`): the ground truth for evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StudyTrial {
    /// Message envelope.
    pub envelope: Envelope,
    /// Trial number within the session.
    pub trial: u64,
    /// Task id (`open_drawers`, `fetch_tools`).
    pub task: String,
    /// Condition.
    pub condition: Condition,
    /// Index of the target within the task (0..3).
    pub target_index: u32,
    /// Attempt at this target (1..=3).
    pub attempt: u32,
    /// The intended target.
    pub target: Target,
    /// Start or end.
    pub phase: TrialPhase,
    /// At the end: whether the robot found the right target (planning success).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planning_ok: Option<bool>,
    /// At the end: whether the task was done (execution success).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub execution_ok: Option<bool>,
}

/// A participant's answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Answer {
    /// Yes, that is right.
    Yes,
    /// No, that is wrong.
    No,
}

/// The participant answers a robot question (stream `participant/answer`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ParticipantAnswer {
    /// Message envelope.
    pub envelope: Envelope,
    /// The answer.
    pub answer: Answer,
    /// Whether the answer was computed from ground truth rather than recorded.
    pub counterfactual: bool,
}

/// The experimenter's foot pedal (stream `study/pedal`): the next instruction, now.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Pedal {
    /// Message envelope.
    pub envelope: Envelope,
    /// Who pressed it (the terminal's user, or `console`).
    pub by: String,
}

impl_event!(StudyTrial => StudyTrial, ParticipantAnswer => ParticipantAnswer, Pedal => Pedal);
