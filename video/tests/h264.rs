//! The H.264 lane's contract: keyframes where the settings say (with SPS and PPS), the same
//! bytes and pixels on every run, the quality it claims, one fixed colour matrix, and decoded
//! planes equal to an independent decoder's (ffmpeg's own H.264 decoder, from PyPI's
//! imageio-ffmpeg that `just setup` installs), whatever its thread count.

use std::path::PathBuf;
use std::process::Command;

use deixis_video::{
    is_keyframe, nal_types, psnr, rgb_to_yuv420, yuv420_to_rgb, Decoder, Encoder, H264Settings,
    VideoError, Yuv420,
};

/// A camera-like frame: a shaded wall, a moving disc, and per-pixel sensor noise from a fixed
/// generator (xorshift), so the test needs no image files.
fn frame(w: u32, h: u32, t: u32, seed: &mut u64) -> Vec<u8> {
    let (w, h) = (w as usize, h as usize);
    let mut rgb = vec![0u8; w * h * 3];
    let cx = (w / 4 + (t as usize * 3) % (w / 2)) as f64;
    let cy = (h / 2) as f64;
    let r2 = (h as f64 * 0.15).powi(2);
    for y in 0..h {
        for x in 0..w {
            *seed ^= *seed << 13;
            *seed ^= *seed >> 7;
            *seed ^= *seed << 17;
            let n = (*seed >> 61) as u8;
            let inside = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) < r2;
            let px = if inside {
                [210, 160, 130]
            } else {
                [
                    (60 + y * 120 / h) as u8,
                    (80 + x * 100 / w) as u8,
                    (90 + (x / 40 + y / 40) % 2 * 40) as u8,
                ]
            };
            let i = (y * w + x) * 3;
            for c in 0..3 {
                rgb[i + c] = px[c].saturating_add(n);
            }
        }
    }
    rgb
}

fn clip(w: u32, h: u32, frames: u32) -> Vec<Vec<u8>> {
    let mut seed = 0x9e37_79b9_7f4a_7c15;
    (0..frames).map(|t| frame(w, h, t, &mut seed)).collect()
}

fn encode(frames: &[Vec<u8>], w: u32, h: u32, settings: H264Settings) -> Vec<Vec<u8>> {
    let mut encoder = Encoder::new(w, h, settings).unwrap();
    frames
        .iter()
        .map(|f| encoder.encode(f).unwrap().data)
        .collect()
}

const SETTINGS: H264Settings = H264Settings {
    keyframe_interval: 10,
    qp: deixis_video::DEFAULT_QP,
};

#[test]
fn an_idr_frame_with_sps_and_pps_every_interval_and_nowhere_else() {
    let frames = clip(160, 120, 25);
    let mut encoder = Encoder::new(160, 120, SETTINGS).unwrap();
    for (i, f) in frames.iter().enumerate() {
        let out = encoder.encode(f).unwrap();
        let types = nal_types(&out.data);
        let expect_key = i % 10 == 0;
        assert_eq!(out.keyframe, expect_key, "frame {i}");
        assert_eq!(is_keyframe(&out.data), expect_key, "frame {i}: {types:?}");
        if expect_key {
            // SPS, PPS, then the IDR slice: what rerun's VideoStream needs on every keyframe.
            assert_eq!(types, vec![7, 8, 5], "frame {i}");
        } else {
            assert_eq!(types, vec![1], "frame {i}");
        }
        assert_eq!(&out.data[..4], &[0, 0, 0, 1], "Annex B start code");
    }
}

#[test]
fn the_same_frames_encode_to_the_same_bytes_and_decode_to_the_same_pixels() {
    let frames = clip(160, 120, 12);
    let a = encode(&frames, 160, 120, SETTINGS);
    let b = encode(&frames, 160, 120, SETTINGS);
    assert_eq!(a, b);
    let decode = |units: &[Vec<u8>]| -> Vec<Vec<u8>> {
        let mut d = Decoder::new().unwrap();
        units.iter().map(|u| d.decode(u).unwrap().2).collect()
    };
    assert_eq!(decode(&a), decode(&a));
    // A second decoder started at the second keyframe sees that group's frames as the first did.
    let whole = decode(&a);
    let late = decode(&a[10..]);
    assert_eq!(&whole[10..], &late[..]);
}

