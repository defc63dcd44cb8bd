//! Text in a release: scrubbing register names, shifting dates, the dataset card and the
//! datasheet.

use std::fmt::Write as _;

use regex::Regex;

use crate::Manifest;

/// What a scrubbed name becomes.
pub const REDACTED: &str = "[name]";

/// Finds and replaces a register's names: each whole name and each of its parts of three
/// letters or more, case-insensitive, as whole words (so a misheard or partial mention is
/// caught, and "Anna" is not found inside "Savannah").
#[derive(Clone, Debug)]
pub struct Scrubber {
    pattern: Option<Regex>,
    names: usize,
}

impl Scrubber {
    /// A scrubber for these names (none: it changes nothing).
    pub fn new(names: &[String]) -> Self {
        let mut parts: Vec<String> = names
            .iter()
            .flat_map(|n| {
                std::iter::once(n.trim().to_string()).chain(
                    n.split_whitespace()
                        .filter(|p| p.chars().count() >= 3)
                        .map(str::to_string),
                )
            })
            .filter(|p| !p.is_empty())
            .collect();
        // Longest first, so a whole name is replaced before its parts.
        parts.sort_by(|a, b| b.len().cmp(&a.len()).then(a.cmp(b)));
        parts.dedup();
        let pattern = (!parts.is_empty()).then(|| {
            let alternatives: Vec<String> = parts.iter().map(|p| regex::escape(p)).collect();
            Regex::new(&format!(r"(?i)\b(?:{})\b", alternatives.join("|")))
                .unwrap_or_else(|_| unreachable!("escaped names make a valid pattern"))
        });
        Self {
            pattern,
            names: names.len(),
        }
    }

    /// How many names it scrubs.
    pub fn len(&self) -> usize {
        self.names
    }

    /// Whether it scrubs no name.
    pub fn is_empty(&self) -> bool {
        self.names == 0
    }

    /// `text` with every name replaced, and how many were.
    pub fn scrub(&self, text: &str) -> (String, u64) {
        let Some(pattern) = &self.pattern else {
            return (text.to_string(), 0);
        };
        let n = pattern.find_iter(text).count() as u64;
        if n == 0 {
            return (text.to_string(), 0);
        }
        (pattern.replace_all(text, REDACTED).into_owned(), n)
    }

    /// The names found in `text` (lower-cased, each once).
    pub fn found(&self, text: &str) -> Vec<String> {
        let Some(pattern) = &self.pattern else {
            return Vec::new();
        };
        let mut found: Vec<String> = pattern
            .find_iter(text)
            .map(|m| m.as_str().to_lowercase())
            .collect();
        found.sort();
        found.dedup();
        found
    }
}

/// Scrubs every string of an event (not its keys): register names become [`REDACTED`], the
/// participant's id as a word becomes their pseudonym. Returns the replacements made.
pub fn scrub_value(
    value: &mut serde_json::Value,
    scrubber: &Scrubber,
    participant: &str,
    pseudonym: &str,
) -> u64 {
    let id = (!participant.is_empty()).then(|| {
        Regex::new(&format!(r"\b{}\b", regex::escape(participant)))
            .unwrap_or_else(|_| unreachable!("an escaped id makes a valid pattern"))
    });
    let mut count = 0;
    walk_strings(value, &mut |s| {
        let (mut text, n) = scrubber.scrub(s);
        if let Some(id) = &id {
            if id.is_match(&text) {
                text = id.replace_all(&text, pseudonym).into_owned();
            }
        }
        count += n;
        *s = text;
    });
    count
}

fn walk_strings(value: &mut serde_json::Value, f: &mut dyn FnMut(&mut String)) {
    match value {
        serde_json::Value::String(s) => f(s),
        serde_json::Value::Array(items) => {
            for item in items {
                walk_strings(item, f);
            }
        }
        serde_json::Value::Object(map) => {
            for (_, item) in map.iter_mut() {
                walk_strings(item, f);
            }
        }
        _ => {}
    }
}

/// The smallest value taken as an absolute time in ns (1973): durations and offsets stay.
const ABSOLUTE_NS: u64 = 100_000_000_000_000_000;

/// Moves every absolute time of an event by `shift_ns`: fields named `*_ns` holding a Unix
/// time in ns, and Foxglove `timestamp` objects (`sec`, `nsec`).
pub fn shift_times(value: &mut serde_json::Value, shift_ns: i64) {
    if shift_ns == 0 {
        return;
    }
    match value {
        serde_json::Value::Array(items) => {
            for item in items {
                shift_times(item, shift_ns);
            }
        }
        serde_json::Value::Object(map) => {
            for (key, item) in map.iter_mut() {
                if key.ends_with("_ns") {
                    if let Some(ns) = item.as_u64().filter(|ns| *ns >= ABSOLUTE_NS) {
                        *item = ns.saturating_add_signed(shift_ns).into();
                        continue;
                    }
                }
                if key == "timestamp" {
                    let sec = item.get("sec").and_then(serde_json::Value::as_u64);
                    let nsec = item.get("nsec").and_then(serde_json::Value::as_u64);
                    if let (Some(sec), Some(nsec)) = (sec, nsec) {
                        let ns = (sec * 1_000_000_000 + nsec).saturating_add_signed(shift_ns);
                        item["sec"] = (ns / 1_000_000_000).into();
                        item["nsec"] = (ns % 1_000_000_000).into();
                        continue;
                    }
                }
                shift_times(item, shift_ns);
            }
        }
        _ => {}
    }
}

