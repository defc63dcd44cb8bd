//! A microphone from a file: a WAV played into `audio/<id>` in 100 ms chunks.

use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::{streams, AudioChunk, Envelope, Topic};

use super::{Wav, COMPONENT_VERSION};

/// Publishes a WAV file as `audio/<mic>` chunks at its own pace (live: real time), then a
/// second of silence so the last utterance ends.
pub struct WavSource {
    id: String,
    stream: Topic<AudioChunk>,
    wav: Wav,
    chunk: usize,
    next: usize,
    start_ns: u64,
    total: usize,
}

/// Samples per chunk: 100 ms.
const CHUNK_S: f64 = 0.1;

impl WavSource {
    /// A source for `wav` on stream `audio/<mic>`.
    pub fn new(wav: Wav, mic: &str) -> Self {
        let chunk = ((f64::from(wav.rate_hz) * CHUNK_S) as usize).max(1);
        let total = wav.samples.len() / usize::from(wav.channels.max(1)) + wav.rate_hz as usize;
        Self {
            id: format!("mic-{mic}"),
            stream: streams::AUDIO.of(mic),
            wav,
            chunk,
            next: 0,
            start_ns: 0,
            total,
        }
    }

    fn ns_of(&self, frames: usize) -> u64 {
        (frames as u128 * 1_000_000_000 / u128::from(self.wav.rate_hz)) as u64
    }
}

impl Component for WavSource {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self) -> String {
        format!(
            "deixis-grounding/{}+wav+c{COMPONENT_VERSION}",
            env!("CARGO_PKG_VERSION")
        )
    }

    fn subscriptions(&self) -> Vec<String> {
        Vec::new()
    }

    fn start(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        self.start_ns = ctx.now_ns();
        ctx.set_timer(self.start_ns, 0);
        Ok(())
    }

    fn handle(&mut self, _input: &Incoming, _ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        Ok(())
    }

    fn on_timer(&mut self, _token: u64, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        if self.next >= self.total {
            return Ok(());
        }
        let c = usize::from(self.wav.channels.max(1));
        let end = (self.next + self.chunk).min(self.total);
        let mut data = Vec::with_capacity((end - self.next) * c * 2);
        for frame in self.next..end {
            for ch in 0..c {
                let s = self.wav.samples.get(frame * c + ch).copied().unwrap_or(0);
                data.extend_from_slice(&s.to_le_bytes());
            }
        }
        let stamp_ns = self.start_ns + self.ns_of(self.next);
        let stream = self.stream.clone();
        ctx.publish(
            stream,
            AudioChunk {
                envelope: Envelope::default(),
                stamp_ns,
                sample_rate_hz: self.wav.rate_hz,
                channels: self.wav.channels,
                data,
            },
        );
        self.next = end;
        if self.next < self.total {
            ctx.set_timer(self.start_ns + self.ns_of(self.next), 0);
        }
        Ok(())
    }

    fn finished(&self) -> bool {
        self.next >= self.total
    }
}
