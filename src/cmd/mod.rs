//! Subcommands, one file each.

mod agent;
mod clocks;
mod demo;
mod eval;
mod frame;
mod gesture;
mod gesture_instruct;
mod import;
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
    #[command(
        after_help = "Examples:\n  deixis record --out session.mcap --duration 60
  deixis record --config lab-bus.toml --out s.mcap --participant P03 --task open_drawers --condition N"
    )]
    Record(record::RecordArgs),
    /// Describe a recording: channels, counts, time span, gaps, metadata, attachments.
    #[command(
        after_help = "Examples:\n  deixis info out/demo/study/p01-fetch-tools-n.mcap
  deixis info session.mcap --json | jq .channels"
    )]
    Info(info::InfoArgs),
    /// Bring a lab's earlier recording in as a session: a ROS 1 bag or a ROS 2 MCAP file.
    #[command(
        after_help = "Examples:\n  deixis import old.bag --map /cam0/image_raw=camera/0/rgb --map /cam0/camera_info=camera/0/calibration --map /audio=audio/mic0 --out old.mcap
  deixis import ros2.mcap --map /camera/color/image_raw=camera/0/rgb --scene open_drawers --out s.mcap"
    )]
    Import(import::ImportArgs),
    /// Rebuild a valid, indexed file from a truncated one.
    #[command(after_help = "Examples:\n  deixis recover crashed.mcap --out fixed.mcap")]
    Recover(recover::RecoverArgs),
    /// Run an agent on the bus.
    #[command(
        subcommand,
        after_help = "Examples:\n  deixis agent panda --task open_drawers
  deixis agent participant --participant P02 --task fetch_tools --condition N"
    )]
    Agent(agent::AgentCommand),
    /// Write the JSON Schemas of every event type.
    #[command(after_help = "Examples:\n  deixis schemas --out schemas/json")]
    Schemas(schemas::SchemasArgs),
    /// One camera image of a recording as a PNG.
    Frame(frame::FrameArgs),
    /// Synthetic user studies.
    #[command(
        subcommand,
        after_help = "Examples:\n  deixis study generate --out study
  deixis study generate --config my-study.toml --participants 2 --seed 5 --out quick"
    )]
    Study(study::StudyCommand),
    /// Republish recorded sessions on Zenoh with their original timing.
    #[command(after_help = "Examples:\n  deixis play session.mcap
  deixis play a.mcap b.mcap --rate 2 --topics 'camera/.*/rgb'")]
    Play(play::PlayArgs),
    /// A session in the rerun viewer (or an .rrd file): cameras, hands, rays, objects, the arm, text.
    #[command(
        after_help = "Examples:\n  deixis view session.mcap --save session.rrd && rerun session.rrd
  deixis view session.mcap --connect rerun+http://127.0.0.1:9876/proxy"
    )]
    View(view::ViewArgs),
    /// Re-run recorded sessions through swapped components; diff against the recording.
    #[command(
        after_help = "Examples:\n  deixis replay study --swap planner=language-baseline --out replayed
  deixis replay study --swap referent=raycast --threads 2 --check --out r"
    )]
    Replay(replay::ReplayArgs),
    /// The paper's measures (planning and execution success, trials, failure causes).
    Eval(eval::EvalArgs),
    /// Data for the learned gesture classifier, and its evaluation.
    #[command(
        subcommand,
        after_help = "Examples:\n  deixis gesture eval --model models/gesture_static.onnx
  deixis gesture perform \"opening a book\" --out book.csv"
    )]
    Gesture(gesture::GestureCommand),
    /// Score a planner on the 36 GestureInstruct scenarios (the paper's rule).
    #[command(after_help = "Examples:\n  deixis gesture-instruct --planner rules
  deixis gesture-instruct --planner llm --llm llm.toml")]
    GestureInstruct(gesture_instruct::GestureInstructArgs),
    /// Draw the simulated Panda and its world (side and top views) as a PNG.
    #[command(after_help = "Examples:\n  deixis render --task open_drawers --out drawers.png")]
    Render(render::RenderArgs),
    /// Record a short live session of publishing agents and print its summary.
    #[command(after_help = "Examples:\n  deixis demo --out out/demo")]
    Demo(demo::DemoArgs),
    /// Start and supervise the agents a lab file places on this host.
    #[command(after_help = "Examples:\n  deixis up config/lab.toml --host robot")]
    Up(lab::UpArgs),
    /// Run one of a lab file's Zenoh routers.
    #[command(after_help = "Examples:\n  deixis router config/lab.toml --name rig-router")]
    Router(lab::RouterArgs),
    /// Start or end a live session on every host of a lab.
    #[command(
        subcommand,
        after_help = "Examples:\n  deixis session start config/lab.toml --participant P03 --task open_drawers --condition N
  deixis session trial config/lab.toml --wait
  deixis session end config/lab.toml"
    )]
    Session(lab::SessionCommand),
    /// Every agent of a lab: alive, uptime, restarts, message rates, clock offsets.
    #[command(after_help = "Examples:\n  deixis status config/lab.toml")]
    Status(lab::StatusArgs),
    /// Make a lab's certificate authority and a certificate (and password) per node.
    #[command(after_help = "Examples:\n  deixis certs config/lab.toml --out lab-secrets")]
    Certs(security::CertsArgs),
    /// Print the Zenoh access control a lab's routers enforce.
    #[command(after_help = "Examples:\n  deixis acl config/lab.toml")]
    Acl(security::AclArgs),
    /// Release a study as a dataset: consented streams, pseudonyms, scrubbed names, tables.
    #[command(
        after_help = "Examples:\n  deixis export study --out releases/giraf --new-key keys/giraf.key --blur-faces --shift-dates -30
  deixis export study --out releases/giraf --key keys/giraf.key --streams video,hand,robot"
    )]
    Export(release::ExportArgs),
    /// Check a release: checksums, schemas, splits, consent, and no register name anywhere.
    #[command(after_help = "Examples:\n  deixis validate release --register study/register.toml")]
    Validate(release::ValidateArgs),
}

