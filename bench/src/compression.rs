//! Frame bytes and image-lane compression (`just bench-compression`): what a frame set is on
//! the bus, and what none, lz4 and zstd level 1 cost and save on the frames a recorder stores,
//! for each encoding of a frame: Foxglove's protobuf (what deixis sends and records) and the
//! JSON with base64 pixels of recordings made before, the video lane (RGB as H.264, depth raw)
//! and the lanes a study records now (RGB as H.264, depth as RVL). The frames: the default
//! study's scene
//! seen by its 3 cameras at 640 x 480 (RGB and depth) with a pointing arm sweeping over it, as
//! rendered, and with camera-like noise (Gaussian, 3 levels per colour channel, 4 mm of depth).
//! Each option writes the same frames through the session writer; the figures are the writer's
//! time per frame set and the bytes on disk, medians of alternating rounds.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use deixis_participant::camera::{Body, Camera, Renderer};
use deixis_participant::participant::static_bodies;
use deixis_participant::Scene;
use deixis_recordings::{ChannelClass, ImageCompression, SessionWriter, WriteOptions};
use deixis_schemas::{CameraImage, Envelope, EventKind, FoxgloveTime};
use rand::SeedableRng as _;

use crate::util::{median, scratch, write_result};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct CompressionArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/compression.json")]
    out: PathBuf,
    /// Frame sets (3 cameras, RGB and depth each) per file.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Alternating rounds over the options.
    #[arg(long, default_value_t = 5)]
    rounds: usize,
}

/// How a frame is encoded.
#[derive(Clone, Copy)]
enum Lane {
    /// Foxglove's protobuf `RawImage` (what deixis sends and records).
    Protobuf,
    /// JSON with base64 pixels (recordings made before protobuf frames).
    Json,
    /// The RGB as H.264 (`foxglove.CompressedVideo`, deixis-video's default settings: qp 26,
    /// a keyframe a second) and the depth as protobuf `RawImage`.
    Video,
    /// The RGB as H.264 and the depth as lossless RVL (`foxglove.CompressedImage`): what a
    /// study records now.
    VideoRvl,
}

/// One camera's RGB and depth events of a frame set.
fn events(
    lane: Lane,
    camera: &Camera,
    rgb: Vec<u8>,
    depth_mm: &[u16],
    seq: u64,
    at: u64,
) -> [Vec<u8>; 2] {
    let intrinsics = camera.intrinsics;
    let (w, h) = (intrinsics.width, intrinsics.height);
    let image = |encoding: &str, step: u32, data: Vec<u8>| {
        let image = CameraImage {
            envelope: Envelope {
                source: "bench".into(),
                seq,
                stamp_ns: at,
                ..Envelope::default()
            },
            timestamp: FoxgloveTime::default(),
            frame_id: format!("camera_{}", camera.id),
            width: w,
            height: h,
            encoding: encoding.into(),
            step,
            data,
            intrinsics,
        };
        match lane {
            Lane::Protobuf | Lane::Video | Lane::VideoRvl => deixis_schemas::encode(&image),
            Lane::Json => serde_json::to_vec(&image).unwrap_or_default(),
        }
    };
    let depth: Vec<u8> = depth_mm.iter().flat_map(|d| d.to_le_bytes()).collect();
    [image("rgb8", w * 3, rgb), image("16UC1", w * 2, depth)]
}

/// A frame set: each camera's (topic, kind, event).
type FrameSet = Vec<(String, EventKind, Vec<u8>)>;

/// The study's 3 cameras at 640 x 480 over the fetch-tools scene, and a renderer for each.
pub(crate) fn study_rig() -> anyhow::Result<(Vec<Camera>, Vec<Renderer>)> {
    let scene =
        Scene::built_in("fetch_tools").ok_or_else(|| anyhow::anyhow!("no fetch_tools scene"))?;
    let world = scene.world();
    let statics: Vec<Body> = static_bodies(&scene, &world);
    let cameras = Camera::study_rig(640, 480);
    let renderers = cameras
        .iter()
        .map(|c| Renderer::new(c.clone(), &statics))
        .collect();
    Ok((cameras, renderers))
}

