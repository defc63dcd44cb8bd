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
    /// At the start: the instruction the person said, as meant (before any recogniser), so a
    /// re-run can tell a misheard instruction from one the planner could not use.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub said: Option<String>,
    /// At the end of a trial that did not succeed: why, from what the parts reported (the
    /// planner's `plan/program` failure, the robot's `robot/result`, the answer) and what the
    /// person meant ([`TrialFailure`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<TrialFailure>,
}

/// Why a trial failed: the paper's failure causes, each decided from a typed report of the
/// part that failed, never from what the robot said.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum TrialFailure {
    /// The recogniser's words differ from what the person said, and the planner could not
    /// use them (or planned the wrong thing from them).
    AsrMisrecognition,
    /// The instruction needed a gesture and the planner saw no pointing around it.
    GestureNotDetected,
    /// The person pointed and the hand agent called it another gesture, so the planner saw no
    /// pointing.
    GestureMisclassified,
    /// The robot showed another target than the person's, who said no.
    WrongReferent,
    /// The planner's program did not parse, check or run.
    PlannerCodeBug,
    /// The person said yes and the robot could not carry it out.
    ExecutionFailure,
    /// The person said no, the robot showing nothing the person could tell.
    PersonSaidNo,
    /// The planner heard the words right and had no program for them, or never answered.
    NoPlan,
}

impl TrialFailure {
    /// Every cause, in the order of this enum.
    pub const ALL: [Self; 8] = [
        Self::AsrMisrecognition,
        Self::GestureNotDetected,
        Self::GestureMisclassified,
        Self::WrongReferent,
        Self::PlannerCodeBug,
        Self::ExecutionFailure,
        Self::PersonSaidNo,
        Self::NoPlan,
    ];

    /// The cause's name in recordings (`asr_misrecognition`).
    pub fn name(self) -> &'static str {
        match self {
            Self::AsrMisrecognition => "asr_misrecognition",
            Self::GestureNotDetected => "gesture_not_detected",
            Self::GestureMisclassified => "gesture_misclassified",
            Self::WrongReferent => "wrong_referent",
            Self::PlannerCodeBug => "planner_code_bug",
            Self::ExecutionFailure => "execution_failure",
            Self::PersonSaidNo => "person_said_no",
            Self::NoPlan => "no_plan",
        }
    }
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
