//! Camera lanes: a camera's RGB as an H.264 stream (OpenH264, Cisco's bundled source, built
//! without assembly so every machine encodes the same bytes), decoded to RGB through one fixed
//! YUV-RGB matrix.
//!
//! - **Bitstream**: Annex B, one access unit a message, Constrained Baseline (no B-frames, so
//!   every frame decodes as it arrives), SPS and PPS before every IDR frame (what Foxglove's
//!   `CompressedVideo` and rerun's `VideoStream` both take), an IDR frame every
//!   `keyframe_interval` frames and at no other point (scene-change detection is off).
//! - **Rate**: one quantiser for every frame (OpenH264's quality mode with its QP range closed
//!   to one value, no skipped frames, one thread): the bytes of a frame depend on its pixels and
//!   its group's earlier frames, never on timing, so a study encodes the same bytes every run.
//! - **Colour**: BT.601 (SMPTE 170M) limited range, 4:2:0 with each chroma sample the rounded
//!   mean of its 2 x 2 pixels, in integer arithmetic both ways ([`rgb_to_yuv420`],
//!   [`yuv420_to_rgb`]); the SPS says so in its VUI, so an outside decoder converts alike.
//! - **Depth** goes lossless as RVL ([`rvl`]): the decoded millimetres are the camera's.
//! - **Decoding** is bit-exact by the standard: the same bytes give the same YUV planes in every
//!   consumer, live or in a replay (tested against ffmpeg's decoder in tests/ffmpeg.rs).

mod lane;
pub mod rvl;

pub use lane::{DepthLane, LaneConfig, RgbLane, VideoFrames, VideoPublisher};

use openh264::decoder::{Decoder as OhDecoder, DecoderConfig};
use openh264::encoder::{
    BitRate, Complexity, Encoder as OhEncoder, EncoderConfig, FrameType, IntraFramePeriod, Profile,
    QpRange, RateControlMode, SpsPpsStrategy, UsageType, VuiConfig,
};
use openh264::formats::{YUVSlices, YUVSource};
use openh264::OpenH264API;

/// Foxglove's `CompressedVideo.format` of this lane.
pub const FORMAT_H264: &str = "h264";

/// What went wrong encoding or decoding a frame.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// The frame's size does not fit the lane.
    #[error("a {width} x {height} frame: {why}")]
    Size {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// Why it does not fit.
        why: &'static str,
    },
    /// The pixel buffer is not width x height x 3 bytes.
    #[error("{got} bytes of RGB for a {width} x {height} frame (want {want})")]
    Pixels {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// Bytes given.
        got: usize,
        /// Bytes wanted.
        want: usize,
    },
    /// OpenH264 refused.
    #[error("openh264: {0}")]
    Codec(String),
    /// Not a stream this lane reads.
    #[error("{0}")]
    Stream(String),
    /// The decoder produced no picture for a whole access unit.
    #[error("an access unit of {0} bytes decoded to no picture")]
    NoPicture(usize),
}

/// How a camera's RGB is encoded; recorded in the session with the encoder's version.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct H264Settings {
    /// An IDR frame every this many frames (a late subscriber or a seek starts within it).
    pub keyframe_interval: u32,
    /// The constant quantiser, 0 (best) to 51.
    pub qp: u8,
}

impl H264Settings {
    /// Defaults for a camera at `rate_hz`: a keyframe every second (at most), quantiser 26.
    pub fn for_rate(rate_hz: f64) -> Self {
        Self {
            keyframe_interval: (rate_hz.floor() as u32).max(1),
            qp: DEFAULT_QP,
        }
    }

    /// The settings as one line, with the encoder's version (what a session records).
    pub fn describe(&self) -> String {
        format!(
            "openh264 {} (bundled source, no assembly), constrained baseline, qp {}, \
             IDR every {} frames with SPS/PPS, BT.601 limited range, 4:2:0",
            openh264_version(),
            self.qp,
            self.keyframe_interval
        )
    }
}

/// The default quantiser: at most 5 % of the raw RGB at 38 dB or better on the Y plane on the
/// study's frames and on a photograph's pan (bench/results/video.json).
pub const DEFAULT_QP: u8 = 26;

/// The bit budget the encoder is given (level 5.1's, more than raw 640 x 480 RGB at 30 Hz):
/// never what limits a frame at a lab camera's sizes.
const MAX_BITRATE_BPS: u32 = 240_000_000;

