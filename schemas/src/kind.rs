//! Event kinds: which type travels on which stream (the kinds themselves are the rows of
//! the table of streams, [`crate::stream`]).

pub use crate::stream::EventKind;

impl EventKind {
    /// Checks that `payload` decodes as this kind's type and returns its envelope.
    pub fn validate(self, payload: &[u8]) -> Result<crate::Envelope, crate::DecodeError> {
        if self.is_protobuf() {
            // Decoded whole (JSON too: the frames of recordings made before protobuf).
            return self.validate_whole(payload);
        }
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
        if self.is_protobuf() {
            out.extend_from_slice(payload);
            return self.validate_whole(payload);
        }
        if let Some(rest) = crate::codec::copy_without_binary(payload, out) {
            if let Ok(envelope) = self.validate_whole(&rest) {
                return Ok(envelope);
            }
        }
        self.validate_whole(payload)
    }
}

impl EventKind {
    /// The kind carried on a session-relative stream (`camera/0/rgb`), if any.
    pub fn of_stream(stream: &str) -> Option<EventKind> {
        Self::ALL
            .iter()
            .copied()
            .find(|kind| crate::key::matches_chunks_of(kind.stream_pattern(), stream))
    }

    /// The camera id and kind of a camera's stream (`camera/2/depth`: `2`, depth image): the
    /// one parser of camera streams. `None` for a stream that is not one camera's.
    pub fn of_camera_stream(stream: &str) -> Option<(&str, EventKind)> {
        Self::ALL.iter().copied().find_map(|kind| {
            let pattern = kind.stream_pattern();
            if !pattern.starts_with("camera/*/") {
                return None;
            }
            Some((crate::key::capture(pattern, stream)?.0?, kind))
        })
    }

    /// Whether this kind travels as protobuf (camera frames, [`crate::proto`]); every other
    /// kind is JSON.
    pub fn is_protobuf(self) -> bool {
        self.is_image()
    }

    /// MCAP's message encoding of this kind: `protobuf` or `json`.
    pub fn message_encoding(self) -> &'static str {
        if self.is_protobuf() {
            "protobuf"
        } else {
            "json"
        }
    }

    /// MCAP's schema encoding and data for this kind: a protobuf `FileDescriptorSet`, or the
    /// JSON Schema.
    pub fn schema_record(self) -> (&'static str, Vec<u8>) {
        if let Some(set) = crate::proto::file_descriptor_set(self.schema_name()) {
            return ("protobuf", set);
        }
        (
            "jsonschema",
            serde_json::to_vec(&self.json_schema()).unwrap_or_default(),
        )
    }

    /// Whether this kind is a camera image (recordings keep images in chunks of their own).
    pub fn is_image(self) -> bool {
        matches!(
            self,
            EventKind::CameraImage
                | EventKind::DepthImage
                | EventKind::CompressedImage
                | EventKind::CompressedDepth
                | EventKind::CompressedVideo
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_streams_parse_through_the_family_parser() {
        assert_eq!(
            EventKind::of_camera_stream("camera/2/depth"),
            Some(("2", EventKind::DepthImage))
        );
        // The camera's id agrees with its family's parser.
        assert_eq!(
            crate::streams::CAMERA_RGB.id_of("camera/p1/rgb"),
            Some("p1")
        );
        assert_eq!(
            EventKind::of_camera_stream("camera/p1/rgb").map(|(id, _)| id),
            Some("p1")
        );
        for not_a_camera in ["camera//rgb", "camera/2", "camera/2/rgb/x", "robot/state"] {
            assert_eq!(
                EventKind::of_camera_stream(not_a_camera),
                None,
                "{not_a_camera}"
            );
            assert_eq!(
                EventKind::of_stream(not_a_camera).filter(|k| k.is_image()),
                None
            );
        }
    }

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
            EventKind::of_stream("camera/2/compressed_depth"),
            Some(EventKind::CompressedDepth)
        );
        assert!(EventKind::CompressedDepth.is_image() && EventKind::CompressedDepth.is_protobuf());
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
