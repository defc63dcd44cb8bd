//! Referent detection (`just bench-grounding`): the paper's referent-detection experiment run
//! through the whole simulated chain, as a lab would run it.
//!
//! A study of the nine referent scenes (`referent_<spacing>_<distance>`: three identical cups
//! 6, 12 or 20 cm apart, the person 0.45, 0.8 or 1.3 m from them, as the scene files place
//! them) is generated with `deixis study generate`: the default study's people point at each
//! cup in turn and say "give me that one", three cameras render the scene and the hand, the
//! hand agent lifts and fuses the detected landmarks through the rendered depth into its held
//! pointing ray, and the planner picks the cup with the paper's heuristic. The same recorded
//! sessions are then re-run with `deixis replay --swap referent=raycast`, so both methods see
//! exactly the same rays. Each trial is scored by `deixis eval`'s reading of the session
//! (planning success: the robot offered the cup the person meant). Speech errors are off
//! (`[speech]` rates 0), so a failure is the gesture's or the referent's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use clap::Args;
use deixis_participant::scene::{Scene, PERSON_DISTANCES};
use deixis_participant::study::{StudyConfig, DEFAULT_STUDY};
use deixis_replay::eval::Trial;
use deixis_schemas::Condition;

use crate::util::{deixis_exe, scratch, write_result};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct ReferentBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/referent.json")]
    out: PathBuf,
    /// People in the study: each points once at each of the 3 cups of every cell, so a cell
    /// holds 3 x this many trials (the paper: 3 trials per cell).
    #[arg(long, default_value_t = 20)]
    participants: u32,
    /// The study's seed.
    #[arg(long, default_value_t = 2023)]
    seed: u64,
}

/// The spacings of the referent scenes, in the paper's order.
const SPACINGS: [&str; 3] = ["compact", "neutral", "sparse"];

/// The paper's result per cell (spacing, distance): correct of 3 trials.
const PAPER: [[&str; 3]; 3] = [
    ["2/3", "2/3", "2/3"],
    ["2/3", "3/3", "3/3"],
    ["3/3", "3/3", "3/3"],
];

/// Runs this benchmark and writes its result to `args.out`.
pub fn run(args: &ReferentBenchArgs) -> anyhow::Result<()> {
    let deixis = deixis_exe()?;
    let work = scratch("referent")?;
    let config = study_config(args)?;
    let config_path = work.join("referent.toml");
    std::fs::write(&config_path, &config)
        .with_context(|| format!("cannot write {}", config_path.display()))?;
    let paper_dir = work.join("paper");
    let raycast_dir = work.join("raycast");
    let start = Instant::now();
    run_deixis(
        &deixis,
        &[
            "study".as_ref(),
            "generate".as_ref(),
            "--config".as_ref(),
            config_path.as_os_str(),
            "--out".as_ref(),
            paper_dir.as_os_str(),
        ],
    )?;
    let generate_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    run_deixis(
        &deixis,
        &[
            "replay".as_ref(),
            paper_dir.as_os_str(),
            "--swap".as_ref(),
            "referent=raycast".as_ref(),
            "--threads".as_ref(),
            "2".as_ref(),
            "--out".as_ref(),
            raycast_dir.as_os_str(),
        ],
    )?;
    let replay_s = start.elapsed().as_secs_f64();

    let paper = cells(&paper_dir)?;
    let raycast = cells(&raycast_dir)?;
    let mut rows = serde_json::Map::new();
    for (si, spacing) in SPACINGS.iter().enumerate() {
        let scene = Scene::built_in(&format!("referent_{spacing}"))
            .with_context(|| format!("no built-in scene referent_{spacing}"))?;
        let mut row = serde_json::Map::new();
        for (di, (distance, metres)) in PERSON_DISTANCES.iter().enumerate() {
            let key = (spacing.to_string(), distance.to_string());
            let (p, r) = (paper.get(&key), raycast.get(&key));
            anyhow::ensure!(
                p.is_some() && r.is_some(),
                "no trials of referent_{spacing}_{distance} in the study's sessions"
            );
            row.insert(
                distance.to_string(),
                serde_json::json!({
                    "person_distance_m": metres,
                    "paper_heuristic": p.map(Tally::json),
                    "raycast": r.map(Tally::json),
                    "paper_reported": PAPER[si][di],
                }),
            );
        }
        row.insert("spacing_m".into(), serde_json::json!(spacing_of(&scene)));
        rows.insert(spacing.to_string(), serde_json::Value::Object(row));
    }
    let study = StudyConfig::parse(&config, "referent.toml")?;
    let result = serde_json::json!({
        "command": "just bench-grounding",
        "chain": "deixis study generate (3 cameras rendered, hand agent's fused held ray, planner with referent=paper), then deixis replay --swap referent=raycast over the same sessions, scored by deixis eval's trials",
        "participants": args.participants,
        "trials_per_cell": args.participants * 3,
        "cameras": {"count": 3, "width": study.cameras.width, "height": study.cameras.height, "rate_hz": study.cameras.rate_hz},
        "person_std_deg": [study.pointing.std_deg_min, study.pointing.std_deg_max],
        "vague_fraction": study.pointing.vague_fraction,
        "accuracy": rows,
        "generate_seconds": generate_s,
        "replay_seconds": replay_s,
    });
    write_result(&args.out, &result)?;
    // The sessions are gigabytes of frames: kept only while the figures are made.
    let _ = std::fs::remove_dir_all(&work);
    Ok(())
}

