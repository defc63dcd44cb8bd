//! The camera lanes as configured and as consumed: which form a camera's RGB takes
//! ([`RgbLane`]), a publisher's per-camera encoders ([`VideoPublisher`]) and a consumer's
//! per-camera decoders ([`VideoFrames`]), so every agent and every reader turns the same video
//! bytes into the same RGB frames.

use std::collections::BTreeMap;

use deixis_schemas::{CameraImage, CompressedVideo, FoxgloveTime, Intrinsics, H264_FORMAT};
use serde::{Deserialize, Serialize};

use crate::{Decoder, Encoder, H264Settings, VideoError};

/// How a camera's RGB travels and rests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RgbLane {
    /// H.264 video on `camera/<id>/video` (the default).
    #[default]
    H264,
    /// Raw `rgb8` frames on `camera/<id>/rgb`.
    Raw,
}

/// How a camera's depth travels and rests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthLane {
    /// RVL (lossless) on `camera/<id>/compressed_depth` (the default).
    #[default]
    Rvl,
    /// Raw `16UC1` frames on `camera/<id>/depth`.
    Raw,
}

impl DepthLane {
    /// What a session records of the lane (`camera/depth` metadata).
    pub fn describe(self) -> &'static str {
        match self {
            DepthLane::Rvl => "rvl: lossless 16UC1 millimetres, ROS compressedDepth framing",
            DepthLane::Raw => "raw 16UC1",
        }
    }
}

/// A camera lane's settings as a config file gives them (`[cameras]` of a study, a lab's
/// cameras): the lane and, for video, the keyframe interval and quantiser.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaneConfig {
    /// `h264` (default) or `raw`.
    pub rgb: RgbLane,
    /// `rvl` (default) or `raw`.
    pub depth: DepthLane,
    /// Seconds between keyframes at most (a late subscriber or a seek starts within it).
    pub keyframe_interval_s: f64,
    /// H.264 quantiser, 0 (best) to 51.
    pub qp: u8,
}

impl Default for LaneConfig {
    fn default() -> Self {
        Self {
            rgb: RgbLane::H264,
            depth: DepthLane::Rvl,
            keyframe_interval_s: 1.0,
            qp: crate::DEFAULT_QP,
        }
    }
}

impl LaneConfig {
    /// Checks the values; the reason names the field.
    pub fn check(&self) -> Result<(), String> {
        if !(self.keyframe_interval_s.is_finite() && self.keyframe_interval_s > 0.0) {
            return Err(format!(
                "keyframe_interval_s = {} (want seconds above 0)",
                self.keyframe_interval_s
            ));
        }
        if self.qp > 51 {
            return Err(format!("qp = {} (H.264's quantiser is 0 to 51)", self.qp));
        }
        Ok(())
    }

    /// The encoder settings for a camera at `rate_hz`: a keyframe every
    /// `keyframe_interval_s` or sooner (a whole number of frames, at least 1).
    pub fn settings(&self, rate_hz: f64) -> H264Settings {
        let frames = (self.keyframe_interval_s * rate_hz + 1e-9).floor();
        H264Settings {
            keyframe_interval: (frames as u32).max(1),
            qp: self.qp,
        }
    }

    /// What a session records of the lane (`camera/rgb` metadata).
    pub fn describe(&self, rate_hz: f64) -> String {
        match self.rgb {
            RgbLane::Raw => "raw rgb8".to_string(),
            RgbLane::H264 => format!("h264: {}", self.settings(rate_hz).describe()),
        }
    }
}

/// A publisher's encoders, one per camera, made at a camera's first frame.
pub struct VideoPublisher {
    settings: H264Settings,
    encoders: BTreeMap<String, Encoder>,
}

impl VideoPublisher {
    /// Encoders with these settings.
    pub fn new(settings: H264Settings) -> Self {
        Self {
            settings,
            encoders: BTreeMap::new(),
        }
    }

