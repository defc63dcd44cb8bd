//! The experimenter's side: start and end sessions on every host, and ask how they are doing.

use std::collections::BTreeMap;
use std::time::Duration;

use deixis_runtime::wall_clock_ns;
use zenoh::Wait as _;

use crate::clock::{best, ClockReply, Exchange};
use crate::supervise::{ControlReply, ControlRequest, HostStatus, SessionSpec};
use crate::{lab_key, Lab, LabError};

/// How long a host has to answer a control request (the recorder host waits for its recorder).
const CONTROL_TIMEOUT: Duration = Duration::from_secs(40);

/// The hosts that have agents, the recorder's first.
fn hosts_in_order(lab: &Lab) -> Vec<String> {
    let mut hosts: Vec<String> = lab.agents.iter().map(|a| a.host.clone()).collect();
    hosts.sort();
    hosts.dedup();
    let recorder = lab.recorder_host().map(str::to_string);
    hosts.sort_by_key(|h| Some(h) != recorder.as_ref());
    hosts
}

/// The payloads of every answer to a query on `key` (with `payload`, if any) within `timeout`.
fn query(
    session: &zenoh::Session,
    key: &str,
    payload: Option<Vec<u8>>,
    timeout: Duration,
) -> Result<Vec<Vec<u8>>, LabError> {
    let mut get = session.get(key).timeout(timeout);
    if let Some(payload) = payload {
        get = get.payload(payload);
    }
    let replies = get.wait().map_err(|e| LabError::Zenoh {
        what: "query",
        key: key.to_string(),
        reason: e.to_string(),
    })?;
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            out.push(sample.payload().to_bytes().into_owned());
        }
    }
    Ok(out)
}

