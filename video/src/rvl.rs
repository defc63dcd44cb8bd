//! The depth lane: 16-bit depth as RVL (Wilson, "Fast Lossless Depth Image Compression", ISS
//! 2017) in ROS's `compressedDepth` framing, the form rerun's `EncodedDepthImage` and ROS's
//! `compressed_depth_image_transport` read. Lossless: the decoded millimetres are the camera's,
//! bit for bit (`just bench-depth` chose it: 22.5 % of raw on the study's noisy depth at 0.12
//! of a core for three cameras at 30 Hz).
//!
//! The bytes: a 12-byte config header (format 0 and two quantisation floats, both zero for
//! 16UC1), the width and height as little-endian `u32`, then the nibble stream: for each run,
//! the count of zeros (no reading) and of non-zeros, then each non-zero as the zigzag of its
//! difference from the previous non-zero, every number in 3-bit groups with a continue bit, eight
//! nibbles to a little-endian 32-bit word, the first in its top bits.

use deixis_schemas::{
    CameraImage, CompressedImage, Envelope, FoxgloveTime, Intrinsics, DEPTH_ENCODING, RVL_FORMAT,
};

use crate::VideoError;

/// The config header and the resolution.
const HEADER: usize = 20;
/// The largest frame the lane takes (a 4K camera's pixels).
const MAX_PIXELS: u64 = 3840 * 2160;

/// RVL's nibble writer.
struct Nibbles {
    out: Vec<u8>,
    word: u32,
    count: u32,
}

impl Nibbles {
    fn push(&mut self, nibble: u32) {
        self.word = (self.word << 4) | nibble;
        self.count += 1;
        if self.count == 8 {
            self.out.extend_from_slice(&self.word.to_le_bytes());
            self.word = 0;
            self.count = 0;
        }
    }

    fn vle(&mut self, mut value: u32) {
        loop {
            let low = value & 0x7;
            value >>= 3;
            if value == 0 {
                self.push(low);
                return;
            }
            self.push(low | 0x8);
        }
    }

    fn finish(mut self) -> Vec<u8> {
        if self.count > 0 {
            self.word <<= 4 * (8 - self.count);
            self.out.extend_from_slice(&self.word.to_le_bytes());
        }
        self.out
    }
}

/// Checks a depth frame's size: at least one pixel, at most 3840 x 2160.
fn check_size(width: u32, height: u32) -> Result<usize, VideoError> {
    let pixels = u64::from(width) * u64::from(height);
    if pixels == 0 {
        return Err(VideoError::Size {
            width,
            height,
            why: "a depth frame has at least one pixel",
        });
    }
    if pixels > MAX_PIXELS {
        return Err(VideoError::Size {
            width,
            height,
            why: "the depth lane takes at most 3840 x 2160",
        });
    }
    Ok(pixels as usize)
}

/// RVL bytes of a `width` x `height` frame of millimetres (0 = no reading), row by row.
pub fn encode(width: u32, height: u32, mm: &[u16]) -> Result<Vec<u8>, VideoError> {
    let pixels = check_size(width, height)?;
    if mm.len() != pixels {
        return Err(VideoError::Pixels {
            width,
            height,
            got: mm.len() * 2,
            want: pixels * 2,
        });
    }
    let mut out = Vec::with_capacity(HEADER + pixels / 2);
    out.extend_from_slice(&0_i32.to_le_bytes());
    out.extend_from_slice(&0_f32.to_le_bytes());
    out.extend_from_slice(&0_f32.to_le_bytes());
    out.extend_from_slice(&width.to_le_bytes());
    out.extend_from_slice(&height.to_le_bytes());
    let mut nibbles = Nibbles {
        out,
        word: 0,
        count: 0,
    };
    let (mut i, mut previous) = (0, 0_i32);
    while i < mm.len() {
        let zeros = mm[i..].iter().take_while(|v| **v == 0).count();
        i += zeros;
        let nonzeros = mm[i..].iter().take_while(|v| **v != 0).count();
        nibbles.vle(zeros as u32);
        nibbles.vle(nonzeros as u32);
        for &v in &mm[i..i + nonzeros] {
            let delta = i32::from(v) - previous;
            previous = i32::from(v);
            // Zigzag: small differences of either sign to small codes.
            nibbles.vle(((delta << 1) ^ (delta >> 31)) as u32);
        }
        i += nonzeros;
    }
    Ok(nibbles.finish())
}

