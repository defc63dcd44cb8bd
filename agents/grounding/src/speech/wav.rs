//! WAV files: reading (PCM16, any channel count to mono) and writing.

use super::SpeechError;

/// Decoded PCM audio.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Wav {
    /// Samples per second.
    pub rate_hz: u32,
    /// Channels (interleaved in `samples`).
    pub channels: u16,
    /// Signed 16-bit samples.
    pub samples: Vec<i16>,
}

impl Wav {
    /// The samples averaged over channels.
    pub fn mono(&self) -> Vec<i16> {
        mono(&self.samples, self.channels)
    }
}

pub(super) fn mono(samples: &[i16], channels: u16) -> Vec<i16> {
    let c = usize::from(channels.max(1));
    if c == 1 {
        return samples.to_vec();
    }
    samples
        .chunks_exact(c)
        .map(|f| (f.iter().map(|s| i32::from(*s)).sum::<i32>() / c as i32) as i16)
        .collect()
}

/// Reads a RIFF/WAVE file of 16-bit PCM.
pub fn read_wav(bytes: &[u8]) -> Result<Wav, SpeechError> {
    if bytes.len() < 12 || &bytes[..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
        return Err(SpeechError::Wav(
            "not a WAV file (no RIFF/WAVE header)".into(),
        ));
    }
    let mut at = 12;
    let mut format: Option<(u16, u16, u32, u16)> = None;
    while at + 8 <= bytes.len() {
        let id = &bytes[at..at + 4];
        let size = u32::from_le_bytes([bytes[at + 4], bytes[at + 5], bytes[at + 6], bytes[at + 7]])
            as usize;
        let body = &bytes[at + 8..];
        match id {
            b"fmt " => {
                if size < 16 || body.len() < 16 {
                    return Err(SpeechError::Wav("WAV fmt chunk is too short".into()));
                }
                let u16_at = |k: usize| u16::from_le_bytes([body[k], body[k + 1]]);
                let rate = u32::from_le_bytes([body[4], body[5], body[6], body[7]]);
                format = Some((u16_at(0), u16_at(2), rate, u16_at(14)));
            }
            b"data" => {
                let (tag, channels, rate, bits) = format.ok_or_else(|| {
                    SpeechError::Wav("WAV data chunk before its fmt chunk".into())
                })?;
                // 1 is PCM; 0xFFFE (extensible) carries PCM in these files too.
                if !(tag == 1 || tag == 0xFFFE) || bits != 16 {
                    return Err(SpeechError::Wav(format!(
                        "WAV format {tag} with {bits}-bit samples: only 16-bit PCM is read"
                    )));
                }
                if channels == 0 || rate == 0 {
                    return Err(SpeechError::Wav(format!(
                        "WAV with {channels} channels at {rate} Hz is not audio"
                    )));
                }
                // espeak-ng writes a size of 0x7fffffff when streaming; take what is there.
                let data = &body[..size.min(body.len())];
                let samples = data
                    .chunks_exact(2)
                    .map(|b| i16::from_le_bytes([b[0], b[1]]))
                    .collect();
                return Ok(Wav {
                    rate_hz: rate,
                    channels,
                    samples,
                });
            }
            _ => {}
        }
        at += 8 + size + (size & 1);
    }
    Err(SpeechError::Wav("WAV file has no data chunk".into()))
}

/// A mono 16-bit PCM WAV file.
pub fn wav_bytes(pcm: &[i16], rate_hz: u32) -> Vec<u8> {
    let data_len = (pcm.len() * 2) as u32;
    let mut out = Vec::with_capacity(44 + pcm.len() * 2);
    out.extend_from_slice(b"RIFF");
    out.extend_from_slice(&(36 + data_len).to_le_bytes());
    out.extend_from_slice(b"WAVEfmt ");
    out.extend_from_slice(&16u32.to_le_bytes());
    out.extend_from_slice(&1u16.to_le_bytes());
    out.extend_from_slice(&1u16.to_le_bytes());
    out.extend_from_slice(&rate_hz.to_le_bytes());
    out.extend_from_slice(&(rate_hz * 2).to_le_bytes());
    out.extend_from_slice(&2u16.to_le_bytes());
    out.extend_from_slice(&16u16.to_le_bytes());
    out.extend_from_slice(b"data");
    out.extend_from_slice(&data_len.to_le_bytes());
    for s in pcm {
        out.extend_from_slice(&s.to_le_bytes());
    }
    out
}
