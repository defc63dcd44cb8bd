//! `deixis gesture ...`: data for the learned gesture classifier, and its evaluation against
//! the rule classifier on fresh hands.

// The evaluation times inference on the wall clock; nothing it measures is recorded.
#![allow(clippy::disallowed_methods)]

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use clap::{Args, Subcommand};
use deixis_grounding::gesture::MODEL_FEATURES;
use deixis_grounding::hand::{GestureClassifier, RulesClassifier};
use deixis_grounding::learned::OnnxClassifier;
use deixis_participant::gesture_data::{samples, Sample, SHAPES};
use deixis_schemas::Hand3D;

#[derive(Subcommand, Debug)]
pub enum GestureCommand {
    /// Labelled hands from the participant's hand model (CSV: label, then 140 features: world
    /// and image keypoints and scores).
    #[command(after_help = "Examples:\n  deixis gesture data --out hands.csv --samples 18000")]
    Data(DataArgs),
    /// Labelled windows of moving hands for the recurrent classifier (CSV: label, then 16
    /// frames x 80 features).
    #[command(after_help = "Examples:\n  deixis gesture motions --out motions.csv")]
    Motions(DataArgs),
    /// Accuracy per class of the rule classifier and an ONNX model on fresh hands, and the
    /// model's inference time per hand.
    #[command(
        after_help = "Examples:\n  deixis gesture eval --model models/gesture_static.onnx --out gesture.json"
    )]
    Eval(EvalArgs),
    /// The hand model performing one of GestureInstruct's gestures (its dataset label, such as
    /// "opening a book"): the 21 landmarks of each hand per frame (CSV: t, hand, side, then x,
    /// y, z of each landmark, base frame, metres).
    #[command(
        after_help = "Examples:\n  deixis gesture perform \"opening a book\" --out book.csv"
    )]
    Perform(PerformArgs),
}

#[derive(Args, Debug)]
pub struct PerformArgs {
    /// The gesture, as GestureInstruct labels it.
    label: String,
    /// Output CSV.
    #[arg(long)]
    out: PathBuf,
    /// Frames over the gesture's course.
    #[arg(long, default_value_t = 30)]
    frames: usize,
    /// The size a measuring gesture shows, metres.
    #[arg(long)]
    size_m: Option<f64>,
}

#[derive(Args, Debug)]
pub struct DataArgs {
    /// Output CSV.
    #[arg(long)]
    out: PathBuf,
    /// Number of hands (the classes in turn).
    #[arg(long, default_value_t = 18_000)]
    samples: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Standard deviation of the fused landmarks' error, millimetres.
    #[arg(long, default_value_t = 4.0)]
    noise_mm: f64,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// The ONNX model.
    #[arg(long, default_value = "models/gesture_static.onnx")]
    model: PathBuf,
    /// Number of fresh hands.
    #[arg(long, default_value_t = 4500)]
    samples: usize,
    /// Seed (the training data uses 1; a different seed gives unseen hands).
    #[arg(long, default_value_t = 99)]
    seed: u64,
    /// Standard deviation of the fused landmarks' error, millimetres.
    #[arg(long, default_value_t = 4.0)]
    noise_mm: f64,
    /// The recurrent model of moving gestures.
    #[arg(long, default_value = "models/gesture_dynamic.onnx")]
    dynamic: PathBuf,
    /// Also write the results as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(command: &GestureCommand) -> anyhow::Result<ExitCode> {
    match command {
        GestureCommand::Data(args) => data(args),
        GestureCommand::Motions(args) => motion_data(args),
        GestureCommand::Eval(args) => eval(args),
        GestureCommand::Perform(args) => perform(args),
    }
}

/// Creates an output file (and its folder) for writing.
fn create_csv(path: &std::path::Path) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("{}: cannot create", parent.display()))?;
    }
    let file = std::fs::File::create(path)
        .with_context(|| format!("{}: cannot create", path.display()))?;
    Ok(std::io::BufWriter::new(file))
}

