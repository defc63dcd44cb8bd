//! `deixis study generate`: a whole synthetic study under the deterministic driver.
//! `deixis study sweep`: a study per setting of one config key and per seed, each evaluated,
//! with how N's gain over M and its p-value move (the power analysis before recruiting).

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
    /// Generate and evaluate a study for each value of one config key and each seed, and print
    /// how the success gain of pointing over language only and its p-value move.
    #[command(
        after_help = "Examples:\n  deixis study sweep --param speech.asr_error_native=0.1,0.3,0.5 --seeds 3 --participants 4 --out sweep\n  deixis study sweep --config my-study.toml --param participants=4,8,12 --seeds 5 --out power"
    )]
    Sweep(SweepArgs),
}

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Study config (TOML); the paper's protocol when omitted.
    #[arg(long)]
    config: Option<PathBuf>,
    /// The key to vary and its values: `KEY=V1,V2,...` (a dotted key of the config, as in
    /// `speech.asr_error_native=0.1,0.3`).
    #[arg(long, value_name = "KEY=V1,V2,...")]
    param: String,
    /// Seeds per value: the config's seed, then the next ones.
    #[arg(long, value_name = "N", default_value_t = 3)]
    seeds: u32,
    /// Override the config's number of participants (unless it is the key swept).
    #[arg(long, value_name = "N")]
    participants: Option<u32>,
    /// The pipeline's planner.
    #[arg(long, value_enum, default_value = "rules")]
    planner: PlannerChoice,
    /// Output directory: one study per value and seed (`KEY=V/seed-S/`).
    #[arg(long)]
    out: PathBuf,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
}

