//! `deixis up`: one host's agents, supervised.
//!
//! The supervisor joins the bus as a client of its host's router and waits for the
//! experimenter. When a session starts it starts every agent placed on its host as a child
//! process (`deixis agent KIND ...` or `deixis record ...`), the recorder first; an agent that
//! dies is started again after a backoff (100 ms, doubling to 5 s, reset once it has run 10 s);
//! one that exits with status 0 has finished its work and is left alone. When the session ends
//! it stops the agents with SIGINT (the recorder last, so it writes its summary) and SIGKILL
//! after a grace period. Every start, exit, restart and stop is published on
//! `lab/<host>/agent`, so the session's recording holds it.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use deixis_runtime::{wall_clock_ns, BusConfig, OneShot, StopFlag};
use deixis_schemas::{streams, AgentChange, AgentKind, Consent, Envelope, LabAgent};
use serde::{Deserialize, Serialize};
use zenoh::Wait as _;

use crate::clock::ClockReply;
use crate::launch::Launch;
use crate::{lab_key, Agent, Lab, LabError};

const FIRST_BACKOFF_MS: u64 = 100;
const MAX_BACKOFF_MS: u64 = 5000;
/// An agent that ran this long before it died starts again after the first backoff.
const STEADY_NS: u64 = 10_000_000_000;
/// How long an agent has to exit after SIGINT before it is killed.
const GRACE: Duration = Duration::from_secs(10);
/// The recorder gets longer: it compresses and indexes what it still holds.
const RECORDER_GRACE: Duration = Duration::from_mins(1);

/// How `deixis up` runs.
#[derive(Clone, Debug)]
pub struct UpOptions {
    /// The `deixis` binary the agents are started from.
    pub exe: PathBuf,
    /// Where the recorder writes one `<session>.mcap` per session.
    pub out_dir: PathBuf,
    /// Where each agent's output goes (`<session>/<agent>.log`).
    pub log_dir: PathBuf,
    /// Test-only: the skew of this host's clock (`--clock-skew-ms`), passed on to its agents.
    pub clock_skew_ms: i64,
}

/// A session as the experimenter starts it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SessionSpec {
    /// Session name (`p01-fetch-tools-n`).
    pub name: String,
    /// Participant pseudonym.
    pub participant: String,
    /// Task.
    pub task: String,
    /// Condition.
    pub condition: String,
    /// The kinds of data the participant consented to release (`video`, `depth`, `audio`,
    /// `transcript`, `hand`, `robot`), recorded in the session's metadata; `None`: not
    /// asked, and `deixis export` will not release the session.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consent: Option<Vec<Consent>>,
}

/// A request to a supervisor's control queryable.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "snake_case")]
pub enum ControlRequest {
    /// Start the session's agents.
    Start(SessionSpec),
    /// Stop them.
    End {
        /// The session to end.
        name: String,
    },
}

/// A supervisor's answer.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ControlReply {
    /// Whether it was done.
    pub ok: bool,
    /// What went wrong, or what was done.
    pub message: String,
}

/// One agent, as `deixis status` shows it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentStatus {
    /// Agent name.
    pub name: String,
    /// Its kind.
    pub kind: AgentKind,
    /// Whether its process is running.
    pub running: bool,
    /// Its process id, while running.
    pub pid: Option<u32>,
    /// Seconds since its process started, while running.
    pub uptime_s: Option<f64>,
    /// Restarts in this session.
    pub restarts: u32,
    /// How its last process ended (`exit 0`, `signal 9`), if one has.
    pub last_exit: Option<String>,
}

/// A supervisor's status answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HostStatus {
    /// The host.
    pub host: String,
    /// The running session, if any.
    pub session: Option<SessionSpec>,
    /// Its agents.
    pub agents: Vec<AgentStatus>,
    /// The supervisor's clock when it answered, ns.
    pub now_ns: u64,
}

struct Supervised {
    agent: Agent,
    process: Option<std::process::Child>,
    started_ns: u64,
    restarts: u32,
    backoff_ms: u64,
    restart_at_ns: Option<u64>,
    last_exit: Option<String>,
    /// Exited with status 0: its work is done for this session.
    done: bool,
}

