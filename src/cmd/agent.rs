//! `deixis agent ...`: run one agent as its own process.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Args, Subcommand};
use deixis_runtime::LiveDriver;
use deixis_sensors::{FakeSensors, FakeSensorsConfig};

use crate::bus::{stop_on_signals, BusArgs};

#[derive(Subcommand, Debug)]
pub enum AgentCommand {
    /// Publish realistic sensor load: RGB-D cameras, hand landmarks, speech and gestures.
    #[command(
        after_help = "Examples:\n  deixis agent fake-sensors --cameras 3 --width 640 --height 480 --rate-hz 30 --duration 60"
    )]
    FakeSensors(FakeSensorsArgs),
    /// The robot agent on the simulated Panda: executes `robot/command`, publishes
    /// `robot/state` (100 Hz), `robot/result` and `robot/say`.
    #[command(
        after_help = "Examples:\n  deixis agent panda --task open_drawers --connect tcp/127.0.0.1:7447"
    )]
    Panda(PandaArgs),
    /// The hand agent: per-camera landmarks and depth in, `hand/state`, `hand/gesture` and
    /// `hand/ray` out.
    #[command(
        after_help = "Examples:\n  deixis agent hand\n  deixis agent hand --classifier models/gesture_static.onnx"
    )]
    Hand(HandArgs),
    /// MediaPipe's hand landmark detector on real RGB frames: `camera/*/rgb` in,
    /// `camera/*/hands` out (the hand agent's input).
    #[command(
        after_help = "Examples:\n  deixis agent landmarks --models ~/.cache/deixis/models/mediapipe"
    )]
    Landmarks(LandmarksArgs),
    /// The scene agent: depth and calibration in, `scene/objects` out.
    #[command(after_help = "Examples:\n  deixis agent scene --scene fetch_tools")]
    Scene(SceneArgs),
    /// The speech agent: `audio/*` in, `speech/words` out (offline Whisper or an HTTP
    /// transcription endpoint).
    #[command(
        after_help = "Examples:\n  deixis agent speech\n  deixis agent speech --asr http --url http://127.0.0.1:8000/v1/audio/transcriptions"
    )]
    Speech(SpeechArgs),
    /// A microphone from a WAV file: publishes it as `audio/<mic>` in real time.
    #[command(after_help = "Examples:\n  deixis agent mic --wav instruction.wav --mic 0")]
    Mic(MicArgs),
    /// The planner: `speech/words` and the grounding streams in, programs and robot commands out.
    #[command(
        after_help = "Examples:\n  deixis agent planner --planner rules\n  deixis agent planner --planner llm --llm llm.toml"
    )]
    Planner(PlannerArgs),
    /// The simulated participant seen by three RGB-D cameras, live: runs the study protocol
    /// (instructions, pointing, answers) against the robot on the bus.
    #[command(
        after_help = "Examples:\n  deixis agent participant --participant P02 --task fetch_tools --condition N"
    )]
    Participant(ParticipantArgs),
}

#[derive(Args, Debug)]
pub struct ParticipantArgs {
    /// Study config whose people, rates and cameras to use (default: the built-in GIRAF study).
    #[arg(long, value_name = "FILE")]
    study_config: Option<PathBuf>,
    /// Participant pseudonym (one of the study's people, P01..; another name is a steady
    /// native speaker).
    #[arg(long, default_value = "P01")]
    participant: String,
    /// Task.
    #[arg(long, value_enum, default_value = "fetch_tools")]
    task: Task,
    /// Condition: M (language only) or N (language and pointing).
    #[arg(long, default_value = "N")]
    condition: String,
    /// Camera image width, pixels (default: the study's).
    #[arg(long)]
    width: Option<u32>,
    /// Camera image height, pixels (default: the study's).
    #[arg(long)]
    height: Option<u32>,
    /// Camera frame rate, Hz (default: the study's).
    #[arg(long)]
    rate_hz: Option<f64>,
    /// Camera RGB lane: h264 (video on camera/<id>/video) or raw (rgb8 frames on
    /// camera/<id>/rgb) (default: the study's, h264 unless it says).
    #[arg(long, value_parser = ["h264", "raw"])]
    rgb: Option<String>,
    /// Camera depth lane: rvl (lossless RVL on camera/<id>/compressed_depth) or raw (16UC1
    /// frames on camera/<id>/depth) (default: the study's, rvl unless it says).
    #[arg(long, value_parser = ["rvl", "raw"])]
    depth: Option<String>,
    /// Targets in this session (default: the study's).
    #[arg(long)]
    targets: Option<u32>,
    /// Seconds before the first instruction, while the other agents join.
    #[arg(long, default_value_t = 3.0)]
    first_trial_after_s: f64,
    /// Open each trial on the experimenter's foot pedal (`deixis session trial`) instead.
    #[arg(long)]
    pedal: bool,
    #[command(flatten)]
    run: RunArgs,
}