/// The keys of the liveliness tokens under `key`, sorted.
fn tokens(session: &zenoh::Session, key: &str) -> Result<Vec<String>, LabError> {
    let replies = session
        .liveliness()
        .get(key)
        .timeout(Duration::from_secs(2))
        .wait()
        .map_err(|e| LabError::Zenoh {
            what: "liveliness query",
            key: key.to_string(),
            reason: e.to_string(),
        })?;
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            out.push(sample.key_expr().as_str().to_string());
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// Hosts whose supervisor holds its liveliness token.
pub fn hosts_up(session: &zenoh::Session, lab: &Lab) -> Result<Vec<String>, LabError> {
    let prefix = lab_key(&lab.name, "host", "");
    Ok(tokens(session, &format!("{prefix}*"))?
        .into_iter()
        .filter_map(|k| k.strip_prefix(&prefix).map(str::to_string))
        .collect())
}

/// `host/agent` of every agent holding its liveliness token (`deixis up` gives each one).
pub fn agents_alive(session: &zenoh::Session, lab: &Lab) -> Result<Vec<String>, LabError> {
    let all = crate::lab_key(&lab.name, "alive", "**");
    let prefix = all.trim_end_matches("**").to_string();
    Ok(tokens(session, &all)?
        .into_iter()
        .filter_map(|k| k.strip_prefix(&prefix).map(str::to_string))
        .collect())
}

fn request(
    session: &zenoh::Session,
    lab: &Lab,
    host: &str,
    request: &ControlRequest,
) -> Result<String, LabError> {
    let key = lab_key(&lab.name, "control", host);
    let payload = serde_json::to_vec(request).unwrap_or_default();
    let answers = query(session, &key, Some(payload), CONTROL_TIMEOUT)?;
    let Some(bytes) = answers.first() else {
        return Err(LabError::Host {
            host: host.to_string(),
            reason: format!(
                "no answer within {} s: is `deixis up {} --host {host}` running?",
                CONTROL_TIMEOUT.as_secs(),
                lab.path.display()
            ),
        });
    };
    let answer: ControlReply = serde_json::from_slice(bytes).map_err(|e| LabError::Host {
        host: host.to_string(),
        reason: format!("malformed answer: {e}"),
    })?;
    if answer.ok {
        Ok(answer.message)
    } else {
        Err(LabError::Host {
            host: host.to_string(),
            reason: answer.message,
        })
    }
}

fn require_hosts(session: &zenoh::Session, lab: &Lab) -> Result<Vec<String>, LabError> {
    let wanted = hosts_in_order(lab);
    let up = hosts_up(session, lab)?;
    let missing: Vec<&String> = wanted.iter().filter(|h| !up.contains(h)).collect();
    if !missing.is_empty() {
        return Err(LabError::Usage {
            reason: format!(
                "no supervisor answers for host {}: run `deixis up {} --host NAME` there first",
                missing
                    .iter()
                    .map(|h| h.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                lab.path.display()
            ),
        });
    }
    Ok(wanted)
}

/// Starts a session on every host (the recorder's first, so nothing is published unrecorded);
/// returns each host's answer. A host that fails stops the start: the hosts already started
/// are ended again.
pub fn start(
    session: &zenoh::Session,
    lab: &Lab,
    spec: &SessionSpec,
) -> Result<Vec<(String, String)>, LabError> {
    let hosts = require_hosts(session, lab)?;
    let mut done: Vec<(String, String)> = Vec::new();
    for host in &hosts {
        match request(session, lab, host, &ControlRequest::Start(spec.clone())) {
            Ok(message) => done.push((host.clone(), message)),
            Err(e) => {
                for (started, _) in done.iter().rev() {
                    let _ = request(
                        session,
                        lab,
                        started,
                        &ControlRequest::End {
                            name: spec.name.clone(),
                        },
                    );
                }
                return Err(e);
            }
        }
    }
    Ok(done)
}

/// Ends a session on every host, the recorder's last.
pub fn end(
    session: &zenoh::Session,
    lab: &Lab,
    name: &str,
) -> Result<Vec<(String, String)>, LabError> {
    let mut hosts = require_hosts(session, lab)?;
    hosts.reverse();
    let mut done = Vec::new();
    for host in hosts {
        let message = request(
            session,
            lab,
            &host,
            &ControlRequest::End {
                name: name.to_string(),
            },
        )?;
        done.push((host, message));
    }
    Ok(done)
}

/// Every answering supervisor's status, by host.
pub fn status(
    session: &zenoh::Session,
    lab: &Lab,
) -> Result<BTreeMap<String, HostStatus>, LabError> {
    let key = lab_key(&lab.name, "status", "*");
    Ok(query(session, &key, None, Duration::from_secs(3))?
        .iter()
        .filter_map(|bytes| serde_json::from_slice::<HostStatus>(bytes).ok())
        .map(|status| (status.host.clone(), status))
        .collect())
}

/// The running session, as the supervisors report it (the recorder host's first).
pub fn running_session(
    session: &zenoh::Session,
    lab: &Lab,
) -> Result<Option<SessionSpec>, LabError> {
    let statuses = status(session, lab)?;
    let recorder = lab.recorder_host().unwrap_or_default();
    Ok(statuses
        .get(recorder)
        .and_then(|s| s.session.clone())
        .or_else(|| statuses.values().find_map(|s| s.session.clone())))
}

/// Measures `host`'s clock against this process's: `rounds` exchanges, the least queued kept.
pub fn measure_clock(
    session: &zenoh::Session,
    lab: &Lab,
    host: &str,
    rounds: usize,
) -> Result<Option<Exchange>, LabError> {
    let key = lab_key(&lab.name, "clock", host);
    let mut exchanges = Vec::new();
    for _ in 0..rounds {
        let t0 = wall_clock_ns();
        let answers = query(session, &key, None, Duration::from_secs(1))?;
        let t3 = wall_clock_ns();
        if let Some(r) = answers
            .first()
            .and_then(|b| serde_json::from_slice::<ClockReply>(b).ok())
        {
            exchanges.push(Exchange {
                t0,
                t1: r.received_ns,
                t2: r.replied_ns,
                t3,
            });
        }
    }
    Ok(best(&exchanges))
}

/// Per stream of the running session: messages seen in a window, its rate and the age of the
/// last one at the end of the window (by its source stamp, so a skewed clock shows).
#[derive(Clone, Debug, PartialEq)]
pub struct StreamRate {
    /// Stream, relative to the session.
    pub stream: String,
    /// Publishing agent (the envelope's source).
    pub source: String,
    /// Messages in the window.
    pub messages: u64,
    /// Messages per second.
    pub rate_hz: f64,
    /// Seconds from the last message's source stamp to the end of the window.
    pub last_age_s: f64,
}

/// Listens to `deixis/<study>/<session>/**` for `window` and counts per stream and source.
pub fn stream_rates(
    session: &zenoh::Session,
    lab: &Lab,
    session_name: &str,
    window: Duration,
) -> Result<Vec<StreamRate>, LabError> {
    let key = deixis_schemas::Key::session_streams(&lab.study, session_name);
    let subscriber = session
        .declare_subscriber(&key)
        .wait()
        .map_err(|e| LabError::Zenoh {
            what: "subscriber",
            key: key.clone(),
            reason: e.to_string(),
        })?;
    let end = wall_clock_ns() + window.as_nanos() as u64;
    let mut seen: BTreeMap<(String, String), (u64, u64)> = BTreeMap::new();
    loop {
        let now = wall_clock_ns();
        if now >= end {
            break;
        }
        if let Ok(Some(sample)) = subscriber.recv_timeout(Duration::from_nanos(end - now)) {
            if let Ok(envelope) = deixis_schemas::decode_envelope(&sample.payload().to_bytes()) {
                let entry = seen
                    .entry((envelope.stream.clone(), envelope.source.clone()))
                    .or_insert((0, 0));
                entry.0 += 1;
                entry.1 = entry.1.max(envelope.stamp_ns);
            }
        }
    }
    let end = wall_clock_ns();
    Ok(seen
        .into_iter()
        .map(|((stream, source), (messages, last))| StreamRate {
            stream,
            source,
            messages,
            rate_hz: messages as f64 / window.as_secs_f64(),
            last_age_s: (end as i64 - last as i64) as f64 / 1e9,
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recorder_host_comes_first() {
        let lab = Lab::parse(
            r#"
name = "l"
study = "s"
[[host]]
name = "a"
connect = ["tcp/127.0.0.1:1"]
[[host]]
name = "z"
connect = ["tcp/127.0.0.1:1"]
[[agent]]
kind = "hand"
host = "a"
[[agent]]
kind = "recorder"
host = "z"
"#,
            std::path::Path::new("lab.toml"),
        )
        .unwrap();
        assert_eq!(hosts_in_order(&lab), vec!["z".to_string(), "a".to_string()]);
    }
}
