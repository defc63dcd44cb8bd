//! Bus configuration: a TOML section with `deny_unknown_fields`, turned into a zenoh config.

use serde::{Deserialize, Serialize};

use crate::RuntimeError;

/// Zenoh node mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Peer-to-peer (the default on one machine).
    #[default]
    Peer,
    /// Client of a router.
    Client,
    /// A router (across machines).
    Router,
}

/// How an agent joins the bus.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// Zenoh mode.
    pub mode: Mode,
    /// Endpoints to listen on (`tcp/127.0.0.1:7447`).
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Multicast scouting; off by default so loopback tests do not find each other by accident.
    pub multicast_scouting: bool,
    /// How long to try the `connect` endpoints before failing, ms.
    pub connect_timeout_ms: u64,
    /// TLS for `tls/` endpoints (the lab's CA, this node's certificate and key).
    pub tls: Option<TlsConfig>,
    /// User/password authentication: a file holding this node's `user:password` (one line).
    /// The password is read when the session opens and goes nowhere but into Zenoh.
    pub auth_file: Option<std::path::PathBuf>,
    /// A router's user/password dictionary (`user:password` per line): who may connect.
    pub password_dictionary: Option<std::path::PathBuf>,
    /// Zenoh's `access_control` section (JSON), for a router; from `deixis acl`.
    #[serde(skip)]
    pub access_control: Option<String>,
}

/// TLS settings: PEM files.
#[derive(Clone, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TlsConfig {
    /// The certificate authority that signed every certificate of the lab.
    pub root_ca: std::path::PathBuf,
    /// This node's certificate (shown when listening, and when connecting with mutual TLS).
    pub certificate: Option<std::path::PathBuf>,
    /// Its private key.
    pub private_key: Option<std::path::PathBuf>,
    /// Mutual TLS: a listener asks every client for a certificate of the CA (whose common
    /// name then names the client for access control).
    #[serde(default)]
    pub mtls: bool,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            mode: Mode::Peer,
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            connect_timeout_ms: 5000,
            tls: None,
            auth_file: None,
            password_dictionary: None,
            access_control: None,
        }
    }
}

impl BusConfig {
    /// Parses a `[bus]`-shaped TOML document.
    pub fn from_toml(text: &str, path: &std::path::Path) -> Result<Self, RuntimeError> {
        toml::from_str(text).map_err(|e| RuntimeError::ConfigFile {
            reason: toml_error(text, &e),
            path: path.to_path_buf(),
        })
    }

    /// The endpoints, for error messages.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if !self.listen.is_empty() {
            parts.push(format!("listen {}", self.listen.join(",")));
        }
        if !self.connect.is_empty() {
            parts.push(format!("connect {}", self.connect.join(",")));
        }
        if parts.is_empty() {
            "no endpoints".to_string()
        } else {
            parts.join("; ")
        }
    }

    /// The zenoh configuration this describes.
    #[cfg(feature = "live")]
    pub fn to_zenoh(&self) -> Result<zenoh::Config, RuntimeError> {
        let mut config = zenoh::Config::default();
        let mode = match self.mode {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        };
        let json = |v: &[String]| {
            format!(
                "[{}]",
                v.iter()
                    .map(|s| format!("{s:?}"))
                    .collect::<Vec<_>>()
                    .join(",")
            )
        };
        for endpoint in self.listen.iter().chain(&self.connect) {
            endpoint
                .parse::<zenoh::config::EndPoint>()
                .map_err(|e| RuntimeError::Config {
                    key: "endpoint".into(),
                    reason: format!("`{endpoint}`: {e}"),
                })?;
        }
        let settings = [
            ("mode", format!("{mode:?}")),
            (
                "scouting/multicast/enabled",
                self.multicast_scouting.to_string(),
            ),
            ("listen/endpoints", json(&self.listen)),
            ("connect/endpoints", json(&self.connect)),
            ("connect/timeout_ms", self.connect_timeout_ms.to_string()),
            ("connect/exit_on_failure", "true".into()),
            ("timestamping/enabled", "true".into()),
            // A host whose clock runs ahead of a router's by more than the HLC's bound (500 ms)
            // would have its samples dropped with `true`; with `false` zenoh re-stamps them and
            // they arrive. deixis orders by envelope stamps and receive times, not the HLC.
            ("timestamping/drop_future_timestamp", "false".into()),
            // Camera frames go with drop congestion (runtime::live). Zenoh's default queue of
            // 2 batches (128 KiB) drops part of every 3-camera burst even on loopback; 16
            // batches hold a burst, and a frame waits up to 50 ms for room before it is
            // dropped, so only real congestion drops frames.
            ("transport/link/tx/queue/size/data", "16".into()),
            (
                "transport/link/tx/queue/congestion_control/drop/wait_before_drop",
                "50000".into(),
            ),
        ];
        let mut settings: Vec<(&str, String)> = settings.into();
        let path = |p: &std::path::Path, what: &str| -> Result<String, RuntimeError> {
            if !p.is_file() {
                return Err(RuntimeError::Config {
                    key: what.into(),
                    reason: format!("{}: no such file", p.display()),
                });
            }
            Ok(format!("{:?}", p.display().to_string()))
        };
        if let Some(tls) = &self.tls {
            settings.push((
                "transport/link/tls/root_ca_certificate",
                path(&tls.root_ca, "tls.root_ca")?,
            ));
            if let (Some(cert), Some(key)) = (&tls.certificate, &tls.private_key) {
                let (cert, key) = (
                    path(cert, "tls.certificate")?,
                    path(key, "tls.private_key")?,
                );
                settings.push(("transport/link/tls/listen_certificate", cert.clone()));
                settings.push(("transport/link/tls/listen_private_key", key.clone()));
                settings.push(("transport/link/tls/connect_certificate", cert));
                settings.push(("transport/link/tls/connect_private_key", key));
            }
            settings.push(("transport/link/tls/enable_mtls", tls.mtls.to_string()));
        }
        if let Some(file) = &self.auth_file {
            let text = std::fs::read_to_string(file).map_err(|e| RuntimeError::Config {
                key: "auth_file".into(),
                reason: format!("{}: {e}", file.display()),
            })?;
            let (user, password) = text
                .trim()
                .split_once(':')
                .filter(|(u, p)| !u.is_empty() && !p.is_empty())
                .ok_or_else(|| RuntimeError::Config {
                    key: "auth_file".into(),
                    reason: format!("{}: expected one line user:password", file.display()),
                })?;
            settings.push(("transport/auth/usrpwd/user", format!("{user:?}")));
            settings.push(("transport/auth/usrpwd/password", format!("{password:?}")));
        }
        if let Some(file) = &self.password_dictionary {
            settings.push((
                "transport/auth/usrpwd/dictionary_file",
                path(file, "password_dictionary")?,
            ));
        }
        if let Some(acl) = &self.access_control {
            settings.push(("access_control", acl.clone()));
        }
        for (key, value) in settings {
            // The value may hold a password: errors name the key, never the value.
            config
                .insert_json5(key, &value)
                .map_err(|e| RuntimeError::Config {
                    key: key.into(),
                    reason: if key.contains("usrpwd") {
                        "invalid value".into()
                    } else {
                        e.to_string()
                    },
                })?;
        }
        Ok(config)
    }
}

