//! A session's `deixis.session` metadata, read once into one typed value.

use std::collections::BTreeMap;

use deixis_schemas::Consent;

/// What a session's metadata record says: the entries deixis reads, typed, and every entry
/// as it was written (what a release copies by name and a re-run passes on).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SessionMeta {
    /// Study name.
    pub study: Option<String>,
    /// Session name.
    pub session: Option<String>,
    /// Participant pseudonym (as recorded: a release replaces it).
    pub participant: Option<String>,
    /// Task (`fetch_tools`, `open_drawers`).
    pub task: Option<String>,
    /// Condition (`M`, `N`).
    pub condition: Option<String>,
    /// The scene's name.
    pub scene: Option<String>,
    /// The study generator's seed.
    pub seed: Option<u64>,
    /// The study config it was generated from (TOML).
    pub config: Option<String>,
    /// What made it (`deixis-participant/...`).
    pub generator: Option<String>,
    /// The recorder's host, for a live session.
    pub host: Option<String>,
    /// Whether the participant is a native speaker.
    pub native_speaker: Option<bool>,
    /// When the session started, ns.
    pub started_ns: Option<u64>,
    /// `consent/<kind>` of each asked kind that was recorded.
    pub consent: BTreeMap<Consent, bool>,
    /// `consent/withdrawn`, if recorded.
    pub withdrawn: Option<bool>,
    /// Every entry, as written.
    pub entries: BTreeMap<String, String>,
}

impl SessionMeta {
    /// Reads a metadata record's entries (a value that does not parse is taken as absent).
    pub fn from_entries(entries: &BTreeMap<String, String>) -> Self {
        let text = |k: &str| entries.get(k).cloned();
        let number = |k: &str| entries.get(k).and_then(|v| v.parse::<u64>().ok());
        let flag = |k: &str| entries.get(k).and_then(|v| v.parse::<bool>().ok());
        Self {
            study: text("study"),
            session: text("session"),
            participant: text("participant"),
            task: text("task"),
            condition: text("condition"),
            scene: text("scene"),
            seed: number("seed"),
            config: text("config"),
            generator: text("generator"),
            host: text("host"),
            native_speaker: flag("native_speaker"),
            started_ns: number("started_ns"),
            consent: Consent::ASKED
                .into_iter()
                .filter_map(|k| Some((k, flag(&format!("consent/{k}"))?)))
                .collect(),
            withdrawn: flag("consent/withdrawn"),
            entries: entries.clone(),
        }
    }

    /// Whether consent to release `kind` was recorded as given (`None`: not recorded).
    pub fn consented(&self, kind: Consent) -> Option<bool> {
        self.consent.get(&kind).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_what_it_knows_and_keeps_everything() {
        let entries: BTreeMap<String, String> = [
            ("study", "giraf"),
            ("seed", "7"),
            ("native_speaker", "false"),
            ("consent/video", "true"),
            ("consent/audio", "false"),
            ("consent/withdrawn", "false"),
            ("lab", "lab1"),
            ("started_ns", "not a number"),
        ]
        .iter()
        .map(|(k, v)| ((*k).to_string(), (*v).to_string()))
        .collect();
        let meta = SessionMeta::from_entries(&entries);
        assert_eq!(meta.study.as_deref(), Some("giraf"));
        assert_eq!(meta.seed, Some(7));
        assert_eq!(meta.native_speaker, Some(false));
        assert_eq!(meta.consented(Consent::Video), Some(true));
        assert_eq!(meta.consented(Consent::Audio), Some(false));
        assert_eq!(meta.consented(Consent::Depth), None);
        assert_eq!(meta.withdrawn, Some(false));
        assert_eq!(meta.started_ns, None);
        assert_eq!(meta.entries, entries);
    }
}
