//! The deixis component model and its two drivers.
//!
//! A [`Component`] is a state machine: it handles an input or a timer with a [`Context`] that
//! gives it the time, a seeded RNG, timers and publish, and nothing else. The same component
//! runs under the [`SimDriver`] (one thread, virtual clock, total order: timestamp, then
//! source, then stream, then sequence) and the [`LiveDriver`] (Zenoh, real clock). This crate
//! is the only one allowed to read the wall clock.

mod component;
mod config;
mod error;
#[cfg(feature = "live")]
mod live;
mod oneshot;
pub mod pool;
pub mod process;
mod seed;
mod sim;

pub use component::{Component, ComponentError, Context, Incoming, Outgoing};
pub use config::{toml_error, BusConfig, Mode, TlsConfig};
pub use error::RuntimeError;
#[cfg(feature = "live")]
pub use live::{
    announce, clock_skew_ns, open_session, set_clock_skew_ns, wait_for_role, wall_clock_ns,
    LiveDriver, LiveStats, Publishers, StopFlag,
};
pub use oneshot::OneShot;
pub use seed::{component_rng, stable_hash};
pub use sim::{SimDriver, SimError, KEPT_ERRORS};

/// Wall-clock time for measurements that are recorded as data, never used for decisions (an
/// LLM call's latency). The only clock outside the live driver.
#[derive(Clone, Copy, Debug)]
pub struct Stopwatch(std::time::Instant);

impl Stopwatch {
    /// Starts now.
    #[allow(clippy::disallowed_methods)] // the runtime owns the wall clock
    pub fn start() -> Self {
        Self(std::time::Instant::now())
    }

    /// Milliseconds since the start.
    pub fn elapsed_ms(&self) -> f64 {
        self.0.elapsed().as_secs_f64() * 1e3
    }
}
