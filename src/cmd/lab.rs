//! `deixis up`, `deixis router`, `deixis session`, `deixis status`: a live study across
//! machines from one lab file.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context as _;
use clap::{Args, Subcommand};
use deixis_lab::supervise::{host_bus_as, SessionSpec, Supervisor, UpOptions};
use deixis_lab::{control, Lab};
use deixis_schemas::{streams, AgentKind, Key};

use crate::bus::stop_on_signals;

#[derive(Args, Debug)]
pub struct UpArgs {
    /// The lab file (see config/lab.toml).
    lab: PathBuf,
    /// This machine's host name in the lab file.
    #[arg(long)]
    host: String,
    /// Where the recorder writes one MCAP per session.
    #[arg(long, value_name = "DIR", default_value = "sessions")]
    out: PathBuf,
    /// Where each agent's output goes (DIR/<session>/<agent>.log).
    #[arg(long, value_name = "DIR", default_value = "sessions/logs")]
    logs: PathBuf,
    /// Also run the lab's routers placed on this host, in this process.
    #[arg(long)]
    with_routers: bool,
}

#[derive(Args, Debug)]
pub struct RouterArgs {
    /// The lab file.
    lab: PathBuf,
    /// The router's name in the lab file.
    #[arg(long)]
    name: String,
}

#[derive(Subcommand, Debug)]
pub enum SessionCommand {
    /// Start a session on every host: the recorder opens its file, then the agents start.
    #[command(
        after_help = "Examples:\n  deixis session start config/lab.toml --participant P03 --task open_drawers --condition N --consent video,depth,hand,robot"
    )]
    Start(StartArgs),
    /// End the running session: the agents stop, then the recorder closes its file.
    #[command(after_help = "Examples:\n  deixis session end config/lab.toml")]
    End(EndArgs),
    /// The foot pedal: the participant gives the next instruction now (a participant agent
    /// run with `--pedal`); with --wait, until the trial ends, and its outcome.
    #[command(after_help = "Examples:\n  deixis session trial config/lab.toml --wait")]
    Trial(TrialArgs),
}

#[derive(Args, Debug)]
pub struct TrialArgs {
    #[command(flatten)]
    through: Through,
    /// Wait for the trial's end marker and print its outcome.
    #[arg(long)]
    wait: bool,
    /// Give up waiting after this many seconds.
    #[arg(long, default_value_t = 120.0)]
    timeout_s: f64,
}

/// Which machine of the lab this command joins through.
#[derive(Args, Debug)]
pub struct Through {
    /// The lab file.
    lab: PathBuf,
    /// Join the bus through this host's routers (default: the recorder's host).
    #[arg(long)]
    host: Option<String>,
}

#[derive(Args, Debug)]
pub struct StartArgs {
    #[command(flatten)]
    through: Through,
    /// Participant pseudonym (default: the lab file's [session]).
    #[arg(long)]
    participant: Option<String>,
    /// Task (default: the lab file's [session]).
    #[arg(long, value_enum)]
    task: Option<super::agent::Task>,
    /// Condition: M (language only) or N (language and pointing).
    #[arg(long)]
    condition: Option<String>,
    /// Session name (default: participant-task-condition, as `study generate` names them).
    #[arg(long)]
    name: Option<String>,
    /// What the participant consented to release, comma-separated: video, depth, audio,
    /// transcript, hand, robot (or `none`); recorded in the session, used by `deixis export`.
    /// Without it no consent is recorded and the session is never released.
    #[arg(long, value_name = "KINDS")]
    consent: Option<String>,
}

#[derive(Args, Debug)]
pub struct EndArgs {
    #[command(flatten)]
    through: Through,
}

#[derive(Args, Debug)]
pub struct StatusArgs {
    #[command(flatten)]
    through: Through,
    /// Seconds to listen for message rates.
    #[arg(long, default_value_t = 2.0)]
    window: f64,
    /// Print one JSON object (hosts, agents, streams, clocks, warnings) instead of tables.
    #[arg(long)]
    json: bool,
}

