//! Key expressions: `deixis/<study>/<session>/<stream>`.

use std::fmt;

/// Root of every deixis key expression.
pub const ROOT: &str = "deixis";

/// A key expression that cannot be built or parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// A study or session name is empty or holds a character zenoh reserves.
    #[error("invalid {what} name `{value}`: use letters, digits, `-`, `_` or `.`")]
    BadName {
        /// `study`, `session` or `stream`.
        what: &'static str,
        /// The offending value.
        value: String,
    },
    /// A key does not start with `deixis/<study>/<session>/`.
    #[error("key `{0}` is not of the form deixis/<study>/<session>/<stream>")]
    NotDeixis(String),
}

/// A parsed or built key: study, session and session-relative stream.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Key {
    /// Study name.
    pub study: String,
    /// Session name.
    pub session: String,
    /// Stream relative to the session (`camera/0/rgb`).
    pub stream: String,
}

fn check(what: &'static str, value: &str, allow_slash: bool) -> Result<(), KeyError> {
    let ok = !value.is_empty()
        && value.split('/').all(|chunk| {
            !chunk.is_empty()
                && chunk
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        })
        && (allow_slash || !value.contains('/'));
    if ok {
        Ok(())
    } else {
        Err(KeyError::BadName {
            what,
            value: value.to_string(),
        })
    }
}

impl Key {
    /// Builds a key, checking every part.
    pub fn new(study: &str, session: &str, stream: &str) -> Result<Self, KeyError> {
        check("study", study, false)?;
        check("session", session, false)?;
        check("stream", stream, true)?;
        Ok(Self {
            study: study.into(),
            session: session.into(),
            stream: stream.into(),
        })
    }

    /// Parses a full key expression.
    pub fn parse(key: &str) -> Result<Self, KeyError> {
        let mut parts = key.splitn(4, '/');
        match (parts.next(), parts.next(), parts.next(), parts.next()) {
            (Some(ROOT), Some(study), Some(session), Some(stream)) => {
                Self::new(study, session, stream).map_err(|_| KeyError::NotDeixis(key.to_string()))
            }
            _ => Err(KeyError::NotDeixis(key.to_string())),
        }
    }

    /// The stream of a topic `deixis/<study>/<session>/<stream>`, borrowed from it: the rule
    /// of [`Key::parse`] without its allocations, for the paths that look at every message
    /// (replay, eval, view, play). `None` for a topic that is not a deixis key.
    pub fn stream_of(topic: &str) -> Option<&str> {
        let mut parts = topic.splitn(4, '/');
        match (parts.next(), parts.next(), parts.next(), parts.next()) {
            (Some(ROOT), Some(study), Some(session), Some(stream))
                if check("study", study, false).is_ok()
                    && check("session", session, false).is_ok()
                    && check("stream", stream, true).is_ok() =>
            {
                Some(stream)
            }
            _ => None,
        }
    }

    /// The key expression selecting every stream of a session.
    pub fn session_wildcard(study: &str, session: &str) -> Result<String, KeyError> {
        check("study", study, false)?;
        check("session", session, false)?;
        Ok(Self::session_streams(study, session))
    }
}

/// Every deixis key expression (what the recorder subscribes to).
pub const EVERYTHING: &str = "deixis/**";

/// The key expressions deixis uses besides a session's streams, built in this one place.
/// The names in them (study, session, lab, host, role) are checked where they enter (a lab
/// file, the CLI, a control query); these only join them.
impl Key {
    /// `deixis/<study>/<session>/<stream>` from names already checked.
    pub fn topic(study: &str, session: &str, stream: &str) -> String {
        format!("{ROOT}/{study}/{session}/{stream}")
    }

    /// `deixis/<study>/<session>/`: what every key of a session starts with.
    pub fn session_prefix(study: &str, session: &str) -> String {
        format!("{ROOT}/{study}/{session}/")
    }

    /// `deixis/<study>/<session>/**`: every stream of a session, names already checked.
    pub fn session_streams(study: &str, session: &str) -> String {
        format!("{ROOT}/{study}/{session}/**")
    }

    /// `deixis/<study>/*/<pattern>`: a stream pattern in every session of a study (the
    /// access control's keys).
    pub fn every_session(study: &str, pattern: &str) -> String {
        format!("{ROOT}/{study}/*/{pattern}")
    }

    /// `deixis/@lab/<lab>/<what>/<host>`: a lab's own expressions (control, status, clock,
    /// liveliness per host); `host` may be `*` or `**`.
    pub fn lab(lab: &str, what: &str, host: &str) -> String {
        format!("{ROOT}/@lab/{lab}/{what}/{host}")
    }

    /// `deixis/@lab/<lab>/**`: all of a lab's own expressions.
    pub fn lab_all(lab: &str) -> String {
        format!("{ROOT}/@lab/{lab}/**")
    }

    /// `deixis/@<role>/<id>`: a role's liveliness token (`recorder`); `id` may be `*` or `**`.
    pub fn role(role: &str, id: &str) -> String {
        format!("{ROOT}/@{role}/{id}")
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{ROOT}/{}/{}/{}", self.study, self.session, self.stream)
    }
}

