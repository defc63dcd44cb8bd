//! What of each stream a release keeps: the consent class of each of its fields, from the
//! table of streams (`deixis_schemas::stream`), against what the participant consented to.

use deixis_schemas::{Consent, EventKind, StreamSpec};
use serde_json::Value;

/// What goes out of one stream's messages.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Keep {
    /// Every field.
    All,
    /// None: the message is left out.
    Nothing,
    /// The message without these fields (each left blank).
    Without(Vec<&'static str>),
}

/// What a stream keeps when `wanted` says which classes go out: a field goes out when every
/// class it needs does; all when every field does, nothing when none does, else the message
/// without the fields that do not. A stream that is not a session's (the lab's own, replay's
/// feed) keeps nothing, whatever its fields say.
pub(crate) fn keep(spec: &StreamSpec, wanted: &dyn Fn(Consent) -> bool) -> Keep {
    if spec.scope != deixis_schemas::Scope::Session {
        return Keep::Nothing;
    }
    let (kept, withheld): (Vec<_>, Vec<_>) = spec
        .fields
        .iter()
        .filter(|(name, _)| *name != "envelope")
        .partition(|(_, classes)| classes.iter().all(|c| wanted(*c)));
    if withheld.is_empty() {
        return Keep::All;
    }
    if kept.is_empty() {
        return Keep::Nothing;
    }
    Keep::Without(withheld.into_iter().map(|(name, _)| name).collect())
}

/// The first top-level field of a message that the table gives no class: a release refuses
/// what it cannot classify.
pub(crate) fn unclassed<'a>(spec: &StreamSpec, value: &'a Value) -> Option<&'a str> {
    value
        .as_object()?
        .keys()
        .map(String::as_str)
        .find(|field| spec.field_classes(field).is_none())
}

/// Blanks `fields` of a message (null where its type allows, else the empty value of the
/// field's JSON type) and encodes it as `kind`; `None` when a field cannot be blanked and
/// still fit the type (the message is then left out: never released with the field).
pub(crate) fn withhold(kind: EventKind, value: &Value, fields: &[&str]) -> Option<Vec<u8>> {
    let mut nulled = value.clone();
    for field in fields {
        if let Some(v) = nulled.get_mut(*field) {
            *v = Value::Null;
        }
    }
    if let Ok(bytes) = kind.reencode(nulled) {
        return Some(bytes);
    }
    let mut emptied = value.clone();
    for field in fields {
        if let Some(v) = emptied.get_mut(*field) {
            *v = empty_like(v);
        }
    }
    let bytes = kind.reencode(emptied).ok()?;
    // Whatever the type made of the blank, it must still be blank.
    let back: Value = serde_json::from_slice(&bytes).ok()?;
    fields
        .iter()
        .all(|f| back.get(*f).is_none_or(is_blank))
        .then_some(bytes)
}

/// The fields that hash personal content (a prompt, a stretch of the microphone): a bare
/// SHA-256 can be matched against guesses (the register's names tried in a prompt), so a
/// release re-keys each with the release key ([`rekey`]).
pub(crate) const HASHES: [(EventKind, &str); 2] = [
    (EventKind::LlmExchange, "request_hash"),
    (EventKind::AsrExchange, "audio_hash"),
];

/// Replaces each hash field of `kind` in `value` by the release key's HMAC-SHA256 of it (hex),
/// so nothing outside the lab can test a guess against it, while equal hashes stay equal
/// within the release.
pub(crate) fn rekey(key: &[u8], kind: EventKind, value: &mut Value) {
    for (of, field) in HASHES {
        if of != kind {
            continue;
        }
        let Some(Value::String(hash)) = value.get_mut(field) else {
            continue;
        };
        *hash = crate::hex(&crate::keyed(
            key,
            &[field.as_bytes(), b":", hash.as_bytes()],
        ));
    }
}

/// The empty value of a JSON value's type.
fn empty_like(v: &Value) -> Value {
    match v {
        Value::String(_) => Value::String(String::new()),
        Value::Array(_) => Value::Array(Vec::new()),
        Value::Number(_) => Value::from(0),
        Value::Bool(_) => Value::Bool(false),
        Value::Object(_) => Value::Object(serde_json::Map::new()),
        Value::Null => Value::Null,
    }
}

