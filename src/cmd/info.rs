//! `deixis info`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use super::secs;

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The recording.
    file: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &InfoArgs) -> anyhow::Result<ExitCode> {
    let info = deixis_recordings::info(&args.file)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&info)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!("file:        {}", args.file.display());
    println!(
        "size:        {:.1} MB ({} bytes)",
        info.bytes as f64 / 1e6,
        info.bytes
    );
    println!("library:     {} (profile {})", info.library, info.profile);
    println!(
        "read from:   {}",
        if info.from_summary {
            "summary"
        } else {
            "full scan (no summary)"
        }
    );
    let span = match (info.start_ns, info.end_ns) {
        (Some(a), Some(b)) => format!("{} s ({} .. {})", secs(b - a), a, b),
        _ => "empty".into(),
    };
    println!("time span:   {span}");
    println!(
        "messages:    {}  (unknown {}, chunks {})",
        info.messages, info.unknown_messages, info.chunks
    );
    println!(
        "gaps:        {}",
        info.gaps.map_or("not recorded".into(), |g| g.to_string())
    );
    println!("channels:    {}", info.channels.len());
    let width = info
        .channels
        .iter()
        .map(|c| c.topic.len())
        .max()
        .unwrap_or(5);
    for c in &info.channels {
        let flag = if c.unknown { "  [unknown]" } else { "" };
        println!(
            "  {:>3}  {:<width$}  {:>8}  {}{flag}",
            c.id, c.topic, c.messages, c.schema
        );
    }
    for (name, values) in &info.metadata {
        println!("metadata {name}:");
        for (k, v) in values {
            if v.contains('\n') {
                // A config (or any text of several lines) reads as it was written, indented.
                println!("  {k}:");
                for line in v.trim_end().lines() {
                    println!("    | {line}");
                }
            } else {
                println!("  {k} = {v}");
            }
        }
    }
    for a in &info.attachments {
        println!(
            "attachment:  {} ({}, {} bytes)",
            a.name, a.media_type, a.bytes
        );
    }
    Ok(ExitCode::SUCCESS)
}