/// What the study's authors must still write, marked so no one mistakes it for done.
const TO_WRITE: &str = "**TO BE WRITTEN by the study's authors:**";

fn size_category(n: usize) -> &'static str {
    match n {
        0..1_000 => "n<1K",
        1_000..10_000 => "1K<n<10K",
        10_000..100_000 => "10K<n<100K",
        _ => "100K<n<1M",
    }
}

fn counts_by_split(m: &Manifest) -> (usize, usize, usize) {
    let count = |s: &str| m.splits.values().filter(|v| v.as_str() == s).count();
    (count("train"), count("validation"), count("test"))
}

/// `README.md`: a Hugging Face dataset card (its YAML header names the Parquet tables as
/// configs) filled from the manifest.
pub fn dataset_card(m: &Manifest, messages: u64) -> String {
    let rows: u64 = m.tables.values().sum();
    let mut t = String::from("---\n");
    let _ = writeln!(
        t,
        "# TO BE WRITTEN: the licence the participants' consent allows (an SPDX id)\nlicense: other\npretty_name: \"{}\"\ntask_categories:\n- robotics\ntags:\n- human-robot-interaction\n- deixis\n- mcap\nsize_categories:\n- {}\nconfigs:",
        m.release,
        size_category(rows as usize)
    );
    for file in m.tables.keys() {
        let name = file
            .trim_start_matches("tables/")
            .trim_end_matches(".parquet");
        let _ = writeln!(t, "- config_name: {name}\n  data_files: {file}");
    }
    t.push_str("---\n\n");
    let (train, validation, test) = counts_by_split(m);
    let _ = write!(
        t,
        "# {release}\n\nRecorded interactions of a person instructing a robot arm by speech and pointing \
         (a study after GIRAF, CoRL 2023), released with deixis {version} (event schema version \
         {schema}).\n\n{TO_WRITE} what the study was for, who ran it, and how to cite it.\n\n\
         ## Contents\n\n- {sessions} sessions of {participants} participants ({train} train, \
         {validation} validation, {test} test; no participant in two splits), {messages} messages \
         in MCAP files under `sessions/` (open them in Foxglove or read them with the `mcap` \
         package).\n- {tables} Parquet tables under `tables/` with {rows} rows: one row per \
         event, with its session, participant pseudonym, trial and times.\n- `manifest.json`: every \
         session's task, condition, trials and outcomes, streams and counts, the split of every \
         participant, and the SHA-256 of every file. `DATASHEET.md`: how the data came to be.\n\n\
         Participants are named by pseudonyms (keyed hashes; the key is not released). Only the \
         streams each participant consented to are included; participants who withdrew are not.\n\n\
         ## Loading\n\n```python\nimport pandas as pd\nwords = pd.read_parquet(\"tables/speech_words.parquet\")\n\
         import polars as pl\ntrials = pl.read_parquet(\"tables/study_trial.parquet\")\n```\n",
        release = m.release,
        version = m.deixis_version,
        schema = m.schema_version,
        sessions = m.sessions.len(),
        participants = m.splits.len(),
        tables = m.tables.len(),
    );
    t
}

