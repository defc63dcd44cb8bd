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

/// Decodes only the envelope of any event, skipping the rest of the payload.
pub fn decode_envelope(payload: &[u8]) -> Result<Envelope, DecodeError> {
    #[derive(Deserialize)]
    struct Probe {
        envelope: Envelope,
    }
    decode::<Probe>(payload).map(|p| p.envelope)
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
