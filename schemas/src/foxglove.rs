//! What places a session in Foxglove's 3D panel: camera calibrations, frame transforms and
//! scene updates. The fields after `envelope` are Foxglove's own (`foxglove.CameraCalibration`,
//! `foxglove.FrameTransforms`, `foxglove.SceneUpdate`, checked against Foxglove's published
//! JSON schemas in `tests/foxglove_3d.rs`), so the panel reads them as they are.
//!
//! Frames: `base` is the Panda's base frame, the root of every session; `camera_<id>` the
//! optical frame of a camera (x right, y down, z forward); `panda_link1` .. `panda_link7`,
//! `panda_hand` and `panda_tcp` the arm's.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::envelope::impl_event;
use crate::{Envelope, FoxgloveTime, Intrinsics, Pose};

/// The root frame of a session: the Panda's base.
pub const BASE_FRAME: &str = "base";

/// A point or vector (Foxglove `Vector3` / `Point3`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<[f64; 3]> for Vector3 {
    fn from([x, y, z]: [f64; 3]) -> Self {
        Self { x, y, z }
    }
}

/// A unit quaternion (Foxglove `Quaternion`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::from([0.0, 0.0, 0.0, 1.0])
    }
}

impl From<[f64; 4]> for Quaternion {
    fn from([x, y, z, w]: [f64; 4]) -> Self {
        Self { x, y, z, w }
    }
}

impl Quaternion {
    /// The rotation about z by `yaw` radians.
    pub fn yaw(yaw: f64) -> Self {
        Self::from([0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()])
    }

    /// The shortest rotation taking +z onto `direction` (any length but zero).
    pub fn z_onto(direction: [f64; 3]) -> Self {
        let n = direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        if n < 1e-12 {
            return Self::default();
        }
        let d = direction.map(|v| v / n);
        // Half-way quaternion: (z x d, 1 + z . d), normalised; opposite to z: half a turn.
        let q = [-d[1], d[0], 0.0, 1.0 + d[2]];
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm < 1e-9 {
            return Self::from([1.0, 0.0, 0.0, 0.0]);
        }
        Self::from(q.map(|v| v / norm))
    }

    /// The rotation taking +x onto `direction` (for arrows, which point along x).
    pub fn x_onto(direction: [f64; 3]) -> Self {
        let n = direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        if n < 1e-12 {
            return Self::default();
        }
        let d = direction.map(|v| v / n);
        // (x x d, 1 + x . d) = ((0, -d.z, d.y), 1 + d.x).
        let q = [0.0, -d[2], d[1], 1.0 + d[0]];
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm < 1e-9 {
            return Self::from([0.0, 0.0, 1.0, 0.0]);
        }
        Self::from(q.map(|v| v / norm))
    }
}

/// A position and orientation (Foxglove `Pose`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FoxglovePose {
    /// Position, metres.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl From<Pose> for FoxglovePose {
    fn from(p: Pose) -> Self {
        Self {
            position: p.translation_m.into(),
            orientation: p.rotation_xyzw.into(),
        }
    }
}

/// A colour, each channel 0..1 (Foxglove `Color`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Opacity.
    pub a: f64,
}

impl Color {
    /// An opaque colour from 8-bit channels.
    pub fn rgb8([r, g, b]: [u8; 3]) -> Self {
        Self {
            r: f64::from(r) / 255.0,
            g: f64::from(g) / 255.0,
            b: f64::from(b) / 255.0,
            a: 1.0,
        }
    }

    /// The colour with opacity `a`.
    pub fn with_alpha(self, a: f64) -> Self {
        Self { a, ..self }
    }
}

/// Calibration of one camera (stream `camera/<id>/calibration`, beside each of its images).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FoxgloveCalibration {
    /// Message envelope.
    pub envelope: Envelope,
    /// Time of the image it goes with (Foxglove field).
    pub timestamp: FoxgloveTime,
    /// Optical frame of the camera (Foxglove field), as in its images.
    pub frame_id: String,
    /// Image width (Foxglove field).
    pub width: u32,
    /// Image height (Foxglove field).
    pub height: u32,
    /// Distortion model (Foxglove field): `plumb_bob`, all zero (rendered pinhole cameras).
    pub distortion_model: String,
    /// Distortion parameters (Foxglove field).
    #[serde(rename = "D")]
    pub d: Vec<f64>,
    /// Intrinsic matrix, 3 x 3 row-major (Foxglove field).
    #[serde(rename = "K")]
    pub k: [f64; 9],
    /// Rectification matrix, identity (Foxglove field).
    #[serde(rename = "R")]
    pub r: [f64; 9],
    /// Projection matrix, 3 x 4 row-major (Foxglove field).
    #[serde(rename = "P")]
    pub p: [f64; 12],
}