/// Runs a parsed command.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    deixis_runtime::set_clock_skew_ns(cli.clock_skew_ms.saturating_mul(1_000_000));
    if matches!(
        cli.command,
        Command::Up(_) | Command::Router(_) | Command::Record(_) | Command::Agent(_)
    ) {
        // A long-running node's log (the supervisor keeps one per agent) carries its agents'
        // rate-limited warnings (target `deixis`) and zenoh's transport errors, on stderr: a
        // transport closed under load is where messages go missing. RUST_LOG overrides
        // (`RUST_LOG=zenoh_transport=debug` shows every link that closes and opens).
        let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
            tracing_subscriber::EnvFilter::new("deixis=warn,zenoh_transport=error")
        });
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
        Command::Import(args) => import::run(&args),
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

#[cfg(test)]
mod tests {
    use clap::{CommandFactory as _, Parser as _};

    /// Every subcommand's help ends with examples, and every example parses.
    #[test]
    fn every_subcommand_has_examples_that_parse() {
        fn walk(command: &clap::Command, path: &mut Vec<String>, missing: &mut Vec<String>) {
            for sub in command.get_subcommands() {
                if sub.is_hide_set() || sub.get_name() == "help" {
                    continue;
                }
                path.push(sub.get_name().to_string());
                let help = sub
                    .get_after_help()
                    .map(ToString::to_string)
                    .unwrap_or_default();
                if !help.starts_with("Examples:") {
                    missing.push(path.join(" "));
                }
                for line in help.lines().skip(1) {
                    // The command, without what a shell does with it (`&& rerun`, `| jq`, `>`)
                    // and without its comment.
                    let line = line.trim();
                    let line = line
                        .split(&['&', '|', '>', '#'][..])
                        .next()
                        .unwrap_or("")
                        .trim();
                    let words = shell_words(line);
                    assert_eq!(words.first().map(String::as_str), Some("deixis"), "{line}");
                    if let Err(e) = super::Cli::try_parse_from(&words) {
                        panic!("example `{line}` of `deixis {}`: {e}", path.join(" "));
                    }
                }
                walk(sub, path, missing);
                path.pop();
            }
        }
        fn shell_words(line: &str) -> Vec<String> {
            let (mut words, mut word, mut quote) = (Vec::new(), String::new(), None);
            for c in line.chars() {
                match (c, quote) {
                    ('"' | '\'', None) => quote = Some(c),
                    (c, Some(q)) if c == q => quote = None,
                    (' ', None) => {
                        if !word.is_empty() {
                            words.push(std::mem::take(&mut word));
                        }
                    }
                    (c, _) => word.push(c),
                }
            }
            if !word.is_empty() {
                words.push(word);
            }
            words
        }
        let mut missing = Vec::new();
        walk(&super::Cli::command(), &mut Vec::new(), &mut missing);
        assert!(
            missing.is_empty(),
            "subcommands without examples: {missing:?}"
        );
    }

