//! `deixis frame`: one camera image of a recording as a PNG (depth as grey levels).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use deixis_schemas::{decode, CameraImage, DEPTH_ENCODING, RGB_ENCODING};

#[derive(Args, Debug)]
pub struct FrameArgs {
    /// The recording.
    file: PathBuf,
    /// Camera id.
    #[arg(long, default_value = "0")]
    camera: String,
    /// The depth image instead of RGB.
    #[arg(long)]
    depth: bool,
    /// Which frame of that camera, from 0.
    #[arg(long, default_value_t = 0)]
    index: usize,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: &FrameArgs) -> anyhow::Result<ExitCode> {
    let file = deixis_recordings::MappedFile::open(&args.file)?;
    let suffix = format!(
        "/camera/{}/{}",
        args.camera,
        if args.depth { "depth" } else { "rgb" }
    );
    let stream = mcap::MessageStream::new(file.bytes())
        .with_context(|| format!("{}: not a readable MCAP file", args.file.display()))?;
    let mut seen = 0;
    for message in stream {
        let message =
            message.with_context(|| format!("{}: damaged record", args.file.display()))?;
        if !message.channel.topic.ends_with(&suffix) {
            continue;
        }
        if seen < args.index {
            seen += 1;
            continue;
        }
        let image: CameraImage = decode(&message.data)
            .with_context(|| format!("{} on {}", args.file.display(), message.channel.topic))?;
        let (w, h) = (image.width as usize, image.height as usize);
        let rgb: Vec<u8> = match image.encoding.as_str() {
            RGB_ENCODING if image.data.len() == w * h * 3 => image.data,
            DEPTH_ENCODING if image.data.len() == w * h * 2 => {
                let depth: Vec<u16> = image
                    .data
                    .chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]))
                    .collect();
                let max = depth.iter().copied().max().unwrap_or(1).max(1);
                depth
                    .iter()
                    .flat_map(|d| [(u32::from(*d) * 255 / u32::from(max)) as u8; 3])
                    .collect()
            }
            other => anyhow::bail!(
                "{}: frame {} has encoding {other} and {} bytes for {w} x {h}",
                message.channel.topic,
                args.index,
                image.data.len()
            ),
        };
        let png_bytes = deixis_panda::render::Image {
            width: w,
            height: h,
            rgb,
        }
        .to_png()?;
        std::fs::write(&args.out, png_bytes)
            .with_context(|| format!("cannot write {}", args.out.display()))?;
        println!(
            "wrote {} ({}, frame {})",
            args.out.display(),
            message.channel.topic,
            args.index
        );
        return Ok(ExitCode::SUCCESS);
    }
    anyhow::bail!(
        "{}: no frame {} on a topic ending in {suffix} ({seen} found)",
        args.file.display(),
        args.index
    )
}
