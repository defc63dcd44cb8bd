//! Bus arguments shared by every command that joins Zenoh.

use std::path::PathBuf;

use clap::Args;

use crate::config::Config;

/// `--connect`, `--listen`, `--config`.
#[derive(Args, Clone, Debug, Default)]
pub struct BusArgs {
    /// Zenoh endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long, value_name = "EP")]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable).
    #[arg(long, value_name = "EP")]
    pub listen: Vec<String>,
    /// TOML configuration file (see config/default.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

impl BusArgs {
    /// The configuration with the endpoints from the command line applied.
    pub fn resolve(&self) -> anyhow::Result<Config> {
        let mut config = Config::load(self.config.as_deref())?;
        if !self.connect.is_empty() {
            config.bus.connect.clone_from(&self.connect);
        }
        if !self.listen.is_empty() {
            config.bus.listen.clone_from(&self.listen);
        }
        Ok(config)
    }
}

/// Installs SIGINT/SIGTERM handlers that set the returned flag.
pub fn stop_on_signals() -> anyhow::Result<deixis_runtime::StopFlag> {
    let stop = deixis_runtime::StopFlag::new();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.inner())?;
    }
    Ok(stop)
}