impl FoxgloveCalibration {
    /// A pinhole camera's calibration at `stamp_ns`.
    pub fn pinhole(frame_id: &str, k: &Intrinsics, stamp_ns: u64) -> Self {
        Self {
            envelope: Envelope::default(),
            timestamp: FoxgloveTime::from_ns(stamp_ns),
            frame_id: frame_id.to_string(),
            width: k.width,
            height: k.height,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
        }
    }
}

/// One transform between two frames (Foxglove `FrameTransform`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrameTransform {
    /// Time of the transform.
    pub timestamp: FoxgloveTime,
    /// Parent frame.
    pub parent_frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Translation of the child's origin in the parent frame, metres.
    pub translation: Vector3,
    /// Rotation of the child frame in the parent frame.
    pub rotation: Quaternion,
}

impl FrameTransform {
    /// `child`'s pose in `parent` at `stamp_ns`.
    pub fn new(parent: &str, child: &str, pose: Pose, stamp_ns: u64) -> Self {
        Self {
            timestamp: FoxgloveTime::from_ns(stamp_ns),
            parent_frame_id: parent.to_string(),
            child_frame_id: child.to_string(),
            translation: pose.translation_m.into(),
            rotation: pose.rotation_xyzw.into(),
        }
    }
}

/// Transforms published together (streams `camera/tf`, `robot/tf`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrameTransforms {
    /// Message envelope.
    pub envelope: Envelope,
    /// The transforms (Foxglove field).
    pub transforms: Vec<FrameTransform>,
}

/// A duration (Foxglove `duration`); zero means "until replaced".
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FoxgloveDuration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

/// A key and value attached to an entity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// An arrow along its pose's +x (Foxglove `ArrowPrimitive`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ArrowPrimitive {
    /// Tail position and direction.
    pub pose: FoxglovePose,
    /// Shaft length, metres.
    pub shaft_length: f64,
    /// Shaft diameter, metres.
    pub shaft_diameter: f64,
    /// Head length, metres.
    pub head_length: f64,
    /// Head diameter, metres.
    pub head_diameter: f64,
    /// Colour.
    pub color: Color,
}

/// A box or an ellipsoid centred on its pose (Foxglove `CubePrimitive` / `SpherePrimitive`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CubePrimitive {
    /// Centre and orientation.
    pub pose: FoxglovePose,
    /// Full size along each axis, metres.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// A cylinder along its pose's z, centred on it (Foxglove `CylinderPrimitive`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CylinderPrimitive {
    /// Centre and orientation.
    pub pose: FoxglovePose,
    /// Diameters along x and y, length along z, metres.
    pub size: Vector3,
    /// Scale of the bottom face's diameter.
    pub bottom_scale: f64,
    /// Scale of the top face's diameter.
    pub top_scale: f64,
    /// Colour.
    pub color: Color,
}

impl CylinderPrimitive {
    /// A cylinder of `radius` from `a` to `b`.
    pub fn between(a: [f64; 3], b: [f64; 3], radius: f64, color: Color) -> Self {
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let length = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        Self {
            pose: FoxglovePose {
                position: [
                    f64::midpoint(a[0], b[0]),
                    f64::midpoint(a[1], b[1]),
                    f64::midpoint(a[2], b[2]),
                ]
                .into(),
                orientation: Quaternion::z_onto(d),
            },
            size: [2.0 * radius, 2.0 * radius, length].into(),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color,
        }
    }
}

/// Lines through points (Foxglove `LinePrimitive`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LinePrimitive {
    /// 0: a strip through the points, 1: a closed loop, 2: pairs of points.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Origin of the points.
    pub pose: FoxglovePose,
    /// Thickness, metres (pixels when `scale_invariant`).
    pub thickness: f64,
    /// Whether `thickness` is in pixels.
    pub scale_invariant: bool,
    /// The points.
    pub points: Vec<Vector3>,
    /// Colour of every point when `colors` is empty.
    pub color: Color,
    /// Per-point colours.
    pub colors: Vec<Color>,
    /// Indices into `points` (empty: all, in order).
    pub indices: Vec<u32>,
}