fn load(path: &Path) -> anyhow::Result<Lab> {
    Ok(Lab::load(path)?)
}

/// A session on the bus as a client of `host`'s routers (default: the recorder's host).
fn join(lab: &Lab, host: Option<&String>) -> anyhow::Result<zenoh::Session> {
    let host = match host {
        Some(h) => h.clone(),
        None => lab
            .recorder_host()
            .map(str::to_string)
            .or_else(|| lab.hosts.keys().next().cloned())
            .context("the lab file has no hosts")?,
    };
    let bus = host_bus_as(lab, &host, deixis_lab::security::EXPERIMENTER)?;
    Ok(deixis_runtime::open_session(&bus)?)
}

fn open_router(lab: &Lab, name: &str) -> anyhow::Result<zenoh::Session> {
    Ok(deixis_runtime::open_session(&lab.router_bus(name)?)?)
}

pub fn up(args: &UpArgs) -> anyhow::Result<ExitCode> {
    let lab = load(&args.lab)?;
    lab.host(&args.host)?;
    let stop = stop_on_signals()?;
    let mut routers = Vec::new();
    if args.with_routers {
        for router in lab.routers.iter().filter(|r| r.host == args.host) {
            routers.push(open_router(&lab, &router.name)?);
            eprintln!(
                "up: router {} listening on {}",
                router.name,
                router.listen.join(", ")
            );
        }
    }
    let options = UpOptions {
        exe: std::env::current_exe().context("cannot find the deixis executable")?,
        out_dir: args.out.clone(),
        log_dir: args.logs.clone(),
        clock_skew_ms: crate::cmd::clock_skew_ms(),
    };
    Supervisor::new(&lab, &args.host, options)?.run(&stop)?;
    drop(routers);
    Ok(ExitCode::SUCCESS)
}

pub fn router(args: &RouterArgs) -> anyhow::Result<ExitCode> {
    let lab = load(&args.lab)?;
    let stop = stop_on_signals()?;
    let session = open_router(&lab, &args.name)?;
    let router = lab.router(&args.name)?;
    eprintln!(
        "router {} of lab {} listening on {}{}",
        router.name,
        lab.name,
        router.listen.join(", "),
        if router.connect.is_empty() {
            String::new()
        } else {
            format!(", connected to {}", router.connect.join(", "))
        }
    );
    while !stop.is_set() {
        std::thread::sleep(Duration::from_millis(100));
    }
    drop(session);
    Ok(ExitCode::SUCCESS)
}

