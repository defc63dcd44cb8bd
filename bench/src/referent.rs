//! Referent detection (`just bench-grounding`): the referent-detection experiment of the paper
//! (3 targets; spacing compact / neutral / sparse from the referent scenes; the person close /
//! neutral / far), many trials per cell, for the paper's heuristic and the ray-cast method.
//! Each trial draws the person's aim error (the study config's per-person spread) and the hand
//! agent's held-ray error (its measured spread), and starts the ray at the fingertip, beside
//! the aim line.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use deixis_grounding::referent::{choose, Candidate, Method};
use deixis_participant::hand::gaussian;
use deixis_schemas::{Envelope, Handedness, PointingRay};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};

use crate::util::write_result;

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct ReferentBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/referent.json")]
    out: PathBuf,
    /// Trials per cell.
    #[arg(long, default_value_t = 2000)]
    trials: usize,
}

/// The held pointing ray's error of the hand agent, per axis (median 3.3 degrees measured by
/// the grounding test `pointing_direction_median_error_is_small`).
const SENSING_STD_RAD: f64 = 0.049;

/// Runs this benchmark and writes its result to `args.out`.
pub fn run(args: &ReferentBenchArgs) -> anyhow::Result<()> {
    let spacings = [("compact", 0.06), ("neutral", 0.12), ("sparse", 0.20)];
    let distances = [("close", 0.45), ("neutral", 0.80), ("far", 1.30)];
    let paper = serde_json::json!({
        "compact": {"close": "2/3", "neutral": "2/3", "far": "2/3"},
        "neutral": {"close": "2/3", "neutral": "3/3", "far": "3/3"},
        "sparse": {"close": "3/3", "neutral": "3/3", "far": "3/3"},
    });
    // The people of the default study: their aim spread comes from its config.
    let study = deixis_participant::study::StudyConfig::parse(
        deixis_participant::study::DEFAULT_STUDY,
        "agents/participant/study/giraf.toml",
    )?;
    let (std_min, std_max) = (study.pointing.std_deg_min, study.pointing.std_deg_max);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2023);
    let mut rows = serde_json::Map::new();
    let start = Instant::now();
    for (sname, spacing) in spacings {
        let mut row = serde_json::Map::new();
        for (dname, distance) in distances {
            let candidates: Vec<Candidate> = [-1.0, 0.0, 1.0]
                .iter()
                .enumerate()
                .map(|(i, k)| Candidate {
                    id: format!("cup-{i}"),
                    label: "cup".into(),
                    center: [0.5, k * spacing, 0.045],
                    extent: [0.045, 0.045, 0.09],
                    yaw: 0.0,
                })
                .collect();
            let mut correct = [0_usize; 2];
            for _ in 0..args.trials {
                let target = rng.gen_range(0..3);
                let t = Vector3::from(candidates[target].center);
                // A person of the study, standing across the table.
                let person_std = rng.gen_range(std_min..=std_max).to_radians();
                let shoulder = Vector3::new(0.5 + distance + 0.25, 0.18, 0.65);
                let aim = (t - shoulder).normalize();
                let side = aim.cross(&Vector3::z()).normalize();
                let down = side.cross(&aim).normalize();
                let std = (person_std.powi(2) + SENSING_STD_RAD.powi(2)).sqrt();
                let dir = Rotation3::from_axis_angle(
                    &Unit::new_normalize(down),
                    gaussian(&mut rng) * std,
                ) * Rotation3::from_axis_angle(
                    &Unit::new_normalize(side),
                    gaussian(&mut rng) * std,
                ) * aim;
                // The fingertip: at arm's length along the aim, the index 2.5 cm to the side.
                let tip = shoulder + aim * 0.62 + side * 0.025;
                let ray = PointingRay {
                    envelope: Envelope::default(),
                    handedness: Handedness::Right,
                    frame_stamp_ns: 0,
                    origin_base_m: tip.into(),
                    direction_base: dir.into(),
                    angular_std_rad: SENSING_STD_RAD,
                };
                for (k, method) in [Method::Paper, Method::Raycast].into_iter().enumerate() {
                    if choose(&candidates, &ray, method).is_some_and(|c| c.index == target) {
                        correct[k] += 1;
                    }
                }
            }
            let n = args.trials as f64;
            row.insert(
                dname.into(),
                serde_json::json!({
                    "paper_heuristic": correct[0] as f64 / n,
                    "raycast": correct[1] as f64 / n,
                    "paper_reported": paper[sname][dname],
                }),
            );
        }
        rows.insert(sname.into(), serde_json::Value::Object(row));
    }
    let result = serde_json::json!({
        "command": "just bench-grounding",
        "trials_per_cell": args.trials,
        "sensing_std_deg": SENSING_STD_RAD.to_degrees(),
        "person_std_deg": [std_min, std_max],
        "accuracy": rows,
        "seconds": start.elapsed().as_secs_f64(),
    });
    write_result(&args.out, &result)
}
