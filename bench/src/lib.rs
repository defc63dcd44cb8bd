//! deixis's benchmarks, as a library: the `deixis-bench` binary's subcommands (one module
//! each, one JSON result under bench/results each) and what the criterion micro-benchmarks
//! (`benches/micro.rs`) share with them.
//!
//! A benchmark measures wall time by nature: the wall-clock rule (clippy.toml) that keeps
//! time out of what is recorded or replayed does not apply to this crate, which records
//! nothing that is replayed.
#![allow(clippy::disallowed_methods)]

pub mod compression;
pub mod depth;
pub mod lab_load;
pub mod landmarks;
pub mod panda;
pub mod peers;
pub mod planner;
pub mod play;
pub mod record;
pub mod referent;
pub mod replay;
pub mod study;
pub mod tls;
pub mod util;
pub mod video;
