//! deixis event types: the contract between agents, recorder and replay.
//!
//! Pure data: serde types, key expressions, schema versions and the one encode/decode entry
//! point ([`encode`], [`decode`]). No I/O, no zenoh, no MCAP. Every message on the bus is a
//! JSON object whose first field is the [`Envelope`]; camera images additionally carry the
//! fields of Foxglove's `foxglove.RawImage` / `foxglove.CompressedImage` at the top level, and
//! calibrations, transforms and scene updates those of Foxglove's 3D messages, so a recording
//! opens in Foxglove, in 2D and in 3D, as it is.

mod camera;
mod codec;
mod consent;
mod envelope;
mod foxglove;
mod hand;
pub mod key;
mod kind;
mod lab;
mod plan;
pub mod proto;
mod robot;
mod scene;
mod speech;
pub mod stream;
mod study;

pub use camera::{
    Calibration, CameraCalibration, CameraImage, CompressedImage, CompressedVideo, FoxgloveTime,
    Intrinsics, Pose, DEPTH_ENCODING, H264_FORMAT, RGB_ENCODING, RVL_FORMAT,
};
pub use codec::{decode, decode_envelope, encode, validate, DecodeError};
pub use consent::{AgentKind, Consent, UnknownAgentKind};
pub use envelope::{Envelope, Event, EventId};
pub use foxglove::{
    ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, FoxgloveCalibration, FoxgloveDuration,
    FoxglovePose, FrameTransform, FrameTransforms, KeyValuePair, LinePrimitive, ModelPrimitive,
    Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, TextPrimitive,
    TriangleListPrimitive, Vector3, BASE_FRAME,
};
pub use hand::{
    CameraHands, Gesture, Hand2D, Hand3D, HandState, Handedness, Landmark2D, PointingRay,
    LANDMARK_COUNT,
};
pub use key::{Key, KeyError};
pub use kind::EventKind;
pub use lab::{AgentChange, ClockSample, LabAgent};
pub use plan::{LlmExchange, LlmParameters, PlanFailure, PlanProgram, PlanRequest};
pub use robot::{
    CommandFailure, Primitive, RobotCommand, RobotResult, RobotSay, RobotState, SayKind,
};
pub use scene::{SceneObject, SceneObjects};
pub use speech::{AsrExchange, AsrWord, AudioChunk, SpeechWords, Word};
pub use stream::{
    streams, Congestion, Family, OnStream, Priority, Scope, Stream, StreamSpec, Topic, SPECS,
};
pub use study::{
    Answer, Condition, ParticipantAnswer, Pedal, StudyTrial, Target, TrialFailure, TrialPhase,
};

/// Version of the event schemas. Recorded in every channel's metadata; a reader refuses a
/// recording whose version is newer than its own.
pub const SCHEMA_VERSION: u32 = 1;

/// JSON Schema of every event kind, sorted by schema name, as `(file stem, schema)`.
///
/// The CLI writes these to `schemas/json/`; a test fails when the files there are stale.
pub fn json_schemas() -> Vec<(String, serde_json::Value)> {
    let mut out: Vec<(String, serde_json::Value)> = EventKind::ALL
        .iter()
        .map(|kind| (kind.schema_name().to_string(), kind.json_schema()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out.dedup_by(|a, b| a.0 == b.0);
    out
}
