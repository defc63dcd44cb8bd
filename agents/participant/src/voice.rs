//! The participant's voice: its instructions spoken by espeak-ng (Debian's), in a voice and at
//! a rate of its own, over room noise, on the microphone stream the live microphone agent
//! publishes (`audio/mic0`, 16-bit mono chunks of 100 ms).
//!
//! The audio is a sensor input like the camera frames: a re-run with `--swap speech=...` feeds
//! it to a recogniser, which replaces the simulated recogniser's `speech/words`. The noise is
//! drawn from a generator of its own (seeded from the session), so a study with sound makes
//! the same random draws, and so the same trials, as the same study without.

use std::collections::BTreeMap;
use std::process::Command;

use deixis_grounding::speech::read_wav;
use deixis_schemas::{AudioChunk, Envelope};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::hand::gaussian;

/// The microphone's id (its stream is `audio/mic0`), as `deixis agent mic` names its default
/// microphone.
pub const MIC_ID: &str = "mic0";
/// Samples per second on the microphone (espeak-ng's own rate).
pub const RATE_HZ: u32 = 22_050;
/// Samples per chunk: 100 ms, as the microphone agent sends them.
const CHUNK: u64 = RATE_HZ as u64 / 10;

/// Voices a native speaker may have (espeak-ng voice and variant). Whisper tiny.en hears
/// these well enough for most instructions (and mishears some, as it does people).
const NATIVE_VOICES: [&str; 4] = ["en-us+f3", "en-us-nyc+f2", "en-gb-x-rp+m3", "en-us"];
/// Voices of the other participants: accents Whisper finds harder.
const OTHER_VOICES: [&str; 3] = ["en-029", "en-gb", "en-gb-scotland+m1"];

/// How a participant sounds.
#[derive(Clone, Debug, PartialEq)]
pub struct Voice {
    /// The espeak-ng voice (`en-us+f3`).
    pub espeak: String,
    /// Speaking rate, words per minute.
    pub words_per_minute: u32,
    /// The room's noise, RMS in dB below full scale.
    pub noise_dbfs: f64,
    /// Seeds the noise.
    pub seed: u64,
}

impl Voice {
    /// The voice of the participant numbered `index` (0-based): native speakers and the others
    /// each cycle through their voices; the rate goes from 140 to 175 words per minute.
    pub fn of(index: usize, native: bool, noise_dbfs: f64, seed: u64) -> Self {
        let voices: &[&str] = if native {
            &NATIVE_VOICES
        } else {
            &OTHER_VOICES
        };
        Self {
            espeak: voices[index % voices.len()].to_string(),
            words_per_minute: 140 + (index as u32 * 5) % 40,
            noise_dbfs,
            seed,
        }
    }
}

/// `text` spoken in `voice` by espeak-ng: mono samples at [`RATE_HZ`].
pub fn speak(text: &str, voice: &Voice) -> Result<Vec<i16>, String> {
    let out = Command::new("espeak-ng")
        .args(["-v", &voice.espeak, "-s", &voice.words_per_minute.to_string()])
        .arg("--stdout")
        .arg(text)
        .output()
        .map_err(|e| format!("espeak-ng: {e} (Debian's espeak-ng speaks a study's audio; `just setup` installs it)"))?;
    if !out.status.success() {
        let why = String::from_utf8_lossy(&out.stderr);
        return Err(format!(
            "espeak-ng -v {} failed ({}): {}",
            voice.espeak,
            out.status,
            why.lines().next().unwrap_or("no message")
        ));
    }
    let wav = read_wav(&out.stdout).map_err(|e| format!("espeak-ng's output: {e}"))?;
    let mono = wav.mono();
    Ok(if wav.rate_hz == RATE_HZ {
        mono
    } else {
        resample(&mono, wav.rate_hz, RATE_HZ)
    })
}

/// Linear resampling.
fn resample(samples: &[i16], from: u32, to: u32) -> Vec<i16> {
    let n = (samples.len() as u64 * u64::from(to) / u64::from(from.max(1))) as usize;
    (0..n)
        .map(|i| {
            let x = i as f64 * f64::from(from) / f64::from(to);
            let k = x as usize;
            let last = samples.len().saturating_sub(1);
            let (a, b) = (
                samples.get(k.min(last)).copied().unwrap_or(0),
                samples.get((k + 1).min(last)).copied().unwrap_or(0),
            );
            let f = x - k as f64;
            (f64::from(a) * (1.0 - f) + f64::from(b) * f).round() as i16
        })
        .collect()
}

/// The microphone in the room: noise, with the person's utterances mixed in where they were
/// said. It is read one 100 ms chunk at a time, in order.
pub struct Microphone {
    voice: Voice,
    noise: ChaCha8Rng,
    /// When its first sample was captured, ns.
    start_ns: u64,
    /// Samples handed out so far.
    next: u64,
    /// Utterances: first sample's index and samples, in order of their start.
    said: Vec<(u64, Vec<i16>)>,
    /// What each text sounds like in this voice.
    spoken: BTreeMap<String, Vec<i16>>,
}

impl Microphone {
    /// A microphone that starts capturing at `start_ns`.
    pub fn new(voice: Voice, start_ns: u64) -> Self {
        Self {
            noise: ChaCha8Rng::seed_from_u64(voice.seed),
            voice,
            start_ns,
            next: 0,
            said: Vec::new(),
            spoken: BTreeMap::new(),
        }
    }

