//! `deixis view`: a session in the rerun viewer, or saved as an `.rrd` file.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// The session.
    file: PathBuf,
    /// Save to this .rrd file (open it with `rerun FILE.rrd`; the viewer is
    /// `pip install rerun-sdk==0.36.3`).
    #[arg(long, value_name = "OUT.rrd")]
    save: Option<PathBuf>,
    /// Stream to a running viewer at this gRPC URL instead.
    #[arg(long, value_name = "URL", conflicts_with = "save")]
    connect: Option<String>,
}

pub fn run(args: &ViewArgs) -> anyhow::Result<ExitCode> {
    deixis_recordings::info(&args.file)?;
    let rec = match (&args.save, &args.connect) {
        (Some(path), _) => deixis_view::save_to("deixis", path)?,
        (None, Some(url)) => rerun::RecordingStreamBuilder::new("deixis")
            .connect_grpc_opts(url.clone())
            .map_err(|e| anyhow::anyhow!("rerun viewer at {url}: {e}"))?,
        (None, None) => {
            eprintln!("error: give --save OUT.rrd, or --connect URL of a running rerun viewer");
            return Ok(ExitCode::from(2));
        }
    };
    let stats = deixis_view::log_session(&rec, &args.file).map_err(|e| anyhow::anyhow!(e))?;
    rec.flush_blocking()
        .map_err(|e| anyhow::anyhow!("rerun: {e}"))?;
    if stats.bad_frames > 0 {
        eprintln!(
            "view: {}: {} camera frames left out (they did not decode, or their pixels are not what their sizes say)",
            args.file.display(),
            stats.bad_frames
        );
    }
    match &args.save {
        Some(p) => println!(
            "{} messages, {} entities ({} log calls) saved to {}",
            stats.messages,
            stats.entities.len(),
            stats.logged,
            p.display()
        ),
        None => println!(
            "{} messages, {} entities ({} log calls) sent",
            stats.messages,
            stats.entities.len(),
            stats.logged
        ),
    }
    Ok(ExitCode::SUCCESS)
}
