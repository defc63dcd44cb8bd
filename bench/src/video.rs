//! The RGB video lane, measured (`just bench-video`): issue 42 asks for a camera's RGB as video,
//! its codec chosen by measured size, quality and CPU on this machine. Every candidate encodes
//! the same 4:2:0 frames (deixis-video's BT.601 conversion of the same RGB), one frame in, one
//! access unit out, a keyframe every 30 frames, no B-frames (what a live lane needs):
//! - deixis's lane: OpenH264 (Cisco's source as the `openh264` crate builds it, no assembly),
//!   Constrained Baseline, one quantiser, one thread, in process;
//! - x264 (`veryfast`, `zerolatency`), SVT-AV1 (preset 10, realtime), libaom (`realtime`,
//!   cpu-used 8, the fastest FFmpeg takes) and rav1e (speed 10, low latency) through FFmpeg (PyPI's imageio-ffmpeg, a
//!   static FFmpeg 9 build), each at a constant quality, their CPU time from FFmpeg's own
//!   `-benchmark` report (user + system) less a copy-only run's (the raw frames' reading).
//!
//! The frames: the default study's scene seen by its 3 cameras at 640 x 480 with the pointing
//! arm sweeping, rendered and with camera-like noise (Gaussian, 3 levels per channel); and a
//! natural image, a slow pan (2 px right and 1 px down a frame) of a 320 x 240 window over
//! scikit-image's astronaut photograph at its own resolution (rendered frames compress
//! unrealistically well). Quality is the mean and the worst per-frame PSNR of the Y plane
//! against the frame encoded; size is against the raw RGB (3 bytes a pixel); CPU times are the
//! medians of 3 rounds.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::Context as _;
use clap::Args;
use deixis_video::{psnr, rgb_to_yuv420, Decoder, Encoder, H264Settings, Yuv420};
use rand::SeedableRng as _;

use crate::util::{scratch, write_result};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct VideoArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/video.json")]
    out: PathBuf,
    /// Frames per camera (the photograph's pan is at most 96).
    #[arg(long, default_value_t = 90)]
    frames: usize,
    /// The Python of the venv `just setup` makes (its imageio-ffmpeg has FFmpeg).
    #[arg(long)]
    python: PathBuf,
    /// scikit-image's astronaut photograph (`just setup` takes it out of the wheel).
    #[arg(long)]
    photo: PathBuf,
    /// Rounds over every codec: CPU times are the medians, sizes and quality the same in each.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
}

/// A clip: its name and its frames' RGB, all one size.
struct Clip {
    key: &'static str,
    name: &'static str,
    width: u32,
    height: u32,
    frames: Vec<Vec<u8>>,
}

fn study_clips(frames: usize) -> anyhow::Result<Vec<Clip>> {
    let (cameras, renderers) = crate::compression::study_rig()?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut rendered = Vec::new();
    let mut noisy = Vec::new();
    for (camera, renderer) in cameras.iter().zip(&renderers).take(3) {
        let _ = camera;
        for k in 0..frames {
            let rgb = renderer.render(&crate::study::pointing_arm(k)).rgb;
            let mut n = rgb.clone();
            for v in &mut n {
                let g: f64 = deixis_participant::hand::gaussian(&mut rng) * 3.0;
                *v = (f64::from(*v) + g).round().clamp(0.0, 255.0) as u8;
            }
            rendered.push(rgb);
            noisy.push(n);
        }
    }
    Ok(vec![
        Clip {
            key: "study_rendered",
            name: "study, rendered (3 cameras, 640 x 480)",
            width: 640,
            height: 480,
            frames: rendered,
        },
        Clip {
            key: "study_noisy",
            name: "study, camera noise (3 cameras, 640 x 480)",
            width: 640,
            height: 480,
            frames: noisy,
        },
    ])
}