/// Runs a host's supervisor until `stop` is set.
pub struct Supervisor<'a> {
    lab: &'a Lab,
    host: String,
    options: UpOptions,
    session: zenoh::Session,
    agents: Vec<Supervised>,
    active: Option<SessionSpec>,
    /// Its lifecycle events' publisher (sequence numbers run on across sessions).
    events: OneShot,
}

/// The bus configuration of `host`'s supervisor: a Zenoh client of its routers (with the
/// host's certificate when the lab is secured).
pub fn host_bus(lab: &Lab, host: &str) -> Result<BusConfig, LabError> {
    host_bus_as(lab, host, host)
}

/// The bus configuration of a client on `host` that is `identity` (a host, an agent, or the
/// experimenter's console) when the lab is secured.
pub fn host_bus_as(lab: &Lab, host: &str, identity: &str) -> Result<BusConfig, LabError> {
    let host = lab.host(host)?;
    Ok(lab.client_bus(identity, &host.connect))
}

impl<'a> Supervisor<'a> {
    /// Joins the bus for `host` of `lab`.
    pub fn new(lab: &'a Lab, host: &str, options: UpOptions) -> Result<Self, LabError> {
        let bus = host_bus(lab, host)?;
        let agents = lab
            .agents_on(host)
            .into_iter()
            .map(|agent| Supervised {
                agent: agent.clone(),
                process: None,
                started_ns: 0,
                restarts: 0,
                backoff_ms: FIRST_BACKOFF_MS,
                restart_at_ns: None,
                last_exit: None,
                done: false,
            })
            .collect();
        let session = deixis_runtime::open_session(&bus)?;
        Ok(Self {
            lab,
            host: host.to_string(),
            options,
            session,
            agents,
            active: None,
            events: OneShot::new(
                format!("supervisor-{host}"),
                concat!("deixis-lab/", env!("CARGO_PKG_VERSION")),
            ),
        })
    }

