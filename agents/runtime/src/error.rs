//! Errors of the runtime.

/// A failure of a driver or of the bus.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// The bus configuration is invalid.
    #[error("invalid bus configuration {key}: {reason}")]
    Config {
        /// The offending key.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// A config file could not be read or parsed.
    #[error("cannot read config {path}: {reason}")]
    ConfigFile {
        /// Why.
        reason: String,
        /// The file.
        path: std::path::PathBuf,
    },
    /// Zenoh could not open a session (an unreachable endpoint, a port in use).
    #[error("cannot open the zenoh session ({endpoints}): {reason}")]
    Open {
        /// Why.
        reason: String,
        /// The endpoints configured.
        endpoints: String,
    },
    /// A subscriber or publisher could not be declared.
    #[error("cannot declare {what} on `{key}`: {reason}")]
    Declare {
        /// `subscriber` or `publisher`.
        what: &'static str,
        /// Why.
        reason: String,
        /// The key expression.
        key: String,
    },
    /// A key expression is invalid.
    #[error(transparent)]
    Key(#[from] deixis_schemas::KeyError),
}
