//! The one place where events become bytes and back: JSON for events, protobuf for camera
//! frames ([`crate::proto`]); JSON frames of older recordings still read.

use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::{Envelope, Event};

/// A payload that is not a valid event of the expected type.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The bytes are not JSON of the expected shape.
    #[error("not a valid {type_name}: {source}")]
    Invalid {
        /// Rust type that was expected.
        type_name: &'static str,
        /// What serde_json said (kept, not formatted: a flood of bad payloads costs no
        /// string formatting until someone prints one).
        #[source]
        source: serde_json::Error,
    },
    /// The bytes are not the type's binary encoding.
    #[error(transparent)]
    Binary(crate::proto::ProtoError),
    /// No event kind is carried on the stream.
    #[error("not a valid event: no event kind is carried on stream `{stream}`")]
    UnknownStream {
        /// The session-relative stream.
        stream: String,
    },
}

/// Encodes an event as the bytes that go on the wire and into recordings: JSON, or the type's
/// binary encoding (camera frames: protobuf).
pub fn encode<T: Event>(event: &T) -> Vec<u8> {
    if let Some(bytes) = event.encode_binary() {
        return bytes;
    }
    // Serialising plain structs of numbers, strings and vectors into a Vec cannot fail.
    let mut out = Vec::with_capacity(4096);
    match serde_json::to_writer(&mut out, event) {
        Ok(()) => out,
        Err(_) => Vec::new(),
    }
}

/// Decodes an event of type `T`.
pub fn decode<T: Event>(payload: &[u8]) -> Result<T, DecodeError> {
    // A type with a binary encoding reads it, and JSON too (recordings made before it: a
    // JSON payload starts with `{`, which no protobuf message of ours does).
    if payload.first() != Some(&b'{') {
        if let Some(decoded) = T::decode_binary(payload) {
            return decoded.map_err(DecodeError::Binary);
        }
    }
    decode_json(payload)
}

