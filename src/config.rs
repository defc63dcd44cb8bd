//! The CLI's TOML configuration: one documented default file (config/default.toml).

use std::path::Path;

use anyhow::Context as _;
use deixis_runtime::BusConfig;
use serde::{Deserialize, Serialize};

/// The default configuration, as shipped.
#[cfg(test)]
pub const DEFAULT_CONFIG: &str = include_str!("../config/default.toml");

/// The whole configuration file.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// How to join the bus.
    pub bus: BusConfig,
    /// Session naming.
    pub session: SessionSection,
    /// Recorder settings.
    pub record: RecordSection,
}

/// `[session]`.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SessionSection {
    /// Study name.
    pub study: String,
    /// Session name.
    pub session: String,
    /// Participant pseudonym.
    pub participant: String,
    /// Condition (M or N), may be empty.
    pub condition: String,
}

impl Default for SessionSection {
    fn default() -> Self {
        Self {
            study: "demo".into(),
            session: "s1".into(),
            participant: "P00".into(),
            condition: String::new(),
        }
    }
}

/// `[record]`.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordSection {
    /// Key expression to record.
    pub key: String,
    /// Chunk size bound, bytes.
    pub chunk_bytes: u64,
    /// Chunk age bound, ms.
    pub chunk_max_age_ms: u64,
    /// zstd level.
    pub zstd_level: u32,
    /// The camera images' chunks: `zstd`, `lz4` or `none`.
    pub image_compression: String,
    /// Store image chunks uncompressed while the writer is behind the cameras.
    pub image_raw_when_behind: bool,
    /// Queue bound, bytes.
    pub queue_bytes: usize,
}

impl Default for RecordSection {
    fn default() -> Self {
        Self {
            key: deixis_schemas::key::EVERYTHING.into(),
            chunk_bytes: 4 << 20,
            chunk_max_age_ms: 1000,
            zstd_level: 1,
            image_compression: "zstd".into(),
            image_raw_when_behind: true,
            queue_bytes: 64 << 20,
        }
    }
}

impl Config {
    /// Reads a config file, or the defaults when there is none.
    pub fn load(path: Option<&Path>) -> anyhow::Result<Self> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("invalid config {}", path.display()))
    }

    /// Parses a config document.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        toml::from_str(text)
            .map_err(|e| anyhow::anyhow!("{}", deixis_runtime::toml_error(text, &e)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_file_parses_to_the_defaults() {
        assert_eq!(Config::parse(DEFAULT_CONFIG).unwrap(), Config::default());
    }

    #[test]
    fn unknown_keys_are_refused() {
        let err = Config::parse("[record]\nkeyy = \"x\"")
            .unwrap_err()
            .to_string();
        assert!(err.contains("keyy"), "{err}");
    }
}
