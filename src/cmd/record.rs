//! `deixis record`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context as _;
use clap::Args;
use deixis_recorder::{record_with_status, RecordStatus, RecorderConfig};
use deixis_recordings::WriteOptions;
use deixis_schemas::Consent;

use crate::bus::{stop_on_signals, BusArgs};

#[derive(Args, Debug)]
pub struct RecordArgs {
    /// Output MCAP file.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Key expression to record (default from the config: deixis/**).
    #[arg(long, value_name = "EXPR")]
    key: Option<String>,
    /// Stop after this many seconds (default: until SIGINT or SIGTERM).
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    /// Study name for the file's metadata.
    #[arg(long)]
    study: Option<String>,
    /// What the participant consented to release, comma-separated: video, depth, audio,
    /// transcript, hand, robot (or `none`). Recorded as `consent/<kind>`; without it the
    /// session records no consent, and `deixis export` never releases it.
    #[arg(long, value_name = "KINDS")]
    consent: Option<String>,
    /// Session name for the file's metadata.
    #[arg(long)]
    session: Option<String>,
    /// Participant pseudonym.
    #[arg(long)]
    participant: Option<String>,
    /// Condition (M: language only, N: language and pointing).
    #[arg(long)]
    condition: Option<String>,
    /// Task, for the file's metadata (and the scene a replay uses).
    #[arg(long, value_enum)]
    task: Option<super::agent::Task>,
    /// Measure the clock of every host of this lab file against this one through the
    /// session (a four-timestamp exchange every 5 s), recorded as `lab/<host>/clock` and in
    /// the closing metadata.
    #[arg(long, value_name = "LAB.toml")]
    lab: Option<PathBuf>,
    /// File to attach (repeatable), e.g. a camera calibration.
    #[arg(long, value_name = "FILE")]
    attach: Vec<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Print a status line to stderr this often while recording, with a warning when nothing
    /// has arrived for that long (0: never).
    #[arg(long, value_name = "SECS", default_value_t = 10.0)]
    status_secs: f64,
    #[command(flatten)]
    bus: BusArgs,
}