    /// Every argv a supervisor builds (each agent kind, secured with passwords, with consent,
    /// a clock skew, and the shipped lab files' own `args`) parses with the CLI's clap
    /// definition, as the subcommand it names.
    #[test]
    fn every_argv_a_supervisor_builds_parses() {
        use deixis_lab::launch::Launch;
        use deixis_lab::supervise::{SessionSpec, UpOptions};
        use deixis_schemas::{AgentKind, Consent};
        use std::fmt::Write as _;
        let mut text = String::from(
            "name = \"lab\"\nstudy = \"giraf\"\n\n[[router]]\nname = \"hub\"\nhost = \"rig\"\nlisten = [\"tcp/127.0.0.1:7447\"]\n\n[[host]]\nname = \"rig\"\nconnect = [\"tcp/127.0.0.1:7447\"]\n\n",
        );
        for kind in AgentKind::lab() {
            // A microphone needs its sound: the one flag a lab file must give.
            let args = if kind == AgentKind::Mic {
                "args = [\"--wav\", \"voice.wav\"]\n"
            } else {
                ""
            };
            let _ = writeln!(text, "[[agent]]\nkind = \"{kind}\"\nhost = \"rig\"\n{args}");
        }
        text.push_str("[security]\ncerts = \"certs\"\npasswords = true\n");
        let secured = deixis_lab::Lab::parse(&text, std::path::Path::new("lab.toml")).unwrap();
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut labs = vec![secured];
        for file in ["config/lab.toml", "config/lab-demo.toml"] {
            labs.push(deixis_lab::Lab::load(&root.join(file)).unwrap());
        }
        let options = UpOptions {
            exe: "deixis".into(),
            out_dir: "out".into(),
            log_dir: "logs".into(),
            clock_skew_ms: -40,
        };
        let mut seen = std::collections::BTreeSet::new();
        for lab in &labs {
            for consent in [
                None,
                Some(vec![]),
                Some(vec![Consent::Video, Consent::Hand]),
            ] {
                let spec = SessionSpec {
                    name: "p03-open-drawers-n".into(),
                    participant: "P03".into(),
                    task: "open_drawers".into(),
                    condition: "N".into(),
                    consent,
                };
                for agent in &lab.agents {
                    let argv = Launch::new(lab, &options, agent, &spec, "out/s.mcap".into()).argv();
                    let parsed = super::Cli::try_parse_from(
                        std::iter::once("deixis".to_string()).chain(argv.iter().cloned()),
                    )
                    .unwrap_or_else(|e| panic!("{}: {argv:?}: {e}", agent.kind));
                    assert_eq!(parsed.clock_skew_ms, -40);
                    let named = match (&parsed.command, agent.kind) {
                        (super::Command::Record(_), AgentKind::Recorder) => true,
                        (super::Command::Agent(_), kind) => argv[1] == kind.name(),
                        _ => false,
                    };
                    assert!(named, "{}: {argv:?} runs another command", agent.kind);
                    seen.insert(agent.kind);
                }
            }
        }
        assert_eq!(seen.len(), AgentKind::lab().count(), "{seen:?}");
    }
}