/// Decodes JSON of any shape (an event's, or a probe of one).
fn decode_json<T: DeserializeOwned>(payload: &[u8]) -> Result<T, DecodeError> {
    serde_json::from_slice(payload).map_err(|source| DecodeError::Invalid {
        type_name: short_type_name::<T>(),
        source,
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
    if payload.first().is_some_and(|b| *b != b'{') {
        return crate::proto::envelope_of(payload).map_err(DecodeError::Binary);
    }
    if let Some(envelope) = leading_envelope(payload) {
        return Ok(envelope);
    }
    decode_json::<Probe>(payload).map(|p| p.envelope)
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
    let kind = crate::EventKind::of_stream(stream).ok_or_else(|| DecodeError::UnknownStream {
        stream: stream.to_string(),
    })?;
    kind.validate(payload)
}

/// Payloads smaller than this are decoded whole when validated.
const BINARY_SPLIT_MIN: usize = 16 * 1024;

/// For validation: the payload with the contents of its `"data":"..."` string (the base64 of a
/// frame or an audio chunk) removed, when those contents are valid standard base64; `None`
/// otherwise (small payloads, no such field, other spacing, bad base64).
///
/// Exact: outside a JSON string a `"` is never preceded by a letter inside one, so the match
/// is a string's end and the next string's start; base64 holds no `"` or `\`, so the next
/// `"` ends it. Putting valid base64 back into the emptied string gives the original, so the
/// original decodes exactly when the rest does (the caller decodes the whole payload when the
/// rest does not).
pub(crate) fn without_binary(payload: &[u8]) -> Option<Vec<u8>> {
    if payload.len() < BINARY_SPLIT_MIN {
        return None;
    }
    let start = binary_start(payload)?;
    split_at_binary(payload, start, symbol_run(&payload[start..]))
}

/// [`without_binary`] while appending `payload` to `out` (always, whole, whatever it holds),
/// in one pass over the binary: the recorder checks a frame as it copies it into a chunk.
pub(crate) fn copy_without_binary(payload: &[u8], out: &mut Vec<u8>) -> Option<Vec<u8>> {
    let start = (payload.len() >= BINARY_SPLIT_MIN)
        .then(|| binary_start(payload))
        .flatten();
    let Some(start) = start else {
        out.extend_from_slice(payload);
        return None;
    };
    out.reserve(payload.len());
    out.extend_from_slice(&payload[..start]);
    let run = copy_symbol_run(&payload[start..], out);
    split_at_binary(payload, start, run)
}

/// Where the contents of the `"data":"` string begin.
fn binary_start(payload: &[u8]) -> Option<usize> {
    const KEY: &[u8] = b"\"data\":\"";
    Some(memchr::memmem::find(payload, KEY)? + KEY.len())
}

/// Given the run of base64 symbols at `start`: at most two `=`, then the closing quote, and
/// the payload without the string's contents.
fn split_at_binary(payload: &[u8], start: usize, run: usize) -> Option<Vec<u8>> {
    let mut end = start + run;
    while end < payload.len() && payload[end] == b'=' && end - start - run < 2 {
        end += 1;
    }
    if payload.get(end) != Some(&b'"') || !is_base64_tail(&payload[start..end], run) {
        return None;
    }
    let mut rest = Vec::with_capacity(payload.len() - (end - start));
    rest.extend_from_slice(&payload[..start]);
    rest.extend_from_slice(&payload[end..]);
    Some(rest)
}

/// Appends `text` to `out` and returns how many of its leading bytes are base64 symbols. Each
/// span is copied, then checked in its copy while that is in the first-level cache: `text` is
/// read from memory once, by the copy, which streams it faster than the check could.
fn copy_symbol_run(text: &[u8], out: &mut Vec<u8>) -> usize {
    const SPAN: usize = 4096;
    let mut run = None;
    for (i, span) in text.chunks(SPAN).enumerate() {
        let at = out.len();
        out.extend_from_slice(span);
        if run.is_none() {
            let n = symbol_run(&out[at..]);
            if n < span.len() {
                run = Some(i * SPAN + n);
            }
        }
    }
    run.unwrap_or(text.len())
}

/// A standard base64 symbol (`A-Z`, `a-z`, `0-9`, `+`, `/`), branch-free.
#[inline]
#[allow(clippy::needless_bitwise_bool)] // branch-free on purpose: it vectorises
fn symbol(b: u8) -> bool {
    // Letters fold onto lower case; `/` and the digits are one range.
    ((b | 0x20).wrapping_sub(b'a') < 26) | (b.wrapping_sub(b'/') < 11) | (b == b'+')
}

/// How many leading bytes are base64 symbols. Whole blocks are checked without branches, so
/// the compiler vectorises it.
fn symbol_run(text: &[u8]) -> usize {
    let mut blocks = text.chunks_exact(64);
    let mut n = 0;
    for block in &mut blocks {
        let bad = block
            .iter()
            .fold(0_u8, |bad, &b| bad | u8::from(!symbol(b)));
        if bad != 0 {
            return n + block.iter().take_while(|&&b| symbol(b)).count();
        }
        n += 64;
    }
    n + blocks
        .remainder()
        .iter()
        .take_while(|&&b| symbol(b))
        .count()
}

/// Whether `text`, whose first `symbols` bytes are alphabet symbols, is what the standard
/// base64 engine decodes (canonical padding), without decoding it: every quantum but the last
/// holds only symbols (known from the one scan); the engine checks the last (padding and
/// trailing bits).
fn is_base64_tail(text: &[u8], symbols: usize) -> bool {
    use base64::Engine as _;
    if !text.len().is_multiple_of(4) {
        return false;
    }
    if text.is_empty() {
        return true;
    }
    let last = &text[text.len() - 4..];
    symbols >= text.len() - 4
        && base64::engine::general_purpose::STANDARD
            .decode(last)
            .is_ok()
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

#[cfg(test)]
mod tests {
    use super::*;
    use base64::Engine as _;

    /// Camera frames encode as protobuf; their JSON form (recordings made before) still
    /// decodes, to the same frame.
    #[test]
    fn frames_encode_as_protobuf_and_their_json_form_still_decodes() {
        let image = crate::CameraImage {
            envelope: Envelope::default(),
            timestamp: crate::FoxgloveTime::from_ns(5),
            frame_id: r#"cam "data":"" 0"#.into(),
            width: 64,
            height: 48,
            encoding: "rgb8".into(),
            step: 192,
            data: (0..64 * 48 * 3).map(|i| (i * 7 % 251) as u8).collect(),
            intrinsics: crate::Intrinsics::default(),
        };
        let bytes = encode(&image);
        assert_eq!(bytes, crate::proto::encode_raw(&image));
        assert_eq!(decode::<crate::CameraImage>(&bytes).unwrap(), image);
        let json = serde_json::to_vec(&image).unwrap();
        assert_eq!(decode::<crate::CameraImage>(&json).unwrap(), image);
        assert_eq!(decode_envelope(&bytes).unwrap(), image.envelope);
        let compressed = crate::CompressedImage {
            envelope: Envelope::default(),
            timestamp: crate::FoxgloveTime::from_ns(5),
            frame_id: "c".into(),
            format: "png".into(),
            data: vec![0xff; 10_000],
            intrinsics: crate::Intrinsics::default(),
        };
        let bytes = encode(&compressed);
        assert_eq!(
            decode::<crate::CompressedImage>(&bytes).unwrap(),
            compressed
        );
        let json = serde_json::to_vec(&compressed).unwrap();
        assert_eq!(decode::<crate::CompressedImage>(&json).unwrap(), compressed);
        // An event without a binary encoding is JSON only.
        assert!(decode::<crate::RobotSay>(&bytes).is_err());
    }

    #[test]
    fn base64_check_agrees_with_decoding() {
        let alphabet = b"AZaz09+/=-_ *\"\\\n";
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let (mut valid, mut total) = (0, 0);
        for len in 0..90 {
            for _ in 0..300 {
                let good = base64::engine::general_purpose::STANDARD
                    .encode((0..len).map(|_| next() as u8).collect::<Vec<u8>>());
                let mut text = good.into_bytes();
                // Mostly valid text, with a symbol or two changed now and then.
                for _ in 0..(next() % 3) {
                    if !text.is_empty() && next() % 2 == 0 {
                        let i = (next() as usize) % text.len();
                        text[i] = alphabet[(next() as usize) % alphabet.len()];
                    }
                }
                let want = base64::engine::general_purpose::STANDARD
                    .decode(&text)
                    .is_ok();
                assert_eq!(
                    is_base64_tail(&text, symbol_run(&text)),
                    want,
                    "{:?}",
                    String::from_utf8_lossy(&text)
                );
                valid += usize::from(want);
                total += 1;
            }
        }
        assert!(valid > total / 3 && valid < total, "{valid} of {total}");
    }

    /// The copying check splits exactly where the plain check does, and always appends the
    /// whole payload, whatever is wrong with it and in whichever of its spans.
    #[test]
    fn copying_check_agrees_and_copies_everything() {
        let data = base64::engine::general_purpose::STANDARD.encode(vec![7_u8; 30_001]);
        let payload = format!(r#"{{"envelope":{{"seq":1}},"data":"{data}","w":2}}"#);
        let at = payload.find("\"data\":\"").unwrap() + 8;
        let mut cases = vec![payload.clone().into_bytes()];
        // A bad symbol in the first span, at the spans' edges, in the last span.
        for i in [0, 100, 4095, 4096, 4097, 8191, data.len() - 5] {
            let mut bad = payload.clone().into_bytes();
            bad[at + i] = b'*';
            cases.push(bad);
        }
        // No closing quote, bad padding, an escape, no field, too small.
        cases.push(payload.as_bytes()[..payload.len() - 10].to_vec());
        cases.push(payload.replacen("=\"", "===\"", 1).into_bytes());
        cases.push(payload.replacen("BwcH", "\\u0042", 1).into_bytes());
        cases.push(payload.replacen("\"data\"", "\"dat\"", 1).into_bytes());
        cases.push(br#"{"data":"AAAA"}"#.to_vec());
        let mut splits = 0;
        for case in &cases {
            let mut out = b"prefix".to_vec();
            let split = copy_without_binary(case, &mut out);
            assert_eq!(split, without_binary(case));
            assert_eq!(&out[..6], b"prefix");
            assert_eq!(&out[6..], &case[..]);
            splits += usize::from(split.is_some());
        }
        assert_eq!(splits, 1, "only the valid payload splits");
    }

    #[test]
    fn binary_is_split_only_when_it_is_base64() {
        let data = base64::engine::general_purpose::STANDARD.encode(vec![7_u8; 30_000]);
        let payload = format!(r#"{{"envelope":{{"seq":1}},"data":"{data}","w":2}}"#);
        let rest = without_binary(payload.as_bytes()).unwrap();
        assert_eq!(rest, br#"{"envelope":{"seq":1},"data":"","w":2}"#);
        // A bad symbol, an escape, a small payload or other spacing: no split.
        let bad = payload.replacen("BwcH", "Bw*H", 1);
        assert!(without_binary(bad.as_bytes()).is_none());
        let escaped = payload.replacen("BwcH", "\\u0042wcH", 1);
        assert!(without_binary(escaped.as_bytes()).is_none());
        assert!(without_binary(br#"{"data":"AAAA"}"#).is_none());
        let spaced = payload.replacen("\"data\":\"", "\"data\": \"", 1);
        assert!(without_binary(spaced.as_bytes()).is_none());
    }
}