fn photo_pan(photo: &Path, frames: usize) -> anyhow::Result<Clip> {
    let file = std::fs::File::open(photo)
        .with_context(|| format!("{} (run `just setup`)", photo.display()))?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info()?;
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader.next_frame(&mut buf)?;
    let channels = info.color_type.samples();
    let (pw, ph) = (info.width as usize, info.height as usize);
    let (w, h) = (320usize, 240usize);
    anyhow::ensure!(
        pw >= w + 2 * frames && ph >= h + frames,
        "{}: {pw} x {ph} is too small for a {frames}-frame pan",
        photo.display()
    );
    let mut out = Vec::with_capacity(frames);
    for k in 0..frames {
        let (x0, y0) = (2 * k, k);
        let mut rgb = Vec::with_capacity(w * h * 3);
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                let i = (y * pw + x) * channels;
                rgb.extend_from_slice(&buf[i..i + 3]);
            }
        }
        out.push(rgb);
    }
    Ok(Clip {
        key: "photo_pan",
        name: "astronaut photograph, slow pan (320 x 240)",
        width: w as u32,
        height: h as u32,
        frames: out,
    })
}

/// A codec through FFmpeg: its name, settings, encoder flags, container and decoder flags.
type Peer = (
    &'static str,
    &'static str,
    Vec<&'static str>,
    &'static str,
    &'static [&'static str],
);

/// One codec's figures on one clip.
struct Figures {
    bytes: u64,
    psnr: Vec<f64>,
    encode_s: f64,
    decode_s: f64,
}

fn summary(codec: &str, settings: &str, clip: &Clip, f: &Figures) -> serde_json::Value {
    let n = clip.frames.len() as f64;
    let raw = n * f64::from(clip.width * clip.height * 3);
    let mean = f.psnr.iter().sum::<f64>() / n;
    let worst = f.psnr.iter().copied().fold(f64::INFINITY, f64::min);
    let percent = 100.0 * f.bytes as f64 / raw;
    println!(
        "{:44} {codec:10} {settings:32} {percent:6.2} % of raw  Y PSNR {mean:5.1} dB (worst {worst:5.1})  encode {:6.2} ms  decode {:5.2} ms a frame",
        clip.name,
        1e3 * f.encode_s / n,
        1e3 * f.decode_s / n
    );
    serde_json::json!({
        "codec": codec,
        "settings": settings,
        "bytes_per_frame": (f.bytes as f64 / n).round(),
        "percent_of_raw_rgb": (percent * 100.0).round() / 100.0,
        "psnr_y_mean_db": (mean * 100.0).round() / 100.0,
        "psnr_y_worst_db": (worst * 100.0).round() / 100.0,
        "encode_cpu_ms_per_frame": (1e5 * f.encode_s / n).round() / 100.0,
        "decode_cpu_ms_per_frame": (1e5 * f.decode_s / n).round() / 100.0,
        "meets_5_percent_at_38_db": percent <= 5.0 && mean >= 38.0,
    })
}

/// The runs' median encode and decode times; the bytes and quality of the first (every run
/// encodes the same frames with the same settings).
fn median_of(mut runs: Vec<Figures>) -> Figures {
    let encode: Vec<f64> = runs.iter().map(|r| r.encode_s).collect();
    let decode: Vec<f64> = runs.iter().map(|r| r.decode_s).collect();
    let mut first = runs.swap_remove(0);
    first.encode_s = crate::util::median(&encode);
    first.decode_s = crate::util::median(&decode);
    first
}

/// deixis's lane, in process: each camera's frames through its own encoder (a keyframe every
/// 30 frames), then decoded.
fn deixis_lane(clip: &Clip, sources: &[Yuv420], qp: u8, per_camera: usize) -> Figures {
    let settings = H264Settings {
        keyframe_interval: 30,
        qp,
    };
    let mut units = Vec::with_capacity(clip.frames.len());
    let started = Instant::now();
    for camera in clip.frames.chunks(per_camera) {
        let mut encoder = Encoder::new(clip.width, clip.height, settings).expect("encoder");
        for rgb in camera {
            units.push(encoder.encode(rgb).expect("encode").data);
        }
    }
    let encode_s = started.elapsed().as_secs_f64();
    let mut psnrs = Vec::new();
    let started = Instant::now();
    let mut decoded = Vec::with_capacity(units.len());
    for camera in units.chunks(per_camera) {
        let mut decoder = Decoder::new().expect("decoder");
        for unit in camera {
            decoded.push(decoder.decode_yuv(unit).expect("decode"));
        }
    }
    let decode_s = started.elapsed().as_secs_f64();
    for (d, s) in decoded.iter().zip(sources) {
        psnrs.push(psnr(&s.y, &d.y));
    }
    Figures {
        bytes: units.iter().map(|u| u.len() as u64).sum(),
        psnr: psnrs,
        encode_s,
        decode_s,
    }
}