/// The study of this benchmark: the default study's people and cameras, the nine referent
/// scenes, condition N only, each cup once, no speech errors.
fn study_config(args: &ReferentBenchArgs) -> anyhow::Result<String> {
    let mut study = StudyConfig::parse(DEFAULT_STUDY, "agents/participant/study/giraf.toml")?;
    study.name = "referent".into();
    study.seed = args.seed;
    study.participants = args.participants;
    study.native_speakers = args.participants;
    study.tasks = SPACINGS
        .iter()
        .flat_map(|s| {
            PERSON_DISTANCES
                .iter()
                .map(move |(d, _)| format!("referent_{s}_{d}"))
        })
        .collect();
    study.conditions = vec![Condition::N];
    study.targets_per_task = 3;
    study.max_trials_per_target = 1;
    study.speech.asr_error_native = 0.0;
    study.speech.asr_error_non_native = 0.0;
    study.speech.audio = false;
    study.consent = deixis_participant::study::ConsentConfig::default();
    Ok(toml::to_string(&study)?)
}

/// Runs the `deixis` CLI to its end; an error names the command and its exit.
fn run_deixis(deixis: &Path, args: &[&std::ffi::OsStr]) -> anyhow::Result<()> {
    let status = std::process::Command::new(deixis)
        .args(args)
        .stdout(std::process::Stdio::null())
        .status()
        .with_context(|| format!("cannot start {}", deixis.display()))?;
    anyhow::ensure!(
        status.success(),
        "deixis {} failed: {status}",
        args.iter()
            .map(|a| a.to_string_lossy())
            .collect::<Vec<_>>()
            .join(" ")
    );
    Ok(())
}

/// A cell's trials: how many, and how each ended.
#[derive(Debug, Default)]
struct Tally {
    trials: usize,
    correct: usize,
    causes: BTreeMap<String, usize>,
}

impl Tally {
    fn json(&self) -> serde_json::Value {
        let (low, high) = wilson(self.correct, self.trials);
        serde_json::json!({
            "accuracy": self.correct as f64 / self.trials.max(1) as f64,
            "correct": self.correct,
            "trials": self.trials,
            "ci95": [low, high],
            "failures": self.causes,
        })
    }
}

/// Every session of a folder scored per (spacing, distance), from its session name
/// (`p01-referent-compact-close-n`).
fn cells(dir: &Path) -> anyhow::Result<BTreeMap<(String, String), Tally>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    let mut cells: BTreeMap<(String, String), Tally> = BTreeMap::new();
    for file in &files {
        for trial in deixis_replay::eval::session_trials(file)
            .with_context(|| format!("cannot evaluate {}", file.display()))?
        {
            let key = cell_of(&trial)
                .with_context(|| format!("{}: not a referent session", file.display()))?;
            let tally = cells.entry(key).or_default();
            tally.trials += 1;
            if trial.planning_ok {
                tally.correct += 1;
            } else {
                let cause = trial
                    .cause
                    .map_or(deixis_replay::eval::UNRECORDED, |c| c.name());
                *tally.causes.entry(cause.to_string()).or_default() += 1;
            }
        }
    }
    Ok(cells)
}

/// The (spacing, distance) of a referent session's trial.
fn cell_of(trial: &Trial) -> Option<(String, String)> {
    let mut parts = trial.session.split('-');
    parts.find(|p| *p == "referent")?;
    let spacing = parts.next()?;
    let distance = parts.next()?;
    (SPACINGS.contains(&spacing) && PERSON_DISTANCES.iter().any(|(d, _)| *d == distance))
        .then(|| (spacing.to_string(), distance.to_string()))
}

/// The distance between neighbouring cups of a referent scene, metres.
fn spacing_of(scene: &Scene) -> f64 {
    let mut ys: Vec<f64> = scene.objects.iter().map(|o| o.xy_m[1]).collect();
    ys.sort_by(f64::total_cmp);
    ys.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max)
}

/// The Wilson score interval at 95 % for `k` of `n`.
fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n, z) = (k as f64, n as f64, 1.96_f64);
    let p = k / n;
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z * ((p * (1.0 - p) + z * z / (4.0 * n)) / n).sqrt() / (1.0 + z * z / n);
    (centre - half, centre + half)
}
