//! `deixis study generate`: a whole synthetic study under the deterministic driver.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};
use deixis_participant::study::DEFAULT_STUDY;
use deixis_participant::StudyConfig;

#[derive(Subcommand, Debug)]
pub enum StudyCommand {
    /// Generate a synthetic study: one MCAP per participant, task and condition.
    #[command(
        after_help = "Examples:\n  deixis study generate --out study\n  deixis study generate --config my-study.toml --participants 2 --seed 5 --out quick"
    )]
    Generate(GenerateArgs),
    /// Print the default study config (the paper's protocol).
    #[command(after_help = "Examples:\n  deixis study default-config > my-study.toml")]
    DefaultConfig,
}

#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Study config (TOML); the paper's protocol when omitted.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// The planner of the pipeline that runs in every session (grounding, planner, simulated
    /// Panda), so a generated session looks like a live one.
    #[arg(long, value_enum, default_value = "rules")]
    planner: PlannerChoice,
    /// Keep only the sensor streams and the ground truth (no pipeline).
    #[arg(long)]
    raw: bool,
    /// Override the config's number of participants (a quick run: `--participants 2`).
    #[arg(long, value_name = "N")]
    participants: Option<u32>,
    /// Override the config's seed.
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
}

/// Planners that can run in a generated study.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PlannerChoice {
    /// The fixed gesture library (offline default).
    Rules,
    /// Deterministic and language-only (the paper's baseline condition).
    LanguageBaseline,
}

pub fn run(command: &StudyCommand) -> anyhow::Result<ExitCode> {
    match command {
        StudyCommand::DefaultConfig => {
            print!("{DEFAULT_STUDY}");
            Ok(ExitCode::SUCCESS)
        }
        StudyCommand::Generate(args) => {
            let (mut config, mut text) = match &args.config {
                Some(path) => StudyConfig::load_resolved(path)?,
                None => (
                    StudyConfig::parse(DEFAULT_STUDY, "default study")?,
                    DEFAULT_STUDY.to_string(),
                ),
            };
            if args.participants.is_some() || args.seed.is_some() {
                // A quick run: the flags are applied as a partial config over the file's,
                // so the sessions record the config that made them.
                let mut over = String::new();
                if let Some(n) = args.participants {
                    let _ = writeln!(over, "participants = {n}");
                    if config.native_speakers > n {
                        let _ = writeln!(over, "native_speakers = {n}");
                    }
                }
                if let Some(seed) = args.seed {
                    let _ = writeln!(over, "seed = {seed}");
                }
                let base_path = args
                    .config
                    .as_ref()
                    .map_or("default study".to_string(), |p| p.display().to_string());
                (config, text) =
                    StudyConfig::resolve_over(&text, &base_path, &over, "--participants/--seed")?;
            }
            let extra =
                |scene: &deixis_participant::Scene| -> Vec<Box<dyn deixis_runtime::Component>> {
                    if args.raw {
                        return Vec::new();
                    }
                    let planner = match args.planner {
                        PlannerChoice::Rules => deixis_replay::PlannerImpl::Rules,
                        PlannerChoice::LanguageBaseline => {
                            deixis_replay::PlannerImpl::LanguageBaseline
                        }
                    };
                    deixis_replay::pipeline::components(
                        scene,
                        planner,
                        deixis_grounding::referent::Method::Paper,
                    )
                };
            let report = deixis_participant::generate_with(
                &config,
                &text,
                &args.out,
                &extra,
                &mut |done, total, s| {
                    eprintln!(
                        "[{done}/{total}] {}: {} trials, {} messages, {:.1} s",
                        s.session, s.trials, s.messages, s.duration_s
                    );
                },
            )?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "wrote {} sessions into {}",
                    report.sessions.len(),
                    args.out.display()
                );
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
