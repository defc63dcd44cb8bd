//! Event kinds: which type travels on which stream, under which schema name.

use crate::Event;

macro_rules! kinds {
    ($($kind:ident: $ty:ty, $schema:literal, $pattern:literal;)*) => {
        /// Every kind of event deixis knows.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum EventKind {
            $(#[doc = concat!("`", $pattern, "` (", $schema, ")")] $kind,)*
        }

        impl EventKind {
            /// All kinds, in declaration order.
            pub const ALL: &'static [EventKind] = &[$(EventKind::$kind,)*];

            /// Schema name as stored in MCAP (Foxglove names for images and 3D).
            pub fn schema_name(self) -> &'static str {
                match self { $(EventKind::$kind => $schema,)* }
            }

            /// Stream pattern relative to the session (`*` is one chunk).
            pub fn stream_pattern(self) -> &'static str {
                match self { $(EventKind::$kind => $pattern,)* }
            }

            /// The JSON Schema of this kind's type.
            pub fn json_schema(self) -> serde_json::Value {
                match self {
                    $(EventKind::$kind => {
                        let mut schema = schemars::schema_for!($ty).to_value();
                        if let Some(obj) = schema.as_object_mut() {
                            obj.insert("title".into(), $schema.into());
                            obj.insert("$id".into(), concat!("https://deixis.invalid/schemas/", $schema, ".json").into());
                        }
                        schema
                    })*
                }
            }

            /// Checks that `payload` decodes as this kind's type and returns its envelope.
            pub fn validate(self, payload: &[u8]) -> Result<crate::Envelope, crate::DecodeError> {
                // A big binary field (a camera frame) is checked as base64 on its own and the
                // rest of the event decoded without it (exact: see `codec::without_binary`).
                if let Some(rest) = crate::codec::without_binary(payload) {
                    if let Ok(envelope) = self.validate_whole(&rest) {
                        return Ok(envelope);
                    }
                }
                self.validate_whole(payload)
            }

            /// [`validate`](Self::validate) while appending `payload` to `out`, always and
            /// whole: a frame is checked and copied in one pass over its bytes.
            pub fn validate_into(
                self,
                payload: &[u8],
                out: &mut Vec<u8>,
            ) -> Result<crate::Envelope, crate::DecodeError> {
                if let Some(rest) = crate::codec::copy_without_binary(payload, out) {
                    if let Ok(envelope) = self.validate_whole(&rest) {
                        return Ok(envelope);
                    }
                }
                self.validate_whole(payload)
            }

            /// Encodes a JSON value (an event edited as JSON: scrubbed, re-timed) as this
            /// kind's type, so its fields keep their order (the envelope first); an error if
            /// it no longer fits the type.
            pub fn reencode(self, value: serde_json::Value) -> Result<Vec<u8>, String> {
                match self {
                    $(EventKind::$kind => serde_json::from_value::<$ty>(value)
                        .map(|event| crate::encode(&event))
                        .map_err(|e| e.to_string()),)*
                }
            }

            fn validate_whole(self, payload: &[u8]) -> Result<crate::Envelope, crate::DecodeError> {
                match self {
                    $(EventKind::$kind => crate::decode::<$ty>(payload)
                        .map(|event| event.envelope),)*
                }
            }
        }

        $(const _: () = { let _ = <$ty as Event>::KIND; };)*
    };
}

kinds! {
    CameraImage: crate::CameraImage, "foxglove.RawImage", "camera/*/rgb";
    DepthImage: crate::CameraImage, "foxglove.RawImage", "camera/*/depth";
    CompressedImage: crate::CompressedImage, "foxglove.CompressedImage", "camera/*/compressed";
    CameraHands: crate::CameraHands, "deixis.CameraHands", "camera/*/hands";
    FoxgloveCalibration: crate::FoxgloveCalibration, "foxglove.CameraCalibration", "camera/*/calibration";
    CameraTransforms: crate::FrameTransforms, "foxglove.FrameTransforms", "camera/tf";
    RobotTransforms: crate::FrameTransforms, "foxglove.FrameTransforms", "robot/tf";
    RobotScene: crate::SceneUpdate, "foxglove.SceneUpdate", "robot/3d";
    ObjectScene: crate::SceneUpdate, "foxglove.SceneUpdate", "scene/3d";
    RayScene: crate::SceneUpdate, "foxglove.SceneUpdate", "hand/3d";
    Calibration: crate::Calibration, "deixis.Calibration", "calibration";
    HandState: crate::HandState, "deixis.HandState", "hand/state";
    Gesture: crate::Gesture, "deixis.Gesture", "hand/gesture";
    PointingRay: crate::PointingRay, "deixis.PointingRay", "hand/ray";
    SceneObjects: crate::SceneObjects, "deixis.SceneObjects", "scene/objects";
    DetectedObjects: crate::SceneObjects, "deixis.SceneObjects", "detector/objects";
    SpeechWords: crate::SpeechWords, "deixis.SpeechWords", "speech/words";
    AudioChunk: crate::AudioChunk, "deixis.AudioChunk", "audio/*";
    AsrExchange: crate::AsrExchange, "deixis.AsrExchange", "asr/exchange";
    PlanRequest: crate::PlanRequest, "deixis.PlanRequest", "plan/request";
    PlanProgram: crate::PlanProgram, "deixis.PlanProgram", "plan/program";
    LlmExchange: crate::LlmExchange, "deixis.LlmExchange", "llm/exchange";
    RobotCommand: crate::RobotCommand, "deixis.RobotCommand", "robot/command";
    RobotResult: crate::RobotResult, "deixis.RobotResult", "robot/result";
    RobotState: crate::RobotState, "deixis.RobotState", "robot/state";
    RobotSay: crate::RobotSay, "deixis.RobotSay", "robot/say";
    ParticipantAnswer: crate::ParticipantAnswer, "deixis.ParticipantAnswer", "participant/answer";
    StudyTrial: crate::StudyTrial, "deixis.StudyTrial", "study/trial";
    Pedal: crate::Pedal, "deixis.Pedal", "study/pedal";
    LabAgent: crate::LabAgent, "deixis.LabAgent", "lab/*/agent";
    ClockSample: crate::ClockSample, "deixis.ClockSample", "lab/*/clock";
}

impl EventKind {
    /// The kind carried on a session-relative stream (`camera/0/rgb`), if any.
    pub fn of_stream(stream: &str) -> Option<EventKind> {
        Self::ALL
            .iter()
            .copied()
            .find(|kind| crate::key::matches(kind.stream_pattern(), stream))
    }

    /// Whether this kind is a camera image (recordings keep images in chunks of their own).
    pub fn is_image(self) -> bool {
        matches!(
            self,
            EventKind::CameraImage | EventKind::DepthImage | EventKind::CompressedImage
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_map_to_kinds() {
        assert_eq!(
            EventKind::of_stream("camera/2/rgb"),
            Some(EventKind::CameraImage)
        );
        assert_eq!(
            EventKind::of_stream("camera/2/depth"),
            Some(EventKind::DepthImage)
        );
        assert_eq!(
            EventKind::of_stream("robot/state"),
            Some(EventKind::RobotState)
        );
        assert_eq!(EventKind::of_stream("camera/2/3/rgb"), None);
        assert_eq!(EventKind::of_stream("robot/dance"), None);
    }

    #[test]
    fn every_pattern_is_distinct() {
        let mut patterns: Vec<_> = EventKind::ALL.iter().map(|k| k.stream_pattern()).collect();
        patterns.sort_unstable();
        let before = patterns.len();
        patterns.dedup();
        assert_eq!(before, patterns.len());
    }
}