    fn sample_at(&self, ns: u64) -> u64 {
        (u128::from(ns.saturating_sub(self.start_ns)) * u128::from(RATE_HZ) / 1_000_000_000) as u64
    }

    fn ns_of(&self, sample: u64) -> u64 {
        self.start_ns + (u128::from(sample) * 1_000_000_000 / u128::from(RATE_HZ)) as u64
    }

    /// The person says `text` from `at_ns` on; returns when they stop, ns.
    pub fn say(&mut self, text: &str, at_ns: u64) -> Result<u64, String> {
        let samples = if let Some(s) = self.spoken.get(text) {
            s.clone()
        } else {
            let s = speak(text, &self.voice)?;
            self.spoken.insert(text.to_string(), s.clone());
            s
        };
        // Not before what has already been captured.
        let first = self.sample_at(at_ns).max(self.next);
        let end = self.ns_of(first + samples.len() as u64);
        self.said.push((first, samples));
        Ok(end)
    }

    /// When the next chunk is complete (and can be sent), ns.
    pub fn next_due_ns(&self) -> u64 {
        self.ns_of(self.next + CHUNK)
    }

    /// The next 100 ms of audio.
    pub fn chunk(&mut self) -> AudioChunk {
        let (from, to) = (self.next, self.next + CHUNK);
        let rms = 32768.0 * 10f64.powf(self.voice.noise_dbfs / 20.0);
        let mut mixed: Vec<f64> = (from..to)
            .map(|_| gaussian(&mut self.noise) * rms)
            .collect();
        for (first, samples) in &self.said {
            let end = first + samples.len() as u64;
            for i in from.max(*first)..to.min(end) {
                mixed[(i - from) as usize] += f64::from(samples[(i - first) as usize]);
            }
        }
        // Done with utterances that ended before this chunk's end.
        self.said
            .retain(|(first, samples)| first + samples.len() as u64 > to);
        self.next = to;
        AudioChunk {
            envelope: Envelope::default(),
            stamp_ns: self.ns_of(from),
            sample_rate_hz: RATE_HZ,
            channels: 1,
            data: mixed
                .iter()
                .flat_map(|s| (s.round().clamp(-32768.0, 32767.0) as i16).to_le_bytes())
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_keeps_duration_and_shape() {
        let ramp: Vec<i16> = (0..1000).map(|i| i as i16).collect();
        let out = resample(&ramp, 16_000, 22_050);
        assert_eq!(out.len(), 1378);
        assert!(out.windows(2).all(|w| w[1] >= w[0]), "still a ramp");
        assert_eq!(out[0], 0);
    }

    #[test]
    fn the_microphone_is_quiet_noise_between_utterances_and_chunks_tile_time() {
        let voice = Voice::of(0, true, -50.0, 9);
        let mut mic = Microphone::new(voice.clone(), 1_000_000_000);
        // An utterance placed by hand (no espeak-ng needed): a 440 Hz tone of 0.15 s at 1.25 s.
        let tone: Vec<i16> = (0..3307)
            .map(|i| (8000.0 * (i as f64 * 440.0 * std::f64::consts::TAU / 22050.0).sin()) as i16)
            .collect();
        mic.spoken.insert("tone".into(), tone);
        let end = mic.say("tone", 1_250_000_000).unwrap();
        // From the sample at 1.25 s (5512 after the start), for 3307 samples.
        assert_eq!(end, mic.ns_of(5512 + 3307));
        let mut last_end = 1_000_000_000;
        let mut loud = Vec::new();
        for _ in 0..6 {
            assert_eq!(mic.next_due_ns(), mic.ns_of(mic.next + CHUNK));
            let c = mic.chunk();
            assert_eq!(c.stamp_ns, last_end, "chunks follow each other");
            last_end = c.stamp_ns + 100_000_000;
            let s: Vec<f64> = c
                .data
                .chunks_exact(2)
                .map(|b| f64::from(i16::from_le_bytes([b[0], b[1]])))
                .collect();
            assert_eq!(s.len(), 2205);
            let rms = (s.iter().map(|v| v * v).sum::<f64>() / s.len() as f64).sqrt();
            loud.push(rms > 1000.0);
            if !loud[loud.len() - 1] {
                // -50 dBFS is about 104 RMS.
                assert!((60.0..160.0).contains(&rms), "noise RMS {rms}");
            }
        }
        assert_eq!(loud, [false, false, true, true, false, false]);
        // The same seed, the same noise.
        let mut again = Microphone::new(voice, 1_000_000_000);
        let mut first = Microphone::new(Voice::of(0, true, -50.0, 9), 1_000_000_000);
        assert_eq!(again.chunk(), first.chunk());
    }

    #[test]
    fn espeak_speaks_in_the_voice_and_a_bad_voice_says_why() {
        let voice = Voice::of(1, true, -60.0, 1);
        let samples = speak("give me that tool", &voice).unwrap();
        // About a second of speech at 145 words per minute.
        let s = samples.len() as f64 / f64::from(RATE_HZ);
        assert!((0.6..3.0).contains(&s), "{s} s");
        let bad = Voice {
            espeak: "xx-nonexistent".into(),
            ..voice
        };
        let e = speak("hello", &bad).unwrap_err();
        assert!(e.contains("xx-nonexistent"), "{e}");
    }
}