/// User + system seconds FFmpeg reports with `-benchmark`.
fn ffmpeg_cpu(stderr: &str) -> Option<f64> {
    let line = stderr.lines().rev().find(|l| l.contains("bench: utime="))?;
    let field = |name: &str| -> Option<f64> {
        let rest = line.split(name).nth(1)?;
        rest.trim_start_matches('=')
            .split('s')
            .next()?
            .trim()
            .parse()
            .ok()
    };
    Some(field("utime")? + field("stime")?)
}

fn run_ffmpeg(ffmpeg: &Path, args: &[String]) -> anyhow::Result<f64> {
    let out = Command::new(ffmpeg)
        .args([
            "-hide_banner",
            "-nostdin",
            "-nostats",
            // Its -benchmark line is printed at info level.
            "-loglevel",
            "info",
            "-benchmark",
        ])
        .args(args)
        .output()
        .with_context(|| format!("cannot run {}", ffmpeg.display()))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    anyhow::ensure!(out.status.success(), "ffmpeg {}: {stderr}", args.join(" "));
    ffmpeg_cpu(&stderr).ok_or_else(|| anyhow::anyhow!("ffmpeg printed no benchmark line"))
}

/// A codec through FFmpeg: each camera's frames encoded as one stream, decoded back to raw
/// 4:2:0. CPU less that of copying the same raw frames.
#[allow(clippy::too_many_arguments)]
fn ffmpeg_lane(
    ffmpeg: &Path,
    dir: &Path,
    clip: &Clip,
    sources: &[Yuv420],
    per_camera: usize,
    format: &str,
    encoder_args: &[&str],
    decoder: &[&str],
) -> anyhow::Result<Figures> {
    let size = format!("{}x{}", clip.width, clip.height);
    let (mut bytes, mut encode_s, mut decode_s) = (0u64, 0.0, 0.0);
    let mut psnrs = Vec::new();
    for (c, camera) in sources.chunks(per_camera).enumerate() {
        let raw = dir.join(format!("c{c}.yuv"));
        let mut planes = Vec::new();
        for f in camera {
            planes.extend_from_slice(&f.y);
            planes.extend_from_slice(&f.u);
            planes.extend_from_slice(&f.v);
        }
        std::fs::write(&raw, &planes)?;
        let input: Vec<String> = [
            "-f", "rawvideo", "-pix_fmt", "yuv420p", "-s", &size, "-r", "30", "-i",
        ]
        .iter()
        .map(|s| (*s).to_string())
        .chain([raw.display().to_string()])
        .collect();
        let copy = dir.join("copy.yuv");
        let mut args = input.clone();
        args.extend(["-f", "rawvideo", "-y"].map(String::from));
        args.push(copy.display().to_string());
        let baseline = run_ffmpeg(ffmpeg, &args)?;
        let stream = dir.join(format!("c{c}.{format}"));
        let mut args = input.clone();
        args.extend(encoder_args.iter().map(|s| (*s).to_string()));
        args.extend(["-f", format, "-y"].map(String::from));
        args.push(stream.display().to_string());
        encode_s += (run_ffmpeg(ffmpeg, &args)? - baseline).max(0.0);
        bytes += std::fs::metadata(&stream)?.len();
        let decoded = dir.join(format!("c{c}.out.yuv"));
        let mut args: Vec<String> = decoder.iter().map(|s| (*s).to_string()).collect();
        args.extend(["-i".to_string(), stream.display().to_string()]);
        args.extend(["-f", "rawvideo", "-pix_fmt", "yuv420p", "-y"].map(String::from));
        args.push(decoded.display().to_string());
        decode_s += (run_ffmpeg(ffmpeg, &args)? - baseline).max(0.0);
        let out = std::fs::read(&decoded)?;
        let plane = (clip.width * clip.height) as usize;
        let picture = plane * 3 / 2;
        anyhow::ensure!(
            out.len() == picture * camera.len(),
            "{format}: {} bytes decoded, {} frames expected",
            out.len(),
            camera.len()
        );
        for (f, d) in camera.iter().zip(out.chunks(picture)) {
            psnrs.push(psnr(&f.y, &d[..plane]));
        }
    }
    Ok(Figures {
        bytes,
        psnr: psnrs,
        encode_s,
        decode_s,
    })
}