pub fn run(args: &RecordArgs) -> anyhow::Result<ExitCode> {
    let config = args.bus.resolve()?;
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds, got {d}"
        );
    }
    anyhow::ensure!(
        args.status_secs.is_finite() && args.status_secs >= 0.0,
        "--status-secs must be 0 or a positive number of seconds, got {}",
        args.status_secs
    );
    let stop = stop_on_signals()?;
    let mut recorder = RecorderConfig::new(args.out.clone());
    recorder.key = args.key.clone().unwrap_or(config.record.key.clone());
    recorder.duration = args.duration.map(Duration::from_secs_f64);
    recorder.queue_bytes = config.record.queue_bytes;
    recorder.image_raw_when_behind = config.record.image_raw_when_behind;
    let image_compression = deixis_recordings::ImageCompression::parse(
        &config.record.image_compression,
    )
    .ok_or_else(|| {
        anyhow::anyhow!(
            "[record] image_compression = {:?}: expected zstd, lz4 or none",
            config.record.image_compression
        )
    })?;
    recorder.write = WriteOptions {
        chunk_bytes: config.record.chunk_bytes,
        chunk_max_age_ns: config.record.chunk_max_age_ms * 1_000_000,
        zstd_level: config.record.zstd_level,
        image_compression,
    };
    let mut session = BTreeMap::new();
    let pick =
        |flag: &Option<String>, default: &str| flag.clone().unwrap_or_else(|| default.to_string());
    let (study, session_name) = (
        pick(&args.study, &config.session.study),
        pick(&args.session, &config.session.session),
    );
    session.insert("study".into(), study.clone());
    session.insert("session".into(), session_name.clone());
    session.insert(
        "participant".into(),
        pick(&args.participant, &config.session.participant),
    );
    session.insert(
        "condition".into(),
        pick(&args.condition, &config.session.condition),
    );
    if let Some(task) = args.task {
        session.insert("task".into(), task.as_str().into());
        // A live session's scene is its task's (as `deixis up` gives the scene agent), so
        // the session replays like a simulated one.
        session.insert("scene".into(), task.as_str().into());
    }
    session.insert("host".into(), hostname());
    session.insert("deixis_version".into(), env!("CARGO_PKG_VERSION").into());
    session.insert(
        "schema_version".into(),
        deixis_schemas::SCHEMA_VERSION.to_string(),
    );
    session.insert(
        "config".into(),
        toml::to_string(&config).unwrap_or_default(),
    );
    recorder.session = session;
    for path in &args.attach {
        let data = std::fs::read(path)
            .with_context(|| format!("cannot read attachment {}", path.display()))?;
        let name = path
            .file_name()
            .map_or_else(|| "attachment".into(), |n| n.to_string_lossy().to_string());
        let media_type = if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"))
        {
            "application/json"
        } else {
            "application/octet-stream"
        };
        recorder.attachments.push((name, media_type.into(), data));
    }
    let lab = match &args.lab {
        Some(path) => Some(deixis_lab::Lab::load(path)?),
        None => None,
    };
    if let Some(text) = &args.consent {
        let kinds = consent_kinds(text).map_err(|e| anyhow::anyhow!("--consent {text}: {e}"))?;
        for kind in Consent::ASKED {
            recorder
                .session
                .insert(format!("consent/{kind}"), kinds.contains(&kind).to_string());
        }
        recorder
            .session
            .insert("consent/withdrawn".into(), "false".into());
    }
    // The security mode and certificate fingerprints; never a key or a password.
    if let Some(tls) = &config.bus.tls {
        let mut mode = if tls.mtls { "mtls" } else { "tls" }.to_string();
        if config.bus.auth_file.is_some() {
            mode.push_str("+usrpwd");
        }
        if lab
            .as_ref()
            .and_then(|l| l.security.as_ref())
            .is_some_and(|s| s.acl)
        {
            mode.push_str("+acl");
        }
        recorder.session.insert("security".into(), mode);
        recorder.session.insert(
            "tls/ca_sha256".into(),
            deixis_lab::security::fingerprint(&tls.root_ca).map_err(anyhow::Error::msg)?,
        );
        if let Some(cert) = &tls.certificate {
            recorder.session.insert(
                "tls/recorder_sha256".into(),
                deixis_lab::security::fingerprint(cert).map_err(anyhow::Error::msg)?,
            );
        }
    } else {
        recorder.session.insert("security".into(), "none".into());
    }
    if let Some(lab) = &lab {
        recorder.session.insert("lab".into(), lab.name.clone());
        recorder
            .session
            .insert("clock_bound_ms".into(), lab.clock_bound_ms.to_string());
        // Where each agent runs: whose clock offset corrects its stamps (`--clock corrected`).
        for agent in &lab.agents {
            recorder
                .session
                .insert(format!("host/{}", agent.kind), agent.host.clone());
        }
    }
    let bus = args.bus.open(&config)?;
    let every = (args.status_secs > 0.0).then(|| Duration::from_secs_f64(args.status_secs));
    let clocks_stop = deixis_runtime::StopFlag::new();
    let report = std::thread::scope(|scope| {
        if let Some(lab) = &lab {
            let (session, closing, stop) = (&bus.session, recorder.closing.clone(), &clocks_stop);
            let (study, name) = (&study, &session_name);
            scope.spawn(move || {
                super::clocks::measure(session, lab, study, name, &closing, stop);
            });
        }
        let report = record_with_status(&bus.session, &recorder, &stop, every, &mut |status| {
            print_status(status, args.status_secs);
        });
        clocks_stop.stop();
        report
    })?;
    drop(bus);
    if args.json {
        let span = report
            .span_ns
            .map(|(a, b)| serde_json::json!({"start_ns": a, "end_ns": b}));
        let json = serde_json::json!({
            "file": args.out, "messages": report.messages, "unknown": report.unknown,
            "payload_bytes": report.payload_bytes, "gaps": report.gaps, "out_of_order": report.out_of_order,
            "publishers": report.publishers, "span": span, "gaps_by_publisher": report.gaps_by_publisher,
            "image_chunks": report.image_chunks, "image_chunks_uncompressed": report.image_chunks_uncompressed,
        });
        println!("{json}");
    } else {
        let span = report.span_ns.map_or(0, |(a, b)| b - a);
        println!(
            "recorded {} messages ({} unknown, {} lost in gaps, {:.1} MB) over {} s from {} publishers into {}",
            report.messages,
            report.unknown,
            report.gaps,
            report.payload_bytes as f64 / 1e6,
            super::secs(span),
            report.publishers,
            args.out.display()
        );
        let (compressed, raw) = (
            report.image_chunks - report.image_chunks_uncompressed,
            report.image_chunks_uncompressed,
        );
        if raw > 0 && compressed > 0 {
            println!(
                "{raw} of {} image chunks stored uncompressed: the writer was behind the cameras then",
                report.image_chunks
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// One status line on stderr; a warning instead when nothing has arrived for `quiet_s`.
/// The kinds of a `--consent` value (`video,hand`, or `none`), each checked.
pub fn consent_kinds(text: &str) -> Result<Vec<Consent>, String> {
    if text.trim() == "none" {
        return Ok(Vec::new());
    }
    let mut kinds = Vec::new();
    for kind in text.split(',').map(str::trim) {
        let Some(asked) = Consent::asked(kind) else {
            return Err(format!(
                "{kind:?} is not a kind of data ({}, or none)",
                Consent::asked_list()
            ));
        };
        kinds.push(asked);
    }
    Ok(kinds)
}

fn print_status(status: &RecordStatus, quiet_s: f64) {
    let counts = format!(
        "{} messages ({} unknown, {} lost in gaps, {:.1} MB) from {} publishers",
        status.messages,
        status.unknown,
        status.gaps,
        status.payload_bytes as f64 / 1e6,
        status.publishers
    );
    if status.idle_s >= quiet_s {
        eprintln!(
            "recording {:.1} s: nothing received for {:.1} s; is a publisher connected? {counts}",
            status.elapsed_s, status.idle_s
        );
    } else {
        eprintln!("recording {:.1} s: {counts}", status.elapsed_s);
    }
}

fn hostname() -> String {
    std::fs::read_to_string("/etc/hostname")
        .map_or_else(|_| "unknown".into(), |h| h.trim().to_string())
}