/// A decoded depth frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Depth {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Millimetres, row by row (0 = no reading).
    pub mm: Vec<u16>,
}

/// RVL's nibble reader over the stream after the header.
struct Reader<'a> {
    words: std::slice::ChunksExact<'a, u8>,
    word: u32,
    left: u32,
    used: usize,
}

impl Reader<'_> {
    fn nibble(&mut self) -> Result<u32, VideoError> {
        if self.left == 0 {
            let Some(word) = self.words.next() else {
                return Err(bad("the stream ends before the last pixel"));
            };
            self.word = u32::from_le_bytes([word[0], word[1], word[2], word[3]]);
            self.left = 8;
            self.used += 1;
        }
        self.left -= 1;
        Ok((self.word >> (4 * self.left)) & 0xf)
    }

    fn vle(&mut self) -> Result<u32, VideoError> {
        let mut value = 0_u32;
        // A u32 takes at most 11 groups of three bits; a longer number is not RVL's.
        for group in 0..11 {
            let nibble = self.nibble()?;
            value |= (nibble & 0x7) << (3 * group);
            if nibble & 0x8 == 0 {
                return Ok(value);
            }
        }
        Err(bad("a number longer than 32 bits"))
    }
}

fn bad(why: &str) -> VideoError {
    VideoError::Stream(format!("RVL depth: {why}"))
}

/// A frame from RVL bytes, refused with the reason when the bytes are not exactly one frame of
/// this lane: a header other than 16UC1's, a size of no pixels or past 3840 x 2160, runs past
/// the last pixel, an empty run, a value outside 1 to 65535 in a run of readings, a stream that
/// ends early or bytes after the stream's last word.
pub fn decode(bytes: &[u8]) -> Result<Depth, VideoError> {
    if bytes.len() < HEADER {
        return Err(bad(&format!(
            "{} bytes, shorter than the {HEADER}-byte header",
            bytes.len()
        )));
    }
    let word = |at: usize| [bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]];
    let format = i32::from_le_bytes(word(0));
    let (a, b) = (f32::from_le_bytes(word(4)), f32::from_le_bytes(word(8)));
    if format != 0 || a != 0.0 || b != 0.0 {
        return Err(bad(&format!(
            "config header (format {format}, quantisation {a}, {b}) is not 16UC1's (0, 0, 0)"
        )));
    }
    let (width, height) = (u32::from_le_bytes(word(12)), u32::from_le_bytes(word(16)));
    let pixels = check_size(width, height)?;
    let stream = &bytes[HEADER..];
    if !stream.len().is_multiple_of(4) {
        return Err(bad(&format!(
            "a stream of {} bytes, not whole 32-bit words",
            stream.len()
        )));
    }
    let mut reader = Reader {
        words: stream.chunks_exact(4),
        word: 0,
        left: 0,
        used: 0,
    };
    let mut mm = Vec::with_capacity(pixels);
    let mut previous = 0_i32;
    while mm.len() < pixels {
        let left = pixels - mm.len();
        let zeros = reader.vle()? as usize;
        if zeros > left {
            return Err(bad(&format!("{zeros} empty pixels where {left} are left")));
        }
        mm.resize(mm.len() + zeros, 0);
        let nonzeros = reader.vle()? as usize;
        if nonzeros > left - zeros {
            return Err(bad(&format!(
                "{nonzeros} readings where {} pixels are left",
                left - zeros
            )));
        }
        if zeros == 0 && nonzeros == 0 {
            return Err(bad("an empty run"));
        }
        for _ in 0..nonzeros {
            let zigzag = reader.vle()?;
            let delta = (zigzag >> 1) as i32 ^ -((zigzag & 1) as i32);
            let value = previous.wrapping_add(delta);
            if !(1..=i32::from(u16::MAX)).contains(&value) {
                return Err(bad(&format!(
                    "a reading of {value} (a run's readings are 1 to 65535 mm)"
                )));
            }
            mm.push(value as u16);
            previous = value;
        }
    }
    if reader.used * 4 != stream.len() {
        return Err(bad(&format!(
            "{} bytes after the last pixel's word",
            stream.len() - reader.used * 4
        )));
    }
    Ok(Depth { width, height, mm })
}