/// Triangles (Foxglove `TriangleListPrimitive`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TriangleListPrimitive {
    /// Origin of the points.
    pub pose: FoxglovePose,
    /// Vertices, three per triangle.
    pub points: Vec<Vector3>,
    /// Colour of every vertex when `colors` is empty.
    pub color: Color,
    /// Per-vertex colours.
    pub colors: Vec<Color>,
    /// Indices into `points` (empty: all, in order).
    pub indices: Vec<u32>,
}

/// Text in the scene (Foxglove `TextPrimitive`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TextPrimitive {
    /// Position of the text.
    pub pose: FoxglovePose,
    /// Whether the text always faces the camera.
    pub billboard: bool,
    /// Font size (pixels when `scale_invariant`, else metres).
    pub font_size: f64,
    /// Whether `font_size` is in pixels.
    pub scale_invariant: bool,
    /// Colour.
    pub color: Color,
    /// The text.
    pub text: String,
}

/// A 3D model (Foxglove `ModelPrimitive`); deixis sends none.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelPrimitive {
    /// Origin of the model.
    pub pose: FoxglovePose,
    /// Scale along each axis.
    pub scale: Vector3,
    /// Colour, used when `override_color`.
    pub color: Color,
    /// Whether `color` replaces the model's own.
    pub override_color: bool,
    /// Where the model is (empty when embedded in `data`).
    pub url: String,
    /// Media type of `data`.
    pub media_type: String,
    /// The model's bytes, base64 in JSON.
    #[serde(with = "crate::codec::base64_bytes")]
    #[schemars(with = "String", extend("contentEncoding" = "base64"))]
    pub data: Vec<u8>,
}

/// One thing in the scene (Foxglove `SceneEntity`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneEntity {
    /// Time of the entity.
    pub timestamp: FoxgloveTime,
    /// Frame its primitives are in.
    pub frame_id: String,
    /// Id; a later entity with the same id replaces it.
    pub id: String,
    /// How long it shows; zero: until replaced or deleted.
    pub lifetime: FoxgloveDuration,
    /// Whether it moves with its frame after it is received.
    pub frame_locked: bool,
    /// What it is, as keys and values.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows.
    pub arrows: Vec<ArrowPrimitive>,
    /// Boxes.
    pub cubes: Vec<CubePrimitive>,
    /// Spheres.
    pub spheres: Vec<CubePrimitive>,
    /// Cylinders.
    pub cylinders: Vec<CylinderPrimitive>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Triangles.
    pub triangles: Vec<TriangleListPrimitive>,
    /// Texts.
    pub texts: Vec<TextPrimitive>,
    /// Models.
    pub models: Vec<ModelPrimitive>,
}

impl SceneEntity {
    /// An empty entity `id` in the base frame at `stamp_ns`, shown until replaced.
    pub fn new(id: &str, stamp_ns: u64) -> Self {
        Self {
            timestamp: FoxgloveTime::from_ns(stamp_ns),
            frame_id: BASE_FRAME.into(),
            id: id.to_string(),
            lifetime: FoxgloveDuration::default(),
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }

    /// The entity with `key = value` in its metadata.
    pub fn with(mut self, key: &str, value: &str) -> Self {
        self.metadata.push(KeyValuePair {
            key: key.to_string(),
            value: value.to_string(),
        });
        self
    }
}

/// Removes entities (Foxglove `SceneEntityDeletion`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneEntityDeletion {
    /// Time of the deletion.
    pub timestamp: FoxgloveTime,
    /// 0: the entity `id`; 1: every entity of this stream.
    #[serde(rename = "type")]
    pub kind: u8,
    /// The entity removed (type 0).
    pub id: String,
}

impl SceneEntityDeletion {
    /// Deletes every entity this stream showed before, at `stamp_ns`.
    pub fn all(stamp_ns: u64) -> Self {
        Self {
            timestamp: FoxgloveTime::from_ns(stamp_ns),
            kind: 1,
            id: String::new(),
        }
    }
}

/// What a component shows in 3D (streams `robot/3d`, `scene/3d`, `hand/3d`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneUpdate {
    /// Message envelope.
    pub envelope: Envelope,
    /// Entities removed first (Foxglove field).
    pub deletions: Vec<SceneEntityDeletion>,
    /// Entities added or replaced (Foxglove field).
    pub entities: Vec<SceneEntity>,
}

impl_event!(
    FoxgloveCalibration => FoxgloveCalibration,
    FrameTransforms => CameraTransforms,
    SceneUpdate => RobotScene,
);
