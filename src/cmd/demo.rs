//! `deixis demo`: a whole live session from a lab file, every agent its own process.
//!
//! It writes the demo lab (config/lab-demo.toml with a free port), starts its router and one
//! `deixis up` per host, starts a session, waits for the simulated participant to finish its
//! trials, ends the session, and shows the recording: its summary, its evaluation and an
//! `.rrd` for the rerun viewer.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::Duration;

use anyhow::Context as _;
use clap::Args;
use deixis_lab::{control, Lab};

/// The demo's lab file, as shipped.
const DEMO_LAB: &str = include_str!("../../config/lab-demo.toml");

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Folder for the lab file, the session's recording and the logs.
    #[arg(long, value_name = "DIR", default_value = "out/demo")]
    out: PathBuf,
    /// Give up on the session after this many seconds.
    #[arg(long, default_value_t = 240.0)]
    timeout_s: f64,
}

/// A loopback TCP port nobody listens on (yet).
pub(crate) fn free_port() -> anyhow::Result<u16> {
    deixis_runtime::process::free_loopback_port().context("cannot find a free loopback port")
}

/// Sends SIGINT to a child, as Ctrl-C would.
pub(crate) fn interrupt(child: &std::process::Child) -> anyhow::Result<()> {
    deixis_runtime::process::interrupt(child).context("cannot run kill -INT")
}

/// Children stopped with SIGINT (and waited for) when the demo ends, however it ends.
struct Running(Vec<(String, Child)>);

impl Drop for Running {
    fn drop(&mut self) {
        for (_, child) in self.0.iter().rev() {
            let _ = interrupt(child);
        }
        for (name, child) in self.0.iter_mut().rev() {
            if child.wait().is_err() {
                eprintln!("warning: {name} did not stop");
            }
        }
    }
}

fn run_step(exe: &Path, args: &[&str]) -> anyhow::Result<()> {
    let status = Command::new(exe)
        .args(args)
        .status()
        .with_context(|| format!("cannot run deixis {}", args.join(" ")))?;
    anyhow::ensure!(
        status.success(),
        "deixis {} failed ({status})",
        args.join(" ")
    );
    Ok(())
}

pub fn run(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.timeout_s.is_finite() && args.timeout_s > 0.0,
        "--timeout-s must be positive"
    );
    let live = args.out.join("live");
    if live.exists() {
        std::fs::remove_dir_all(&live)
            .with_context(|| format!("cannot clear {}", live.display()))?;
    }
    std::fs::create_dir_all(&live).with_context(|| format!("cannot create {}", live.display()))?;
    let exe = std::env::current_exe().context("cannot find the deixis executable")?;
    let port = free_port()?;
    let lab_path = args.out.join("lab.toml");
    std::fs::write(&lab_path, DEMO_LAB.replace(":7447", &format!(":{port}")))
        .with_context(|| format!("cannot write {}", lab_path.display()))?;
    let lab = Lab::load(&lab_path)?;
    let lab_arg = lab_path.display().to_string();
    println!(
        "[1/6] lab {}: router hub on tcp/127.0.0.1:{port}; host rig runs {}; host robot runs {}",
        lab_path.display(),
        names(&lab, "rig"),
        names(&lab, "robot")
    );
    let mut running = Running(Vec::new());
    let router = Command::new(&exe)
        .args(["router", &lab_arg, "--name", "hub"])
        .stdin(Stdio::null())
        .spawn()
        .context("cannot start the router")?;
    running.0.push(("router".into(), router));
    println!("[2/6] deixis up on each host (the agents start when the session does)");
    for host in ["robot", "rig"] {
        let log = std::fs::File::create(live.join(format!("up-{host}.log")))?;
        let up = Command::new(&exe)
            .args(["up", &lab_arg, "--host", host, "--out"])
            .arg(&live)
            .arg("--logs")
            .arg(live.join("logs"))
            .stdin(Stdio::null())
            .stderr(log)
            .spawn()
            .with_context(|| format!("cannot start deixis up --host {host}"))?;
        running.0.push((format!("up {host}"), up));
    }
    let bus = deixis_runtime::open_session(&deixis_lab::supervise::host_bus_as(
        &lab,
        "robot",
        deixis_lab::security::EXPERIMENTER,
    )?)?;
    wait_for_hosts(&bus, &lab)?;
    println!("[3/6] deixis session start");
    run_step(&exe, &["session", "start", &lab_arg])?;
    std::thread::sleep(Duration::from_secs(4));
    run_step(&exe, &["status", &lab_arg, "--window", "2"])?;
    println!("[4/6] the participant runs its trials against the robot...");
    wait_for_participant(&bus, &lab, args.timeout_s)?;
    println!("[5/6] deixis session end");
    run_step(&exe, &["session", "end", &lab_arg])?;
    drop(bus);
    drop(running);
    let file = std::fs::read_dir(&live)?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .context("the recorder wrote no session file")?;
    let file_arg = file.display().to_string();
    println!("[6/6] the live session: {file_arg}");
    run_step(&exe, &["info", &file_arg])?;
    run_step(&exe, &["eval", &live.display().to_string()])?;
    let rrd = args.out.join("live.rrd").display().to_string();
    run_step(&exe, &["view", &file_arg, "--save", &rrd])?;
    Ok(ExitCode::SUCCESS)
}

fn names(lab: &Lab, host: &str) -> String {
    lab.agents_on(host)
        .iter()
        .map(|a| a.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn wait_for_hosts(bus: &zenoh::Session, lab: &Lab) -> anyhow::Result<()> {
    for _ in 0..100 {
        if control::hosts_up(bus, lab)?.len() == lab.hosts.len() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    anyhow::bail!("the hosts' supervisors did not come up within 20 s")
}

/// Until the participant agent has exited by itself with status 0 (its trials are done).
fn wait_for_participant(bus: &zenoh::Session, lab: &Lab, timeout_s: f64) -> anyhow::Result<()> {
    let polls = (timeout_s / 0.5).ceil() as u64;
    for _ in 0..polls {
        let statuses = control::status(bus, lab)?;
        let participant = statuses
            .values()
            .flat_map(|s| s.agents.iter())
            .find(|a| a.kind == deixis_schemas::AgentKind::Participant);
        if let Some(p) = participant {
            if !p.running && p.last_exit.as_deref() == Some("exit 0") {
                return Ok(());
            }
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    anyhow::bail!("the participant did not finish within {timeout_s} s")
}
