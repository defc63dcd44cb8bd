//! The one place where events become bytes and back: JSON, with base64 for binary fields.

use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::{Envelope, Event};

/// A payload that is not a valid event of the expected type.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The bytes are not JSON of the expected shape.
    #[error("not a valid {type_name}: {reason}")]
    Invalid {
        /// Rust type that was expected.
        type_name: &'static str,
        /// What serde_json said.
        reason: String,
    },
}

/// Encodes an event as the bytes that go on the wire and into recordings.
pub fn encode<T: Event>(event: &T) -> Vec<u8> {
    // Serialising plain structs of numbers, strings and vectors into a Vec cannot fail.
    let mut out = Vec::with_capacity(4096);
    match serde_json::to_writer(&mut out, event) {
        Ok(()) => out,
        Err(_) => Vec::new(),
    }
}

/// Decodes an event of type `T`.
pub fn decode<T: DeserializeOwned>(payload: &[u8]) -> Result<T, DecodeError> {
    serde_json::from_slice(payload).map_err(|e| DecodeError::Invalid {
        type_name: short_type_name::<T>(),
        reason: e.to_string(),
    })
}

/// Decodes only the envelope of any event. Events put it first, so parsing stops right after
/// it: the rest of the payload (a camera frame's megabyte of base64) is neither read nor
/// checked; whoever decodes the whole event checks it. A payload whose first field is not the
/// envelope is parsed whole.
pub fn decode_envelope(payload: &[u8]) -> Result<Envelope, DecodeError> {
    #[derive(Deserialize)]
    struct Probe {
        envelope: Envelope,
    }
    if let Some(envelope) = leading_envelope(payload) {
        return Ok(envelope);
    }
    decode::<Probe>(payload).map(|p| p.envelope)
}

/// The envelope when it is the payload's first field, read without looking further.
fn leading_envelope(payload: &[u8]) -> Option<Envelope> {
    use serde::de::{Deserializer as _, MapAccess, Visitor};
    struct First<'a>(&'a mut Option<Envelope>);
    impl<'de> Visitor<'de> for First<'_> {
        type Value = ();
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an event object")
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
            if map.next_key::<std::borrow::Cow<'de, str>>()?.as_deref() == Some("envelope") {
                *self.0 = Some(map.next_value()?);
            }
            // Stop here: the parser then reports the fields not read as an error, which is
            // ignored.
            Ok(())
        }
    }
    let mut found = None;
    let mut de = serde_json::Deserializer::from_slice(payload);
    let _ = de.deserialize_map(First(&mut found));
    found
}

/// Checks that `payload` is a valid event for the session-relative `stream`; returns its
/// envelope.
pub fn validate(stream: &str, payload: &[u8]) -> Result<Envelope, DecodeError> {
    let kind = crate::EventKind::of_stream(stream).ok_or_else(|| DecodeError::Invalid {
        type_name: "event",
        reason: format!("no event kind is carried on stream `{stream}`"),
    })?;
    kind.validate(payload)
}

fn short_type_name<T>() -> &'static str {
    let full = std::any::type_name::<T>();
    full.rsplit("::").next().unwrap_or(full)
}

/// serde adapter: `Vec<u8>` as a standard base64 string (Foxglove's JSON image encoding).
pub(crate) mod base64_bytes {
    use base64::Engine as _;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        // Streamed into the serializer: no intermediate copy of a whole image as text.
        s.collect_str(&base64::display::Base64Display::new(
            bytes,
            &base64::engine::general_purpose::STANDARD,
        ))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        base64::engine::general_purpose::STANDARD
            .decode(text.as_bytes())
            .map_err(serde::de::Error::custom)
    }
}

#[allow(dead_code)]
fn _assert_serialize<T: Serialize>() {}
