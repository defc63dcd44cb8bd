//! Consent classes and agent kinds: the words the table of streams ([`crate::streams`]) is
//! written in.

use std::fmt;
use std::str::FromStr;

/// What a field of a stream may leave the lab under: one of the six kinds a participant
/// consents to, or always, or never.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Consent {
    /// RGB images of the participant, and what places them (calibration, transforms).
    Video,
    /// Depth images.
    Depth,
    /// The microphone's sound.
    Audio,
    /// Any text the participant said, or that quotes it (prompts, requests, programs, what
    /// the robot says back).
    Transcript,
    /// The participant's hands: landmarks, gestures, pointing rays.
    Hand,
    /// The robot's motion and its words' timing.
    Robot,
    /// Released with every session (trial markers, answers, scene objects).
    Always,
    /// Never released (the lab's own operational streams).
    Never,
}

impl Consent {
    /// The six kinds a participant is asked about, in the consent form's order.
    pub const ASKED: [Consent; 6] = [
        Consent::Video,
        Consent::Depth,
        Consent::Audio,
        Consent::Transcript,
        Consent::Hand,
        Consent::Robot,
    ];

    /// Its name in a study file, the session metadata (`consent/<name>`) and the CLI.
    pub fn name(self) -> &'static str {
        match self {
            Consent::Video => "video",
            Consent::Depth => "depth",
            Consent::Audio => "audio",
            Consent::Transcript => "transcript",
            Consent::Hand => "hand",
            Consent::Robot => "robot",
            Consent::Always => "always",
            Consent::Never => "never",
        }
    }

    /// One of [`Consent::ASKED`] by name; `None` for any other word (`always` and `never`
    /// are not asked).
    pub fn asked(name: &str) -> Option<Consent> {
        Self::ASKED.into_iter().find(|c| c.name() == name)
    }

    /// The names of [`Consent::ASKED`], comma separated (for error messages).
    pub fn asked_list() -> String {
        Self::ASKED.map(Consent::name).join(", ")
    }
}

impl fmt::Display for Consent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A word that names no agent kind.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown agent kind {0:?} (one of {list})", list = AgentKind::lab_list())]
pub struct UnknownAgentKind(pub String);

macro_rules! agent_kinds {
    ($($(#[doc = $doc:literal])* $kind:ident = $name:literal, lab $lab:literal;)*) => {
        /// Who produces and consumes streams: the agents a lab file starts, and the parties
        /// around them (a host's supervisor, the experimenter's console, replay's responder).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum AgentKind {
            $($(#[doc = $doc])* $kind,)*
        }

        impl AgentKind {
            /// Every kind, in declaration order.
            pub const ALL: &'static [AgentKind] = &[$(AgentKind::$kind,)*];

            /// Its name (a lab file's `kind`, `deixis agent <kind>`).
            pub fn name(self) -> &'static str {
                match self { $(AgentKind::$kind => $name,)* }
            }

            /// Whether a lab file can start it (`deixis up`).
            pub fn in_lab(self) -> bool {
                match self { $(AgentKind::$kind => $lab,)* }
            }
        }
    };
}

agent_kinds! {
    /// The simulated participant: cameras, microphone, answers, trial markers.
    Participant = "participant", lab true;
    /// The sensor load generator.
    FakeSensors = "fake-sensors", lab true;
    /// MediaPipe's hand landmarks on RGB frames.
    Landmarks = "landmarks", lab true;
    /// The hand agent: 3D hands, gestures, pointing rays.
    Hand = "hand", lab true;
    /// The scene agent: objects from depth.
    Scene = "scene", lab true;
    /// The speech agent: words from the microphone.
    Speech = "speech", lab true;
    /// A microphone.
    Mic = "mic", lab true;
    /// The planner.
    Planner = "planner", lab true;
    /// The (simulated) Franka Panda.
    Panda = "panda", lab true;
    /// The recorder.
    Recorder = "recorder", lab true;
    /// A host's supervisor (`deixis supervise`).
    Supervisor = "supervisor", lab false;
    /// The experimenter's console (`deixis session`, `deixis status`).
    Experimenter = "experimenter", lab false;
    /// Replay's stand-in for the participant: answers and trial markers from the recording.
    Responder = "responder", lab false;
}

impl AgentKind {
    /// The kinds a lab file can start.
    pub fn lab() -> impl Iterator<Item = AgentKind> {
        Self::ALL.iter().copied().filter(|k| k.in_lab())
    }

    /// The names of the kinds a lab file can start, comma separated (for error messages).
    pub fn lab_list() -> String {
        Self::lab()
            .map(AgentKind::name)
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl FromStr for AgentKind {
    type Err = UnknownAgentKind;

    /// A kind a lab file can start, by name.
    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Self::lab()
            .find(|k| k.name() == name)
            .ok_or_else(|| UnknownAgentKind(name.to_string()))
    }
}

/// On the wire (a supervisor's reports, `deixis status --json`), a lab kind by its name; any
/// other name is refused.
impl serde::Serialize for AgentKind {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for AgentKind {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = <std::borrow::Cow<'de, str>>::deserialize(deserializer)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

impl schemars::JsonSchema for AgentKind {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "AgentKind".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let names: Vec<&str> = Self::lab().map(AgentKind::name).collect();
        schemars::json_schema!({
            "description": "An agent kind a lab file can start.",
            "type": "string",
            "enum": names,
        })
    }
}

impl fmt::Display for AgentKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_go_on_the_wire_by_name_and_unknown_names_are_refused() {
        for kind in AgentKind::lab() {
            let json = serde_json::to_string(&kind).unwrap();
            assert_eq!(json, format!("\"{}\"", kind.name()));
            assert_eq!(serde_json::from_str::<AgentKind>(&json).unwrap(), kind);
        }
        let e = serde_json::from_str::<AgentKind>("\"toaster\"").unwrap_err();
        assert!(e.to_string().contains("toaster"), "{e}");
    }

    #[test]
    fn names_round_trip() {
        for kind in AgentKind::lab() {
            assert_eq!(kind.name().parse::<AgentKind>(), Ok(kind));
        }
        // A party around the agents is not something a lab file starts.
        assert!("responder".parse::<AgentKind>().is_err());
        assert!("experimenter".parse::<AgentKind>().is_err());
        let err = "hnad".parse::<AgentKind>().unwrap_err().to_string();
        assert!(
            err.starts_with("unknown agent kind \"hnad\" (one of participant,"),
            "{err}"
        );
        for c in Consent::ASKED {
            assert_eq!(Consent::asked(c.name()), Some(c));
        }
        assert_eq!(Consent::asked("always"), None);
    }
}