    /// Serves control, status and clock queries and keeps the agents running until `stop`.
    pub fn run(mut self, stop: &StopFlag) -> Result<(), LabError> {
        let zenoh_err = |what: &'static str, key: &str| {
            let key = key.to_string();
            move |e: zenoh::Error| LabError::Zenoh {
                what,
                key,
                reason: e.to_string(),
            }
        };
        let host_key = crate::host_token(&self.lab.name, &self.host);
        let _token = self
            .session
            .liveliness()
            .declare_token(&host_key)
            .wait()
            .map_err(zenoh_err("liveliness token", &host_key))?;
        let control_key = lab_key(&self.lab.name, "control", &self.host);
        let control = self
            .session
            .declare_queryable(&control_key)
            .wait()
            .map_err(zenoh_err("queryable", &control_key))?;
        let status_key = lab_key(&self.lab.name, "status", &self.host);
        let status = self
            .session
            .declare_queryable(&status_key)
            .wait()
            .map_err(zenoh_err("queryable", &status_key))?;
        // Clock replies are stamped in zenoh's callback, as close to the wire as this gets.
        let clock_key = lab_key(&self.lab.name, "clock", &self.host);
        let reply_key = clock_key.clone();
        let _clock = self
            .session
            .declare_queryable(&clock_key)
            .callback(move |query| {
                let received_ns = wall_clock_ns();
                let reply = ClockReply {
                    received_ns,
                    replied_ns: wall_clock_ns(),
                };
                let payload = serde_json::to_vec(&reply).unwrap_or_default();
                let _ = query.reply(&reply_key, payload).wait();
            })
            .wait()
            .map_err(zenoh_err("queryable", &clock_key))?;
        eprintln!(
            "up: host {} of lab {}: {} agents ({}), waiting for `deixis session start`",
            self.host,
            self.lab.name,
            self.agents.len(),
            self.agents
                .iter()
                .map(|a| a.agent.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        while !stop.is_set() {
            if let Ok(Some(query)) = control.recv_timeout(Duration::from_millis(50)) {
                let reply = match query
                    .payload()
                    .map(|p| serde_json::from_slice::<ControlRequest>(&p.to_bytes()))
                {
                    Some(Ok(request)) => self.control(request),
                    Some(Err(e)) => ControlReply {
                        ok: false,
                        message: format!("malformed control request: {e}"),
                    },
                    None => ControlReply {
                        ok: false,
                        message: "control request without a payload".into(),
                    },
                };
                let payload = serde_json::to_vec(&reply).unwrap_or_default();
                let _ = query.reply(&control_key, payload).wait();
            }
            while let Ok(Some(query)) = status.try_recv() {
                let payload = serde_json::to_vec(&self.status()).unwrap_or_default();
                let _ = query.reply(&status_key, payload).wait();
            }
            self.supervise();
        }
        if let Some(active) = self.active.clone() {
            eprintln!("up: stopping session {}", active.name);
            self.stop_all();
        }
        Ok(())
    }

    fn control(&mut self, request: ControlRequest) -> ControlReply {
        match request {
            ControlRequest::Start(spec) => match &self.active {
                Some(active) if active.name == spec.name => ControlReply {
                    ok: true,
                    message: format!("session {} already running", spec.name),
                },
                Some(active) => ControlReply {
                    ok: false,
                    message: format!(
                        "session {} is running; end it first (`deixis session end`)",
                        active.name
                    ),
                },
                None => match self.start_session(&spec) {
                    Ok(started) => ControlReply {
                        ok: true,
                        message: format!("started {}", started.join(", ")),
                    },
                    Err(e) => {
                        self.stop_all();
                        self.active = None;
                        ControlReply {
                            ok: false,
                            message: e.to_string(),
                        }
                    }
                },
            },
            ControlRequest::End { name } => match &self.active {
                Some(active) if active.name == name => {
                    let stopped = self.stop_all();
                    self.active = None;
                    ControlReply {
                        ok: true,
                        message: format!("stopped {}", stopped.join(", ")),
                    }
                }
                Some(active) => ControlReply {
                    ok: false,
                    message: format!("the running session is {}, not {name}", active.name),
                },
                None => ControlReply {
                    ok: true,
                    message: "no session running".into(),
                },
            },
        }
    }

    fn start_session(&mut self, spec: &SessionSpec) -> Result<Vec<String>, LabError> {
        if self
            .agents
            .iter()
            .any(|a| a.agent.kind == AgentKind::Recorder)
        {
            let file = self.recording(spec, 0);
            if file.exists() {
                return Err(LabError::Usage {
                    reason: format!(
                        "{} exists: a recorded session is never overwritten; name the session anew (--name)",
                        file.display()
                    ),
                });
            }
        }
        self.active = Some(spec.clone());
        for agent in &mut self.agents {
            agent.restarts = 0;
            agent.backoff_ms = FIRST_BACKOFF_MS;
            agent.restart_at_ns = None;
            agent.last_exit = None;
            agent.done = false;
        }
        // The recorder first, and only once it listens do the others start.
        let mut order: Vec<usize> = (0..self.agents.len()).collect();
        order.sort_by_key(|&i| self.agents[i].agent.kind != AgentKind::Recorder);
        let mut started = Vec::new();
        for i in order {
            self.spawn(i, AgentChange::Start)?;
            started.push(self.agents[i].agent.name.clone());
        }
        Ok(started)
    }

    fn log_path(&self, agent: &Agent) -> PathBuf {
        let session = self.active.as_ref().map_or("none", |s| s.name.as_str());
        self.options
            .log_dir
            .join(session)
            .join(format!("{}.log", agent.name))
    }

    /// The file the recorder writes: `<session>.mcap`, and after a restart
    /// `<session>.part<N>.mcap`, so a restarted recorder never writes over what the one before
    /// it recorded (a killed recorder's file is read up to its cut by `deixis recover`).
    pub fn recording(&self, spec: &SessionSpec, restarts: u32) -> PathBuf {
        let name = if restarts == 0 {
            format!("{}.mcap", spec.name)
        } else {
            format!("{}.part{}.mcap", spec.name, restarts + 1)
        };
        self.options.out_dir.join(name)
    }

    /// The command line of an agent in the running session (after `restarts` restarts).
    pub fn command(&self, agent: &Agent, spec: &SessionSpec, restarts: u32) -> Vec<String> {
        Launch::new(
            self.lab,
            &self.options,
            agent,
            spec,
            self.recording(spec, restarts),
        )
        .argv()
    }

    fn spawn(&mut self, index: usize, change: AgentChange) -> Result<(), LabError> {
        let Some(spec) = self.active.clone() else {
            return Ok(());
        };
        let agent = self.agents[index].agent.clone();
        let args = self.command(&agent, &spec, self.agents[index].restarts);
        let log = self.log_path(&agent);
        let command_line = format!("{} {}", self.options.exe.display(), args.join(" "));
        let spawn_error = |reason: String| LabError::Spawn {
            agent: agent.name.clone(),
            command: command_line.clone(),
            reason,
        };
        if let Some(dir) = log.parent() {
            std::fs::create_dir_all(dir)
                .map_err(|e| spawn_error(format!("{}: {e}", dir.display())))?;
        }
        if agent.kind == AgentKind::Recorder {
            std::fs::create_dir_all(&self.options.out_dir)
                .map_err(|e| spawn_error(format!("{}: {e}", self.options.out_dir.display())))?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .map_err(|e| spawn_error(format!("{}: {e}", log.display())))?;
        let err = file
            .try_clone()
            .map_err(|e| spawn_error(format!("{}: {e}", log.display())))?;
        let child = Command::new(&self.options.exe)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(file)
            .stderr(err)
            .spawn()
            .map_err(|e| spawn_error(e.to_string()))?;
        let pid = child.id();
        let supervised = &mut self.agents[index];
        supervised.process = Some(child);
        supervised.started_ns = wall_clock_ns();
        supervised.restart_at_ns = None;
        let restarts = supervised.restarts;
        eprintln!(
            "up: {:?} {} (pid {pid}, log {})",
            change,
            agent.name,
            log.display()
        );
        if agent.kind == AgentKind::Recorder {
            // Said once it listens, so its own file holds it.
            if !deixis_runtime::wait_for_role(
                &self.session,
                AgentKind::Recorder.name(),
                Duration::from_secs(20),
            )? {
                return Err(LabError::Host {
                    host: self.host.clone(),
                    reason: format!(
                        "the recorder did not start listening within 20 s; see {}",
                        log.display()
                    ),
                });
            }
        }
        self.publish(&agent, change, pid, None, None, restarts, None);
        Ok(())
    }

    /// Reaps exited agents and restarts those due.
    fn supervise(&mut self) {
        if self.active.is_none() {
            return;
        }
        let now = wall_clock_ns();
        for index in 0..self.agents.len() {
            let exited = {
                let supervised = &mut self.agents[index];
                match supervised
                    .process
                    .as_mut()
                    .map(std::process::Child::try_wait)
                {
                    Some(Ok(Some(status))) => {
                        let pid = supervised.process.take().map_or(0, |c| c.id());
                        Some((pid, status))
                    }
                    _ => None,
                }
            };
            if let Some((pid, status)) = exited {
                use std::os::unix::process::ExitStatusExt as _;
                let code = status.code();
                let signal = status.signal();
                let supervised = &mut self.agents[index];
                supervised.last_exit = Some(match (code, signal) {
                    (Some(c), _) => format!("exit {c}"),
                    (None, Some(s)) => format!("signal {s}"),
                    _ => "unknown".into(),
                });
                let ran_ns = now.saturating_sub(supervised.started_ns);
                if ran_ns >= STEADY_NS {
                    supervised.backoff_ms = FIRST_BACKOFF_MS;
                }
                let restart = code != Some(0) && supervised.agent.restart;
                let backoff = restart.then_some(supervised.backoff_ms);
                if restart {
                    supervised.restart_at_ns = Some(now + supervised.backoff_ms * 1_000_000);
                    supervised.backoff_ms = (supervised.backoff_ms * 2).min(MAX_BACKOFF_MS);
                } else {
                    supervised.done = code == Some(0);
                }
                let agent = supervised.agent.clone();
                let restarts = supervised.restarts;
                eprintln!(
                    "up: {} exited ({}){}",
                    agent.name,
                    supervised.last_exit.as_deref().unwrap_or(""),
                    backoff.map_or(String::new(), |b| format!(", restarting in {b} ms"))
                );
                self.publish(
                    &agent,
                    AgentChange::Exit,
                    pid,
                    code,
                    signal,
                    restarts,
                    backoff,
                );
            }
            let due = self.agents[index].restart_at_ns.is_some_and(|at| now >= at);
            if due {
                self.agents[index].restarts += 1;
                if let Err(e) = self.spawn(index, AgentChange::Restart) {
                    eprintln!("up: {e}");
                    let backoff = self.agents[index].backoff_ms;
                    self.agents[index].restart_at_ns = Some(now + backoff * 1_000_000);
                }
            }
        }
    }

    /// Stops every agent, the recorder last; returns their names.
    fn stop_all(&mut self) -> Vec<String> {
        let mut order: Vec<usize> = (0..self.agents.len()).collect();
        order.sort_by_key(|&i| self.agents[i].agent.kind == AgentKind::Recorder);
        let mut stopped = Vec::new();
        for i in order {
            self.agents[i].restart_at_ns = None;
            let Some(mut child) = self.agents[i].process.take() else {
                continue;
            };
            let pid = child.id();
            let grace = if self.agents[i].agent.kind == AgentKind::Recorder {
                RECORDER_GRACE
            } else {
                GRACE
            };
            let status = interrupt_and_wait(&mut child, grace);
            let agent = self.agents[i].agent.clone();
            let restarts = self.agents[i].restarts;
            self.agents[i].last_exit = Some(status.clone());
            // After the recorder has closed its file nothing more is recorded; its own stop is
            // still said on the bus.
            self.publish(&agent, AgentChange::Stop, pid, None, None, restarts, None);
            stopped.push(format!("{} ({status})", agent.name));
        }
        stopped
    }

    fn status(&self) -> HostStatus {
        let now = wall_clock_ns();
        HostStatus {
            host: self.host.clone(),
            session: self.active.clone(),
            agents: self
                .agents
                .iter()
                .map(|a| AgentStatus {
                    name: a.agent.name.clone(),
                    kind: a.agent.kind,
                    running: a.process.is_some(),
                    pid: a.process.as_ref().map(std::process::Child::id),
                    uptime_s: a
                        .process
                        .as_ref()
                        .map(|_| now.saturating_sub(a.started_ns) as f64 / 1e9),
                    restarts: a.restarts,
                    last_exit: a.last_exit.clone(),
                })
                .collect(),
            now_ns: wall_clock_ns(),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn publish(
        &mut self,
        agent: &Agent,
        change: AgentChange,
        pid: u32,
        exit_code: Option<i32>,
        signal: Option<i32>,
        restarts: u32,
        backoff_ms: Option<u64>,
    ) {
        let Some(spec) = &self.active else {
            return;
        };
        let event = LabAgent {
            envelope: Envelope::default(),
            host: self.host.clone(),
            agent: agent.name.clone(),
            kind: agent.kind,
            change,
            pid,
            exit_code,
            signal,
            restarts,
            backoff_ms,
        };
        let stream = streams::LAB_AGENT.of(&self.host);
        if let Err(e) = self
            .events
            .put(&self.session, &self.lab.study, &spec.name, &stream, event)
        {
            eprintln!("up: {e}");
        }
    }
}

/// SIGINT, then SIGKILL after `grace`; how the process ended.
fn interrupt_and_wait(child: &mut std::process::Child, grace: Duration) -> String {
    use std::os::unix::process::ExitStatusExt as _;
    let _ = Command::new("kill")
        .arg("-INT")
        .arg(child.id().to_string())
        .status();
    let deadline = wall_clock_ns() + grace.as_nanos() as u64;
    loop {
        match child.try_wait() {
            Ok(Some(status)) => {
                return match (status.code(), status.signal()) {
                    (Some(c), _) => format!("exit {c}"),
                    (None, Some(s)) => format!("signal {s}"),
                    _ => "ended".into(),
                }
            }
            Ok(None) if wall_clock_ns() < deadline => {
                std::thread::sleep(Duration::from_millis(20));
            }
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return format!("killed after {} s", grace.as_secs());
            }
        }
    }
}