/// What every agent takes: where it runs and for how long.
#[derive(Args, Debug)]
pub struct RunArgs {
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
pub struct HandArgs {
    /// Gesture classifier: `rules`, or a model FILE.onnx (scripts/train_gesture.py).
    #[arg(long, default_value = "rules")]
    classifier: String,
    /// Also classify moving gestures with this recurrent model (FILE.onnx,
    /// scripts/train_motion.py), for example models/gesture_dynamic.onnx.
    #[arg(long, value_name = "FILE")]
    dynamic: Option<PathBuf>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args, Debug)]
pub struct LandmarksArgs {
    /// Folder with palm_detection_full.onnx and hand_landmark_full.onnx (default: where
    /// `just setup` converts them, ~/.cache/deixis/models/mediapipe).
    #[arg(long)]
    models: Option<PathBuf>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args, Debug)]
pub struct SceneArgs {
    /// The scene whose known objects label the clusters: a built-in name (fetch_tools,
    /// open_drawers, referent_*) or a scene file.
    #[arg(long, default_value = "fetch_tools")]
    scene: String,
    #[command(flatten)]
    run: RunArgs,
}

/// Speech recognisers.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Asr {
    /// Whisper tiny.en, offline (faster-whisper in the project's venv).
    Whisper,
    /// An OpenAI-compatible transcription endpoint (`--url`).
    Http,
}

#[derive(Args, Debug)]
pub struct SpeechArgs {
    /// The recogniser.
    #[arg(long, value_enum, default_value = "whisper")]
    asr: Asr,
    /// Python with faster-whisper (default: the project's venv, or DEIXIS_PYTHON).
    #[arg(long)]
    python: Option<PathBuf>,
    /// Base URL of the transcription endpoint (for example http://127.0.0.1:8000/v1).
    #[arg(long)]
    url: Option<String>,
    /// Model name sent to the endpoint.
    #[arg(long, default_value = "whisper-1")]
    model: String,
    /// File holding the endpoint's API key.
    #[arg(long, value_name = "FILE")]
    api_key_file: Option<PathBuf>,
    /// Seconds before a transcription request is given up.
    #[arg(long, default_value_t = 30.0)]
    timeout_s: f64,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args, Debug)]
pub struct MicArgs {
    /// The WAV file (16-bit PCM).
    #[arg(long)]
    wav: PathBuf,
    /// Microphone name: the stream is `audio/<mic>`.
    #[arg(long, default_value = "mic0")]
    mic: String,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args, Debug)]
pub struct PlannerArgs {
    /// The planner: rules, language-baseline, or llm (with --llm).
    #[arg(long, default_value = "rules")]
    planner: String,
    /// The LLM endpoint for `--planner llm` (TOML: base_url, model, api_key_file, api, ...;
    /// see the README). Its exchanges are published on `llm/exchange`.
    #[arg(long, value_name = "FILE")]
    llm: Option<PathBuf>,
    /// Referent detection: paper or raycast.
    #[arg(long, default_value = "paper")]
    referent: String,
    #[command(flatten)]
    run: RunArgs,
}

