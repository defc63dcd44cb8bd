//! TLS against plain TCP (`just bench-tls`): camera-sized frames from a publishing client
//! through a router to a subscribing client, on loopback, in alternating rounds in one run.
//!
//! - throughput: `count` frames put as fast as the bus takes them (blocking congestion),
//!   timed from the first put to the last frame's arrival (or the last that came: frames
//!   that never arrive are counted as lost);
//! - latency: frames at 90 Hz (3 cameras at 30 Hz), each carrying its send time; the
//!   latency is taken where the frame arrives, in the subscriber's callback.
//!
//! The TLS runs use the lab's set-up: mutual TLS with certificates of a fresh lab CA, as
//! `deixis certs` makes them. Timing uses the wall clock; nothing timed here is recorded.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::Args;
use deixis_runtime::{BusConfig, Mode, TlsConfig};
use zenoh::Wait as _;

use crate::util::{free_port, median, percentile};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct TlsBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/tls.json")]
    out: PathBuf,
    /// Frames per throughput run.
    #[arg(long, default_value_t = 2_000)]
    count: u64,
    /// Frames per latency run (at 90 Hz).
    #[arg(long, default_value_t = 450)]
    latency_count: u64,
    /// Frame size, bytes (a 320x240 RGB frame is 230,400).
    #[arg(long, default_value_t = 230_400)]
    bytes: usize,
    /// Alternating (TCP, TLS) rounds; the median of each is reported.
    #[arg(long, default_value_t = 5)]
    rounds: u32,
}

fn bus(mode: Mode, scheme: &str, port: u16, certs: &Path, name: &str) -> BusConfig {
    let endpoint = vec![format!("{scheme}/127.0.0.1:{port}")];
    let mut bus = BusConfig {
        mode,
        ..BusConfig::default()
    };
    if mode == Mode::Router {
        bus.listen = endpoint;
    } else {
        bus.connect = endpoint;
    }
    if scheme == "tls" {
        bus.tls = Some(TlsConfig {
            root_ca: certs.join("ca.pem"),
            certificate: Some(certs.join(format!("{name}.pem"))),
            private_key: Some(certs.join(format!("{name}.key"))),
            mtls: true,
        });
    }
    bus
}

struct Round {
    /// Frames that never arrived (throughput and latency runs).
    lost: u64,
    frames_per_s: f64,
    mb_per_s: f64,
    latency_ms: Vec<f64>,
}

