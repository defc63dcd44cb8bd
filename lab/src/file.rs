//! The lab file: which hosts and routers there are, and which agent runs where.
//!
//! TOML with unknown keys refused, validated as a whole before anything starts; every error
//! names the file and the line of the offending entry.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use deixis_schemas::AgentKind;
use serde::Deserialize;
use toml::Spanned;

use crate::LabError;

/// A parsed and validated lab file.
#[derive(Clone, Debug, PartialEq)]
pub struct Lab {
    /// The file it came from.
    pub path: PathBuf,
    /// Lab name: its supervisors answer under `deixis/@lab/<name>/`.
    pub name: String,
    /// Study name: streams are `deixis/<study>/<session>/<stream>`.
    pub study: String,
    /// Defaults for `deixis session start`.
    pub session: SessionDefaults,
    /// Clock offsets beyond this are a warning, ms.
    pub clock_bound_ms: u64,
    /// Zenoh routers.
    pub routers: Vec<Router>,
    /// Hosts, by name.
    pub hosts: BTreeMap<String, Host>,
    /// Agents, in file order.
    pub agents: Vec<Agent>,
    /// `[security]`: TLS, passwords and access control ([`crate::security`]).
    pub security: Option<crate::security::Security>,
}

/// `[session]`: defaults for a new session.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SessionDefaults {
    /// Participant pseudonym.
    pub participant: String,
    /// Task: `fetch_tools` or `open_drawers`.
    pub task: String,
    /// Condition: `M` (language only) or `N` (language and pointing).
    pub condition: String,
}

impl Default for SessionDefaults {
    fn default() -> Self {
        Self {
            participant: "P01".into(),
            task: "fetch_tools".into(),
            condition: "N".into(),
        }
    }
}

/// A Zenoh router.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Router {
    /// Its name (`deixis router LAB --name NAME`).
    pub name: String,
    /// The host it runs on.
    pub host: String,
    /// Endpoints it listens on.
    pub listen: Vec<String>,
    /// Other routers it connects to.
    pub connect: Vec<String>,
}

/// A machine of the lab.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Host {
    /// Its name in the lab file (one key chunk: letters, digits, `-`, `_`).
    pub name: String,
    /// The router endpoints its agents connect to as Zenoh clients.
    pub connect: Vec<String>,
}

