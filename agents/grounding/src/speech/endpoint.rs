//! Endpointing: audio cut into utterances by its energy.

/// Cuts a stream of audio into utterances by energy.
#[derive(Clone, Debug)]
pub struct Endpointer {
    pub(super) rate_hz: u32,
    /// A 20 ms frame louder than this RMS is speech.
    pub threshold_rms: f64,
    /// Silence that ends an utterance, frames.
    pub hangover_frames: usize,
    /// Audio kept before the first loud frame, frames.
    pub preroll_frames: usize,
    /// The longest utterance, frames (then it is cut).
    pub max_frames: usize,
    /// Samples not yet a whole frame, and the time of the first.
    pending: Vec<i16>,
    pending_ns: u64,
    /// Recent quiet frames (the pre-roll), with their times.
    quiet: std::collections::VecDeque<(u64, Vec<i16>)>,
    /// The utterance being heard: its start and samples, and the silence at its end.
    current: Option<(u64, Vec<i16>)>,
    silent_frames: usize,
    frames_in: usize,
}

/// One utterance: its first sample's time and its samples.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Utterance {
    /// Time of the first sample, ns.
    pub start_ns: u64,
    /// Samples per second.
    pub rate_hz: u32,
    /// Mono samples.
    pub samples: Vec<i16>,
}

impl Endpointer {
    /// An endpointer for audio at `rate_hz`.
    pub fn new(rate_hz: u32) -> Self {
        Self {
            rate_hz,
            threshold_rms: 300.0,
            hangover_frames: 30,
            preroll_frames: 10,
            max_frames: 1500,
            pending: Vec::new(),
            pending_ns: 0,
            quiet: std::collections::VecDeque::new(),
            current: None,
            silent_frames: 0,
            frames_in: 0,
        }
    }

    fn frame_len(&self) -> usize {
        (self.rate_hz / 50).max(1) as usize
    }

    fn ns_of(&self, samples: usize) -> u64 {
        (samples as u128 * 1_000_000_000 / u128::from(self.rate_hz)) as u64
    }

    /// Feeds mono samples whose first was captured at `stamp_ns`; returns finished utterances.
    pub fn push(&mut self, stamp_ns: u64, samples: &[i16]) -> Vec<Utterance> {
        if self.pending.is_empty() {
            self.pending_ns = stamp_ns;
        }
        self.pending.extend_from_slice(samples);
        let n = self.frame_len();
        let mut out = Vec::new();
        while self.pending.len() >= n {
            let frame: Vec<i16> = self.pending.drain(..n).collect();
            let t = self.pending_ns;
            self.pending_ns += self.ns_of(n);
            if let Some(u) = self.frame(t, frame) {
                out.push(u);
            }
        }
        out
    }

    /// Ends the utterance being heard, if any (the stream stopped).
    pub fn flush(&mut self) -> Option<Utterance> {
        let (start_ns, samples) = self.current.take()?;
        self.silent_frames = 0;
        self.frames_in = 0;
        Some(Utterance {
            start_ns,
            rate_hz: self.rate_hz,
            samples,
        })
    }

    fn frame(&mut self, t: u64, frame: Vec<i16>) -> Option<Utterance> {
        let rms = (frame.iter().map(|s| f64::from(*s).powi(2)).sum::<f64>()
            / frame.len().max(1) as f64)
            .sqrt();
        let loud = rms > self.threshold_rms;
        match &mut self.current {
            None if loud => {
                let start = self.quiet.front().map_or(t, |(qt, _)| *qt);
                let mut samples: Vec<i16> = self.quiet.drain(..).flat_map(|(_, f)| f).collect();
                samples.extend_from_slice(&frame);
                self.current = Some((start, samples));
                self.silent_frames = 0;
                self.frames_in = 1;
                None
            }
            None => {
                self.quiet.push_back((t, frame));
                while self.quiet.len() > self.preroll_frames {
                    self.quiet.pop_front();
                }
                None
            }
            Some((_, samples)) => {
                samples.extend_from_slice(&frame);
                self.frames_in += 1;
                self.silent_frames = if loud { 0 } else { self.silent_frames + 1 };
                if self.silent_frames >= self.hangover_frames || self.frames_in >= self.max_frames {
                    // Keep 0.2 s of the trailing silence.
                    let keep = self.hangover_frames.saturating_sub(10) * self.frame_len();
                    let (start, mut samples) = self.current.take()?;
                    let cut = samples.len().saturating_sub(keep.min(samples.len()));
                    if self.silent_frames >= self.hangover_frames {
                        samples.truncate(cut.max(1));
                    }
                    self.silent_frames = 0;
                    self.frames_in = 0;
                    return Some(Utterance {
                        start_ns: start,
                        rate_hz: self.rate_hz,
                        samples,
                    });
                }
                None
            }
        }
    }
}