#[cfg(all(test, feature = "live"))]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects_unknown_keys() {
        let path = std::path::Path::new("bus.toml");
        let config = BusConfig::from_toml(
            "mode = \"client\"\nconnect = [\"tcp/127.0.0.1:7447\"]",
            path,
        )
        .unwrap();
        assert_eq!(config.mode, Mode::Client);
        assert!(config.to_zenoh().is_ok());
        let err = BusConfig::from_toml("lisen = []", path)
            .unwrap_err()
            .to_string();
        assert!(err.contains("bus.toml") && err.contains("lisen"), "{err}");
    }

    #[test]
    fn bad_endpoint_is_named() {
        let config = BusConfig {
            connect: vec!["nonsense".into()],
            ..BusConfig::default()
        };
        let err = config.to_zenoh().unwrap_err().to_string();
        assert!(err.contains("nonsense"), "{err}");
    }
}

/// A TOML error as deixis prints it: what is wrong and where on the first line, then the
/// offending line with a caret under the span (toml's drawing, kept on lines of its own).
/// The caller puts the file's name in front.
pub fn toml_error(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim();
    let Some(span) = e.span() else {
        return message.to_string();
    };
    let start = span.start.min(text.len());
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line_no = text[..start].matches('\n').count() + 1;
    let line = text[line_start..].lines().next().unwrap_or("");
    let column = text[line_start..start].chars().count() + 1;
    let width = text[start..span.end.clamp(start, text.len())]
        .chars()
        .take_while(|c| *c != '\n')
        .count()
        .max(1);
    let gutter = " ".repeat(line_no.to_string().len());
    format!(
        "{message} (line {line_no}, column {column})\n{gutter} |\n{line_no} | {line}\n{gutter} | {}{}",
        " ".repeat(column - 1),
        "^".repeat(width)
    )
}

#[cfg(test)]
mod toml_error_tests {
    #[test]
    fn names_the_file_and_line_and_draws_the_caret_under_the_key() {
        let text = "mode = \"peer\"\nlisen = []\n";
        let e = toml::from_str::<super::BusConfig>(text).unwrap_err();
        let shown = super::toml_error(text, &e);
        let lines: Vec<&str> = shown.lines().collect();
        assert!(lines[0].starts_with("unknown field `lisen`"), "{shown}");
        assert!(lines[0].ends_with("(line 2, column 1)"), "{shown}");
        assert_eq!(lines[2], "2 | lisen = []");
        assert_eq!(lines[3], "  | ^^^^^");
    }
}