/// A study task: the world the simulated arm works in and the scene the agents know. Spelt
/// `fetch_tools` as in study configs, scene names and session metadata; `fetch-tools` is
/// accepted everywhere too.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Task {
    /// The table, a tool rack and six similar tools.
    #[value(name = "fetch_tools", alias = "fetch-tools")]
    FetchTools,
    /// The table and the 8 x 8 drawer cabinet.
    #[value(name = "open_drawers", alias = "open-drawers")]
    OpenDrawers,
}

impl Task {
    /// The name of the task (and of its built-in scene).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::FetchTools => "fetch_tools",
            Self::OpenDrawers => "open_drawers",
        }
    }

    /// The task of a name in either spelling.
    pub fn parse(name: &str) -> Option<Self> {
        match name.replace('-', "_").as_str() {
            "fetch_tools" => Some(Self::FetchTools),
            "open_drawers" => Some(Self::OpenDrawers),
            _ => None,
        }
    }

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
    #[arg(long, value_enum, default_value = "fetch_tools")]
    task: Task,
    #[command(flatten)]
    run: RunArgs,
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
    /// Camera RGB lane: raw (rgb8 frames on camera/<id>/rgb, the load generator's default) or
    /// h264 (video on camera/<id>/video, deixis-video's default settings).
    #[arg(long, value_parser = ["raw", "h264"], default_value = "raw")]
    rgb: String,
    /// Camera depth lane: raw (16UC1 frames on camera/<id>/depth, the load generator's
    /// default) or rvl (lossless RVL on camera/<id>/compressed_depth).
    #[arg(long, value_parser = ["raw", "rvl"], default_value = "raw")]
    depth: String,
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
        AgentCommand::Participant(args) => participant(&args),
        AgentCommand::FakeSensors(args) => fake_sensors(&args),
        AgentCommand::Panda(args) => panda(&args),
        AgentCommand::Hand(args) => {
            let implementation = if args.classifier == "rules" {
                deixis_replay::pipeline::HandImpl::Rules
            } else {
                deixis_replay::pipeline::HandImpl::Onnx(PathBuf::from(&args.classifier))
            };
            let classifier: Box<dyn deixis_grounding::hand::GestureClassifier> =
                match implementation {
                    deixis_replay::pipeline::HandImpl::Rules => {
                        Box::new(deixis_grounding::hand::RulesClassifier)
                    }
                    deixis_replay::pipeline::HandImpl::Onnx(path) => Box::new(
                        deixis_grounding::learned::OnnxClassifier::load(&path)
                            .map_err(|e| anyhow::anyhow!("--classifier: {e}"))?,
                    ),
                };
            let mut agent = deixis_grounding::HandAgent::with_classifier(classifier);
            if let Some(path) = &args.dynamic {
                agent = agent.with_dynamic(
                    deixis_grounding::learned::OnnxSequenceClassifier::load(path)
                        .map_err(|e| anyhow::anyhow!("--dynamic: {e}"))?,
                );
            }
            serve("hand", Box::new(agent), &args.run)
        }
        AgentCommand::Scene(args) => {
            let scene = match deixis_participant::Scene::built_in(&args.scene) {
                Some(scene) => scene,
                None => deixis_participant::Scene::load(std::path::Path::new(&args.scene))
                    .map_err(|e| anyhow::anyhow!("--scene {}: {e}", args.scene))?,
            };
            serve(
                "scene",
                deixis_replay::pipeline::scene_agent(&scene),
                &args.run,
            )
        }
        AgentCommand::Speech(args) => speech(&args),
        AgentCommand::Landmarks(args) => {
            let dir = args
                .models
                .clone()
                .unwrap_or_else(deixis_grounding::mediapipe::default_dir);
            let detector = deixis_grounding::mediapipe::MediaPipeHands::load(&dir)
                .map_err(anyhow::Error::msg)?;
            serve(
                "landmarks",
                Box::new(deixis_grounding::mediapipe::LandmarkAgent::new(detector)),
                &args.run,
            )
        }
        AgentCommand::Mic(args) => {
            let bytes = std::fs::read(&args.wav)
                .map_err(|e| anyhow::anyhow!("{}: {e}", args.wav.display()))?;
            let wav = deixis_grounding::speech::read_wav(&bytes)
                .map_err(|e| anyhow::anyhow!("{}: {e}", args.wav.display()))?;
            serve(
                "mic",
                Box::new(deixis_grounding::speech::WavSource::new(wav, &args.mic)),
                &args.run,
            )
        }
        AgentCommand::Planner(args) => {
            let method = args
                .referent
                .parse()
                .map_err(|e: String| anyhow::anyhow!("--referent {}: {e}", args.referent))?;
            let component = if args.planner == "llm" {
                let path = args.llm.as_ref().ok_or_else(|| {
                    anyhow::anyhow!("--planner llm needs --llm FILE (the endpoint)")
                })?;
                let config =
                    deixis_planner::llm::LlmConfig::load(path).map_err(anyhow::Error::msg)?;
                let prompt = deixis_planner::llm::Prompt {
                    template: deixis_planner::llm::GIRAF_PROMPT.to_string(),
                    fidelity: deixis_planner::llm::Fidelity::Label,
                };
                let llm =
                    deixis_planner::llm::Llm::new(config, prompt).map_err(anyhow::Error::msg)?;
                deixis_replay::pipeline::planner_llm(llm, method)
            } else {
                let implementation = deixis_replay::pipeline::PlannerImpl::parse(&args.planner)
                    .ok_or_else(|| {
                        anyhow::anyhow!(
                            "--planner {}: unknown (rules, language-baseline, llm)",
                            args.planner
                        )
                    })?;
                deixis_replay::pipeline::planner(implementation, method)
            };
            serve("planner", component, &args.run)
        }
    }
}