/// Whether a value holds nothing (what a withheld field must be in a release).
pub(crate) fn is_blank(v: &Value) -> bool {
    match v {
        Value::Null | Value::Bool(false) => true,
        Value::String(s) => s.is_empty(),
        Value::Array(a) => a.is_empty(),
        Value::Object(o) => o.is_empty(),
        Value::Number(n) => n.as_f64() == Some(0.0),
        Value::Bool(true) => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use deixis_schemas::streams;

    fn no_transcript(c: Consent) -> bool {
        c != Consent::Transcript && c != Consent::Never
    }

    #[test]
    fn every_hash_field_of_every_stream_is_rekeyed() {
        // A field named as a hash that the release would pass on bare fails here.
        for spec in deixis_schemas::SPECS {
            for (field, _) in spec.fields {
                if field.ends_with("_hash") || field.ends_with("_sha256") {
                    assert!(
                        HASHES.contains(&(spec.kind, field)),
                        "{}.{field}: a hash the release does not re-key",
                        spec.pattern
                    );
                }
            }
        }
        let mut value = serde_json::json!({"request_hash": "ab", "prompt": "p"});
        rekey(b"k1", EventKind::LlmExchange, &mut value);
        let once = value["request_hash"].as_str().unwrap().to_string();
        assert_eq!(once.len(), 64);
        assert_ne!(once, "ab");
        let mut again = serde_json::json!({"request_hash": "ab"});
        rekey(b"k1", EventKind::LlmExchange, &mut again);
        assert_eq!(again["request_hash"], once.as_str());
        let mut other = serde_json::json!({"request_hash": "ab"});
        rekey(b"k2", EventKind::LlmExchange, &mut other);
        assert_ne!(other["request_hash"], once.as_str());
    }

    #[test]
    fn a_stream_keeps_by_the_classes_of_its_fields() {
        let all = |c: Consent| c != Consent::Never;
        assert_eq!(keep(streams::STUDY_TRIAL.spec(), &all), Keep::All);
        assert_eq!(
            keep(streams::STUDY_TRIAL.spec(), &no_transcript),
            Keep::Without(vec!["said"])
        );
        assert_eq!(
            keep(streams::SPEECH_WORDS.spec(), &no_transcript),
            Keep::Nothing
        );
        assert_eq!(
            keep(streams::ROBOT_SAY.spec(), &no_transcript),
            Keep::Without(vec!["text"])
        );
        assert_eq!(keep(streams::LAB_CLOCK.spec(), &all), Keep::Nothing);
        // Not a session's stream: nothing, even were every class wanted.
        let everything = |_: Consent| true;
        assert_eq!(keep(streams::LAB_CLOCK.spec(), &everything), Keep::Nothing);
        assert_eq!(
            keep(streams::RECORDED_TRIALS.spec(), &everything),
            Keep::Nothing
        );
        assert_eq!(keep(streams::STUDY_TRIAL.spec(), &everything), Keep::All);
        // A robot command can be words for the person: without transcript consent it
        // keeps only its id, which the release cannot leave alone (the message goes).
        assert_eq!(
            keep(streams::ROBOT_COMMAND.spec(), &no_transcript),
            Keep::Without(vec!["primitive"])
        );
    }

    #[test]
    fn a_withheld_field_is_blank_and_an_unclassed_one_is_found() {
        let trial = serde_json::to_value(deixis_schemas::StudyTrial {
            envelope: deixis_schemas::Envelope::default(),
            trial: 1,
            task: "fetch_tools".into(),
            condition: deixis_schemas::Condition::N,
            target_index: 0,
            attempt: 1,
            target: deixis_schemas::Target::Object {
                id: "obj-1".into(),
                label: "hammer".into(),
            },
            phase: deixis_schemas::TrialPhase::Start,
            planning_ok: None,
            execution_ok: None,
            said: Some("give me that tool".into()),
            failure: None,
        })
        .unwrap();
        let bytes = withhold(EventKind::StudyTrial, &trial, &["said"]).unwrap();
        assert!(!String::from_utf8_lossy(&bytes).contains("give me"));
        let back: Value = serde_json::from_slice(&bytes).unwrap();
        assert!(back.get("said").is_none_or(is_blank));
        let say = serde_json::to_value(deixis_schemas::RobotSay {
            envelope: deixis_schemas::Envelope::default(),
            text: "You said \"give me that tool\"".into(),
            kind: deixis_schemas::SayKind::Statement,
        })
        .unwrap();
        let bytes = withhold(EventKind::RobotSay, &say, &["text"]).unwrap();
        assert!(!String::from_utf8_lossy(&bytes).contains("give me"));
        // The robot's kind of utterance cannot be blanked: the message is left out.
        assert_eq!(withhold(EventKind::RobotSay, &say, &["kind"]), None);
        let mut extra = say.clone();
        extra["whispered"] = Value::from("a secret");
        assert_eq!(
            unclassed(streams::ROBOT_SAY.spec(), &extra),
            Some("whispered")
        );
        assert_eq!(unclassed(streams::ROBOT_SAY.spec(), &say), None);
    }
}
