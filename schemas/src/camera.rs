//! Camera frames (Foxglove `RawImage` / `CompressedImage` compatible) and calibration.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::envelope::impl_event;
use crate::Envelope;

/// Foxglove's encoding name for 8-bit RGB pixels.
pub const RGB_ENCODING: &str = "rgb8";
/// Foxglove's encoding name for 16-bit depth in millimetres.
pub const DEPTH_ENCODING: &str = "16UC1";

/// Foxglove's `time` type: seconds and nanoseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FoxgloveTime {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

impl FoxgloveTime {
    /// Splits a nanosecond timestamp.
    pub fn from_ns(stamp_ns: u64) -> Self {
        Self {
            sec: (stamp_ns / 1_000_000_000) as u32,
            nsec: (stamp_ns % 1_000_000_000) as u32,
        }
    }

    /// The timestamp in nanoseconds.
    pub fn to_ns(self) -> u64 {
        u64::from(self.sec) * 1_000_000_000 + u64::from(self.nsec)
    }
}

/// Pinhole intrinsics of a camera, in pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

/// A rigid transform: translation in metres and a unit quaternion (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Translation in metres.
    pub translation_m: [f64; 3],
    /// Rotation as a unit quaternion, (x, y, z, w).
    pub rotation_xyzw: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Self {
            translation_m: [0.0; 3],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

/// An uncompressed camera image; the fields after `envelope` are Foxglove's `RawImage`.
///
/// `camera/<id>/rgb` carries `rgb8`, `camera/<id>/depth` carries `16UC1` (millimetres,
/// little-endian, 0 = no reading).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraImage {
    /// Message envelope.
    pub envelope: Envelope,
    /// Capture time (Foxglove field).
    pub timestamp: FoxgloveTime,
    /// Optical frame of the camera (Foxglove field), e.g. `camera_0`.
    pub frame_id: String,
    /// Width in pixels (Foxglove field).
    pub width: u32,
    /// Height in pixels (Foxglove field).
    pub height: u32,
    /// Pixel encoding (Foxglove field): `rgb8` or `16UC1`.
    pub encoding: String,
    /// Bytes per row (Foxglove field).
    pub step: u32,
    /// Pixel data, base64 in JSON (Foxglove field).
    #[serde(with = "crate::codec::base64_bytes")]
    #[schemars(with = "String", extend("contentEncoding" = "base64"))]
    pub data: Vec<u8>,
    /// Intrinsics of the camera that took the image.
    pub intrinsics: Intrinsics,
}

impl CameraImage {
    /// Whether its pixels are what its fields say: a known encoding (`rgb8`, `16UC1`), a size
    /// above zero, a row of at least the width's pixels and exactly `step` x `height` bytes.
    /// A frame that fails is not shown or read as an image (a hostile file's sizes overflow).
    pub fn check_pixels(&self) -> Result<(), String> {
        let bytes_per_pixel = match self.encoding.as_str() {
            RGB_ENCODING => 3,
            DEPTH_ENCODING => 2,
            other => return Err(format!("pixel encoding {other:?} is not rgb8 or 16UC1")),
        };
        let (w, h, step) = (
            u64::from(self.width),
            u64::from(self.height),
            u64::from(self.step),
        );
        if w == 0 || h == 0 {
            return Err(format!("a {w} x {h} image"));
        }
        if step < w * bytes_per_pixel {
            return Err(format!("a row of {step} bytes for {w} pixels"));
        }
        if self.data.len() as u64 != step * h {
            return Err(format!(
                "{} bytes of pixels, not step {step} x height {h}",
                self.data.len()
            ));
        }
        Ok(())
    }
}

/// A compressed camera image; the fields after `envelope` are Foxglove's `CompressedImage`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CompressedImage {
    /// Message envelope.
    pub envelope: Envelope,
    /// Capture time (Foxglove field).
    pub timestamp: FoxgloveTime,
    /// Optical frame of the camera (Foxglove field).
    pub frame_id: String,
    /// Image format (Foxglove field): `jpeg` or `png`, or `16UC1; compressedDepth rvl` for
    /// the depth lane's RVL.
    pub format: String,
    /// Compressed bytes, base64 in JSON (Foxglove field).
    #[serde(with = "crate::codec::base64_bytes")]
    #[schemars(with = "String", extend("contentEncoding" = "base64"))]
    pub data: Vec<u8>,
    /// Intrinsics of the camera that took the image.
    pub intrinsics: Intrinsics,
}

/// A camera's RGB as video, one access unit a message; the fields after `envelope` are
/// Foxglove's `CompressedVideo`.
///
/// `format` is `h264`: Annex B, Constrained Baseline (no B-frames), SPS and PPS before every
/// IDR frame, BT.601 limited range in its VUI (deixis-video). A frame with an IDR slice decodes
/// alone; any other needs every frame since its group's IDR frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CompressedVideo {
    /// Message envelope.
    pub envelope: Envelope,
    /// Capture time (Foxglove field).
    pub timestamp: FoxgloveTime,
    /// Optical frame of the camera (Foxglove field).
    pub frame_id: String,
    /// The access unit, Annex B (Foxglove field), base64 in JSON.
    #[serde(with = "crate::codec::base64_bytes")]
    #[schemars(with = "String", extend("contentEncoding" = "base64"))]
    pub data: Vec<u8>,
    /// Video format (Foxglove field): `h264`.
    pub format: String,
    /// Intrinsics of the camera that took the frame.
    pub intrinsics: Intrinsics,
}

/// `CompressedImage.format` of the depth lane: 16-bit millimetres as RVL in ROS's
/// `compressedDepth` framing (the string ROS's `compressed_depth_image_transport` writes).
pub const RVL_FORMAT: &str = "16UC1; compressedDepth rvl";

/// Foxglove's `CompressedVideo.format` of H.264.
pub const H264_FORMAT: &str = "h264";

/// Calibration of one camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraCalibration {
    /// Camera id as used in stream names (`camera/<id>/...`).
    pub camera_id: String,
    /// Optical frame id used in its images.
    pub frame_id: String,
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Pose of the camera's optical frame in the robot base frame (x right, y down, z forward).
    pub base_from_camera: Pose,
}

/// Calibration of every camera of a session (stream `calibration`; also an MCAP attachment).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Message envelope.
    pub envelope: Envelope,
    /// Cameras, sorted by id.
    pub cameras: Vec<CameraCalibration>,
}

impl_event!(Calibration => Calibration);
impl_event!(protobuf
    CameraImage => CameraImage, crate::proto::encode_raw, crate::proto::decode_raw;
    CompressedImage => CompressedImage, crate::proto::encode_compressed, crate::proto::decode_compressed;
    CompressedVideo => CompressedVideo, crate::proto::encode_video, crate::proto::decode_video;
);
