//! Which clock orders a recording's messages for replay and evaluation.
//!
//! A message carries two times: when the recorder received it (the MCAP log time, on the
//! recorder's clock) and when its agent made it (the envelope's `stamp_ns`, on the clock of the
//! agent's host). `receive` orders by the first; `corrected` by the second, less the host's
//! clock offset that the recorder measured through the session (`lab/<host>/clock`, the median
//! of its measurements), so a message that was held up on the way (a link down, a queue) takes
//! its place by when it was made, on one time line. A session recorded with `--lab` names the
//! host of every agent in its metadata (`host/<agent>`); a source whose host is not named, or
//! was not measured, keeps its own stamp.

use std::collections::BTreeMap;

use deixis_schemas::{decode, decode_envelope, ClockSample};

/// The clock that orders messages.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ClockMode {
    /// The recorder's receive time (the file's order).
    #[default]
    Receive,
    /// The source's own stamp, less its host's measured offset.
    Corrected,
}

impl std::str::FromStr for ClockMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "receive" => Ok(Self::Receive),
            "corrected" => Ok(Self::Corrected),
            other => Err(format!("unknown clock {other:?} (receive, corrected)")),
        }
    }
}

/// Each host's measured offset and each source's host: what a corrected time needs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Correction {
    mode: ClockMode,
    /// Source (envelope `source`) → host.
    hosts: BTreeMap<String, String>,
    /// Host → its offset measurements, ns (host minus recorder).
    samples: BTreeMap<String, Vec<i64>>,
    /// Host → the median of its measurements.
    offsets: BTreeMap<String, i64>,
}

impl Correction {
    /// A correction in `mode` for a session with this metadata (`host/<agent>` keys).
    pub fn new(mode: ClockMode, session: &BTreeMap<String, String>) -> Self {
        let hosts = session
            .iter()
            .filter_map(|(k, v)| Some((k.strip_prefix("host/")?.to_string(), v.clone())))
            .collect();
        Self {
            mode,
            hosts,
            ..Self::default()
        }
    }

    /// The mode.
    pub fn mode(&self) -> ClockMode {
        self.mode
    }

    /// The streams [`see`](Self::see) takes: the hosts' clock measurements, `lab/<host>/clock`.
    pub fn reads(stream: &str) -> bool {
        deixis_schemas::streams::LAB_CLOCK.id_of(stream).is_some()
    }

    /// Takes in one recorded message, keeping it if it is a clock measurement.
    pub fn see(&mut self, stream: &str, payload: &[u8]) {
        if !Self::reads(stream) {
            return;
        }
        if let Ok(sample) = decode::<ClockSample>(payload) {
            self.samples
                .entry(sample.host)
                .or_default()
                .push(sample.offset_ns);
            self.offsets.clear();
        }
    }

    /// The host an envelope source runs on: named in the metadata (`host/hand`), a
    /// microphone (`mic-<name>`, on the `mic` agent's host) or a supervisor
    /// (`supervisor-<host>`).
    fn host_of(&self, source: &str) -> Option<String> {
        if let Some(host) = self.hosts.get(source) {
            return Some(host.clone());
        }
        if source.starts_with("mic-") {
            return self.hosts.get("mic").cloned();
        }
        source.strip_prefix("supervisor-").map(str::to_string)
    }

    /// The median offset of each measured host, ns.
    pub fn offsets(&mut self) -> &BTreeMap<String, i64> {
        if self.offsets.is_empty() {
            for (host, samples) in &self.samples {
                let mut sorted = samples.clone();
                sorted.sort_unstable();
                self.offsets.insert(host.clone(), sorted[sorted.len() / 2]);
            }
        }
        &self.offsets
    }

    /// The largest |offset| of any measured host, ns.
    pub fn max_offset_ns(&mut self) -> u64 {
        self.offsets()
            .values()
            .map(|o| o.unsigned_abs())
            .max()
            .unwrap_or(0)
    }

    /// The time that orders a message received at `log_ns` with this payload.
    pub fn time(&mut self, payload: &[u8], log_ns: u64) -> u64 {
        if self.mode == ClockMode::Receive {
            return log_ns;
        }
        let Ok(envelope) = decode_envelope(payload) else {
            return log_ns;
        };
        let offset = self
            .host_of(&envelope.source)
            .and_then(|host| self.offsets().get(&host).copied())
            .unwrap_or(0);
        envelope.stamp_ns.saturating_add_signed(-offset)
    }
}

#[cfg(test)]
mod tests {
    use deixis_schemas::{encode, Envelope, RobotSay, SayKind};

    use super::*;

    fn say(source: &str, stamp_ns: u64) -> Vec<u8> {
        encode(&RobotSay {
            envelope: Envelope {
                source: source.into(),
                stamp_ns,
                ..Envelope::default()
            },
            text: String::new(),
            kind: SayKind::Statement,
        })
    }

    fn clock(host: &str, offset_ns: i64) -> Vec<u8> {
        encode(&ClockSample {
            envelope: Envelope::default(),
            host: host.into(),
            offset_ns,
            rtt_ns: 1_000_000,
            over_bound: false,
        })
    }

    #[test]
    fn corrected_times_take_off_the_median_offset_of_the_sources_host() {
        let meta: BTreeMap<String, String> = [
            ("host/hand".to_string(), "rig".to_string()),
            ("host/mic".to_string(), "rig".to_string()),
            ("host/panda".to_string(), "robot".to_string()),
        ]
        .into();
        let mut c = Correction::new(ClockMode::Corrected, &meta);
        for offset in [2_000_000_000, 2_000_100_000, 1_900_000_000] {
            c.see("lab/rig/clock", &clock("rig", offset));
        }
        c.see("lab/robot/clock", &clock("robot", -5_000_000));
        assert_eq!(c.offsets()["rig"], 2_000_000_000);
        assert_eq!(c.max_offset_ns(), 2_000_000_000);
        // The rig is 2 s ahead: its stamps come back by 2 s; the robot's go on by 5 ms.
        assert_eq!(c.time(&say("hand", 12_000_000_000), 99), 10_000_000_000);
        assert_eq!(c.time(&say("mic-desk", 12_000_000_000), 99), 10_000_000_000);
        assert_eq!(
            c.time(&say("supervisor-rig", 12_000_000_000), 99),
            10_000_000_000
        );
        assert_eq!(c.time(&say("panda", 1_000_000_000), 99), 1_005_000_000);
        // A source on no named host keeps its stamp; receive mode keeps the log time.
        assert_eq!(c.time(&say("stranger", 7), 99), 7);
        let mut r = Correction::new(ClockMode::Receive, &meta);
        r.see("lab/rig/clock", &clock("rig", 2_000_000_000));
        assert_eq!(r.time(&say("hand", 12_000_000_000), 99), 99);
        assert_eq!("corrected".parse::<ClockMode>(), Ok(ClockMode::Corrected));
        assert!("wall"
            .parse::<ClockMode>()
            .unwrap_err()
            .contains("receive, corrected"));
    }
}