/// One study of a sweep, evaluated.
#[derive(serde::Serialize)]
struct SweepRun {
    value: String,
    seed: u64,
    dir: PathBuf,
    gains: Option<[deixis_replay::stats::Gain; 2]>,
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
        StudyCommand::Sweep(args) => sweep(args),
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
            let planner = (!args.raw).then_some(args.planner);
            let report = generate(&config, &text, &args.out, planner, "")?;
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

/// Generates a study with the pipeline of `planner` in every session (none: sensors and
/// ground truth only), saying each session's progress on stderr after `label`.
fn generate(
    config: &StudyConfig,
    text: &str,
    out: &std::path::Path,
    planner: Option<PlannerChoice>,
    label: &str,
) -> anyhow::Result<deixis_participant::StudyReport> {
    let extra = |scene: &deixis_participant::Scene| -> Vec<Box<dyn deixis_runtime::Component>> {
        let Some(planner) = planner else {
            return Vec::new();
        };
        let planner = match planner {
            PlannerChoice::Rules => deixis_replay::PlannerImpl::Rules,
            PlannerChoice::LanguageBaseline => deixis_replay::PlannerImpl::LanguageBaseline,
        };
        deixis_replay::pipeline::components(
            scene,
            planner,
            deixis_grounding::referent::Method::Paper,
        )
    };
    Ok(deixis_participant::generate_with(
        config,
        text,
        out,
        &extra,
        &mut |done, total, s| {
            eprintln!(
                "{label}[{done}/{total}] {}: {} trials, {} messages, {:.1} s",
                s.session, s.trials, s.messages, s.duration_s
            );
        },
    )?)
}

/// A value from the command line as TOML: as written when it is a TOML value (a number, a
/// boolean, a quoted string, an array), else as a string.
fn toml_value(v: &str) -> String {
    if toml::from_str::<toml::Table>(&format!("v = {v}")).is_ok() {
        v.to_string()
    } else {
        toml::Value::String(v.to_string()).to_string()
    }
}

fn sweep(args: &SweepArgs) -> anyhow::Result<ExitCode> {
    let Some((key, values)) = args.param.split_once('=') else {
        anyhow::bail!("--param {}: expected KEY=V1,V2,...", args.param);
    };
    let key = key.trim();
    let values: Vec<&str> = values
        .split(',')
        .map(str::trim)
        .filter(|v| !v.is_empty())
        .collect();
    let key_ok = !key.is_empty()
        && key
            .split('.')
            .all(|k| !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
    if !key_ok || values.is_empty() {
        anyhow::bail!(
            "--param {}: expected KEY=V1,V2,... with a dotted config key and at least one value",
            args.param
        );
    }
    if args.seeds == 0 {
        anyhow::bail!("--seeds 0: a sweep needs at least one seed");
    }
    let (base, base_text) = match &args.config {
        Some(path) => StudyConfig::load_resolved(path)?,
        None => (
            StudyConfig::parse(DEFAULT_STUDY, "default study")?,
            DEFAULT_STUDY.to_string(),
        ),
    };
    let base_path = args
        .config
        .as_ref()
        .map_or("default study".to_string(), |p| p.display().to_string());
    let mut runs = Vec::new();
    let total = values.len() * args.seeds as usize;
    for value in &values {
        for i in 0..args.seeds {
            let seed = base.seed + u64::from(i);
            let mut over = format!("{key} = {}\n", toml_value(value));
            if key != "seed" {
                let _ = writeln!(over, "seed = {seed}");
            }
            if let (Some(n), false) = (args.participants, key == "participants") {
                let _ = writeln!(over, "participants = {n}");
                if base.native_speakers > n && key != "native_speakers" {
                    let _ = writeln!(over, "native_speakers = {n}");
                }
            }
            let what = format!("--param {key}={value}");
            let (config, text) = StudyConfig::resolve_over(&base_text, &base_path, &over, &what)?;
            let dir = args
                .out
                .join(format!("{key}={value}"))
                .join(format!("seed-{seed}"));
            let label = format!("[{}/{total}] {key}={value} seed {seed} ", runs.len() + 1);
            let report = generate(&config, &text, &dir, Some(args.planner), &label)?;
            let paths: Vec<PathBuf> = report.sessions.iter().map(|s| s.path.clone()).collect();
            let evaluation = deixis_replay::eval::evaluate(&paths)?;
            runs.push(SweepRun {
                value: (*value).to_string(),
                seed,
                dir,
                gains: deixis_replay::stats::gains(&evaluation.trials),
            });
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&runs)?);
        return Ok(ExitCode::SUCCESS);
    }
    print!("{}", sweep_table(key, &runs));
    Ok(ExitCode::SUCCESS)
}

/// The sweep as text: each run's gains and p-values, then per value the median gain and how
/// many seeds reached p < .05 (and the paper's p < .01).
fn sweep_table(key: &str, runs: &[SweepRun]) -> String {
    let gain = |g: &deixis_replay::stats::Gain| match (g.gain, g.p_value) {
        (Some(x), Some(p)) => format!("{:+.0} % (p = {p:.3})", 100.0 * x),
        (Some(x), None) => format!("{:+.0} % (no p)", 100.0 * x),
        (None, _) => "n/a (M at 0 %)".to_string(),
    };
    let mut s = format!(
        "{key:<28} {:>6}  {:<22} {:<22}\n",
        "seed", "planning gain", "execution gain"
    );
    let mut values: Vec<&str> = Vec::new();
    for r in runs {
        if !values.contains(&r.value.as_str()) {
            values.push(&r.value);
        }
        let (p, e) = match &r.gains {
            Some([p, e]) => (gain(p), gain(e)),
            None => ("needs both conditions".into(), String::new()),
        };
        let _ = writeln!(s, "{:<28} {:>6}  {p:<22} {e:<22}", r.value, r.seed);
    }
    for v in values {
        let of: Vec<&SweepRun> = runs.iter().filter(|r| r.value == v).collect();
        for (i, measure) in ["planning", "execution"].iter().enumerate() {
            let gains: Vec<&deixis_replay::stats::Gain> = of
                .iter()
                .filter_map(|r| r.gains.as_ref().map(|g| &g[i]))
                .collect();
            let mut x: Vec<f64> = gains.iter().filter_map(|g| g.gain).collect();
            x.sort_by(f64::total_cmp);
            let median = if x.is_empty() {
                "n/a".to_string()
            } else {
                let m = if x.len() % 2 == 1 {
                    x[x.len() / 2]
                } else {
                    f64::midpoint(x[x.len() / 2 - 1], x[x.len() / 2])
                };
                format!("{:+.0} %", 100.0 * m)
            };
            let below = |level: f64| {
                gains
                    .iter()
                    .filter(|g| {
                        g.p_value.is_some_and(|p| p < level) && g.gain.is_some_and(|x| x > 0.0)
                    })
                    .count()
            };
            let _ = writeln!(
                s,
                "{key} = {v}: {measure} gain median {median}; p < .05 in {} of {} seeds, p < .01 in {}",
                below(0.05),
                of.len(),
                below(0.01)
            );
        }
    }
    s
}