#[test]
fn the_default_quantiser_keeps_the_claimed_quality_and_size() {
    let (w, h) = (320, 240);
    let frames = clip(w, h, 30);
    let units = encode(&frames, w, h, H264Settings::for_rate(30.0));
    let mut decoder = Decoder::new().unwrap();
    let mut bytes = 0usize;
    for (unit, rgb) in units.iter().zip(&frames) {
        bytes += unit.len();
        let decoded = decoder.decode_yuv(unit).unwrap();
        let source = rgb_to_yuv420(rgb, w, h).unwrap();
        let db = psnr(&source.y, &decoded.y);
        assert!(db >= 38.0, "Y PSNR {db:.1} dB");
    }
    let raw = frames.len() * (w * h * 3) as usize;
    let ratio = bytes as f64 / raw as f64;
    assert!(ratio <= 0.05, "{:.2} % of raw", ratio * 100.0);
    // A coarser quantiser writes fewer bytes: the setting reaches the encoder.
    let coarse = encode(
        &frames,
        w,
        h,
        H264Settings {
            qp: 40,
            ..H264Settings::for_rate(30.0)
        },
    );
    let coarse: usize = coarse.iter().map(Vec::len).sum();
    assert!(coarse < bytes / 2, "qp 40: {coarse} bytes, qp 26: {bytes}");
}

#[test]
fn one_fixed_colour_matrix() {
    // BT.601 limited range: white and black at 235 and 16, no colour at 128.
    let yuv = rgb_to_yuv420(&[255; 12], 2, 2).unwrap();
    assert_eq!((yuv.y[0], yuv.u[0], yuv.v[0]), (235, 128, 128));
    let yuv = rgb_to_yuv420(&[0; 12], 2, 2).unwrap();
    assert_eq!((yuv.y[0], yuv.u[0], yuv.v[0]), (16, 128, 128));
    // Saturated red: Y 82, Cb 90, Cr 240 (the standard's table).
    let red: Vec<u8> = [255, 0, 0].repeat(4);
    let yuv = rgb_to_yuv420(&red, 2, 2).unwrap();
    assert_eq!((yuv.y[0], yuv.u[0], yuv.v[0]), (82, 90, 240));
    assert_eq!(yuv420_to_rgb(&yuv), [[255, 1, 0]; 4].concat());
    // A grey ramp comes back within one level.
    let ramp: Vec<u8> = (0..=255u8).flat_map(|v| [v, v, v, v, v, v]).collect();
    let yuv = rgb_to_yuv420(&ramp, 2, 256).unwrap();
    let back = yuv420_to_rgb(&yuv);
    for (a, b) in ramp.iter().zip(&back) {
        assert!(a.abs_diff(*b) <= 1, "{a} came back {b}");
    }
}

#[test]
fn sizes_the_lane_cannot_carry_are_refused_with_the_reason() {
    let err = |r: Result<Encoder, VideoError>| r.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err(Encoder::new(321, 240, SETTINGS)).contains("even width and height"));
    assert!(err(Encoder::new(0, 240, SETTINGS)).contains("no pixels"));
    assert!(err(Encoder::new(16, 12, SETTINGS)).contains("at least 16 x 16"));
    assert!(err(Encoder::new(4000, 240, SETTINGS)).contains("3840"));
    let mut encoder = Encoder::new(16, 16, SETTINGS).unwrap();
    let e = encoder.encode(&[0; 10]).unwrap_err().to_string();
    assert!(
        e.contains("10 bytes of RGB for a 16 x 16 frame (want 768)"),
        "{e}"
    );
    // Garbage is an error, not a panic.
    let mut decoder = Decoder::new().unwrap();
    let e = decoder
        .decode(&[0, 0, 0, 1, 0x65, 1, 2, 3])
        .unwrap_err()
        .to_string();
    // In words, not the wrapper's debug text.
    assert!(
        e.starts_with("openh264: ") && !e.contains("Backtraces"),
        "{e}"
    );
    assert!(decoder.decode(&[]).is_err());
}

#[test]
fn a_thumbnail_and_a_full_hd_camera_both_encode_and_decode() {
    for (w, h) in [(16, 16), (64, 48), (1920, 1080)] {
        let frames = clip(w, h, 2);
        let units = encode(&frames, w, h, SETTINGS);
        let mut decoder = Decoder::new().unwrap();
        for unit in &units {
            let (dw, dh, rgb) = decoder.decode(unit).unwrap();
            assert_eq!((dw, dh, rgb.len()), (w, h, (w * h * 3) as usize));
        }
    }
}

