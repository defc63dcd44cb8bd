//! Live studies across machines.
//!
//! A lab file ([`Lab`]) places agents on hosts and names the Zenoh routers that join them.
//! `deixis up` runs a [`supervise::Supervisor`] on each host: it starts the host's agents as
//! child processes of the `deixis` binary when a session starts, restarts one that dies, and
//! publishes every start, exit and restart as a [`deixis_schemas::LabAgent`] event, so the
//! session's recording holds them. The experimenter drives sessions with [`control`]; clocks
//! are compared with [`clock`]'s four-timestamp exchange.
//!
//! The topology is the lab file's, not the user's: every agent is a Zenoh client of its host's
//! router, and routers connect to each other. Peers joined only through a common peer do not
//! reach each other in zenoh 1.10, so agents are never peers here.
//!
//! Key expressions of the lab itself (not recorded: they are outside `deixis/<study>/`):
//! `deixis/@lab/<lab>/host/<host>` (a supervisor's liveliness token),
//! `deixis/@lab/<lab>/alive/<host>/<agent>` (an agent's), and the queryables
//! `deixis/@lab/<lab>/control/<host>`, `.../status/<host>` and `.../clock/<host>`.

pub mod clock;
pub mod control;
mod file;
pub mod launch;
pub mod security;
pub mod supervise;

pub use file::{valid_name, Agent, Host, Lab, Router, SessionDefaults};

use std::path::PathBuf;

/// A failure of the lab layer.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// The lab file is unreadable or invalid.
    #[error("{}:{line}: {reason}", path.display())]
    File {
        /// Where.
        path: PathBuf,
        /// 1-based line (0: the file as a whole).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A request that cannot be carried out as asked.
    #[error("{reason}")]
    Usage {
        /// What is wrong and what to do.
        reason: String,
    },
    /// The bus failed.
    #[error(transparent)]
    Runtime(#[from] deixis_runtime::RuntimeError),
    /// A Zenoh operation failed.
    #[error("zenoh {what} on `{key}`: {reason}")]
    Zenoh {
        /// The operation.
        what: &'static str,
        /// The key expression.
        key: String,
        /// Why.
        reason: String,
    },
    /// An agent process could not be started.
    #[error("cannot start agent {agent} ({command}): {reason}")]
    Spawn {
        /// The agent.
        agent: String,
        /// The command line.
        command: String,
        /// Why.
        reason: String,
    },
    /// A host answered a request with an error, or did not answer.
    #[error("host {host}: {reason}")]
    Host {
        /// The host.
        host: String,
        /// What it said.
        reason: String,
    },
}

/// The key prefix of a lab's own expressions.
pub fn lab_key(lab: &str, what: &str, host: &str) -> String {
    deixis_schemas::Key::lab(lab, what, host)
}

/// The liveliness token of `host`'s supervisor (`deixis/@lab/<lab>/host/<host>`).
pub fn host_token(lab: &str, host: &str) -> String {
    lab_key(lab, "host", host)
}

/// The liveliness token of agent `agent` on `host` (`deixis/@lab/<lab>/alive/<host>/<agent>`).
pub fn agent_token(lab: &str, host: &str, agent: &str) -> String {
    format!("{}/{agent}", lab_key(lab, "alive", host))
}

/// The session name for a participant, task and condition (`p01-fetch-tools-n`), as the
/// study generator names its sessions.
pub fn session_name(participant: &str, task: &str, condition: &str) -> String {
    format!("{participant}-{task}-{condition}")
        .replace('_', "-")
        .to_lowercase()
}
