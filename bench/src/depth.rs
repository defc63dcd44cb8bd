//! Lossless 16-bit depth codecs, measured (`just bench-depth`): issue 42 asks for a depth lane
//! whose decoded depth is bit for bit what the camera made, chosen by measured size and CPU.
//! The candidates, on the default study's depth frames (3 cameras at 640 x 480, the fetch-tools
//! scene with a pointing arm, as rendered and with 4 mm of camera noise):
//! - zstd level 1 on the little-endian pixels (what the image lane's chunk compression does);
//! - zstd level 1 on row deltas (each pixel minus its left neighbour, wrapping);
//! - 16-bit grayscale PNG (the png crate, its fast setting);
//! - RVL (Wilson 2017: run lengths of zeros, then zigzag deltas in 3-bit nibble codes), in ROS's
//!   `compressedDepth` framing, encoded by deixis's depth lane (`deixis_video::rvl`) and decoded
//!   by rerun's own decoder (`re_rvl`).
//!
//! Every decoded frame is compared with its original: a codec that is not exact fails the run.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use rand::SeedableRng as _;

use crate::util::{median, write_result};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct DepthArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/depth.json")]
    out: PathBuf,
    /// Frame sets (3 cameras' depth each).
    #[arg(long, default_value_t = 30)]
    frames: usize,
    /// Rounds over the codecs (medians).
    #[arg(long, default_value_t = 3)]
    rounds: usize,
}

/// One depth frame: width, height, millimetres (0 = no reading).
struct Depth {
    width: u32,
    height: u32,
    mm: Vec<u16>,
}

/// The study's depth frames, rendered or with noise added.
fn frames(count: usize, noisy: bool) -> anyhow::Result<Vec<Depth>> {
    let (cameras, renderers) = crate::compression::study_rig()?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut out = Vec::new();
    for k in 0..count {
        let moving = crate::study::pointing_arm(k);
        for (camera, renderer) in cameras.iter().zip(&renderers) {
            let mut mm = renderer.render(&moving).depth_mm;
            if noisy {
                for d in mm.iter_mut().filter(|d| **d > 0) {
                    let n: f64 = deixis_participant::hand::gaussian(&mut rng) * 4.0;
                    *d = (f64::from(*d) + n).round().clamp(1.0, 65535.0) as u16;
                }
            }
            out.push(Depth {
                width: camera.intrinsics.width,
                height: camera.intrinsics.height,
                mm,
            });
        }
    }
    Ok(out)
}

fn le_bytes(mm: &[u16]) -> Vec<u8> {
    mm.iter().flat_map(|d| d.to_le_bytes()).collect()
}

fn from_le(bytes: &[u8]) -> Vec<u16> {
    bytes
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .collect()
}

fn zstd_plain(d: &Depth) -> anyhow::Result<Vec<u8>> {
    Ok(zstd::bulk::compress(&le_bytes(&d.mm), 1)?)
}

fn unzstd_plain(bytes: &[u8], d: &Depth) -> anyhow::Result<Vec<u16>> {
    Ok(from_le(&zstd::bulk::decompress(bytes, d.mm.len() * 2)?))
}

fn zstd_deltas(d: &Depth) -> anyhow::Result<Vec<u8>> {
    let w = d.width as usize;
    let mut deltas = Vec::with_capacity(d.mm.len());
    for row in d.mm.chunks(w) {
        let mut left = 0_u16;
        for &v in row {
            deltas.push(v.wrapping_sub(left));
            left = v;
        }
    }
    Ok(zstd::bulk::compress(&le_bytes(&deltas), 1)?)
}

fn unzstd_deltas(bytes: &[u8], d: &Depth) -> anyhow::Result<Vec<u16>> {
    let w = d.width as usize;
    let mut mm = from_le(&zstd::bulk::decompress(bytes, d.mm.len() * 2)?);
    for row in mm.chunks_mut(w) {
        let mut left = 0_u16;
        for v in row {
            *v = v.wrapping_add(left);
            left = *v;
        }
    }
    Ok(mm)
}

fn png16(d: &Depth) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, d.width, d.height);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Sixteen);
    enc.set_compression(png::Compression::Fast);
    let mut w = enc.write_header()?;
    // PNG's samples are big-endian.
    let be: Vec<u8> = d.mm.iter().flat_map(|v| v.to_be_bytes()).collect();
    w.write_image_data(&be)?;
    w.finish()?;
    Ok(out)
}

fn unpng16(bytes: &[u8]) -> anyhow::Result<Vec<u16>> {
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info()?;
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader.next_frame(&mut buf)?;
    Ok(buf[..info.buffer_size()]
        .chunks_exact(2)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect())
}

/// RVL in ROS's `compressedDepth` framing: deixis's depth lane encoder (deixis-video).
fn rvl(d: &Depth) -> anyhow::Result<Vec<u8>> {
    Ok(deixis_video::rvl::encode(d.width, d.height, &d.mm)?)
}

