//! Synthetic-study benchmarks (`just bench-study`): rendering throughput of the three cameras
//! and the time to generate the default study. Timing uses the monotonic clock; nothing timed
//! here reaches a recording.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use deixis_participant::camera::{Body, Camera, Renderer, Shape};
use deixis_participant::hand::{Hand, HandShape};
use deixis_participant::participant::static_bodies;
use deixis_participant::study::DEFAULT_STUDY;
use deixis_participant::{generate, Scene, StudyConfig};
use deixis_schemas::Handedness;
use nalgebra::Vector3;

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct StudyBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/study.json")]
    out: PathBuf,
    /// Frame sets to render.
    #[arg(long, default_value_t = 450)]
    frames: usize,
    /// Skip generating the default study (it writes several GB).
    #[arg(long)]
    no_generate: bool,
}

/// The moving bodies of frame `k`: a pointing hand sweeping slowly, with its forearm.
pub fn pointing_arm(k: usize) -> Vec<Body> {
    let t = k as f64 / 15.0;
    let wrist = Vector3::new(
        0.95 - 0.05 * (t * 0.7).sin(),
        -0.1 + 0.05 * (t * 0.5).cos(),
        0.35,
    );
    let hand = Hand {
        wrist,
        forward: Vector3::new(-1.0, 0.1, -0.5),
        normal: Vector3::new(0.0, 0.0, -1.0),
        shape: HandShape::Pointing,
        side: Handedness::Right,
        flex: [0.0; 5],
    };
    let mut moving = hand.bodies([224, 172, 140]);
    moving.push(Body {
        shape: Shape::Capsule {
            a: [1.3, -0.18, 0.65],
            b: wrist.into(),
            radius: 0.04,
        },
        color: [60, 90, 150],
    });
    moving
}

/// Runs this benchmark and writes its result to `args.out`.
pub fn run(args: &StudyBenchArgs) -> anyhow::Result<()> {
    let scene =
        Scene::built_in("fetch_tools").ok_or_else(|| anyhow::anyhow!("no fetch_tools scene"))?;
    let world = scene.world();
    let statics: Vec<Body> = static_bodies(&scene, &world);
    let renderers: Vec<Renderer> = Camera::study_rig(320, 240)
        .into_iter()
        .map(|c| Renderer::new(c, &statics))
        .collect();
    let start = Instant::now();
    let mut checksum = 0_u64;
    for k in 0..args.frames {
        let moving = pointing_arm(k);
        for r in &renderers {
            let f = r.render(&moving);
            checksum = checksum.wrapping_add(f.depth_mm.iter().map(|d| u64::from(*d)).sum::<u64>());
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let fps = args.frames as f64 / seconds;
    let render = serde_json::json!({
        "cameras": 3, "width": 320, "height": 240, "frame_sets": args.frames,
        "frame_sets_per_s": fps, "realtime_factor_at_15_hz": fps / 15.0, "threads": 1, "checksum": checksum,
    });
    eprintln!("bench study: render {render}");
    let generate_result = if args.no_generate {
        serde_json::Value::Null
    } else {
        let config = StudyConfig::parse(DEFAULT_STUDY, "default study")?;
        let dir = std::env::temp_dir().join(format!("deixis-bench-study-{}", std::process::id()));
        let start = Instant::now();
        let report = generate(&config, DEFAULT_STUDY, &dir, &mut |done, total, s| {
            eprintln!(
                "bench study: [{done}/{total}] {} ({} messages)",
                s.session, s.messages
            );
        })?;
        let seconds = start.elapsed().as_secs_f64();
        let bytes: u64 = report
            .sessions
            .iter()
            .filter_map(|s| std::fs::metadata(&s.path).ok())
            .map(|m| m.len())
            .sum();
        let messages: u64 = report.sessions.iter().map(|s| s.messages).sum();
        let virtual_s: f64 = report.sessions.iter().map(|s| s.duration_s).sum();
        let _ = std::fs::remove_dir_all(&dir);
        serde_json::json!({
            "sessions": report.sessions.len(), "messages": messages, "virtual_s": virtual_s,
            "seconds": seconds, "bytes": bytes,
        })
    };
    let result = serde_json::json!({
        "command": "just bench-study",
        "profile": if cfg!(debug_assertions) { "debug" } else { "release" },
        "render": render,
        "generate_default_study": generate_result,
    });
    crate::util::write_result(&args.out, &result)
}
