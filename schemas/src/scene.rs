//! Scene objects as the scene agent sees them.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::envelope::impl_event;
use crate::Envelope;

/// One object in the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Stable id within the session (`obj-3`).
    pub id: String,
    /// Label from the study's object list (`hex_screwdriver`) or `unknown`.
    pub label: String,
    /// Centre in the base frame, metres.
    pub center_base_m: [f64; 3],
    /// Full extent along the object's axes, metres.
    pub extent_m: [f64; 3],
    /// Rotation about the base z axis, radians.
    pub yaw_rad: f64,
    /// Mean colour, if measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub color_rgb: Option<[u8; 3]>,
    /// Confidence of the label, 0..1.
    pub confidence: f32,
}

/// Objects seen in one frame set (stream `scene/objects`), sorted by id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneObjects {
    /// Message envelope.
    pub envelope: Envelope,
    /// Capture time of the frames.
    pub frame_stamp_ns: u64,
    /// The objects.
    pub objects: Vec<SceneObject>,
}

impl_event!(SceneObjects => SceneObjects);
