//! Hands: per-camera 2D landmarks, fused 3D hand state, gestures and the pointing ray.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::envelope::impl_event;
use crate::Envelope;

/// Landmarks per hand in MediaPipe's layout (0 wrist, 4 thumb tip, 5..8 index MCP..tip, ...).
pub const LANDMARK_COUNT: usize = 21;

/// Which hand.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Handedness {
    /// The person's left hand.
    Left,
    /// The person's right hand.
    Right,
}

/// One 2D landmark in normalised image coordinates, as MediaPipe reports it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Landmark2D {
    /// Horizontal position, 0 = left edge, 1 = right edge.
    pub x: f32,
    /// Vertical position, 0 = top edge, 1 = bottom edge.
    pub y: f32,
    /// Relative depth to the wrist (MediaPipe's z, same scale as x).
    pub z: f32,
    /// Visibility / confidence of this landmark, 0..1.
    pub score: f32,
}

/// One hand as one camera sees it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Hand2D {
    /// Which hand.
    pub handedness: Handedness,
    /// Detection score, 0..1.
    pub score: f32,
    /// The 21 landmarks.
    pub landmarks: [Landmark2D; LANDMARK_COUNT],
}

/// Hands detected in one camera frame (stream `camera/<id>/hands`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraHands {
    /// Message envelope.
    pub envelope: Envelope,
    /// Camera id.
    pub camera_id: String,
    /// Capture time of the frame the landmarks come from.
    pub frame_stamp_ns: u64,
    /// Detected hands; empty when none is seen.
    pub hands: Vec<Hand2D>,
}

/// One hand in 3D in the robot base frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Hand3D {
    /// Which hand.
    pub handedness: Handedness,
    /// Fused confidence, 0..1.
    pub score: f32,
    /// The 21 landmarks in the base frame, metres.
    pub landmarks_base_m: [[f64; 3]; LANDMARK_COUNT],
    /// Cameras that contributed, sorted.
    pub cameras: Vec<String>,
}

/// Fused 3D hand state for one frame set (stream `hand/state`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HandState {
    /// Message envelope.
    pub envelope: Envelope,
    /// Capture time of the frames.
    pub frame_stamp_ns: u64,
    /// Hands seen by at least one camera.
    pub hands: Vec<Hand3D>,
}

/// A classified gesture (stream `hand/gesture`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Gesture {
    /// Message envelope.
    pub envelope: Envelope,
    /// Which hand made it.
    pub handedness: Handedness,
    /// Label (`pointing`, `open_palm_up`, `fist`, ... or `unknown` below the threshold).
    pub label: String,
    /// Classifier confidence, 0..1.
    pub confidence: f32,
    /// Start of the gesture, ns.
    pub start_ns: u64,
    /// End of the gesture (or the latest frame), ns.
    pub end_ns: u64,
    /// A measured size where the gesture shows one (two fingers apart), metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size_m: Option<f64>,
}

/// A pointing ray in the base frame (stream `hand/ray`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PointingRay {
    /// Message envelope.
    pub envelope: Envelope,
    /// Which hand points.
    pub handedness: Handedness,
    /// Capture time of the frames the ray comes from.
    pub frame_stamp_ns: u64,
    /// Ray origin (index fingertip), base frame, metres.
    pub origin_base_m: [f64; 3],
    /// Unit direction (index PIP to tip), base frame.
    pub direction_base: [f64; 3],
    /// One-sigma angular uncertainty of the direction, radians.
    pub angular_std_rad: f64,
}

impl_event!(
    CameraHands => CameraHands,
    HandState => HandState,
    Gesture => Gesture,
    PointingRay => PointingRay,
);
