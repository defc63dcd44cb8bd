//! The recorder's clock measurements: every host of the lab against the recorder's clock,
//! through the session, published as `lab/<host>/clock` (so they are recorded) and kept for the
//! closing metadata.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use deixis_lab::{control, Lab};
use deixis_runtime::{OneShot, StopFlag};
use deixis_schemas::{streams, AgentKind, ClockSample, Envelope};

/// Seconds between two measurements of every host.
const EVERY_S: u64 = 5;
/// Exchanges per measurement; the least queued is kept.
const ROUNDS: usize = 5;

/// Measures until `stop`, first at once.
pub fn measure(
    session: &zenoh::Session,
    lab: &Lab,
    study: &str,
    name: &str,
    closing: &Arc<Mutex<BTreeMap<String, String>>>,
    stop: &StopFlag,
) {
    let mut samples = OneShot::new(
        AgentKind::Recorder.name(),
        concat!("deixis/", env!("CARGO_PKG_VERSION")),
    );
    let mut worst: BTreeMap<String, i64> = BTreeMap::new();
    loop {
        for host in lab.hosts.keys() {
            let Ok(Some(exchange)) = control::measure_clock(session, lab, host, ROUNDS) else {
                continue;
            };
            let offset_ns = exchange.offset_ns();
            let over_bound = offset_ns.unsigned_abs() > lab.clock_bound_ms * 1_000_000;
            let sample = ClockSample {
                envelope: Envelope::default(),
                host: host.clone(),
                offset_ns,
                rtt_ns: exchange.rtt_ns(),
                over_bound,
            };
            if over_bound && !worst.contains_key(host) {
                eprintln!(
                    "warning: host {host}'s clock is {:+.1} ms off the recorder's (bound {} ms); recorded as lab/{host}/clock",
                    offset_ns as f64 / 1e6,
                    lab.clock_bound_ms
                );
            }
            let w = worst.entry(host.clone()).or_insert(0);
            if offset_ns.abs() >= w.abs() {
                *w = offset_ns;
            }
            let _ = samples.put(session, study, name, streams::LAB_CLOCK.of(host), sample);
            if let Ok(mut closing) = closing.lock() {
                closing.insert(
                    format!("clock/{host}/offset_ms"),
                    format!("{:.3}", offset_ns as f64 / 1e6),
                );
                closing.insert(
                    format!("clock/{host}/rtt_ms"),
                    format!("{:.3}", exchange.rtt_ns() as f64 / 1e6),
                );
                closing.insert(
                    format!("clock/{host}/max_offset_ms"),
                    format!("{:.3}", *w as f64 / 1e6),
                );
                closing.insert(format!("clock/{host}/over_bound"), over_bound.to_string());
            }
        }
        for _ in 0..EVERY_S * 10 {
            if stop.is_set() {
                return;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}