/// The version of the OpenH264 library built in (`2.6.0`).
#[allow(unsafe_code)]
pub fn openh264_version() -> String {
    use openh264_sys2::API as _;
    let api = OpenH264API::from_source();
    // SAFETY: WelsGetCodecVersion takes no arguments and returns a plain struct by value.
    let v = unsafe { api.WelsGetCodecVersion() };
    format!("{}.{}.{}", v.uMajor, v.uMinor, v.uRevision)
}

/// One encoded frame: an Annex B access unit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EncodedFrame {
    /// Annex B bytes (start codes, SPS and PPS before an IDR slice).
    pub data: Vec<u8>,
    /// Whether it is an IDR frame (decodable on its own).
    pub keyframe: bool,
}

/// A camera's encoder.
pub struct Encoder {
    inner: OhEncoder,
    settings: H264Settings,
    width: u32,
    height: u32,
    frames: u64,
    yuv: Yuv420,
}

impl Encoder {
    /// An encoder for `width` x `height` frames (both even, at most 3840 x 2160).
    pub fn new(width: u32, height: u32, settings: H264Settings) -> Result<Self, VideoError> {
        check_size(width, height)?;
        let config = EncoderConfig::new()
            .usage_type(UsageType::CameraVideoRealTime)
            .profile(Profile::Baseline)
            // Quality mode with the QP range closed holds every frame at one quantiser. Frame
            // skipping stays on in name only (OpenH264 warns on stderr without it) under a
            // budget no camera reaches; a skipped frame would be an error below, not a gap.
            .rate_control_mode(RateControlMode::Quality)
            .bitrate(BitRate::from_bps(MAX_BITRATE_BPS))
            .qp(QpRange::new(settings.qp, settings.qp))
            .skip_frames(true)
            .scene_change_detect(false)
            .background_detection(false)
            .adaptive_quantization(false)
            .long_term_reference(false)
            .complexity(Complexity::Low)
            .num_threads(1)
            .sps_pps_strategy(SpsPpsStrategy::ConstantId)
            .intra_frame_period(IntraFramePeriod::from_num_frames(
                settings.keyframe_interval.max(1),
            ))
            .vui(VuiConfig::bt601());
        let inner = OhEncoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| VideoError::Codec(e.to_string()))?;
        Ok(Self {
            inner,
            settings,
            width,
            height,
            frames: 0,
            yuv: Yuv420::new(width, height),
        })
    }

    /// The settings it encodes with.
    pub fn settings(&self) -> H264Settings {
        self.settings
    }

    /// Encodes one RGB frame (`rgb8`, rows packed).
    pub fn encode(&mut self, rgb: &[u8]) -> Result<EncodedFrame, VideoError> {
        check_pixels(self.width, self.height, rgb.len())?;
        rgb_to_yuv420_into(rgb, &mut self.yuv);
        let interval = u64::from(self.settings.keyframe_interval.max(1));
        if self.frames.is_multiple_of(interval) && self.frames > 0 {
            self.inner.force_intra_frame();
        }
        let stamp = openh264::Timestamp::from_millis(self.frames * 33);
        let slices = YUVSlices::new(
            (&self.yuv.y, &self.yuv.u, &self.yuv.v),
            (self.width as usize, self.height as usize),
            (
                self.width as usize,
                self.width as usize / 2,
                self.width as usize / 2,
            ),
        );
        let stream = self
            .inner
            .encode_at(&slices, stamp)
            .map_err(|e| VideoError::Codec(e.to_string()))?;
        let keyframe = matches!(stream.frame_type(), FrameType::IDR);
        if matches!(stream.frame_type(), FrameType::Skip | FrameType::Invalid) {
            return Err(VideoError::Codec(format!(
                "frame {} was not encoded ({:?})",
                self.frames,
                stream.frame_type()
            )));
        }
        let data = stream.to_vec();
        self.frames += 1;
        Ok(EncodedFrame { data, keyframe })
    }
}

/// A camera's decoder: one per stream, fed its access units in order.
pub struct Decoder {
    inner: OhDecoder,
}

impl Decoder {
    /// A decoder.
    pub fn new() -> Result<Self, VideoError> {
        let inner = OhDecoder::with_api_config(OpenH264API::from_source(), DecoderConfig::new())
            .map_err(|e| VideoError::Codec(e.to_string()))?;
        Ok(Self { inner })
    }