/// A `16UC1` depth image as an RVL `CompressedImage` with the same stamp, frame and intrinsics
/// (envelope left for the runtime).
pub fn compress(image: &CameraImage) -> Result<CompressedImage, VideoError> {
    if image.encoding != DEPTH_ENCODING {
        return Err(VideoError::Stream(format!(
            "a depth frame in {:?}, not {DEPTH_ENCODING}",
            image.encoding
        )));
    }
    image.check_pixels().map_err(VideoError::Stream)?;
    let row = image.width as usize * 2;
    let mm: Vec<u16> = image
        .data
        .chunks_exact(image.step as usize)
        .flat_map(|r| r[..row].chunks_exact(2))
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .collect();
    Ok(CompressedImage {
        envelope: Envelope::default(),
        timestamp: image.timestamp,
        frame_id: image.frame_id.clone(),
        format: RVL_FORMAT.to_string(),
        data: encode(image.width, image.height, &mm)?,
        intrinsics: image.intrinsics,
    })
}

/// A depth frame from its millimetres, as an RVL `CompressedImage` (what the publishers send).
pub fn compressed(
    stamp_ns: u64,
    frame_id: &str,
    intrinsics: Intrinsics,
    mm: &[u16],
) -> Result<CompressedImage, VideoError> {
    Ok(CompressedImage {
        envelope: Envelope::default(),
        timestamp: FoxgloveTime::from_ns(stamp_ns),
        frame_id: frame_id.to_string(),
        format: RVL_FORMAT.to_string(),
        data: encode(intrinsics.width, intrinsics.height, mm)?,
        intrinsics,
    })
}