/// ffmpeg from the venv's imageio-ffmpeg (a static build of FFmpeg 9).
fn ffmpeg() -> PathBuf {
    let python = std::env::var_os("DEIXIS_PYTHON").map_or_else(
        || {
            PathBuf::from(std::env::var_os("HOME").unwrap_or_default())
                .join(".cache/deixis/venv/bin/python")
        },
        PathBuf::from,
    );
    let out = Command::new(&python)
        .args([
            "-c",
            "import imageio_ffmpeg; print(imageio_ffmpeg.get_ffmpeg_exe())",
        ])
        .output()
        .unwrap_or_else(|e| panic!("{}: {e} (run `just setup`)", python.display()));
    assert!(
        out.status.success(),
        "imageio-ffmpeg is not in {} (run `just setup`): {}",
        python.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    PathBuf::from(String::from_utf8(out.stdout).unwrap().trim())
}

#[test]
fn ffmpeg_decodes_the_same_planes_at_any_thread_count() {
    let (w, h) = (320, 240);
    let frames = clip(w, h, 24);
    let units = encode(&frames, w, h, SETTINGS);
    let mut ours: Vec<Yuv420> = Vec::new();
    let mut decoder = Decoder::new().unwrap();
    for unit in &units {
        ours.push(decoder.decode_yuv(unit).unwrap());
    }
    let dir = tempfile::tempdir().unwrap();
    let stream = dir.path().join("camera.h264");
    std::fs::write(&stream, units.concat()).unwrap();
    let ffmpeg = ffmpeg();
    for threads in ["1", "2", "4"] {
        let out = dir.path().join(format!("decoded-{threads}.yuv"));
        let status = Command::new(&ffmpeg)
            .args([
                "-hide_banner",
                "-loglevel",
                "error",
                "-threads",
                threads,
                "-f",
                "h264",
            ])
            .arg("-i")
            .arg(&stream)
            .args(["-f", "rawvideo", "-pix_fmt", "yuv420p", "-y"])
            .arg(&out)
            .status()
            .unwrap();
        assert!(status.success());
        let theirs = std::fs::read(&out).unwrap();
        let plane = (w * h) as usize;
        let picture = plane * 3 / 2;
        assert_eq!(
            theirs.len(),
            picture * ours.len(),
            "{threads} threads: frame count"
        );
        for (i, (a, b)) in ours.iter().zip(theirs.chunks(picture)).enumerate() {
            assert!(a.y == b[..plane], "{threads} threads: frame {i} Y differs");
            assert!(
                a.u == b[plane..plane * 5 / 4],
                "{threads} threads: frame {i} Cb differs"
            );
            assert!(
                a.v == b[plane * 5 / 4..],
                "{threads} threads: frame {i} Cr differs"
            );
        }
    }
    // A stream with B-frames (x264's Main profile) gives its pictures out of order: refused,
    // naming the profile, rather than shown as the wrong frames.
    let raw = dir.path().join("frames.yuv");
    let mut planes = Vec::new();
    for f in &frames {
        let yuv = rgb_to_yuv420(f, w, h).unwrap();
        planes.extend_from_slice(&yuv.y);
        planes.extend_from_slice(&yuv.u);
        planes.extend_from_slice(&yuv.v);
    }
    std::fs::write(&raw, planes).unwrap();
    let main = dir.path().join("main.h264");
    let status = Command::new(&ffmpeg)
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "yuv420p",
        ])
        .args(["-s", "320x240", "-i"])
        .arg(&raw)
        .args([
            "-c:v",
            "libx264",
            "-profile:v",
            "main",
            "-bf",
            "2",
            "-g",
            "4",
            "-f",
            "h264",
            "-y",
        ])
        .arg(&main)
        .status()
        .unwrap();
    assert!(status.success());
    let main = std::fs::read(&main).unwrap();
    assert_eq!(deixis_video::sps_profile(&main), Some(77));
    assert_eq!(deixis_video::sps_profile(&units[0]), Some(66));
    let frame = deixis_schemas::CompressedVideo {
        envelope: deixis_schemas::Envelope::default(),
        timestamp: deixis_schemas::FoxgloveTime::default(),
        frame_id: "camera_0".into(),
        data: main,
        format: "h264".into(),
        intrinsics: deixis_schemas::Intrinsics::default(),
    };
    let e = deixis_video::VideoFrames::new()
        .push("0", &frame)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("H.264 profile 77") && e.contains("no B-frames"),
        "{e}"
    );
    // ffmpeg reads the colour description the SPS carries.
    let probe = Command::new(&ffmpeg)
        .args(["-hide_banner", "-f", "h264", "-i"])
        .arg(&stream)
        .output()
        .unwrap();
    let info = String::from_utf8_lossy(&probe.stderr);
    assert!(
        info.contains("yuv420p(tv, smpte170m") && info.contains("Constrained Baseline"),
        "{info}"
    );
}