/// An agent placed on a host.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Agent {
    /// Its name (unique in the lab).
    pub name: String,
    /// Its kind (one a lab file can start).
    pub kind: AgentKind,
    /// The host it runs on.
    pub host: String,
    /// Extra arguments for its command.
    pub args: Vec<String>,
    /// Restart it when it exits during a session.
    pub restart: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLab {
    name: Spanned<String>,
    study: Spanned<String>,
    #[serde(default)]
    session: SessionDefaults,
    #[serde(default = "default_clock_bound_ms")]
    clock_bound_ms: u64,
    #[serde(default)]
    router: Vec<Spanned<RawRouter>>,
    #[serde(default)]
    host: Vec<Spanned<RawHost>>,
    #[serde(default)]
    agent: Vec<Spanned<RawAgent>>,
    security: Option<Spanned<RawSecurity>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSecurity {
    certs: PathBuf,
    #[serde(default = "yes")]
    mtls: bool,
    #[serde(default)]
    passwords: bool,
    #[serde(default = "yes")]
    acl: bool,
}

fn default_clock_bound_ms() -> u64 {
    50
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRouter {
    name: String,
    host: String,
    #[serde(default)]
    listen: Vec<String>,
    #[serde(default)]
    connect: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHost {
    name: String,
    #[serde(default)]
    connect: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAgent {
    name: Option<String>,
    kind: String,
    host: String,
    #[serde(default)]
    args: Vec<String>,
    #[serde(default = "yes")]
    restart: bool,
}

fn yes() -> bool {
    true
}

/// 1-based line of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Whether `name` can stand as one key-expression chunk.
pub fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl Lab {
    /// Reads and validates a lab file.
    pub fn load(path: &Path) -> Result<Self, LabError> {
        let text = std::fs::read_to_string(path).map_err(|e| LabError::File {
            path: path.to_path_buf(),
            line: 0,
            reason: e.to_string(),
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates lab-file text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Self, LabError> {
        let error = |offset: usize, reason: String| LabError::File {
            path: path.to_path_buf(),
            line: line_of(text, offset),
            reason,
        };
        let raw: RawLab = toml::from_str(text).map_err(|e| {
            let offset = e.span().map_or(0, |s| s.start);
            error(offset, e.message().trim().to_string())
        })?;
        for (what, value) in [("name", &raw.name), ("study", &raw.study)] {
            if !valid_name(value.get_ref()) {
                return Err(error(
                    value.span().start,
                    format!(
                        "{what} {:?} must be letters, digits, '-' or '_'",
                        value.get_ref()
                    ),
                ));
            }
        }
        let mut hosts = BTreeMap::new();
        for spanned in &raw.host {
            let at = spanned.span().start;
            let h = spanned.get_ref();
            if !valid_name(&h.name) {
                return Err(error(
                    at,
                    format!("host name {:?} must be letters, digits, '-' or '_'", h.name),
                ));
            }
            if hosts.contains_key(&h.name) {
                return Err(error(at, format!("host {:?} is declared twice", h.name)));
            }
            check_endpoints(&h.connect).map_err(|r| error(at, r))?;
            hosts.insert(
                h.name.clone(),
                Host {
                    name: h.name.clone(),
                    connect: h.connect.clone(),
                },
            );
        }
        let mut routers: Vec<Router> = Vec::new();
        for spanned in &raw.router {
            let at = spanned.span().start;
            let r = spanned.get_ref();
            if !valid_name(&r.name) || routers.iter().any(|o| o.name == r.name) {
                return Err(error(
                    at,
                    format!("router name {:?} is invalid or used twice", r.name),
                ));
            }
            if !hosts.contains_key(&r.host) {
                return Err(error(
                    at,
                    format!("router {:?} is on unknown host {:?}", r.name, r.host),
                ));
            }
            if r.listen.is_empty() {
                return Err(error(
                    at,
                    format!("router {:?} has no listen endpoints", r.name),
                ));
            }
            check_endpoints(&r.listen).map_err(|e| error(at, e))?;
            check_endpoints(&r.connect).map_err(|e| error(at, e))?;
            routers.push(Router {
                name: r.name.clone(),
                host: r.host.clone(),
                listen: r.listen.clone(),
                connect: r.connect.clone(),
            });
        }
        let mut agents: Vec<Agent> = Vec::new();
        let mut recorder_line = None;
        for spanned in &raw.agent {
            let at = spanned.span().start;
            let a = spanned.get_ref();
            let kind: AgentKind = a.kind.parse().map_err(|e| error(at, format!("{e}")))?;
            let name = a.name.clone().unwrap_or_else(|| a.kind.clone());
            if !valid_name(&name) {
                return Err(error(
                    at,
                    format!("agent name {name:?} must be letters, digits, '-' or '_'"),
                ));
            }
            let Some(host) = hosts.get(&a.host) else {
                return Err(error(
                    at,
                    format!("agent {name:?} is placed on unknown host {:?}", a.host),
                ));
            };
            if host.connect.is_empty() {
                return Err(error(
                    at,
                    format!(
                        "agent {name:?} is placed on host {:?}, which has no endpoints (give the host `connect = [\"tcp/ROUTER:7447\"]`)",
                        a.host
                    ),
                ));
            }
            if let Some(other) = agents.iter().find(|o| o.name == name) {
                return Err(error(
                    at,
                    format!(
                        "agent {name:?} is placed twice (on {:?} and {:?}); give one a `name`",
                        other.host, a.host
                    ),
                ));
            }
            if kind == AgentKind::Recorder {
                if let Some(first) = recorder_line {
                    return Err(error(
                        at,
                        format!("a second recorder (the first is at line {first}); a lab has one"),
                    ));
                }
                recorder_line = Some(line_of(text, at));
            }
            agents.push(Agent {
                name,
                kind,
                host: a.host.clone(),
                args: a.args.clone(),
                restart: a.restart,
            });
        }
        let security = match &raw.security {
            None => None,
            Some(spanned) => {
                let at = spanned.span().start;
                let s = spanned.get_ref();
                if s.acl && !s.mtls && !s.passwords {
                    return Err(error(
                        at,
                        "access control needs to know who each client is: mtls = true or passwords = true".into(),
                    ));
                }
                // Certificates and access-control subjects go by name: one name, one node.
                let mut seen: BTreeMap<&str, &str> = BTreeMap::new();
                seen.insert(crate::security::EXPERIMENTER, "the experimenter's console");
                let named = routers
                    .iter()
                    .map(|r| (r.name.as_str(), "a router"))
                    .chain(hosts.keys().map(|h| (h.as_str(), "a host")))
                    .chain(agents.iter().map(|a| (a.name.as_str(), "an agent")));
                for (name, what) in named {
                    if let Some(other) = seen.insert(name, what) {
                        return Err(error(
                            at,
                            format!("with [security], every name is a certificate's: {name:?} is both {other} and {what}"),
                        ));
                    }
                }
                let folder = path.parent().unwrap_or(Path::new("."));
                Some(crate::security::Security {
                    certs: folder.join(&s.certs),
                    mtls: s.mtls,
                    passwords: s.passwords,
                    acl: s.acl,
                })
            }
        };
        Ok(Self {
            security,
            path: path.to_path_buf(),
            name: raw.name.into_inner(),
            study: raw.study.into_inner(),
            session: raw.session,
            clock_bound_ms: raw.clock_bound_ms,
            routers,
            hosts,
            agents,
        })
    }

    /// The agents placed on `host`, in file order.
    pub fn agents_on(&self, host: &str) -> Vec<&Agent> {
        self.agents.iter().filter(|a| a.host == host).collect()
    }

    /// The host the recorder runs on, if the lab has one.
    pub fn recorder_host(&self) -> Option<&str> {
        self.agents
            .iter()
            .find(|a| a.kind == AgentKind::Recorder)
            .map(|a| a.host.as_str())
    }

    /// The host named `name`, or an error that lists the lab's hosts.
    pub fn host(&self, name: &str) -> Result<&Host, LabError> {
        self.hosts.get(name).ok_or_else(|| LabError::Usage {
            reason: format!(
                "no host {name:?} in {} (hosts: {})",
                self.path.display(),
                self.hosts.keys().cloned().collect::<Vec<_>>().join(", ")
            ),
        })
    }

    /// The router named `name`.
    pub fn router(&self, name: &str) -> Result<&Router, LabError> {
        self.routers
            .iter()
            .find(|r| r.name == name)
            .ok_or_else(|| LabError::Usage {
                reason: format!(
                    "no router {name:?} in {} (routers: {})",
                    self.path.display(),
                    self.routers
                        .iter()
                        .map(|r| r.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })
    }
}

fn check_endpoints(endpoints: &[String]) -> Result<(), String> {
    for endpoint in endpoints {
        endpoint
            .parse::<zenoh::config::EndPoint>()
            .map_err(|e| format!("endpoint {endpoint:?}: {e}"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
name = "lab1"
study = "giraf"

[[router]]
name = "hub"
host = "rec"
listen = ["tcp/127.0.0.1:7447"]

[[host]]
name = "rec"
connect = ["tcp/127.0.0.1:7447"]

[[host]]
name = "cams"
connect = ["tcp/127.0.0.1:7447"]

[[agent]]
kind = "recorder"
host = "rec"

[[agent]]
kind = "hand"
host = "cams"
args = ["--classifier", "rules"]
"#;

    fn parse(text: &str) -> Result<Lab, String> {
        Lab::parse(text, Path::new("lab.toml")).map_err(|e| e.to_string())
    }

    #[test]
    fn valid_lab_parses() {
        let lab = parse(GOOD).unwrap();
        assert_eq!(lab.agents.len(), 2);
        assert_eq!(lab.agents_on("cams")[0].name, "hand");
        assert_eq!(lab.recorder_host(), Some("rec"));
        assert_eq!(lab.session, SessionDefaults::default());
        assert_eq!(lab.router("hub").unwrap().listen.len(), 1);
    }

    fn line_of_needle(text: &str, needle: &str) -> usize {
        line_of(text, text.find(needle).unwrap())
    }

    #[test]
    fn invalid_unknown_agent_names_its_line() {
        let text = GOOD.replace("kind = \"hand\"", "kind = \"hnad\"");
        let err = parse(&text).unwrap_err();
        let line = line_of_needle(&text, "[[agent]]\nkind = \"hnad\"");
        assert!(err.contains(&format!("lab.toml:{line}")), "{err}");
        assert!(err.contains("unknown agent kind \"hnad\""), "{err}");
    }

    #[test]
    fn invalid_host_without_endpoints() {
        let text = GOOD.replace(
            "name = \"cams\"\nconnect = [\"tcp/127.0.0.1:7447\"]",
            "name = \"cams\"",
        );
        let err = parse(&text).unwrap_err();
        assert!(err.contains("no endpoints"), "{err}");
        assert!(err.contains("lab.toml:"), "{err}");
    }

    #[test]
    fn invalid_two_recorders() {
        let text =
            format!("{GOOD}\n[[agent]]\nname = \"rec2\"\nkind = \"recorder\"\nhost = \"cams\"\n");
        let err = parse(&text).unwrap_err();
        assert!(err.contains("second recorder"), "{err}");
        let first = line_of_needle(&text, "[[agent]]\nkind = \"recorder\"");
        assert!(err.contains(&format!("line {first}")), "{err}");
    }

    #[test]
    fn invalid_agent_placed_twice() {
        let text = format!("{GOOD}\n[[agent]]\nkind = \"hand\"\nhost = \"rec\"\n");
        let err = parse(&text).unwrap_err();
        assert!(err.contains("placed twice"), "{err}");
        let line = text.lines().count() - 2;
        assert!(err.contains(&format!("lab.toml:{line}")), "{err}");
    }

    #[test]
    fn invalid_unknown_key_and_bad_endpoint() {
        let err = parse(&GOOD.replace("study = ", "stduy = ")).unwrap_err();
        assert!(err.contains("stduy") && err.contains("lab.toml:3"), "{err}");
        let err = parse(&GOOD.replace(
            "tcp/127.0.0.1:7447\"]\n\n[[host]]\nname = \"rec\"",
            "nonsense\"]\n\n[[host]]\nname = \"rec\"",
        ))
        .unwrap_err();
        assert!(err.contains("nonsense"), "{err}");
    }

    #[test]
    fn invalid_unknown_host() {
        let err = parse(&GOOD.replace("host = \"cams\"", "host = \"gpu\"")).unwrap_err();
        assert!(err.contains("unknown host \"gpu\""), "{err}");
    }

    #[test]
    fn security_is_parsed_and_checked() {
        let secured = format!("{GOOD}\n[security]\ncerts = \"certs\"\npasswords = true\n");
        let lab = Lab::parse(&secured, Path::new("labs/lab.toml")).unwrap();
        let security = lab.security.clone().unwrap();
        assert_eq!(security.certs, Path::new("labs/certs"));
        assert!(security.mtls && security.passwords && security.acl);
        assert_eq!(security.mode(), "mtls+usrpwd+acl");
        // A router's bus: TLS, the dictionary, the access control; a client's: its own files.
        let router = lab.router_bus("hub").unwrap();
        assert_eq!(
            router.tls.unwrap().certificate,
            Some(PathBuf::from("labs/certs/hub.pem"))
        );
        assert_eq!(
            router.password_dictionary,
            Some(PathBuf::from("labs/certs/routers.pwd"))
        );
        assert!(router
            .access_control
            .unwrap()
            .contains("\"default_permission\":\"deny\""));
        let hand = lab.client_bus("hand", &["tls/127.0.0.1:7447".into()]);
        assert_eq!(hand.auth_file, Some(PathBuf::from("labs/certs/hand.pwd")));
        // Access control with no way to tell clients apart is refused, naming the line.
        let blind = format!("{GOOD}\n[security]\ncerts = \"c\"\nmtls = false\n");
        let err = parse(&blind).unwrap_err();
        let line = line_of_needle(&blind, "[security]");
        assert!(err.contains(&format!("lab.toml:{line}")), "{err}");
        assert!(err.contains("mtls = true or passwords = true"), "{err}");
        // One name, one certificate.
        let twice = format!("{GOOD}\n[security]\ncerts = \"c\"\n")
            .replace("name = \"cams\"", "name = \"hand\"")
            .replace("host = \"cams\"", "host = \"hand\"");
        let err = parse(&twice).unwrap_err();
        assert!(
            err.contains("\"hand\" is both a host and an agent"),
            "{err}"
        );
    }
}

#[cfg(test)]
mod shipped {
    use super::*;

    #[test]
    fn the_shipped_lab_files_parse() {
        for (name, text) in [
            ("config/lab.toml", include_str!("../../config/lab.toml")),
            (
                "config/lab-demo.toml",
                include_str!("../../config/lab-demo.toml"),
            ),
        ] {
            let lab = Lab::parse(text, Path::new(name)).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(lab.recorder_host(), Some("robot"), "{name}");
            assert_eq!(lab.agents_on("rig").len(), 3, "{name}");
            assert_eq!(lab.agents_on("robot").len(), 3, "{name}");
        }
    }
}
