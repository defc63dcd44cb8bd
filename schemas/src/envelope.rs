//! The envelope every message carries.

use schemars::JsonSchema;
use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::EventKind;

/// Who sent a message, when, and what caused it.
///
/// Sequence numbers count per publisher, that is per (source, stream): a gap between two
/// consecutive numbers seen by a subscriber is a lost message.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Envelope {
    /// Agent id of the publisher (`participant`, `camera-sim`, `panda`, ...).
    pub source: String,
    /// Build id of the publishing component (crate version and component version).
    pub build: String,
    /// Stream the message was published on, relative to the session (`camera/0/rgb`).
    pub stream: String,
    /// Per-publisher sequence number, starting at 0.
    pub seq: u64,
    /// Source timestamp in nanoseconds (virtual time in replay, Unix time when live).
    pub stamp_ns: u64,
    /// Ids of the input events that caused this one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub causes: Vec<EventId>,
}

impl Envelope {
    /// The id of the message this envelope belongs to.
    pub fn id(&self) -> EventId {
        EventId {
            source: self.source.clone(),
            stream: self.stream.clone(),
            seq: self.seq,
        }
    }
}

/// Identifies one message: its publisher and sequence number.
#[derive(
    Clone, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
#[serde(deny_unknown_fields)]
pub struct EventId {
    /// Publishing agent.
    pub source: String,
    /// Stream, relative to the session.
    pub stream: String,
    /// Sequence number on that stream.
    pub seq: u64,
}

/// A typed event: a serde type with an envelope and a fixed kind.
pub trait Event: Serialize + DeserializeOwned + JsonSchema {
    /// The kind of this event (its schema and stream family).
    const KIND: EventKind;
    /// The message's envelope.
    fn envelope(&self) -> &Envelope;
    /// The message's envelope, to be filled in by the publisher.
    fn envelope_mut(&mut self) -> &mut Envelope;
    /// The type's binary encoding on the wire and in files, if it has one (camera frames:
    /// Foxglove's protobuf, [`crate::proto`]); `None`: JSON.
    fn encode_binary(&self) -> Option<Vec<u8>> {
        None
    }
    /// Reads the type's binary encoding; `None` for a type without one (JSON only).
    fn decode_binary(_bytes: &[u8]) -> Option<Result<Self, crate::proto::ProtoError>>
    where
        Self: Sized,
    {
        None
    }
}

/// Implements [`Event`] for types whose `envelope` field holds the envelope.
/// `protobuf` marks types that travel as protobuf (camera frames; their `data` field is the
/// big binary one), with their encoder and decoder.
macro_rules! impl_event {
    (protobuf $($ty:ty => $kind:ident, $encode:path, $decode:path);* $(;)?) => {
        $(impl $crate::Event for $ty {
            const KIND: $crate::EventKind = $crate::EventKind::$kind;
            fn envelope(&self) -> &$crate::Envelope { &self.envelope }
            fn envelope_mut(&mut self) -> &mut $crate::Envelope { &mut self.envelope }
            fn encode_binary(&self) -> Option<Vec<u8>> { Some($encode(self)) }
            fn decode_binary(bytes: &[u8]) -> Option<Result<Self, $crate::proto::ProtoError>> {
                Some($decode(bytes))
            }
        })*
    };
    ($($ty:ty => $kind:ident),* $(,)?) => {
        $(impl $crate::Event for $ty {
            const KIND: $crate::EventKind = $crate::EventKind::$kind;
            fn envelope(&self) -> &$crate::Envelope { &self.envelope }
            fn envelope_mut(&mut self) -> &mut $crate::Envelope { &mut self.envelope }
        })*
    };
}
pub(crate) use impl_event;
