//! `deixis frame`: one camera image of a recording as a PNG (depth as grey levels), by index,
//! by time, or at a trial's deictic word.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use deixis_replay::frames::{self, Pick};

#[derive(Args, Debug)]
#[command(after_help = "Examples:
  deixis frame session.mcap --out frame.png                    # camera 0's first RGB frame
  deixis frame session.mcap --camera 1 --time 4.5 --out f.png  # 4.5 s into the session
  deixis frame session.mcap --trial 2 --out t2.png             # at trial 2's \"that\"")]
pub struct FrameArgs {
    /// The recording.
    file: PathBuf,
    /// Camera id.
    #[arg(long, default_value = "0")]
    camera: String,
    /// The depth image instead of RGB.
    #[arg(long)]
    depth: bool,
    /// Which frame of that camera, from 0.
    #[arg(long, conflicts_with_all = ["time", "trial"])]
    index: Option<usize>,
    /// The first frame at or after this many seconds from the session's first message.
    #[arg(long, value_name = "S", conflicts_with = "trial")]
    time: Option<f64>,
    /// The frame at this trial's deictic word ("that", "this"; else the middle of its
    /// instruction, else its start), trial numbers as `deixis eval --html` lists them.
    #[arg(long, value_name = "N")]
    trial: Option<u64>,
    /// The PNG to write (its name must end in .png).
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: &FrameArgs) -> anyhow::Result<ExitCode> {
    let png = args
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    anyhow::ensure!(
        png,
        "--out {}: frame writes PNG images; give a name ending in .png",
        args.out.display()
    );
    // The session's first log time, read once: `--time` counts from it, and so does the report.
    let start_ns = deixis_recordings::info(&args.file)?.start_ns;
    let pick = if let Some(s) = args.time {
        anyhow::ensure!(
            s.is_finite() && s >= 0.0,
            "--time {s}: seconds from the session's start, 0 or more"
        );
        let start = start_ns.with_context(|| format!("{}: no messages", args.file.display()))?;
        Pick::At(start.saturating_add((s * 1e9) as u64))
    } else if let Some(n) = args.trial {
        let trials = deixis_replay::eval::session_trials(&args.file)?;
        let Some(t) = trials.iter().find(|t| t.trial == n) else {
            let numbers: Vec<String> = trials.iter().map(|t| t.trial.to_string()).collect();
            anyhow::bail!(
                "{}: no trial {n} (trials: {})",
                args.file.display(),
                if numbers.is_empty() {
                    "none".into()
                } else {
                    numbers.join(", ")
                }
            );
        };
        Pick::At(t.deictic_ns.unwrap_or(t.start_ns))
    } else {
        Pick::Index(args.index.unwrap_or(0))
    };
    let frame = frames::frame(&args.file, &args.camera, args.depth, pick)?;
    let png_bytes = frame.image.to_png()?;
    std::fs::write(&args.out, png_bytes)
        .with_context(|| format!("--out {}: cannot write it", args.out.display()))?;
    println!(
        "wrote {} ({}, frame {}, at {} s)",
        args.out.display(),
        frame.topic,
        frame.index,
        super::secs(
            frame
                .log_time
                .saturating_sub(start_ns.unwrap_or(frame.log_time))
        )
    );
    Ok(ExitCode::SUCCESS)
}
