//! Planning: the grounded request, the program, and the LLM exchange behind it.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::envelope::impl_event;
use crate::Envelope;

/// What the planner is asked (stream `plan/request`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// Message envelope.
    pub envelope: Envelope,
    /// Trial this request belongs to.
    pub trial: u64,
    /// The instruction as heard.
    pub instruction: String,
    /// The gesture, at the chosen fidelity (a label or a description), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gesture: Option<String>,
    /// Object labels in the scene, sorted.
    pub scene_labels: Vec<String>,
}

/// The program a planner produced (stream `plan/program`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanProgram {
    /// Message envelope.
    pub envelope: Envelope,
    /// Trial this program belongs to.
    pub trial: u64,
    /// Planner backend and version (`rules/1`, `llm:smollm2-135m`).
    pub planner: String,
    /// The program text (empty when `failure` says there is none).
    pub program: String,
    /// Why the planner has no program for the instruction, or why its program stopped (then
    /// a second `plan/program` of the same trial says so, without the text).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<PlanFailure>,
    /// The failure in words (the parse error, the planner's reason).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

/// Why a planner has no program to run, or why the one it had stopped (on `plan/program`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlanFailure {
    /// The instruction refers by gesture ("that") and no pointing ray was seen around it.
    GestureNotDetected,
    /// No program for the words.
    NotUnderstood,
    /// The program did not parse or check, or failed while running.
    ProgramError,
}

/// Parameters of one LLM request.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LlmParameters {
    /// Sampling temperature.
    pub temperature: f64,
    /// Maximum tokens to generate.
    pub max_tokens: u32,
    /// Stop sequences.
    pub stop: Vec<String>,
    /// Anything else the backend was sent, by name.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub extra: BTreeMap<String, String>,
}

/// One request to an LLM and its answer (stream `llm/exchange`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LlmExchange {
    /// Message envelope.
    pub envelope: Envelope,
    /// Hash of the request (model, prompt, parameters): the key a recorded backend serves by.
    pub request_hash: String,
    /// Endpoint base URL.
    pub endpoint: String,
    /// Model name.
    pub model: String,
    /// Prompt as sent.
    pub prompt: String,
    /// Parameters as sent.
    pub parameters: LlmParameters,
    /// The answer text; empty on error.
    pub response: String,
    /// Round-trip latency, milliseconds, measured on the wall clock: live only. On a virtual
    /// clock (a study, a re-run) it is left out, so the same answers give the same bytes on
    /// every run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_ms: Option<f64>,
    /// Error, if the request failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl_event!(PlanRequest => PlanRequest, PlanProgram => PlanProgram, LlmExchange => LlmExchange);