/// Writes `rows` (a label, then its features) as CSV under `columns` to `--out`.
fn write_csv(
    args: &DataArgs,
    columns: &[String],
    rows: impl Iterator<Item = (&'static str, Vec<f32>)>,
    what: &str,
) -> anyhow::Result<ExitCode> {
    let mut w = create_csv(&args.out)?;
    writeln!(w, "label,{}", columns.join(","))?;
    for (label, features) in rows {
        write!(w, "{label}")?;
        for f in features {
            write!(w, ",{f}")?;
        }
        writeln!(w)?;
    }
    w.flush()?;
    println!("{}: {} {what}", args.out.display(), args.samples);
    Ok(ExitCode::SUCCESS)
}

fn perform(args: &PerformArgs) -> anyhow::Result<ExitCode> {
    use deixis_participant::performance::{known, perform, Stance};
    if !known(&args.label) {
        eprintln!(
            "error: gesture perform: {:?} is not a GestureInstruct gesture the hand model knows",
            args.label
        );
        return Ok(ExitCode::from(2));
    }
    anyhow::ensure!(
        (2..=10_000).contains(&args.frames),
        "--frames {}: must be 2 to 10000",
        args.frames
    );
    if let Some(size) = args.size_m {
        anyhow::ensure!(
            size.is_finite() && (0.0..=0.2).contains(&size),
            "--size-m {size}: must be 0 to 0.2 m"
        );
    }
    // A person across the table from the robot, as in the fetch-tools scene.
    let stance = Stance::facing_robot(nalgebra::Vector3::new(1.25, 0.0, 0.45));
    let mut w = create_csv(&args.out)?;
    let coords: Vec<String> = (0..21)
        .flat_map(|k| ["x", "y", "z"].map(|c| format!("{c}{k}")))
        .collect();
    writeln!(w, "t,hand,side,{}", coords.join(","))?;
    let mut rows = 0;
    for f in 0..args.frames {
        let t = f as f64 / (args.frames - 1) as f64;
        for (i, hand) in perform(&args.label, &stance, t, args.size_m)
            .unwrap_or_default()
            .iter()
            .enumerate()
        {
            write!(w, "{t:.4},{i},{:?}", hand.side)?;
            for p in hand.landmarks() {
                write!(w, ",{:.5},{:.5},{:.5}", p.x, p.y, p.z)?;
            }
            writeln!(w)?;
            rows += 1;
        }
    }
    w.flush()?;
    println!(
        "{}: {rows} hands over {} frames",
        args.out.display(),
        args.frames
    );
    Ok(ExitCode::SUCCESS)
}

/// The landmarks' noise in metres, checked.
fn noise_m(args: &DataArgs) -> anyhow::Result<f64> {
    anyhow::ensure!(
        args.noise_mm.is_finite() && args.noise_mm >= 0.0,
        "--noise-mm {}: must be a finite, non-negative number",
        args.noise_mm
    );
    Ok(args.noise_mm / 1000.0)
}

fn data(args: &DataArgs) -> anyhow::Result<ExitCode> {
    let noise = noise_m(args)?;
    let columns: Vec<String> = (0..MODEL_FEATURES).map(|k| format!("f{k}")).collect();
    let rows = samples(args.samples, args.seed, noise)
        .into_iter()
        .map(|s| (s.shape.label(), s.features().to_vec()));
    write_csv(args, &columns, rows, "hands")
}

fn motion_data(args: &DataArgs) -> anyhow::Result<ExitCode> {
    use deixis_grounding::gesture::SEQUENCE_FEATURES;
    use deixis_participant::gesture_data::{motions, DYNAMIC, WINDOW};
    let noise = noise_m(args)?;
    let columns: Vec<String> = (0..WINDOW)
        .flat_map(|t| (0..SEQUENCE_FEATURES).map(move |k| format!("t{t}f{k}")))
        .collect();
    let rows = motions(args.samples, args.seed, noise)
        .into_iter()
        .map(|m| (DYNAMIC[m.label], m.features().concat()));
    write_csv(args, &columns, rows, "windows")
}

fn hand(s: &Sample) -> Hand3D {
    Hand3D {
        handedness: s.side,
        score: s.score,
        landmarks_base_m: s.landmarks,
        cameras: Vec::new(),
    }
}

fn eval(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    let mut model = OnnxClassifier::load(&args.model).map_err(anyhow::Error::msg)?;
    let hands = samples(args.samples, args.seed, args.noise_mm / 1000.0);
    let mut rules = RulesClassifier;
    let mut rows = serde_json::Map::new();
    let (mut rules_right, mut model_right, mut unknown) = (0usize, 0usize, 0usize);
    println!(
        "{:<12} {:>7} {:>7} {:>7}",
        "class", "hands", "rules", "onnx"
    );
    for shape in SHAPES {
        let of: Vec<&Sample> = hands.iter().filter(|s| s.shape == shape).collect();
        let features: Vec<[f32; MODEL_FEATURES]> = of.iter().map(|s| s.features()).collect();
        let predicted = model
            .classify_features(&features)
            .map_err(anyhow::Error::msg)?;
        let m = predicted.iter().filter(|(l, _)| l == shape.label()).count();
        unknown += predicted.iter().filter(|(l, _)| l == "unknown").count();
        let r = of
            .iter()
            .filter(|s| {
                rules
                    .classify(&hand(s), s.image.as_ref())
                    .is_ok_and(|(l, _)| l == shape.label())
            })
            .count();
        rules_right += r;
        model_right += m;
        let n = of.len().max(1) as f64;
        println!(
            "{:<12} {:>7} {:>7.3} {:>7.3}",
            shape.label(),
            of.len(),
            r as f64 / n,
            m as f64 / n
        );
        rows.insert(
            shape.label().into(),
            serde_json::json!({"hands": of.len(), "rules": r as f64 / n, "onnx": m as f64 / n}),
        );
    }
    let n = hands.len().max(1) as f64;
    // Inference time per hand, one hand per call (as the agent calls it).
    let one: Vec<[f32; MODEL_FEATURES]> = hands.iter().take(2000).map(Sample::features).collect();
    let start = Instant::now();
    for f in &one {
        model
            .classify_features(std::slice::from_ref(f))
            .map_err(anyhow::Error::msg)?;
    }
    let per_hand_us = start.elapsed().as_secs_f64() * 1e6 / one.len().max(1) as f64;
    println!(
        "{:<12} {:>7} {:>7.3} {:>7.3}   (unknown: {unknown}; onnx {per_hand_us:.1} us per hand)",
        "all",
        hands.len(),
        rules_right as f64 / n,
        model_right as f64 / n
    );
    let dynamic = eval_dynamic(args)?;
    if let Some(out) = &args.out {
        let result = serde_json::json!({
            "command": format!("deixis gesture eval --model {} --samples {} --seed {}", args.model.display(), args.samples, args.seed),
            "model": args.model.display().to_string(),
            "model_hash": model.hash(),
            "hands": hands.len(),
            "noise_mm": args.noise_mm,
            "rules_accuracy": rules_right as f64 / n,
            "onnx_accuracy": model_right as f64 / n,
            "onnx_unknown": unknown,
            "onnx_us_per_hand": per_hand_us,
            "classes": rows,
            "dynamic": dynamic,
        });
        if let Some(parent) = out.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::write(out, serde_json::to_string_pretty(&result)? + "\n")?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The recurrent model on fresh windows of moving hands: accuracy per class and time per window.
fn eval_dynamic(args: &EvalArgs) -> anyhow::Result<serde_json::Value> {
    use deixis_grounding::learned::{OnnxSequenceClassifier, Window};
    use deixis_participant::gesture_data::{motions, Motion, DYNAMIC};
    let mut model = OnnxSequenceClassifier::load(&args.dynamic).map_err(anyhow::Error::msg)?;
    let windows = motions(args.samples / 3, args.seed, args.noise_mm / 1000.0);
    let features: Vec<Window> = windows.iter().map(Motion::features).collect();
    let predicted = model
        .classify_windows(&features)
        .map_err(anyhow::Error::msg)?;
    let mut rows = serde_json::Map::new();
    let mut all_right = 0;
    println!("{:<20} {:>7} {:>7}", "moving gesture", "windows", "onnx");
    for (k, name) in DYNAMIC.iter().enumerate() {
        let of: Vec<usize> = (0..windows.len())
            .filter(|i| windows[*i].label == k)
            .collect();
        let right = of.iter().filter(|i| predicted[**i].0 == *name).count();
        all_right += right;
        let a = right as f64 / of.len().max(1) as f64;
        println!("{name:<20} {:>7} {a:>7.3}", of.len());
        rows.insert(
            (*name).into(),
            serde_json::json!({"windows": of.len(), "onnx": a}),
        );
    }
    let start = Instant::now();
    for f in features.iter().take(300) {
        model
            .classify_windows(std::slice::from_ref(f))
            .map_err(anyhow::Error::msg)?;
    }
    let per_window_us = start.elapsed().as_secs_f64() * 1e6 / features.len().clamp(1, 300) as f64;
    let accuracy = all_right as f64 / windows.len().max(1) as f64;
    println!(
        "{:<20} {:>7} {accuracy:>7.3}   (onnx {per_window_us:.1} us per window of 16 frames)",
        "all",
        windows.len()
    );
    Ok(serde_json::json!({
        "model": args.dynamic.display().to_string(),
        "model_hash": model.hash(),
        "windows": windows.len(),
        "accuracy": accuracy,
        "us_per_window": per_window_us,
        "classes": rows,
    }))
}
