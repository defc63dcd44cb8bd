//! Bus arguments shared by every command that joins Zenoh.

use std::path::PathBuf;

use clap::Args;
use zenoh::Wait as _;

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
    /// Zenoh mode: peer (one machine), client (of a router), router.
    #[arg(long, value_enum)]
    pub mode: Option<BusMode>,
    /// Hold a Zenoh liveliness token on this key while running (`deixis up` gives each agent
    /// one, and `deixis status` looks for them).
    #[arg(long, value_name = "KEY")]
    pub liveliness: Option<String>,
    /// TLS: the lab CA's certificate (PEM), for `tls/` endpoints (see `deixis certs`).
    #[arg(long, value_name = "CA.pem")]
    pub tls_ca: Option<PathBuf>,
    /// TLS: this agent's certificate (PEM; its common name is its name in access control).
    #[arg(long, value_name = "FILE.pem", requires_all = ["tls_ca", "tls_key"])]
    pub tls_cert: Option<PathBuf>,
    /// TLS: this agent's private key (PEM).
    #[arg(long, value_name = "FILE.key", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// User/password: a file holding `user:password` (never give a secret on the command line).
    #[arg(long, value_name = "FILE")]
    pub auth_file: Option<PathBuf>,
}

/// `--mode`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum BusMode {
    /// Peer to peer.
    Peer,
    /// Client of a router.
    Client,
    /// A router.
    Router,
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
        if let Some(ca) = &self.tls_ca {
            config.bus.tls = Some(deixis_runtime::TlsConfig {
                root_ca: ca.clone(),
                certificate: self.tls_cert.clone(),
                private_key: self.tls_key.clone(),
                // A client shows its certificate whenever it has one.
                mtls: self.tls_cert.is_some(),
            });
        }
        if let Some(file) = &self.auth_file {
            config.bus.auth_file = Some(file.clone());
        }
        if let Some(mode) = self.mode {
            config.bus.mode = match mode {
                BusMode::Peer => deixis_runtime::Mode::Peer,
                BusMode::Client => deixis_runtime::Mode::Client,
                BusMode::Router => deixis_runtime::Mode::Router,
            };
        }
        Ok(config)
    }

    /// Opens the zenoh session, holding the `--liveliness` token (if any) as long as it lives.
    pub fn open(&self, config: &Config) -> anyhow::Result<Bus> {
        let session = deixis_runtime::open_session(&config.bus)?;
        let token = match &self.liveliness {
            Some(key) => Some(
                session
                    .liveliness()
                    .declare_token(key.as_str())
                    .wait()
                    .map_err(|e| anyhow::anyhow!("--liveliness {key}: {e}"))?,
            ),
            None => None,
        };
        Ok(Bus {
            session,
            _token: token,
        })
    }
}

/// A zenoh session and the liveliness token it holds.
pub struct Bus {
    /// The session.
    pub session: zenoh::Session,
    _token: Option<zenoh::liveliness::LivelinessToken>,
}

/// Installs SIGINT/SIGTERM handlers that set the returned flag.
pub fn stop_on_signals() -> anyhow::Result<deixis_runtime::StopFlag> {
    let stop = deixis_runtime::StopFlag::new();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.inner())?;
    }
    Ok(stop)
}