fn unrvl(bytes: &[u8]) -> anyhow::Result<Vec<u16>> {
    let meta = re_rvl::RosRvlMetadata::parse(bytes).map_err(|e| anyhow::anyhow!("rvl: {e}"))?;
    let depth = re_rvl::decode_rvl_with_quantization(bytes, &meta)
        .map_err(|e| anyhow::anyhow!("rvl: {e}"))?;
    Ok(depth.into_iter().map(|v| v as u16).collect())
}

type Encode = fn(&Depth) -> anyhow::Result<Vec<u8>>;
type Decode = fn(&[u8], &Depth) -> anyhow::Result<Vec<u16>>;

/// The codecs: name, encoder, decoder.
fn codecs() -> [(&'static str, Encode, Decode); 4] {
    [
        ("zstd1", zstd_plain, unzstd_plain),
        ("zstd1_row_deltas", zstd_deltas, unzstd_deltas),
        ("png16_fast", png16, |b, _| unpng16(b)),
        ("rvl", rvl, |b, _| unrvl(b)),
    ]
}

/// Runs this benchmark and writes its result to `args.out`.
pub fn run(args: &DepthArgs) -> anyhow::Result<()> {
    let mut rows = serde_json::Map::new();
    for (kind, noisy) in [("rendered", false), ("noisy", true)] {
        let depth = frames(args.frames, noisy)?;
        let raw: usize = depth.iter().map(|d| d.mm.len() * 2).sum();
        let mut by_codec = serde_json::Map::new();
        for (name, encode, decode) in codecs() {
            let (mut enc_s, mut dec_s, mut bytes) = (Vec::new(), Vec::new(), 0);
            for _ in 0..args.rounds.max(1) {
                let start = Instant::now();
                let encoded: Vec<Vec<u8>> =
                    depth.iter().map(encode).collect::<anyhow::Result<_>>()?;
                enc_s.push(start.elapsed().as_secs_f64());
                let start = Instant::now();
                let decoded: Vec<Vec<u16>> = encoded
                    .iter()
                    .zip(&depth)
                    .map(|(e, d)| decode(e, d))
                    .collect::<anyhow::Result<_>>()?;
                dec_s.push(start.elapsed().as_secs_f64());
                for (back, d) in decoded.iter().zip(&depth) {
                    anyhow::ensure!(back == &d.mm, "{name}: a decoded {kind} frame differs");
                }
                bytes = encoded.iter().map(Vec::len).sum();
            }
            let n = depth.len() as f64;
            by_codec.insert(
                name.into(),
                serde_json::json!({
                    "ratio_of_raw": bytes as f64 / raw as f64,
                    "bytes_per_frame": bytes as f64 / n,
                    "encode_ms_per_frame": median(&enc_s) * 1e3 / n,
                    "decode_ms_per_frame": median(&dec_s) * 1e3 / n,
                    // Of one core: encoding 3 cameras' depth at 30 Hz.
                    "encode_core_share_3_cameras_30_hz": median(&enc_s) / n * 90.0,
                    "exact": true,
                }),
            );
        }
        eprintln!(
            "bench depth: {kind}: {}",
            serde_json::Value::Object(by_codec.clone())
        );
        rows.insert(
            kind.into(),
            serde_json::json!({"frames": depth.len(), "raw_bytes_per_frame": raw / depth.len(), "codecs": by_codec}),
        );
    }
    let result = serde_json::json!({
        "command": "just bench-depth",
        "width": 640,
        "height": 480,
        "rounds": args.rounds,
        "depth": rows,
    });
    write_result(&args.out, &result)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth(width: u32, mm: Vec<u16>) -> Depth {
        Depth {
            width,
            height: mm.len() as u32 / width,
            mm,
        }
    }

    /// The RVL written here reads back through rerun's decoder, exactly, whatever the runs.
    #[test]
    fn rvl_round_trips_through_reruns_decoder() {
        let cases = [
            vec![0, 1200, 1201, 0, 800, 0],
            vec![0; 12],
            vec![65535, 0, 1, 65535, 2, 3],
            (0..64).map(|i| (i * 1031 % 65536) as u16).collect(),
        ];
        for mm in cases {
            let d = depth(2, mm);
            assert_eq!(unrvl(&rvl(&d).unwrap()).unwrap(), d.mm);
        }
    }

    #[test]
    fn every_codec_is_exact() {
        let d = depth(
            4,
            (0..32)
                .map(|i| if i % 5 == 0 { 0 } else { 700 + i })
                .collect(),
        );
        for (name, encode, decode) in codecs() {
            let bytes = encode(&d).unwrap();
            assert_eq!(decode(&bytes, &d).unwrap(), d.mm, "{name}");
        }
    }
}