fn one_round(scheme: &str, args: &TlsBenchArgs, certs: &Path) -> anyhow::Result<Round> {
    let port = free_port()?;
    let _router = deixis_runtime::open_session(&bus(Mode::Router, scheme, port, certs, "router"))?;
    let sub = deixis_runtime::open_session(&bus(Mode::Client, scheme, port, certs, "client"))?;
    let publisher_session =
        deixis_runtime::open_session(&bus(Mode::Client, scheme, port, certs, "client"))?;
    let origin = Instant::now();
    // (phase, arrival, send time), ms since `origin`.
    let arrivals: Arc<Mutex<Vec<(u64, f64, f64)>>> = Arc::new(Mutex::new(Vec::new()));
    let seen = arrivals.clone();
    let _subscriber = sub
        .declare_subscriber("bench/frames")
        .callback(move |sample| {
            let at = origin.elapsed().as_secs_f64() * 1e3;
            let bytes = sample.payload().to_bytes();
            if bytes.len() >= 16 {
                let phase = u64::from_le_bytes(bytes[0..8].try_into().unwrap_or([0; 8]));
                let sent = f64::from_le_bytes(bytes[8..16].try_into().unwrap_or([0; 8]));
                if let Ok(mut seen) = seen.lock() {
                    seen.push((phase, at, sent));
                }
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscriber: {e}"))?;
    let publisher = publisher_session
        .declare_publisher("bench/frames")
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("publisher: {e}"))?;
    std::thread::sleep(Duration::from_millis(500));
    let mut frame = vec![7_u8; args.bytes.max(16)];
    let put = |phase: u64, frame: &mut Vec<u8>| -> anyhow::Result<()> {
        frame[0..8].copy_from_slice(&phase.to_le_bytes());
        let now = origin.elapsed().as_secs_f64() * 1e3;
        frame[8..16].copy_from_slice(&now.to_le_bytes());
        publisher
            .put(frame.clone())
            .wait()
            .map_err(|e| anyhow::anyhow!("put: {e}"))
    };
    let count_of = |phase: u64| {
        arrivals
            .lock()
            .map_or(0, |a| a.iter().filter(|(p, ..)| *p == phase).count() as u64)
    };
    // Throughput: until every frame is in, or none came for 2 s.
    let start_ms = origin.elapsed().as_secs_f64() * 1e3;
    for _ in 0..args.count {
        put(1, &mut frame)?;
    }
    let wait_for = |phase: u64, count: u64| {
        let (mut last, mut since) = (0, Instant::now());
        while count_of(phase) < count && since.elapsed() < Duration::from_secs(2) {
            let now = count_of(phase);
            if now != last {
                (last, since) = (now, Instant::now());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    wait_for(1, args.count);
    let got = count_of(1);
    let last_ms = arrivals.lock().map_or(start_ms, |a| {
        a.iter()
            .filter(|(p, ..)| *p == 1)
            .map(|(_, at, _)| *at)
            .fold(start_ms, f64::max)
    });
    let took = ((last_ms - start_ms) / 1e3).max(1e-9);
    // Latency at 90 Hz.
    let period = Duration::from_secs_f64(1.0 / 90.0);
    let start = Instant::now();
    for i in 0..args.latency_count {
        let next = start + period.mul_f64(i as f64);
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        put(2, &mut frame)?;
    }
    wait_for(2, args.latency_count);
    let mut latency_ms: Vec<f64> = arrivals
        .lock()
        .map(|a| {
            a.iter()
                .filter(|(p, ..)| *p == 2)
                .map(|(_, at, sent)| at - sent)
                .collect()
        })
        .unwrap_or_default();
    latency_ms.sort_by(f64::total_cmp);
    Ok(Round {
        lost: args.count - got + args.latency_count - latency_ms.len() as u64,
        frames_per_s: got as f64 / took,
        mb_per_s: (got as f64 * args.bytes as f64) / took / 1e6,
        latency_ms,
    })
}

/// Runs this benchmark and writes its result to `args.out`.
pub fn run(args: &TlsBenchArgs) -> anyhow::Result<()> {
    let certs = std::env::temp_dir().join(format!("deixis-bench-tls-{}", std::process::id()));
    let sans = [(
        "router".to_string(),
        vec!["localhost".to_string(), "127.0.0.1".to_string()],
    )]
    .into();
    deixis_lab::security::make_certs(
        &certs,
        &["router".to_string(), "client".to_string()],
        &sans,
        false,
        true,
    )
    .map_err(anyhow::Error::msg)
    .context("making the benchmark's certificates")?;
    let mut by_scheme: Vec<(&str, Vec<Round>)> = vec![("tcp", Vec::new()), ("tls", Vec::new())];
    for round in 0..args.rounds.max(1) {
        for (scheme, rounds) in &mut by_scheme {
            eprintln!("bench: {scheme}, round {round}");
            rounds.push(one_round(scheme, args, &certs)?);
        }
    }
    let summary = |rounds: &[Round]| {
        let fps: Vec<f64> = rounds.iter().map(|r| r.frames_per_s).collect();
        let mbps: Vec<f64> = rounds.iter().map(|r| r.mb_per_s).collect();
        let p50: Vec<f64> = rounds
            .iter()
            .map(|r| percentile(&r.latency_ms, 0.5))
            .collect();
        let p99: Vec<f64> = rounds
            .iter()
            .map(|r| percentile(&r.latency_ms, 0.99))
            .collect();
        serde_json::json!({
            "frames_per_s": median(&fps),
            "mb_per_s": median(&mbps),
            "latency_p50_ms": median(&p50),
            "latency_p99_ms": median(&p99),
            "frames_per_s_by_round": rounds.iter().map(|r| r.frames_per_s).collect::<Vec<_>>(),
            "lost_by_round": rounds.iter().map(|r| r.lost).collect::<Vec<_>>(),
        })
    };
    let tcp = summary(&by_scheme[0].1);
    let tls = summary(&by_scheme[1].1);
    let ratio = tls["frames_per_s"].as_f64().unwrap_or(0.0)
        / tcp["frames_per_s"].as_f64().unwrap_or(1.0).max(1e-9);
    let result = serde_json::json!({
        "command": "just bench-tls",
        "profile": if cfg!(debug_assertions) { "debug" } else { "release" },
        "frame_bytes": args.bytes,
        "throughput_frames": args.count,
        "latency_frames_at_90_hz": args.latency_count,
        "rounds": args.rounds,
        "tcp": tcp,
        "tls_mutual": tls,
        "tls_over_tcp_throughput": ratio,
    });
    let _ = std::fs::remove_dir_all(&certs);
    crate::util::write_result(&args.out, &result)
}