    /// `camera`'s next frame as a `CompressedVideo` message (envelope left for the runtime).
    pub fn encode(
        &mut self,
        camera: &str,
        stamp_ns: u64,
        frame_id: &str,
        intrinsics: Intrinsics,
        rgb: &[u8],
    ) -> Result<CompressedVideo, VideoError> {
        let encoder = match self.encoders.entry(camera.to_string()) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => e.insert(Encoder::new(
                intrinsics.width,
                intrinsics.height,
                self.settings,
            )?),
        };
        let frame = encoder.encode(rgb)?;
        Ok(CompressedVideo {
            envelope: deixis_schemas::Envelope::default(),
            timestamp: FoxgloveTime::from_ns(stamp_ns),
            frame_id: frame_id.to_string(),
            data: frame.data,
            format: H264_FORMAT.to_string(),
            intrinsics,
        })
    }
}

/// A consumer's decoders, one per camera: video frames in, RGB frames out.
///
/// Frames must come in their stream's order. A gap in a camera's sequence numbers (a frame the
/// bus dropped) or a start in the middle of a group leaves that camera's frames undecodable
/// until its next keyframe: each such frame is counted in [`lost`](Self::lost) and yields no
/// image, never a picture decoded against the wrong reference.
#[derive(Default)]
pub struct VideoFrames {
    cameras: BTreeMap<String, Lane>,
    lost: u64,
}

struct Lane {
    decoder: Decoder,
    next_seq: Option<u64>,
    synced: bool,
}

impl VideoFrames {
    /// No cameras yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Frames that could not be decoded (a gap before them in their group, or a start
    /// mid-group).
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// `camera`'s next video frame as an `rgb8` image with the frame's envelope, or `None`
    /// for a frame lost to a gap. An error for a frame that is not H.264, a stream that is not
    /// Baseline (a profile with B-frames gives pictures out of order: refused, not shown as
    /// the wrong frame), or a frame that does not decode (that camera then waits for its
    /// next keyframe).
    pub fn push(
        &mut self,
        camera: &str,
        frame: &CompressedVideo,
    ) -> Result<Option<CameraImage>, VideoError> {
        let lane = match self.cameras.entry(camera.to_string()) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => e.insert(Lane {
                decoder: Decoder::new()?,
                next_seq: None,
                synced: false,
            }),
        };
        let seq = frame.envelope.seq;
        if let Some(next) = lane.next_seq.filter(|next| *next != seq) {
            // The frames missing are lost, and what follows them until a keyframe.
            lane.synced = false;
            self.lost += seq.wrapping_sub(next).min(1 << 32);
        }
        lane.next_seq = Some(seq.wrapping_add(1));
        if frame.format != H264_FORMAT {
            lane.synced = false;
            self.lost += 1;
            return Err(VideoError::Stream(format!(
                "format {:?} is not {H264_FORMAT}",
                frame.format
            )));
        }
        if let Some(profile) = crate::sps_profile(&frame.data) {
            if profile != crate::BASELINE_PROFILE {
                lane.synced = false;
                self.lost += 1;
                return Err(VideoError::Stream(format!(
                    "H.264 profile {profile} (deixis reads Baseline, 66: frames in the order they \
                     are sent, no B-frames)"
                )));
            }
        }
        if crate::is_keyframe(&frame.data) {
            lane.synced = true;
        }
        if !lane.synced {
            self.lost += 1;
            return Ok(None);
        }
        match lane.decoder.decode(&frame.data) {
            Ok((width, height, rgb)) => Ok(Some(CameraImage {
                envelope: frame.envelope.clone(),
                timestamp: frame.timestamp,
                frame_id: frame.frame_id.clone(),
                width,
                height,
                encoding: deixis_schemas::RGB_ENCODING.to_string(),
                step: width * 3,
                data: rgb,
                intrinsics: frame.intrinsics,
            })),
            Err(e) => {
                lane.synced = false;
                self.lost += 1;
                Err(e)
            }
        }
    }
}
