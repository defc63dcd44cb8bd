//! `deixis agent ...`: run one agent as its own process.

use std::process::ExitCode;
use std::time::Duration;

use clap::{Args, Subcommand};
use deixis_runtime::LiveDriver;
use deixis_sensors::{FakeSensors, FakeSensorsConfig};

use crate::bus::{stop_on_signals, BusArgs};

#[derive(Subcommand, Debug)]
pub enum AgentCommand {
    /// Publish realistic sensor load: RGB-D cameras, hand landmarks, speech and gestures.
    FakeSensors(FakeSensorsArgs),
    /// The robot agent on the simulated Panda: executes `robot/command`, publishes
    /// `robot/state` (100 Hz), `robot/result` and `robot/say`.
    Panda(PandaArgs),
}

/// Which world the simulated arm works in.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Task {
    /// The table and the 8 x 8 drawer cabinet.
    OpenDrawers,
    /// The table, a tool rack and six similar tools.
    FetchTools,
}

impl Task {
    pub fn world(self) -> deixis_panda::World {
        match self {
            Self::OpenDrawers => deixis_panda::World::open_drawers_task(),
            Self::FetchTools => {
                deixis_panda::World::fetch_tools_task(&deixis_panda::world::DEFAULT_TOOLS)
            }
        }
    }
}

#[derive(Args, Debug)]
pub struct PandaArgs {
    /// The world.
    #[arg(long, value_enum, default_value = "fetch-tools")]
    task: Task,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    /// Study name (key expressions deixis/<study>/<session>/...).
    #[arg(long)]
    study: Option<String>,
    /// Session name.
    #[arg(long)]
    session: Option<String>,
    #[command(flatten)]
    bus: BusArgs,
}

#[derive(Args, Debug)]
pub struct FakeSensorsArgs {
    /// Number of cameras.
    #[arg(long, default_value_t = 3)]
    cameras: u32,
    /// Image width, pixels.
    #[arg(long, default_value_t = 320)]
    width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 240)]
    height: u32,
    /// Frame rate, Hz.
    #[arg(long, default_value_t = 30.0)]
    rate_hz: f64,
    /// Stop after this many frame sets.
    #[arg(long)]
    frames: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    /// Wait up to this many seconds for a recorder before publishing (0: do not wait).
    #[arg(long, value_name = "SECS", default_value_t = 0.0)]
    wait_for_recorder: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Study name (key expressions deixis/<study>/<session>/...).
    #[arg(long)]
    study: Option<String>,
    /// Session name.
    #[arg(long)]
    session: Option<String>,
    #[command(flatten)]
    bus: BusArgs,
}

pub fn run(command: AgentCommand) -> anyhow::Result<ExitCode> {
    match command {
        AgentCommand::FakeSensors(args) => fake_sensors(&args),
        AgentCommand::Panda(args) => panda(&args),
    }
}

/// Study and session names: the flags, else the config's.
fn names(
    study: Option<&String>,
    session: Option<&String>,
    config: &crate::config::Config,
) -> (String, String) {
    (
        study
            .cloned()
            .unwrap_or_else(|| config.session.study.clone()),
        session
            .cloned()
            .unwrap_or_else(|| config.session.session.clone()),
    )
}

fn positive(name: &str, value: f64) -> anyhow::Result<()> {
    anyhow::ensure!(
        value.is_finite() && value > 0.0,
        "{name} must be a positive number, got {value}"
    );
    Ok(())
}

fn fake_sensors(args: &FakeSensorsArgs) -> anyhow::Result<ExitCode> {
    positive("--rate-hz", args.rate_hz)?;
    if let Some(d) = args.duration {
        positive("--duration", d)?;
    }
    anyhow::ensure!(
        args.width > 0 && args.height > 0 && args.width <= 4096 && args.height <= 4096,
        "--width and --height must be 1..=4096"
    );
    let config = args.bus.resolve()?;
    let stop = stop_on_signals()?;
    let (study, session_name) = names(args.study.as_ref(), args.session.as_ref(), &config);
    let session = deixis_runtime::open_session(&config.bus)?;
    if args.wait_for_recorder > 0.0 {
        let found = deixis_runtime::wait_for_role(
            &session,
            "recorder",
            Duration::from_secs_f64(args.wait_for_recorder),
        )?;
        anyhow::ensure!(
            found,
            "no recorder answered within {} s on {}",
            args.wait_for_recorder,
            config.bus.describe()
        );
    }
    let mut driver = LiveDriver::new(session, &study, &session_name, args.seed)?;
    driver.add(Box::new(FakeSensors::new(FakeSensorsConfig {
        cameras: args.cameras,
        width: args.width,
        height: args.height,
        rate_hz: args.rate_hz,
        frames: args.frames,
        ..FakeSensorsConfig::default()
    })));
    let stats = driver.run(&stop, args.duration.map(Duration::from_secs_f64))?;
    println!("fake-sensors published {} messages", stats.published);
    Ok(ExitCode::SUCCESS)
}

fn panda(args: &PandaArgs) -> anyhow::Result<ExitCode> {
    if let Some(d) = args.duration {
        positive("--duration", d)?;
    }
    let config = args.bus.resolve()?;
    let stop = stop_on_signals()?;
    let (study, session_name) = names(args.study.as_ref(), args.session.as_ref(), &config);
    let session = deixis_runtime::open_session(&config.bus)?;
    let mut driver = LiveDriver::new(session, &study, &session_name, 0)?;
    driver.add(Box::new(deixis_panda::RobotAgent::new(
        args.task.world(),
        deixis_panda::Safety::default(),
    )));
    let stats = driver.run(&stop, args.duration.map(Duration::from_secs_f64))?;
    println!("panda published {} messages", stats.published);
    Ok(ExitCode::SUCCESS)
}
