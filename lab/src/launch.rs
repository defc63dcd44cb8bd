//! How a supervisor starts an agent: the `deixis` command line, as a typed value.
//!
//! [`Launch`] is built from the lab file, the session and the agent, and only
//! [`Launch::argv`] spells the CLI's flags; a unit test of the CLI parses the argv of every
//! kind with the CLI's own clap definition, so a renamed flag fails there, not in a lab.

use std::path::PathBuf;

use deixis_schemas::{AgentKind, Consent};

use crate::supervise::{SessionSpec, UpOptions};
use crate::{Agent, Lab};

/// What the agent's process runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Run {
    /// `deixis record`: the session's recorder.
    Record {
        /// The file it writes.
        out: PathBuf,
        /// Participant pseudonym.
        participant: String,
        /// Condition.
        condition: String,
        /// Task.
        task: String,
        /// The lab file (its clocks are measured and recorded).
        lab: PathBuf,
        /// What the participant consented to release; `None`: not asked.
        consent: Option<Vec<Consent>>,
    },
    /// `deixis agent participant`.
    Participant {
        /// Participant pseudonym.
        participant: String,
        /// Task.
        task: String,
        /// Condition.
        condition: String,
    },
    /// `deixis agent panda`: the simulated Panda in the task's world.
    Panda {
        /// Task.
        task: String,
    },
    /// `deixis agent scene`: the scene agent for the task's objects.
    Scene {
        /// Task (the scene is named after it).
        scene: String,
    },
    /// `deixis agent <kind>` with no session-specific flags.
    Agent(AgentKind),
}

/// A node's bus credentials on the command line: paths only, never a secret.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Credentials {
    /// The lab CA.
    pub ca: PathBuf,
    /// The node's certificate.
    pub cert: PathBuf,
    /// Its key.
    pub key: PathBuf,
    /// Its `name:password` file, with passwords on.
    pub auth_file: Option<PathBuf>,
}

/// One agent's command line in a session.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Launch {
    /// What it runs.
    pub run: Run,
    /// Study name.
    pub study: String,
    /// Session name.
    pub session: String,
    /// Router endpoints it connects to as a client.
    pub connect: Vec<String>,
    /// Its liveliness token (`deixis/@lab/<lab>/alive/<host>/<agent>`).
    pub liveliness: String,
    /// With a secured lab.
    pub credentials: Option<Credentials>,
    /// Test-only: this host's clock skew, ms (0: none).
    pub clock_skew_ms: i64,
    /// The lab file's `args` for the agent, last.
    pub extra: Vec<String>,
}

impl Launch {
    /// The launch of `agent` in session `spec`, the recorder writing `recording`.
    pub fn new(
        lab: &Lab,
        options: &UpOptions,
        agent: &Agent,
        spec: &SessionSpec,
        recording: PathBuf,
    ) -> Self {
        let run = match agent.kind {
            AgentKind::Recorder => Run::Record {
                out: recording,
                participant: spec.participant.clone(),
                condition: spec.condition.clone(),
                task: spec.task.clone(),
                lab: lab.path.clone(),
                consent: spec.consent.clone(),
            },
            AgentKind::Participant => Run::Participant {
                participant: spec.participant.clone(),
                task: spec.task.clone(),
                condition: spec.condition.clone(),
            },
            AgentKind::Panda => Run::Panda {
                task: spec.task.clone(),
            },
            AgentKind::Scene => Run::Scene {
                scene: spec.task.clone(),
            },
            kind => Run::Agent(kind),
        };
        let credentials = lab.security.as_ref().map(|security| {
            let (cert, key, pwd) = security.files(&agent.name);
            Credentials {
                ca: security.ca(),
                cert,
                key,
                auth_file: security.passwords.then_some(pwd),
            }
        });
        Self {
            run,
            study: lab.study.clone(),
            session: spec.name.clone(),
            connect: lab
                .host(&agent.host)
                .map(|h| h.connect.clone())
                .unwrap_or_default(),
            liveliness: crate::agent_token(&lab.name, &agent.host, &agent.name),
            credentials,
            clock_skew_ms: options.clock_skew_ms,
            extra: agent.args.clone(),
        }
    }

    /// The arguments of `deixis`: the only place the CLI's flags are spelled for it.
    pub fn argv(&self) -> Vec<String> {
        let mut args: Vec<String> = Vec::new();
        let flag = |args: &mut Vec<String>, name: &str, value: String| {
            args.push(name.to_string());
            args.push(value);
        };
        match &self.run {
            Run::Record {
                out,
                participant,
                condition,
                task,
                lab,
                consent,
            } => {
                args.push("record".into());
                flag(&mut args, "--out", out.display().to_string());
                flag(&mut args, "--participant", participant.clone());
                flag(&mut args, "--condition", condition.clone());
                flag(&mut args, "--task", task.clone());
                flag(&mut args, "--lab", lab.display().to_string());
                flag(&mut args, "--status-secs", "0".into());
                if let Some(kinds) = consent {
                    let value = if kinds.is_empty() {
                        "none".to_string()
                    } else {
                        kinds.iter().map(|k| k.name()).collect::<Vec<_>>().join(",")
                    };
                    flag(&mut args, "--consent", value);
                }
            }
            Run::Participant {
                participant,
                task,
                condition,
            } => {
                args.extend(["agent".into(), AgentKind::Participant.name().into()]);
                flag(&mut args, "--participant", participant.clone());
                flag(&mut args, "--task", task.clone());
                flag(&mut args, "--condition", condition.clone());
            }
            Run::Panda { task } => {
                args.extend(["agent".into(), AgentKind::Panda.name().into()]);
                flag(&mut args, "--task", task.clone());
            }
            Run::Scene { scene } => {
                args.extend(["agent".into(), AgentKind::Scene.name().into()]);
                flag(&mut args, "--scene", scene.clone());
            }
            Run::Agent(kind) => args.extend(["agent".into(), kind.name().into()]),
        }
        flag(&mut args, "--study", self.study.clone());
        flag(&mut args, "--session", self.session.clone());
        flag(&mut args, "--mode", "client".into());
        for endpoint in &self.connect {
            flag(&mut args, "--connect", endpoint.clone());
        }
        flag(&mut args, "--liveliness", self.liveliness.clone());
        if let Some(c) = &self.credentials {
            flag(&mut args, "--tls-ca", c.ca.display().to_string());
            flag(&mut args, "--tls-cert", c.cert.display().to_string());
            flag(&mut args, "--tls-key", c.key.display().to_string());
            if let Some(auth) = &c.auth_file {
                flag(&mut args, "--auth-file", auth.display().to_string());
            }
        }
        if self.clock_skew_ms != 0 {
            flag(&mut args, "--clock-skew-ms", self.clock_skew_ms.to_string());
        }
        args.extend(self.extra.iter().cloned());
        args
    }
}