/// Runs the benchmark.
pub fn run(args: &VideoArgs) -> anyhow::Result<()> {
    let out = Command::new(&args.python)
        .args([
            "-c",
            "import imageio_ffmpeg; print(imageio_ffmpeg.get_ffmpeg_exe())",
        ])
        .output()
        .with_context(|| format!("cannot run {}", args.python.display()))?;
    anyhow::ensure!(
        out.status.success(),
        "no imageio-ffmpeg in {} (run `just setup`)",
        args.python.display()
    );
    let ffmpeg = PathBuf::from(String::from_utf8(out.stdout)?.trim());
    let version = Command::new(&ffmpeg).arg("-version").output()?;
    let version = String::from_utf8_lossy(&version.stdout)
        .lines()
        .next()
        .unwrap_or_default()
        .to_string();
    let dir = scratch("video")?;
    let mut clips = study_clips(args.frames)?;
    clips.push(photo_pan(&args.photo, args.frames.min(96))?);
    let mut results = serde_json::Map::new();
    for clip in &clips {
        let per_camera = if clip.frames.len() > args.frames {
            args.frames
        } else {
            clip.frames.len()
        };
        let sources: Vec<Yuv420> = clip
            .frames
            .iter()
            .map(|f| rgb_to_yuv420(f, clip.width, clip.height).expect("even size"))
            .collect();
        let mut rows = serde_json::Map::new();
        for qp in [22u8, 26, 30] {
            let runs: Vec<Figures> = (0..args.rounds.max(1))
                .map(|_| deixis_lane(clip, &sources, qp, per_camera))
                .collect();
            let f = median_of(runs);
            rows.insert(
                format!("openh264_qp{qp}"),
                summary("openh264", &format!("deixis lane, qp {qp}"), clip, &f),
            );
        }
        let gop = ["-g", "30", "-threads", "1"];
        let peers: [Peer; 4] = [
            (
                "x264",
                "veryfast, zerolatency, crf 23",
                vec![
                    "-c:v",
                    "libx264",
                    "-preset",
                    "veryfast",
                    "-tune",
                    "zerolatency",
                    "-crf",
                    "23",
                    "-bf",
                    "0",
                ],
                "h264",
                &["-c:v", "h264", "-threads", "1"],
            ),
            (
                "svt-av1",
                "preset 10, crf 35",
                vec!["-c:v", "libsvtav1", "-preset", "10", "-crf", "35"],
                "ivf",
                &["-c:v", "libdav1d", "-threads", "1"],
            ),
            (
                "libaom",
                "realtime, cpu-used 8, crf 35",
                vec![
                    "-c:v",
                    "libaom-av1",
                    "-usage",
                    "realtime",
                    "-cpu-used",
                    "8",
                    "-crf",
                    "35",
                ],
                "ivf",
                &["-c:v", "libdav1d", "-threads", "1"],
            ),
            (
                "rav1e",
                "speed 10, low latency, qp 100",
                vec![
                    "-c:v",
                    "librav1e",
                    "-speed",
                    "10",
                    "-qp",
                    "100",
                    "-rav1e-params",
                    "low_latency=true",
                ],
                "ivf",
                &["-c:v", "libdav1d", "-threads", "1"],
            ),
        ];
        for (codec, settings, encoder, format, decoder) in peers {
            let mut e = encoder.clone();
            e.extend_from_slice(&gop);
            let runs: anyhow::Result<Vec<Figures>> = (0..args.rounds.max(1))
                .map(|_| {
                    ffmpeg_lane(
                        &ffmpeg, &dir, clip, &sources, per_camera, format, &e, decoder,
                    )
                })
                .collect();
            match runs.map(median_of) {
                Ok(f) => {
                    rows.insert(codec.replace('-', "_"), summary(codec, settings, clip, &f));
                }
                Err(err) => {
                    rows.insert(
                        codec.replace('-', "_"),
                        serde_json::json!({
                            "codec": codec, "settings": settings, "error": err.to_string(),
                        }),
                    );
                }
            }
        }
        results.insert(
            clip.key.to_string(),
            serde_json::json!({
                "clip": clip.name,
                "width": clip.width,
                "height": clip.height,
                "frames": clip.frames.len(),
                "codecs": rows,
            }),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    write_result(
        &args.out,
        &serde_json::json!({
            "benchmark": "video",
            "command": "just bench-video",
            "openh264": deixis_video::openh264_version(),
            "ffmpeg": version,
            "keyframe_interval_frames": 30,
            "clips": results,
        }),
    )
}