    /// Decodes one access unit to its YUV planes.
    pub fn decode_yuv(&mut self, access_unit: &[u8]) -> Result<Yuv420, VideoError> {
        let picture = self
            .inner
            .decode(access_unit)
            .map_err(|e| VideoError::Codec(decoder_error(&e)))?
            .ok_or(VideoError::NoPicture(access_unit.len()))?;
        let (w, h) = picture.dimensions();
        let (sy, su, sv) = picture.strides();
        let mut yuv = Yuv420::new(w as u32, h as u32);
        for row in 0..h {
            yuv.y[row * w..(row + 1) * w].copy_from_slice(&picture.y()[row * sy..row * sy + w]);
        }
        let (cw, ch) = (w / 2, h / 2);
        for row in 0..ch {
            yuv.u[row * cw..(row + 1) * cw].copy_from_slice(&picture.u()[row * su..row * su + cw]);
            yuv.v[row * cw..(row + 1) * cw].copy_from_slice(&picture.v()[row * sv..row * sv + cw]);
        }
        Ok(yuv)
    }

    /// Decodes one access unit to RGB (`rgb8`, rows packed), with [`yuv420_to_rgb`].
    pub fn decode(&mut self, access_unit: &[u8]) -> Result<(u32, u32, Vec<u8>), VideoError> {
        let yuv = self.decode_yuv(access_unit)?;
        Ok((yuv.width, yuv.height, yuv420_to_rgb(&yuv)))
    }
}

/// OpenH264's decoding error in words (its `DECODING_STATE` bits), not the wrapper's debug text.
fn decoder_error(e: &openh264::Error) -> String {
    let text = e.to_string();
    let code = text
        .split("Native:")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse::<u32>().ok());
    let Some(code) = code else {
        return text;
    };
    let names = [
        (0x01, "the access unit is incomplete"),
        (0x02, "a reference frame is missing"),
        (0x04, "the bitstream is broken"),
        (0x08, "a parameter set (SPS or PPS) is missing or wrong"),
        (0x10, "its slices are broken"),
        (0x20, "its reference list is broken"),
        (0x100, "out of memory"),
        (0x1000, "a feature OpenH264 does not decode"),
    ];
    let said: Vec<&str> = names
        .iter()
        .filter(|(bit, _)| code & bit != 0)
        .map(|(_, name)| *name)
        .collect();
    if said.is_empty() {
        format!("decoding failed (state {code:#x})")
    } else {
        format!("{} (state {code:#x})", said.join(", "))
    }
}

/// The `profile_idc` of the first SPS in an access unit (66 Baseline, 77 Main, 100 High).
pub fn sps_profile(annex_b: &[u8]) -> Option<u8> {
    openh264::nal_units(annex_b).find_map(|nal| {
        let header = nal.iter().position(|&b| b != 0)? + 1;
        (nal.get(header)? & 0x1f == 7).then(|| nal.get(header + 1).copied())?
    })
}

/// Baseline's `profile_idc`: the only profile whose frames come out in the order they go in
/// (no B-frames), so one access unit is one picture, the one it says.
pub const BASELINE_PROFILE: u8 = 66;

/// A 4:2:0 picture with its planes packed (no row padding).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Yuv420 {
    /// Width in pixels (even).
    pub width: u32,
    /// Height in pixels (even).
    pub height: u32,
    /// Luma, width x height.
    pub y: Vec<u8>,
    /// Cb, width/2 x height/2.
    pub u: Vec<u8>,
    /// Cr, width/2 x height/2.
    pub v: Vec<u8>,
}

impl Yuv420 {
    fn new(width: u32, height: u32) -> Self {
        let (w, h) = (width as usize, height as usize);
        Self {
            width,
            height,
            y: vec![0; w * h],
            u: vec![0; w / 2 * (h / 2)],
            v: vec![0; w / 2 * (h / 2)],
        }
    }
}

/// Whether frames of this size can go as this lane's video: at least 16 x 16 (one macroblock;
/// OpenH264 refuses less), even both ways (4:2:0), at most 3840 x 2160.
pub fn check_size(width: u32, height: u32) -> Result<(), VideoError> {
    let why = if width == 0 || height == 0 {
        Some("no pixels")
    } else if width < 16 || height < 16 {
        Some("H.264 video needs at least 16 x 16 pixels")
    } else if width % 2 == 1 || height % 2 == 1 {
        Some("4:2:0 video needs an even width and height")
    } else if width.max(height) > 3840 || width.min(height) > 2160 {
        Some("OpenH264 encodes at most 3840 x 2160")
    } else {
        None
    };
    match why {
        Some(why) => Err(VideoError::Size { width, height, why }),
        None => Ok(()),
    }
}