pub fn session(command: &SessionCommand) -> anyhow::Result<ExitCode> {
    match command {
        SessionCommand::Start(args) => {
            let lab = load(&args.through.lab)?;
            let pick = |flag: &Option<String>, default: &str| {
                flag.clone().unwrap_or_else(|| default.to_string())
            };
            let participant = pick(&args.participant, &lab.session.participant);
            let task = match args.task {
                Some(task) => task,
                None => super::agent::Task::parse(&lab.session.task).ok_or_else(|| {
                    anyhow::anyhow!(
                        "{}: [session] task = {:?}: expected fetch_tools or open_drawers",
                        args.through.lab.display(),
                        lab.session.task
                    )
                })?,
            }
            .as_str()
            .to_string();
            let condition = pick(&args.condition, &lab.session.condition);
            anyhow::ensure!(
                matches!(condition.as_str(), "M" | "N"),
                "--condition {condition}: expected M (language only) or N (language and pointing)"
            );
            let name = args
                .name
                .clone()
                .unwrap_or_else(|| deixis_lab::session_name(&participant, &task, &condition));
            anyhow::ensure!(
                deixis_lab::valid_name(&name),
                "--name {name:?}: letters, digits, '-' or '_'"
            );
            let consent = match &args.consent {
                Some(text) => Some(
                    crate::cmd::record::consent_kinds(text)
                        .map_err(|e| anyhow::anyhow!("--consent {text}: {e}"))?,
                ),
                None => None,
            };
            let spec = SessionSpec {
                name,
                participant,
                task,
                condition,
                consent,
            };
            let session = join(&lab, args.through.host.as_ref())?;
            let answers = control::start(&session, &lab, &spec)?;
            println!(
                "session {} started ({} {} {})",
                spec.name, spec.participant, spec.task, spec.condition
            );
            for (host, message) in answers {
                println!("  {host}: {message}");
            }
            Ok(ExitCode::SUCCESS)
        }
        SessionCommand::Trial(args) => trial(args),
        SessionCommand::End(args) => {
            let lab = load(&args.through.lab)?;
            let session = join(&lab, args.through.host.as_ref())?;
            let Some(running) = control::running_session(&session, &lab)? else {
                anyhow::bail!("no session is running in lab {}", lab.name);
            };
            let answers = control::end(&session, &lab, &running.name)?;
            println!("session {} ended", running.name);
            for (host, message) in answers {
                println!("  {host}: {message}");
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn trial(args: &TrialArgs) -> anyhow::Result<ExitCode> {
    use zenoh::Wait as _;
    anyhow::ensure!(
        args.timeout_s.is_finite() && args.timeout_s > 0.0,
        "--timeout-s must be positive"
    );
    let lab = load(&args.through.lab)?;
    let session = join(&lab, args.through.host.as_ref())?;
    let Some(running) = control::running_session(&session, &lab)? else {
        anyhow::bail!("no session is running in lab {}", lab.name);
    };
    let trials_key = Key::topic(&lab.study, &running.name, streams::STUDY_TRIAL.name());
    let trials = session
        .declare_subscriber(&trials_key)
        .wait()
        .map_err(|e| anyhow::anyhow!("subscriber {trials_key}: {e}"))?;
    let pedal = deixis_schemas::Pedal {
        envelope: deixis_schemas::Envelope::default(),
        by: "console".into(),
    };
    // One press per process: the stamp, not the sequence, tells presses apart.
    deixis_runtime::OneShot::new(
        AgentKind::Experimenter.name(),
        concat!("deixis/", env!("CARGO_PKG_VERSION")),
    )
    .put(
        &session,
        &lab.study,
        &running.name,
        streams::STUDY_PEDAL,
        pedal,
    )?;
    println!("pedal pressed in session {}", running.name);
    if !args.wait {
        return Ok(ExitCode::SUCCESS);
    }
    let deadline = deixis_runtime::wall_clock_ns() + (args.timeout_s * 1e9) as u64;
    while deixis_runtime::wall_clock_ns() < deadline {
        let Ok(Some(sample)) = trials.recv_timeout(Duration::from_millis(200)) else {
            continue;
        };
        let Ok(t) =
            deixis_schemas::decode::<deixis_schemas::StudyTrial>(&sample.payload().to_bytes())
        else {
            continue;
        };
        match t.phase {
            deixis_schemas::TrialPhase::Start => println!(
                "trial {} started: target {} attempt {}",
                t.trial, t.target_index, t.attempt
            ),
            deixis_schemas::TrialPhase::End => {
                println!(
                    "trial {} ended: planning {}, execution {}",
                    t.trial,
                    if t.planning_ok == Some(true) {
                        "ok"
                    } else {
                        "failed"
                    },
                    if t.execution_ok == Some(true) {
                        "ok"
                    } else {
                        "failed"
                    }
                );
                return Ok(ExitCode::SUCCESS);
            }
        }
    }
    anyhow::bail!("the trial did not end within {} s", args.timeout_s)
}

pub fn status(args: &StatusArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.window.is_finite() && args.window > 0.0,
        "--window must be a positive number of seconds"
    );
    let lab = load(&args.through.lab)?;
    let session = join(&lab, args.through.host.as_ref())?;
    let statuses = control::status(&session, &lab)?;
    let alive = control::agents_alive(&session, &lab)?;
    let running = statuses.values().find_map(|s| s.session.clone());
    let mut warnings = Vec::new();
    let mut clocks = Vec::new();
    for host in statuses.keys() {
        if let Some(exchange) = control::measure_clock(&session, &lab, host, 5)? {
            let offset_ms = exchange.offset_ns() as f64 / 1e6;
            let rtt_ms = exchange.rtt_ns() as f64 / 1e6;
            if offset_ms.abs() > lab.clock_bound_ms as f64 {
                warnings.push(format!(
                    "warning: host {host}'s clock is {offset_ms:+.1} ms off this one (bound {} ms; round trip {rtt_ms:.2} ms)",
                    lab.clock_bound_ms
                ));
            }
            clocks.push((host.clone(), offset_ms, rtt_ms));
        }
    }
    let missing: Vec<&String> = lab
        .hosts
        .keys()
        .filter(|h| !statuses.contains_key(*h) && !lab.agents_on(h).is_empty())
        .collect();
    for host in &missing {
        warnings.push(format!(
            "warning: host {host}: no supervisor answering (start `deixis up {} --host {host}` there)",
            lab.path.display()
        ));
    }
    let rates = match &running {
        Some(r) => control::stream_rates(
            &session,
            &lab,
            &r.name,
            Duration::from_secs_f64(args.window),
        )?,
        None => Vec::new(),
    };
    if args.json {
        let hosts: serde_json::Map<String, serde_json::Value> = statuses
            .iter()
            .map(|(host, status)| {
                let agents: Vec<serde_json::Value> = status
                    .agents
                    .iter()
                    .map(|a| {
                        let mut v = serde_json::to_value(a).unwrap_or_default();
                        v["alive"] = alive.contains(&format!("{host}/{}", a.name)).into();
                        v
                    })
                    .collect();
                (host.clone(), serde_json::json!({ "agents": agents }))
            })
            .collect();
        let json = serde_json::json!({
            "lab": lab.name,
            "session": running,
            "hosts": hosts,
            "missing": missing,
            "clocks": clocks.iter().map(|(h, o, r)| serde_json::json!({"host": h, "offset_ms": o, "rtt_ms": r})).collect::<Vec<_>>(),
            "streams": rates.iter().map(|r| serde_json::json!({"stream": r.stream, "source": r.source, "messages": r.messages, "rate_hz": r.rate_hz, "last_age_s": r.last_age_s})).collect::<Vec<_>>(),
            "warnings": warnings,
        });
        println!("{json}");
        return Ok(ExitCode::SUCCESS);
    }
    match &running {
        Some(s) => println!(
            "lab {}: session {} ({} {} {})",
            lab.name, s.name, s.participant, s.task, s.condition
        ),
        None => println!("lab {}: no session running", lab.name),
    }
    println!(
        "{:<10} {:<12} {:<12} {:<6} {:>8} {:>9} {:>8}  last exit",
        "host", "agent", "kind", "alive", "pid", "uptime", "restarts"
    );
    for (host, status) in &statuses {
        for agent in &status.agents {
            println!(
                "{:<10} {:<12} {:<12} {:<6} {:>8} {:>9} {:>8}  {}",
                host,
                agent.name,
                agent.kind,
                if alive.contains(&format!("{host}/{}", agent.name)) {
                    "yes"
                } else {
                    "no"
                },
                agent.pid.map_or("-".into(), |p| p.to_string()),
                agent.uptime_s.map_or("-".into(), |u| format!("{u:.1} s")),
                agent.restarts,
                agent.last_exit.as_deref().unwrap_or("-")
            );
        }
    }
    for (host, offset_ms, rtt_ms) in &clocks {
        println!("clock {host:<10} offset {offset_ms:+8.2} ms, round trip {rtt_ms:.2} ms");
    }
    if !rates.is_empty() {
        println!(
            "{:<24} {:<14} {:>9} {:>10}",
            "stream", "source", "rate", "last age"
        );
        for rate in &rates {
            println!(
                "{:<24} {:<14} {:>6.1} Hz {:>8.2} s",
                rate.stream, rate.source, rate.rate_hz, rate.last_age_s
            );
        }
    }
    for warning in warnings {
        eprintln!("{warning}");
    }
    Ok(ExitCode::SUCCESS)
}