/// The frame sets: each camera's events, rendered or with noise added; and the pixel bytes of
/// one set.
fn frame_sets(lane: Lane, frames: usize, noisy: bool) -> anyhow::Result<(Vec<FrameSet>, u64)> {
    let (cameras, renderers) = study_rig()?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut sets = Vec::with_capacity(frames);
    let mut pixels = 0;
    let mut video =
        deixis_video::VideoPublisher::new(deixis_video::LaneConfig::default().settings(30.0));
    for k in 0..frames {
        let at = 1_700_000_000_000_000_000 + k as u64 * 33_333_333;
        let mut set = Vec::new();
        let moving = crate::study::pointing_arm(k);
        for (camera, renderer) in cameras.iter().zip(&renderers) {
            let frame = renderer.render(&moving);
            let (mut rgb, mut depth) = (frame.rgb, frame.depth_mm);
            if noisy {
                for v in &mut rgb {
                    let n: f64 = deixis_participant::hand::gaussian(&mut rng) * 3.0;
                    *v = (f64::from(*v) + n).round().clamp(0.0, 255.0) as u8;
                }
                for d in depth.iter_mut().filter(|d| **d > 0) {
                    let n: f64 = deixis_participant::hand::gaussian(&mut rng) * 4.0;
                    *d = (f64::from(*d) + n).round().clamp(1.0, 65535.0) as u16;
                }
            }
            if k == 0 {
                pixels += (rgb.len() + depth.len() * 2) as u64;
            }
            let topic = |stream: &str| deixis_schemas::Key::topic("bench", "c", stream);
            let streams = deixis_schemas::streams::CAMERA_VIDEO;
            let envelope = || Envelope {
                source: "bench".into(),
                seq: k as u64,
                stamp_ns: at,
                ..Envelope::default()
            };
            if matches!(lane, Lane::Video | Lane::VideoRvl) {
                let mut frame = video.encode(
                    &camera.id,
                    at,
                    &format!("camera_{}", camera.id),
                    camera.intrinsics,
                    &rgb,
                )?;
                frame.envelope = envelope();
                set.push((
                    topic(streams.of(&camera.id).name()),
                    EventKind::CompressedVideo,
                    deixis_schemas::encode(&frame),
                ));
            }
            if let Lane::VideoRvl = lane {
                let mut frame = deixis_video::rvl::compressed(
                    at,
                    &format!("camera_{}", camera.id),
                    camera.intrinsics,
                    &depth,
                )?;
                frame.envelope = envelope();
                set.push((
                    topic(
                        deixis_schemas::streams::CAMERA_COMPRESSED_DEPTH
                            .of(&camera.id)
                            .name(),
                    ),
                    EventKind::CompressedDepth,
                    deixis_schemas::encode(&frame),
                ));
                continue;
            }
            let [rgb, depth] = events(lane, camera, rgb, &depth, k as u64, at);
            if !matches!(lane, Lane::Video) {
                set.push((
                    topic(deixis_schemas::streams::CAMERA_RGB.of(&camera.id).name()),
                    EventKind::CameraImage,
                    rgb,
                ));
            }
            set.push((
                topic(deixis_schemas::streams::CAMERA_DEPTH.of(&camera.id).name()),
                EventKind::DepthImage,
                depth,
            ));
        }
        sets.push(set);
    }
    Ok((sets, pixels))
}

/// Writes the frame sets with one option: (seconds, file bytes).
fn write(
    sets: &[FrameSet],
    option: ImageCompression,
    file: &std::path::Path,
) -> anyhow::Result<(f64, u64)> {
    let start = Instant::now();
    let mut w = SessionWriter::create(
        file,
        WriteOptions {
            image_compression: option,
            ..WriteOptions::default()
        },
    )?;
    for (k, set) in sets.iter().enumerate() {
        let at = 1_700_000_000_000_000_000 + k as u64 * 33_333_333;
        for (topic, kind, payload) in set {
            w.write(topic, ChannelClass::Known(*kind), payload, at, at, k as u64)?;
        }
        w.tick(at)?;
    }
    w.finish()?;
    let seconds = start.elapsed().as_secs_f64();
    Ok((seconds, std::fs::metadata(file)?.len()))
}

