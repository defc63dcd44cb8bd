//! Speech as recognised words with timings.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::envelope::impl_event;
use crate::Envelope;

/// One recognised word.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Word {
    /// The word as recognised.
    pub text: String,
    /// Start time, ns on the session clock.
    pub start_ns: u64,
    /// End time, ns on the session clock.
    pub end_ns: u64,
    /// Recogniser confidence, 0..1.
    pub confidence: f32,
}

/// An utterance (stream `speech/words`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SpeechWords {
    /// Message envelope.
    pub envelope: Envelope,
    /// Utterance number within the session.
    pub utterance: u64,
    /// The words, in order.
    pub words: Vec<Word>,
    /// The whole text.
    pub text: String,
    /// Whether the recogniser is done with this utterance.
    pub is_final: bool,
}

impl_event!(SpeechWords => SpeechWords);

/// A stretch of microphone audio (stream `audio/<mic>`): 16-bit little-endian PCM.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AudioChunk {
    /// Message envelope.
    pub envelope: Envelope,
    /// Capture time of the first sample, ns on the session clock.
    pub stamp_ns: u64,
    /// Samples per second (per channel).
    pub sample_rate_hz: u32,
    /// Interleaved channels.
    pub channels: u16,
    /// Samples, signed 16-bit little-endian, interleaved; base64 in JSON.
    #[serde(with = "crate::codec::base64_bytes")]
    #[schemars(with = "String", extend("contentEncoding" = "base64"))]
    pub data: Vec<u8>,
}

impl_event!(AudioChunk => AudioChunk);

/// One word as a recognition endpoint gave it, in seconds from its utterance's start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AsrWord {
    /// The word.
    pub text: String,
    /// Start, seconds from the utterance's first sample.
    pub start_s: f64,
    /// End, seconds from the utterance's first sample.
    pub end_s: f64,
    /// Confidence, 0..1.
    pub confidence: f32,
}

/// One utterance sent to a recognition endpoint and its answer (stream `asr/exchange`), so a
/// later re-run can serve the same answer offline (`--swap speech=recorded`). Holds no wall
/// clock: the bytes are the same on every run that gets the same answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AsrExchange {
    /// Message envelope.
    pub envelope: Envelope,
    /// SHA-256 of the utterance's rate and samples: the key a recorded recogniser answers by.
    pub audio_hash: String,
    /// The utterance's first sample, ns on the session clock.
    pub utterance_start_ns: u64,
    /// Endpoint URL.
    pub endpoint: String,
    /// Model name sent.
    pub model: String,
    /// The words it answered.
    pub words: Vec<AsrWord>,
}

impl_event!(AsrExchange => AsrExchange);