/// `DATASHEET.md`, after Datasheets for Datasets (Gebru et al.): what the metadata says, and
/// plainly marked what a person must write.
pub fn datasheet(m: &Manifest) -> String {
    let (train, validation, test) = counts_by_split(m);
    let mut tasks: Vec<String> = m
        .sessions
        .iter()
        .map(|s| format!("{} {}", s.task, s.condition))
        .collect();
    tasks.sort();
    tasks.dedup();
    let trials: usize = m.sessions.iter().map(|s| s.trials.len()).sum();
    let planned = m
        .sessions
        .iter()
        .flat_map(|s| &s.trials)
        .filter(|t| t.planning_ok == Some(true))
        .count();
    let executed = m
        .sessions
        .iter()
        .flat_map(|s| &s.trials)
        .filter(|t| t.execution_ok == Some(true))
        .count();
    let hours: f64 = m.sessions.iter().map(|s| s.duration_s).sum::<f64>() / 3600.0;
    let mut consent_lines = String::new();
    for kind in deixis_schemas::Consent::ASKED.map(deixis_schemas::Consent::name) {
        let without = m
            .sessions
            .iter()
            .filter(|s| s.consent.get(kind) == Some(&false))
            .count();
        let _ = writeln!(
            consent_lines,
            "- {kind}: left out of {without} of {} sessions for want of consent",
            m.sessions.len()
        );
    }
    format!(
        "# Datasheet: {release}\n\nAfter Datasheets for Datasets (Gebru et al., 2021). Facts come from the \
         release's metadata; what only the study's authors can say is marked {TO_WRITE}\n\n\
         ## Motivation\n\n{TO_WRITE} for what purpose the dataset was created, by whom, and who \
         funded it.\n\n## Composition\n\n- {sessions} sessions, {participants} participants \
         (pseudonyms), {hours:.2} hours of recording, from the studies {studies}.\n- Tasks and \
         conditions: {tasks}.\n- {trials} trials: the robot found the right target in {planned} and \
         did the task in {executed}.\n- Splits by participant: {train} train, {validation} \
         validation, {test} test.\n- Streams per session are listed in `manifest.json`. Consent, \
         per kind of data:\n{consent_lines}- {withdrawn} sessions of participants who withdrew \
         are not included.\n\n{TO_WRITE} whether the data holds anything else that could identify \
         a person (faces in video are not blurred by this release unless stated here).\n\n\
         ## Collection process\n\n{TO_WRITE} how participants were recruited, what they were told, \
         the consent form, the ethics approval, where and when sessions took place.\n\n\
         ## Preprocessing\n\n- Participant ids replaced by keyed pseudonyms; {names}\n- What the participant did not consent to removed field by field, \
         by each field's consent class: a message with nothing consented left out, a field \
         without consent left blank (what the participant said, and what quotes it: words, \
         plan requests, LLM exchanges, a trial's `said`, the robot's words, the planner's \
         programs; robot commands, which can be words for the person, go with transcripts); \
         hashes of prompts and audio re-keyed with the release key; the lab's operational \
         streams (supervisors, clocks) removed; metadata reduced to the study's own \
         variables.\n- Dates {dates}.{unblurred}\n\n## Uses\n\n{TO_WRITE} tasks the dataset suits, and uses \
         it must not be put to.\n\n## Distribution\n\n{TO_WRITE} where it is published and under \
         which licence.\n\n## Maintenance\n\n{TO_WRITE} who maintains it, how errata and \
         withdrawals after release are handled.\n",
        release = m.release,
        sessions = m.sessions.len(),
        participants = m.splits.len(),
        studies = m.studies.join(", "),
        tasks = tasks.join(", "),
        withdrawn = m.withdrawn_sessions_left_out,
        unblurred = if m.unblurred_frames_left_out == 0 {
            String::new()
        } else {
            format!(
                "\n- Faces were to be blurred, and compressed camera frames are not blurred by this \
                 release: {} of them (the cameras' RGB video among them) were left out, so the \
                 sessions hold no RGB from those cameras.",
                m.unblurred_frames_left_out
            )
        },
        names = if m.register_names == 0 {
            "no participant register was given (`--no-register`): no name was scrubbed, and \
             names said in the sessions are in them."
                .to_string()
        } else {
            format!(
                "the {} names of the participant register replaced by `[name]` in every text \
                 (transcripts, plans, LLM exchanges, metadata); names not in the register \
                 (misheard ones among them) are not.",
                m.register_names
            )
        },
        dates = if m.dates_shifted {
            "shifted by one offset for the whole release"
        } else {
            "as recorded"
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_found_as_words_whatever_their_case() {
        let s = Scrubber::new(&["Anna Lindqvist".into(), "Bo".into()]);
        let (text, n) = s.scrub("give ANNA the cup, lindqvist said; Savannah and Bo stay");
        assert_eq!(
            text,
            "give [name] the cup, [name] said; Savannah and [name] stay"
        );
        assert_eq!(n, 3);
        assert_eq!(s.found("anna lindqvist"), vec!["anna lindqvist"]);
        assert!(Scrubber::new(&[]).found("Anna").is_empty());
    }

    #[test]
    fn absolute_times_move_and_durations_stay() {
        let mut v = serde_json::json!({
            "envelope": {"stamp_ns": 1_699_228_800_000_000_000_u64, "seq": 3},
            "duration_ns": 5_000_000_000_u64,
            "timestamp": {"sec": 1_699_228_800_u64, "nsec": 5},
            "words": [{"start_ns": 1_699_228_801_000_000_000_u64}],
        });
        shift_times(&mut v, -86_400_000_000_000);
        assert_eq!(v["envelope"]["stamp_ns"], 1_699_142_400_000_000_000_u64);
        assert_eq!(v["duration_ns"], 5_000_000_000_u64);
        assert_eq!(v["timestamp"]["sec"], 1_699_142_400_u64);
        assert_eq!(v["timestamp"]["nsec"], 5);
        assert_eq!(v["words"][0]["start_ns"], 1_699_142_401_000_000_000_u64);
    }
}