/// Runs this benchmark and writes its result to `args.out`.
pub fn run(args: &CompressionArgs) -> anyhow::Result<()> {
    let dir = scratch("compression")?;
    let options = [
        ("none", ImageCompression::None),
        ("lz4", ImageCompression::Lz4),
        ("zstd1", ImageCompression::Zstd),
    ];
    let mut rows = serde_json::Map::new();
    let lanes = [
        ("protobuf", Lane::Protobuf),
        ("json", Lane::Json),
        ("video", Lane::Video),
        ("video_rvl", Lane::VideoRvl),
    ];
    for ((kind, noisy), (lane_name, lane)) in [("rendered", false), ("noisy", true)]
        .into_iter()
        .flat_map(|k| lanes.into_iter().map(move |l| (k, l)))
    {
        let (sets, pixels) = frame_sets(lane, args.frames, noisy)?;
        let input: u64 = sets.iter().flatten().map(|(_, _, p)| p.len() as u64).sum();
        let per_set = input as f64 / sets.len() as f64;
        let mut times: Vec<Vec<f64>> = vec![Vec::new(); options.len()];
        let mut sizes = vec![0_u64; options.len()];
        for round in 0..args.rounds.max(1) {
            for k in 0..options.len() {
                let i = (k + round) % options.len();
                let file = dir.join(format!("{}.mcap", options[i].0));
                let (s, bytes) = write(&sets, options[i].1, &file)?;
                times[i].push(s);
                sizes[i] = bytes;
                let _ = std::fs::remove_file(&file);
            }
        }
        let mut by_option = serde_json::Map::new();
        for (i, (name, _)) in options.iter().enumerate() {
            let s = median(&times[i]);
            by_option.insert(
                (*name).into(),
                serde_json::json!({
                    "ms_per_frame_set": s * 1e3 / sets.len() as f64,
                    "input_mb_per_s": input as f64 / 1e6 / s,
                    "file_mb": sizes[i] as f64 / 1e6,
                    "ratio_of_input": sizes[i] as f64 / input as f64,
                    // Of one core: the writer's share of a 30 Hz stream of these frame sets.
                    "core_share_at_30_hz": s / sets.len() as f64 * 30.0,
                }),
            );
        }
        eprintln!(
            "bench compression: {kind} {lane_name}: {}",
            serde_json::Value::Object(by_option.clone())
        );
        let row = serde_json::json!({
            "frame_sets": sets.len(),
            "input_mb": input as f64 / 1e6,
            // On the bus: a frame set's bytes against its pixels'.
            "pixel_bytes_per_set": pixels,
            "bus_bytes_per_set": per_set,
            "bus_over_pixels": per_set / pixels as f64,
            "options": by_option,
        });
        rows.entry(kind)
            .or_insert_with(|| serde_json::json!({}))
            .as_object_mut()
            .map(|m| m.insert(lane_name.into(), row));
    }
    let _ = std::fs::remove_dir_all(&dir);
    let result = serde_json::json!({
        "command": "just bench-compression",
        "cameras": 3,
        "width": 640,
        "height": 480,
        "streams": "rgb8 and 16UC1 depth per camera, as protobuf foxglove.RawImage and as the JSON of older recordings (base64); the video lane: RGB as H.264 foxglove.CompressedVideo (qp 26, a keyframe a second), depth as protobuf foxglove.RawImage; and video_rvl, the lanes a study records now: RGB as H.264 and depth as lossless RVL in foxglove.CompressedImage",
        "rounds": args.rounds,
        "frames": rows,
    });
    write_result(&args.out, &result)
}