/// An RVL `CompressedImage` as the `16UC1` image it was (its envelope kept), refused when its
/// format is not RVL's, its bytes do not decode, or their size is not its intrinsics' size.
pub fn decompress(frame: &CompressedImage) -> Result<CameraImage, VideoError> {
    if frame.format != RVL_FORMAT {
        return Err(VideoError::Stream(format!(
            "compressed depth in format {:?}, not {RVL_FORMAT:?}",
            frame.format
        )));
    }
    let depth = decode(&frame.data)?;
    let k = frame.intrinsics;
    if (depth.width, depth.height) != (k.width, k.height) {
        return Err(bad(&format!(
            "a {} x {} frame from a {} x {} camera",
            depth.width, depth.height, k.width, k.height
        )));
    }
    let mut data = Vec::with_capacity(depth.mm.len() * 2);
    for v in &depth.mm {
        data.extend_from_slice(&v.to_le_bytes());
    }
    Ok(CameraImage {
        envelope: frame.envelope.clone(),
        timestamp: frame.timestamp,
        frame_id: frame.frame_id.clone(),
        width: depth.width,
        height: depth.height,
        encoding: DEPTH_ENCODING.to_string(),
        step: depth.width * 2,
        data,
        intrinsics: k,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(width: u32, height: u32, mm: &[u16]) -> Vec<u8> {
        let bytes = encode(width, height, mm).unwrap();
        let depth = decode(&bytes).unwrap();
        assert_eq!((depth.width, depth.height), (width, height));
        assert_eq!(depth.mm, mm);
        bytes
    }

    #[test]
    fn every_value_and_run_comes_back_exactly() {
        // Extremes of value and difference, runs of readings and of holes at both ends.
        let mm = [
            0, 0, 1, 65535, 1, 0, 65535, 65535, 300, 301, 299, 0, 0, 0, 7, 0,
        ];
        round_trip(4, 4, &mm);
        round_trip(16, 1, &mm);
        round_trip(1, 1, &[0]);
        round_trip(1, 1, &[65535]);
        // A word boundary at the very end, and one nibble into a word.
        for n in 1..40_u32 {
            let mm: Vec<u16> = (0..n).map(|i| (i * 977 % 4000) as u16).collect();
            round_trip(n, 1, &mm);
        }
    }

    #[test]
    fn a_smooth_surface_costs_about_a_nibble_a_pixel() {
        let (w, h) = (64_u32, 48_u32);
        let mm: Vec<u16> = (0..w * h).map(|i| 1000 + (i % w) as u16).collect();
        let bytes = round_trip(w, h, &mm);
        assert!(bytes.len() < (w * h) as usize, "{} bytes", bytes.len());
    }

    #[test]
    fn hostile_bytes_are_refused_with_the_reason() {
        let good = encode(4, 2, &[1, 2, 0, 0, 5, 6, 7, 8]).unwrap();
        let reason = |bytes: &[u8]| decode(bytes).unwrap_err().to_string();
        assert!(reason(&good[..10]).contains("shorter than the 20-byte header"));
        assert!(reason(&good[..good.len() - 4]).contains("ends before the last pixel"));
        assert!(reason(&good[..good.len() - 1]).contains("not whole 32-bit words"));
        let mut extra = good.clone();
        extra.extend_from_slice(&[0; 4]);
        assert!(reason(&extra).contains("4 bytes after"));
        let mut quantised = good.clone();
        quantised[4..8].copy_from_slice(&1.5_f32.to_le_bytes());
        assert!(reason(&quantised).contains("not 16UC1's"));
        let mut huge = good.clone();
        huge[12..20].copy_from_slice(&[0xff; 8]);
        assert!(reason(&huge).contains("at most 3840 x 2160"));
        let mut empty = good.clone();
        empty[12..16].copy_from_slice(&0_u32.to_le_bytes());
        assert!(reason(&empty).contains("at least one pixel"));
        // Runs longer than the frame, and a reading that leaves 1..=65535.
        let mut runs = good[..HEADER].to_vec();
        runs.extend_from_slice(&0xf700_0000_u32.to_le_bytes()); // 63 zeros (7 + 7 x 8)
        assert!(reason(&runs).contains("empty pixels where 8 are left"));
        let mut negative = good[..HEADER].to_vec();
        // No zeros, one reading, zigzag 1 (a difference of -1 from 0).
        negative.extend_from_slice(&0x0110_0000_u32.to_le_bytes());
        assert!(reason(&negative).contains("a reading of -1"));
        let mut long = good[..HEADER].to_vec();
        long.extend_from_slice(&[0xff; 8]);
        assert!(reason(&long).contains("longer than 32 bits"));
    }

    #[test]
    fn images_go_through_the_lane_unchanged() {
        let k = Intrinsics {
            width: 3,
            height: 2,
            fx: 1.0,
            fy: 1.0,
            cx: 1.0,
            cy: 1.0,
        };
        let mm = [0_u16, 900, 901, 65535, 0, 12];
        let frame = compressed(1_500_000_000, "camera_0", k, &mm).unwrap();
        assert_eq!(frame.format, RVL_FORMAT);
        let image = decompress(&frame).unwrap();
        assert_eq!(image.encoding, DEPTH_ENCODING);
        assert_eq!(image.timestamp.to_ns(), 1_500_000_000);
        let back: Vec<u16> = image
            .data
            .chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .collect();
        assert_eq!(back, mm);
        assert_eq!(compress(&image).unwrap().data, frame.data);
        // A frame whose size is not its camera's, or whose format is not RVL, is refused.
        let mut wrong = frame.clone();
        wrong.intrinsics.width = 4;
        assert!(decompress(&wrong)
            .unwrap_err()
            .to_string()
            .contains("a 3 x 2 frame from a 4 x 2 camera"));
        let mut png = frame;
        png.format = "png".into();
        assert!(decompress(&png).unwrap_err().to_string().contains("not"));
    }
}
