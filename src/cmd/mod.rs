//! Subcommands, one file each.

mod agent;
mod bench;
mod bench_landmarks;
mod bench_panda;
mod bench_planner;
mod bench_replay;
mod bench_security;
mod bench_study;
mod clocks;
mod demo;
mod eval;
mod frame;
mod gesture;
mod gesture_instruct;
mod info;
mod lab;
mod play;
mod record;
mod recover;
mod release;
mod render;
mod replay;
mod schemas;
mod security;
mod study;
mod view;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Record, replay and evaluate human-robot interaction studies over Zenoh and MCAP.
#[derive(Parser, Debug)]
#[command(name = "deixis", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Test-only: run this process's live clock this many ms ahead (network namespaces share
    /// the machine's clock, so the multi-host tests skew a host this way).
    #[arg(
        long,
        global = true,
        hide = true,
        default_value_t = 0,
        allow_negative_numbers = true
    )]
    clock_skew_ms: i64,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Record every message under a key expression into one MCAP file.
    Record(record::RecordArgs),
    /// Describe a recording: channels, counts, time span, gaps, metadata, attachments.
    Info(info::InfoArgs),
    /// Rebuild a valid, indexed file from a truncated one.
    Recover(recover::RecoverArgs),
    /// Run an agent on the bus.
    #[command(subcommand)]
    Agent(agent::AgentCommand),
    /// Write the JSON Schemas of every event type.
    Schemas(schemas::SchemasArgs),
    /// One camera image of a recording as a PNG.
    Frame(frame::FrameArgs),
    /// Synthetic user studies.
    #[command(subcommand)]
    Study(study::StudyCommand),
    /// Republish recorded sessions on Zenoh with their original timing.
    Play(play::PlayArgs),
    /// A session in the rerun viewer (or an .rrd file): cameras, hands, rays, objects, the arm, text.
    View(view::ViewArgs),
    /// Re-run recorded sessions through swapped components; diff against the recording.
    Replay(replay::ReplayArgs),
    /// The paper's measures (planning and execution success, trials, failure causes).
    Eval(eval::EvalArgs),
    /// Data for the learned gesture classifier, and its evaluation.
    #[command(subcommand)]
    Gesture(gesture::GestureCommand),
    /// Score a planner on the 36 GestureInstruct scenarios (the paper's rule).
    GestureInstruct(gesture_instruct::GestureInstructArgs),
    /// Draw the simulated Panda and its world (side and top views) as a PNG.
    Render(render::RenderArgs),
    /// Record a short live session of publishing agents and print its summary.
    Demo(demo::DemoArgs),
    /// Start and supervise the agents a lab file places on this host.
    Up(lab::UpArgs),
    /// Run one of a lab file's Zenoh routers.
    Router(lab::RouterArgs),
    /// Start or end a live session on every host of a lab.
    #[command(subcommand)]
    Session(lab::SessionCommand),
    /// Every agent of a lab: alive, uptime, restarts, message rates, clock offsets.
    Status(lab::StatusArgs),
    /// Make a lab's certificate authority and a certificate (and password) per node.
    Certs(security::CertsArgs),
    /// Print the Zenoh access control a lab's routers enforce.
    Acl(security::AclArgs),
    /// Release a study as a dataset: consented streams, pseudonyms, scrubbed names, tables.
    Export(release::ExportArgs),
    /// Check a release: checksums, schemas, splits, consent, and no register name anywhere.
    Validate(release::ValidateArgs),
    /// Benchmark helpers (used by `just bench`).
    #[command(subcommand, hide = true)]
    Bench(bench::BenchCommand),
}

/// Runs a parsed command.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    deixis_runtime::set_clock_skew_ns(cli.clock_skew_ms.saturating_mul(1_000_000));
    if matches!(
        cli.command,
        Command::Up(_) | Command::Router(_) | Command::Record(_) | Command::Agent(_)
    ) {
        // A long-running node's log (the supervisor keeps one per agent) carries zenoh's
        // transport errors, on stderr: a transport closed under load is where messages go
        // missing. RUST_LOG overrides (`RUST_LOG=zenoh_transport=debug` shows every link that
        // closes and opens).
        let filter = tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("zenoh_transport=error"));
        let _ = tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(std::io::stderr)
            .with_ansi(false)
            .try_init();
    }
    match cli.command {
        Command::Up(args) => lab::up(&args),
        Command::Router(args) => lab::router(&args),
        Command::Session(command) => lab::session(&command),
        Command::Status(args) => lab::status(&args),
        Command::Certs(args) => security::certs(&args),
        Command::Acl(args) => security::acl(&args),
        Command::Export(args) => release::run_export(&args),
        Command::Validate(args) => release::run_validate(&args),
        Command::Record(args) => record::run(&args),
        Command::Info(args) => info::run(&args),
        Command::Recover(args) => recover::run(&args),
        Command::Agent(command) => agent::run(command),
        Command::Schemas(args) => schemas::run(&args),
        Command::Render(args) => render::run(&args),
        Command::Study(command) => study::run(&command),
        Command::Frame(args) => frame::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Play(args) => play::run(&args),
        Command::View(args) => view::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Gesture(command) => gesture::run(&command),
        Command::GestureInstruct(args) => gesture_instruct::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Bench(command) => bench::run(command),
    }
}

/// The test-only clock skew of this process, ms.
pub(crate) fn clock_skew_ms() -> i64 {
    deixis_runtime::clock_skew_ns() / 1_000_000
}

/// Formats nanoseconds as seconds with millisecond precision.
pub(crate) fn secs(ns: u64) -> String {
    format!("{:.3}", ns as f64 / 1e9)
}