fn check_pixels(width: u32, height: u32, got: usize) -> Result<(), VideoError> {
    let want = width as usize * height as usize * 3;
    if got == want {
        Ok(())
    } else {
        Err(VideoError::Pixels {
            width,
            height,
            got,
            want,
        })
    }
}

/// RGB to BT.601 limited-range 4:2:0.
pub fn rgb_to_yuv420(rgb: &[u8], width: u32, height: u32) -> Result<Yuv420, VideoError> {
    if width == 0 || height == 0 || width % 2 == 1 || height % 2 == 1 {
        return Err(VideoError::Size {
            width,
            height,
            why: "4:2:0 needs an even width and height",
        });
    }
    check_pixels(width, height, rgb.len())?;
    let mut yuv = Yuv420::new(width, height);
    rgb_to_yuv420_into(rgb, &mut yuv);
    Ok(yuv)
}

fn rgb_to_yuv420_into(rgb: &[u8], yuv: &mut Yuv420) {
    let (w, h) = (yuv.width as usize, yuv.height as usize);
    for (i, px) in rgb.chunks_exact(3).enumerate() {
        let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
        yuv.y[i] = (((66 * r + 129 * g + 25 * b + 128) >> 8) + 16) as u8;
    }
    let cw = w / 2;
    for cy in 0..h / 2 {
        for cx in 0..cw {
            let (mut r, mut g, mut b) = (0i32, 0i32, 0i32);
            for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                let i = ((cy * 2 + dy) * w + cx * 2 + dx) * 3;
                r += i32::from(rgb[i]);
                g += i32::from(rgb[i + 1]);
                b += i32::from(rgb[i + 2]);
            }
            let (r, g, b) = ((r + 2) >> 2, (g + 2) >> 2, (b + 2) >> 2);
            yuv.u[cy * cw + cx] = (((-38 * r - 74 * g + 112 * b + 128) >> 8) + 128) as u8;
            yuv.v[cy * cw + cx] = (((112 * r - 94 * g - 18 * b + 128) >> 8) + 128) as u8;
        }
    }
}

/// BT.601 limited-range 4:2:0 to RGB, each chroma sample shared by its 2 x 2 pixels.
pub fn yuv420_to_rgb(yuv: &Yuv420) -> Vec<u8> {
    let (w, h) = (yuv.width as usize, yuv.height as usize);
    let cw = w / 2;
    let mut rgb = vec![0u8; w * h * 3];
    for row in 0..h {
        for col in 0..w {
            let c = 298 * (i32::from(yuv.y[row * w + col]) - 16);
            let d = i32::from(yuv.u[(row / 2) * cw + col / 2]) - 128;
            let e = i32::from(yuv.v[(row / 2) * cw + col / 2]) - 128;
            let i = (row * w + col) * 3;
            rgb[i] = ((c + 409 * e + 128) >> 8).clamp(0, 255) as u8;
            rgb[i + 1] = ((c - 100 * d - 208 * e + 128) >> 8).clamp(0, 255) as u8;
            rgb[i + 2] = ((c + 516 * d + 128) >> 8).clamp(0, 255) as u8;
        }
    }
    rgb
}

/// The NAL unit types of an Annex B stream, in order (5 IDR slice, 1 other slice, 7 SPS, 8 PPS).
pub fn nal_types(annex_b: &[u8]) -> Vec<u8> {
    openh264::nal_units(annex_b)
        .filter_map(|nal| {
            let header = nal.iter().position(|&b| b != 0).map(|i| i + 1)?;
            nal.get(header).map(|b| b & 0x1f)
        })
        .collect()
}

/// Whether an access unit holds an IDR slice (decodable on its own).
pub fn is_keyframe(annex_b: &[u8]) -> bool {
    nal_types(annex_b).contains(&5)
}

/// Peak signal-to-noise ratio of two planes, dB (infinite when equal).
pub fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let n = a.len().min(b.len()).max(1) as f64;
    let sse: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum();
    if sse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / (sse / n)).log10()
    }
}