/// Runs one component on the bus until stopped, its duration passes or it is finished.
fn serve(
    name: &str,
    component: Box<dyn deixis_runtime::Component>,
    run: &RunArgs,
) -> anyhow::Result<ExitCode> {
    serve_seeded(name, component, run, 0)
}

fn serve_seeded(
    name: &str,
    component: Box<dyn deixis_runtime::Component>,
    run: &RunArgs,
    seed: u64,
) -> anyhow::Result<ExitCode> {
    if let Some(d) = run.duration {
        positive("--duration", d)?;
    }
    let config = run.bus.resolve()?;
    let stop = stop_on_signals()?;
    let (study, session_name) = names(run.study.as_ref(), run.session.as_ref(), &config);
    let bus = run.bus.open(&config)?;
    let mut driver = LiveDriver::new(bus.session.clone(), &study, &session_name, seed)?;
    driver.add(component);
    let stats = driver.run(&stop, run.duration.map(Duration::from_secs_f64))?;
    println!(
        "{name} published {} messages and received {} (dropped {} inputs that were not \
         events; {} errors; {} camera frames dropped on arrival)",
        stats.published, stats.received, stats.malformed, stats.error_count, stats.dropped_frames
    );
    Ok(ExitCode::SUCCESS)
}

fn participant(args: &ParticipantArgs) -> anyhow::Result<ExitCode> {
    use deixis_participant::study::DEFAULT_STUDY;
    use deixis_participant::{Person, Scene, StudyConfig};
    positive("--first-trial-after-s", args.first_trial_after_s)?;
    let mut config = match &args.study_config {
        Some(path) => StudyConfig::load(path)?,
        None => StudyConfig::parse(DEFAULT_STUDY, "built-in study")?,
    };
    if let Some(w) = args.width {
        config.cameras.width = w;
    }
    if let Some(h) = args.height {
        config.cameras.height = h;
    }
    if let Some(r) = args.rate_hz {
        positive("--rate-hz", r)?;
        config.cameras.rate_hz = r;
    }
    anyhow::ensure!(
        (1..=4096).contains(&config.cameras.width) && (1..=4096).contains(&config.cameras.height),
        "--width and --height must be 1..=4096"
    );
    match args.rgb.as_deref() {
        Some("raw") => config.cameras.rgb = deixis_video::RgbLane::Raw,
        Some(_) => config.cameras.rgb = deixis_video::RgbLane::H264,
        None => {}
    }
    match args.depth.as_deref() {
        Some("raw") => config.cameras.depth = deixis_video::DepthLane::Raw,
        Some(_) => config.cameras.depth = deixis_video::DepthLane::Rvl,
        None => {}
    }
    if config.cameras.rgb == deixis_video::RgbLane::H264 {
        if let Err(e) = deixis_video::check_size(config.cameras.width, config.cameras.height) {
            anyhow::bail!("the h264 lane with {e} (or --rgb raw)");
        }
    }
    if let Some(t) = args.targets {
        anyhow::ensure!(t > 0, "--targets must be at least 1");
        config.targets_per_task = t;
    }
    let condition = match args.condition.as_str() {
        "M" => deixis_schemas::Condition::M,
        "N" => deixis_schemas::Condition::N,
        other => anyhow::bail!(
            "--condition {other}: expected M (language only) or N (language and pointing)"
        ),
    };
    let scene = Scene::built_in(args.task.as_str())
        .ok_or_else(|| anyhow::anyhow!("--task {}: no built-in scene", args.task.as_str()))?;
    let person = config
        .people()
        .into_iter()
        .find(|p| p.pseudonym == args.participant)
        .unwrap_or_else(|| Person::steady(&args.participant));
    let run_config = args.run.bus.resolve()?;
    let (_, session_name) = names(
        args.run.study.as_ref(),
        args.run.session.as_ref(),
        &run_config,
    );
    let (seed, participant) =
        deixis_participant::session_participant(&config, &session_name, &person, &scene, condition);
    let mut participant =
        participant.with_first_trial_after_ns((args.first_trial_after_s * 1e9) as u64);
    if args.pedal {
        participant = participant.with_pedal();
    }
    serve_seeded("participant", Box::new(participant), &args.run, seed)
}

