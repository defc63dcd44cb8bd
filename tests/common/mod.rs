//! Helpers shared by the end-to-end tests: the binary, loopback ports, children that die with
//! the test.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

/// The deixis binary under test.
pub fn deixis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deixis"))
}

/// The Python of the venv `just setup` makes (mcap, pyarrow, polars, jsonschema, ...);
/// `DEIXIS_PYTHON` overrides.
pub fn venv_python() -> PathBuf {
    let venv = std::env::var_os("HOME")
        .map(PathBuf::from)
        .unwrap_or_default()
        .join(".cache/deixis/venv/bin/python");
    std::env::var_os("DEIXIS_PYTHON").map_or(venv, PathBuf::from)
}

/// Runs deixis with arguments and returns its output.
pub fn run(args: &[&str]) -> Output {
    deixis()
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("deixis runs")
}

/// A free loopback port.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A loopback endpoint on a free port.
pub fn endpoint() -> String {
    format!("tcp/127.0.0.1:{}", free_port())
}

/// A child process killed when dropped, so a failing test leaves nothing running.
pub struct Guard(pub Option<Child>);

impl Guard {
    pub fn spawn(command: &mut Command) -> Self {
        Self(Some(command.stdin(Stdio::null()).spawn().expect("spawn")))
    }
    pub fn pid(&self) -> u32 {
        self.0.as_ref().unwrap().id()
    }
    pub fn signal(&self, signal: &str) {
        let status = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(self.pid().to_string())
            .status()
            .unwrap();
        assert!(status.success());
    }
    pub fn wait_output(mut self) -> Output {
        self.0.take().unwrap().wait_with_output().unwrap()
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// `deixis record` of study `t`, session `s`, listening on `endpoint`, into `file`; its stdout
/// and stderr as given.
pub fn recorder_command(endpoint: &str, file: &Path, stdout: Stdio, stderr: Stdio) -> Command {
    let mut command = deixis();
    command
        .args([
            "record",
            "--study",
            "t",
            "--session",
            "s",
            "--listen",
            endpoint,
            "--out",
        ])
        .arg(file)
        .stdout(stdout)
        .stderr(stderr);
    command
}

/// Opens an in-process zenoh session connected to `endpoint` and waits for a recorder.
pub fn publisher_session(endpoint: &str) -> zenoh::Session {
    let config = deixis_runtime::BusConfig {
        connect: vec![endpoint.to_string()],
        ..Default::default()
    };
    let session = deixis_runtime::open_session(&config).expect("session");
    assert!(
        deixis_runtime::wait_for_role(&session, "recorder", Duration::from_secs(20)).unwrap(),
        "recorder never appeared"
    );
    session
}

/// Every message of an MCAP file as (topic, log_time, publish_time, bytes), in log-time order
/// (ties in file order): camera images have chunks of their own, so file order is not time
/// order.
pub fn messages(path: &Path) -> Vec<(String, u64, u64, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    let mut all: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (
                m.channel.topic.clone(),
                m.log_time,
                m.publish_time,
                m.data.to_vec(),
            )
        })
        .collect();
    all.sort_by_key(|m| m.1);
    all
}

/// A scratch directory that is removed at the end of the test.
pub fn scratch() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

/// A path inside a scratch directory.
pub fn path_in(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

/// Every file under `dir`, recursively.
#[allow(dead_code)] // not every test uses it
pub fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.extend(walk(&path));
        } else {
            out.push(path);
        }
    }
    out
}

/// A recorded message as JSON: an event's own, or a camera frame's JSON form (frames are
/// protobuf).
pub fn json_of(topic: &str, data: &[u8]) -> serde_json::Value {
    if data.first() == Some(&b'{') {
        return serde_json::from_slice(data).unwrap();
    }
    deixis_schemas::EventKind::of_stream(stream_of(topic))
        .unwrap_or_else(|| panic!("{topic}: not a deixis stream"))
        .to_json(data)
        .unwrap_or_else(|e| panic!("{topic}: {e}"))
}

/// The session-relative stream of a topic `deixis/<study>/<session>/<stream>`.
pub fn stream_of(topic: &str) -> &str {
    topic.splitn(4, '/').nth(3).unwrap_or("")
}

/// A one-session study config (participant P01, a native speaker, one trial at one target of
/// `task` in condition N, no recognition errors) with its cameras and `extra` TOML after.
pub fn one_trial_study(
    name: &str,
    seed: u64,
    task: &str,
    cameras: (u32, u32, f64),
    extra: &str,
) -> String {
    let (width, height, rate_hz) = cameras;
    format!(
        "name = \"{name}\"\nseed = {seed}\nparticipants = 1\nnative_speakers = 1\ntasks = [\"{task}\"]\n\
         conditions = [\"N\"]\ntargets_per_task = 1\nmax_trials_per_target = 1\nresponse_timeout_s = 2.0\n\n\
         [cameras]\nwidth = {width}\nheight = {height}\nrate_hz = {rate_hz}\n\n\
         [speech]\nasr_error_native = 0.0\nasr_error_non_native = 0.0\n{extra}"
    )
}

/// Generates the study of `config` (TOML text) into `dir/study`, and returns that folder.
pub fn generate_study(dir: &Path, config: &str) -> PathBuf {
    let path = dir.join("study.toml");
    std::fs::write(&path, config).unwrap();
    let study = dir.join("study");
    let out = run(&[
        "study",
        "generate",
        "--config",
        path.to_str().unwrap(),
        "--out",
        study.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "study generate: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    study
}

/// A lab on loopback (`{study}lab`): one host with a router on `port` and the six agents of a
/// session, the participant and the planner with the arguments given (TOML arrays).
#[allow(dead_code)] // not every test uses it
pub fn loopback_lab(study: &str, port: u16, participant_args: &str, planner_args: &str) -> String {
    format!(
        r#"name = "{study}lab"
study = "{study}"

[session]
participant = "P02"
task = "fetch_tools"
condition = "N"

[[router]]
name = "hub"
host = "local"
listen = ["tcp/127.0.0.1:{port}"]

[[host]]
name = "local"
connect = ["tcp/127.0.0.1:{port}"]

[[agent]]
kind = "participant"
host = "local"
args = {participant_args}

[[agent]]
kind = "hand"
host = "local"

[[agent]]
kind = "scene"
host = "local"

[[agent]]
kind = "planner"
host = "local"
args = {planner_args}

[[agent]]
kind = "panda"
host = "local"

[[agent]]
kind = "recorder"
host = "local"
"#
    )
}

/// What `deixis up` (its stderr in `dir/up.log`) and each agent of the loopback lab's session
/// (`dir/logs/p02-fetch-tools-n/AGENT.log`) printed, for a failing assertion's message.
#[allow(dead_code)] // not every test uses it
pub fn lab_logs(dir: &Path) -> String {
    use std::fmt::Write as _;
    let mut text = std::fs::read_to_string(dir.join("up.log")).unwrap_or_default();
    for agent in [
        "participant",
        "hand",
        "scene",
        "planner",
        "panda",
        "recorder",
    ] {
        let log = std::fs::read_to_string(dir.join(format!("logs/p02-fetch-tools-n/{agent}.log")))
            .unwrap_or_default();
        let _ = write!(text, "--- {agent}\n{log}");
    }
    text
}