/// Whether `key` matches `pattern` with zenoh's wildcards: `*` is one chunk, `**` any number.
/// A chunk is never empty (zenoh refuses `camera//rgb`), so `*` does not match an empty one.
pub fn matches(pattern: &str, key: &str) -> bool {
    let pattern: Vec<&str> = pattern.split('/').collect();
    let key: Vec<&str> = key.split('/').collect();
    !key.iter().any(|chunk| chunk.is_empty()) && matches_chunks(&pattern, &key)
}

/// [`matches`] for a pattern without `**`, with no allocation (every message's stream is
/// looked up this way).
pub(crate) fn matches_chunks_of(pattern: &str, key: &str) -> bool {
    if pattern.contains("**") {
        return matches(pattern, key);
    }
    capture(pattern, key).is_some()
}

/// A stream that matched a pattern: the chunk the pattern's first `*` stands for, if it has one.
#[derive(Debug, PartialEq, Eq)]
pub(crate) struct Captured<'k>(pub Option<&'k str>);

/// The one parser of a stream against a pattern without `**`: `Some` when `key` matches, with
/// the chunk the pattern's first `*` stands for (`2` for `camera/*/rgb` and `camera/2/rgb`;
/// none for a pattern without `*`). The family ids, the kinds of camera streams and every
/// lookup of a stream's kind go through it.
pub(crate) fn capture<'k>(pattern: &str, key: &'k str) -> Option<Captured<'k>> {
    let (mut p, mut k) = (pattern.split('/'), key.split('/'));
    let mut id = None;
    loop {
        match (p.next(), k.next()) {
            (None, None) => return Some(Captured(id)),
            (Some("*"), Some(chunk)) if !chunk.is_empty() => {
                id = id.or(Some(chunk));
            }
            (Some(want), Some(chunk)) if want == chunk && !chunk.is_empty() => {}
            _ => return None,
        }
    }
}

fn matches_chunks(pattern: &[&str], key: &[&str]) -> bool {
    match pattern.split_first() {
        None => key.is_empty(),
        Some((&"**", rest)) => (0..=key.len()).any(|skip| matches_chunks(rest, &key[skip..])),
        Some((first, rest)) => match key.split_first() {
            Some((k, key_rest)) => (*first == "*" || first == k) && matches_chunks(rest, key_rest),
            None => false,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_and_parses() {
        let key = Key::new("giraf", "p01-s1", "camera/0/rgb").unwrap();
        assert_eq!(key.to_string(), "deixis/giraf/p01-s1/camera/0/rgb");
        assert_eq!(Key::parse(&key.to_string()).unwrap(), key);
        assert_eq!(Key::stream_of(&key.to_string()), Some("camera/0/rgb"));
        // The borrowed parse and the owned one agree, edge cases included.
        for topic in [
            "deixis/giraf/p01/robot/state",
            "deixis/giraf/p01",
            "deixis/giraf//robot/state",
            "deixis/gi raf/p01/robot/state",
            "deixis/giraf/p01/robot//state",
            "other/giraf/p01/robot/state",
            "/cam0/image_raw",
            "",
        ] {
            assert_eq!(
                Key::stream_of(topic),
                Key::parse(topic).ok().as_ref().map(|k| k.stream.as_str()),
                "{topic}"
            );
        }
    }

    #[test]
    fn rejects_reserved_characters() {
        assert!(Key::new("a*", "s", "x").is_err());
        assert!(Key::new("a", "s/t", "x").is_err());
        assert!(Key::new("a", "s", "x//y").is_err());
        assert!(Key::new("", "s", "x").is_err());
        assert!(Key::parse("other/a/b/c").is_err());
        assert!(Key::parse("deixis/a/b").is_err());
    }

    #[test]
    fn wildcards() {
        assert!(matches("camera/*/rgb", "camera/0/rgb"));
        assert!(!matches("camera/*/rgb", "camera/0/1/rgb"));
        assert!(matches("deixis/**", "deixis/a/b/c"));
        assert!(matches("**/rgb", "camera/0/rgb"));
        assert!(matches("deixis/**", "deixis"));
        assert!(!matches("robot/state", "robot/say"));
        // A chunk is never empty: zenoh refuses `camera//rgb`, and so do the matchers.
        assert!(!matches("camera/*/rgb", "camera//rgb"));
        assert!(!matches("audio/*", "audio/"));
        assert!(!matches("**/rgb", "camera//rgb"));
        assert_eq!(
            capture("camera/*/rgb", "camera/2/rgb"),
            Some(Captured(Some("2")))
        );
        assert_eq!(capture("camera/*/rgb", "camera//rgb"), None);
        assert_eq!(capture("robot/state", "robot/state"), Some(Captured(None)));
        assert_eq!(capture("robot/state", "robot/state/x"), None);
        for (pattern, key) in [
            ("camera/*/rgb", "camera/0/rgb"),
            ("camera/*/rgb", "camera/0/1/rgb"),
            ("camera/*/rgb", "camera/0"),
            ("robot/state", "robot/state"),
            ("robot/state", "robot/say"),
            ("audio/*", "audio/mic0"),
            ("audio/*", "audio"),
            ("camera/*/rgb", "camera//rgb"),
            ("audio/*", "audio/"),
            ("robot/state", "robot/state/"),
        ] {
            assert_eq!(
                matches_chunks_of(pattern, key),
                matches(pattern, key),
                "{pattern} {key}"
            );
        }
    }
}
