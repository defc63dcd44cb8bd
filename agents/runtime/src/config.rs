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
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            mode: Mode::Peer,
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            connect_timeout_ms: 5000,
        }
    }
}

impl BusConfig {
    /// Parses a `[bus]`-shaped TOML document.
    pub fn from_toml(text: &str, path: &std::path::Path) -> Result<Self, RuntimeError> {
        toml::from_str(text).map_err(|e| RuntimeError::ConfigFile {
            reason: e.message().to_string(),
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
        for (key, value) in settings {
            config
                .insert_json5(key, &value)
                .map_err(|e| RuntimeError::Config {
                    key: key.into(),
                    reason: e.to_string(),
                })?;
        }
        Ok(config)
    }
}

#[cfg(test)]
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
