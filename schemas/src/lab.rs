//! Live studies across machines: what the supervisors and the recorder say about the lab.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::envelope::impl_event;
use crate::Envelope;

/// What happened to a supervised agent process.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AgentChange {
    /// The process was started (the first time in this session).
    Start,
    /// The process exited or was killed.
    Exit,
    /// The process was started again after an exit.
    Restart,
    /// The supervisor stopped it (the session ended, or Ctrl-C).
    Stop,
}

/// A supervisor's report on one of its agents (stream `lab/<host>/agent`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LabAgent {
    /// Message envelope.
    pub envelope: Envelope,
    /// The host, as named in the lab file.
    pub host: String,
    /// The agent, as named in the lab file.
    pub agent: String,
    /// Its kind (`hand`, `panda`, `recorder`, ...).
    pub kind: crate::AgentKind,
    /// What happened.
    pub change: AgentChange,
    /// The process id.
    pub pid: u32,
    /// At an exit: the exit code, if it exited by itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exit_code: Option<i32>,
    /// At an exit: the signal that ended it, if one did (9 for kill -9).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal: Option<i32>,
    /// Restarts so far in this session.
    pub restarts: u32,
    /// At an exit: how long the supervisor waits before the restart, ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backoff_ms: Option<u64>,
}

/// One measurement of a host's clock against the recorder's (stream `lab/<host>/clock`): a
/// four-timestamp query and reply, as NTP takes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ClockSample {
    /// Message envelope.
    pub envelope: Envelope,
    /// The measured host.
    pub host: String,
    /// The host's clock minus the recorder's, ns (positive: the host is ahead).
    pub offset_ns: i64,
    /// Round trip, less the host's own time between receiving and replying, ns.
    pub rtt_ns: u64,
    /// Whether |offset| exceeds the lab's bound.
    pub over_bound: bool,
}

impl_event!(LabAgent => LabAgent, ClockSample => ClockSample);