fn speech(args: &SpeechArgs) -> anyhow::Result<ExitCode> {
    use deixis_grounding::speech::{default_python, HttpRecogniser, Recogniser, WhisperWorker};
    positive("--timeout-s", args.timeout_s)?;
    let recogniser: Box<dyn Recogniser> = match args.asr {
        Asr::Whisper => {
            let python = args.python.clone().unwrap_or_else(default_python);
            Box::new(WhisperWorker::start(&python).map_err(anyhow::Error::msg)?)
        }
        Asr::Http => {
            let url = args
                .url
                .as_deref()
                .ok_or_else(|| anyhow::anyhow!("--asr http needs --url"))?;
            let key = match &args.api_key_file {
                Some(path) => Some(
                    std::fs::read_to_string(path)
                        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
                        .trim()
                        .to_string(),
                ),
                None => None,
            };
            Box::new(
                HttpRecogniser::new(
                    url,
                    &args.model,
                    key,
                    Duration::from_secs_f64(args.timeout_s),
                )
                .map_err(anyhow::Error::msg)?,
            )
        }
    };
    serve(
        "speech",
        Box::new(deixis_grounding::SpeechAgent::new(recogniser)),
        &args.run,
    )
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
    if args.rgb == "h264" {
        if let Err(e) = deixis_video::check_size(args.width, args.height) {
            anyhow::bail!("--rgb h264 with {e}");
        }
    }
    let config = args.bus.resolve()?;
    let stop = stop_on_signals()?;
    let (study, session_name) = names(args.study.as_ref(), args.session.as_ref(), &config);
    let bus = args.bus.open(&config)?;
    let session = bus.session.clone();
    if args.wait_for_recorder > 0.0 {
        let found = deixis_runtime::wait_for_role(
            &session,
            deixis_schemas::AgentKind::Recorder.name(),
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
        video: (args.rgb == "h264")
            .then(|| deixis_video::LaneConfig::default().settings(args.rate_hz)),
        rvl_depth: args.depth == "rvl",
        ..FakeSensorsConfig::default()
    })));
    let stats = driver.run(&stop, args.duration.map(Duration::from_secs_f64))?;
    println!("fake-sensors published {} messages", stats.published);
    Ok(ExitCode::SUCCESS)
}

fn panda(args: &PandaArgs) -> anyhow::Result<ExitCode> {
    serve(
        "panda",
        Box::new(deixis_panda::RobotAgent::new(
            args.task.world(),
            deixis_panda::Safety::default(),
        )),
        &args.run,
    )
}
