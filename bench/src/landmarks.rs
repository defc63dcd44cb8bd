//! `deixis-bench landmarks` (`just bench-landmarks`): MediaPipe's palm detection and hand landmark models (ONNX, ort)
//! per frame, on the synthetic cameras' RGB frames at 320 x 240 and 640 x 480.

// Timing on the wall clock is what a benchmark measures; nothing here is recorded.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use deixis_grounding::mediapipe::{default_dir, MediaPipeHands};
use deixis_participant::Participant;
use deixis_runtime::SimDriver;
use deixis_schemas::{decode, CameraImage};

use crate::util::median;

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct LandmarksBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/landmarks.json")]
    out: PathBuf,
    /// Frames per size.
    #[arg(long, default_value_t = 60)]
    frames: usize,
}

fn frames(width: u32, height: u32, n: usize) -> Vec<CameraImage> {
    let mut sim = SimDriver::new(3, 0);
    if let Some(participant) = Participant::pointing_trial("obj-2", width, height, 1.0) {
        let _ = sim.add(Box::new(participant));
    }
    let mut out = Vec::new();
    sim.run_until(u64::MAX, &mut |m| {
        if m.stream.ends_with("/rgb") {
            if let Ok(image) = decode::<CameraImage>(&m.payload) {
                out.push(image);
            }
        }
    });
    let step = (out.len() / n.max(1)).max(1);
    out.into_iter().step_by(step).take(n).collect()
}

/// Runs this benchmark and writes its result to `args.out`.
pub fn run(args: &LandmarksBenchArgs) -> anyhow::Result<()> {
    let mut detector = MediaPipeHands::load(&default_dir()).map_err(anyhow::Error::msg)?;
    detector.min_palm_score = 0.3;
    let mut rows = serde_json::Map::new();
    for (w, h) in [(320u32, 240u32), (640, 480)] {
        let images = frames(w, h, args.frames);
        let (mut palm_ms, mut total_ms, mut hands) = (Vec::new(), Vec::new(), 0usize);
        let mut with_palm_ms = Vec::new();
        for image in &images {
            let start = Instant::now();
            let palms = detector.palms(image).map_err(anyhow::Error::msg)?.len();
            palm_ms.push(start.elapsed().as_secs_f64() * 1e3);
            let start = Instant::now();
            hands += detector.detect(image).map_err(anyhow::Error::msg)?.len();
            let ms = start.elapsed().as_secs_f64() * 1e3;
            total_ms.push(ms);
            if palms > 0 {
                with_palm_ms.push(ms);
            }
        }
        let (p, t, f) = (median(&palm_ms), median(&total_ms), median(&with_palm_ms));
        println!(
            "{w}x{h}: palm detection {p:.1} ms, whole detector {t:.1} ms per frame (median of {}); {f:.1} ms on the {} frames with a palm; {hands} hands found",
            images.len(),
            with_palm_ms.len()
        );
        rows.insert(
            format!("{w}x{h}"),
            serde_json::json!({"frames": images.len(), "palm_ms_median": p, "detector_ms_median": t, "frames_with_palm": with_palm_ms.len(), "detector_ms_median_with_palm": f, "hands_found": hands}),
        );
    }
    let result = serde_json::json!({
        "command": "just bench-landmarks",
        "models": "MediaPipe palm_detection_full + hand_landmark_full (mediapipe 0.10.21), ONNX via tflite2onnx, ort 2.0.0-rc.15 on ONNX Runtime 1.32.0, 1 thread",
        "sizes": rows,
    });
    crate::util::write_result(&args.out, &result)
}
