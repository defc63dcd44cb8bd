//! `deixis export` and `deixis validate`: a study released as a dataset, and its check.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use deixis_release::{export, validate, ExportOptions};

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The study: a folder of session files (and its participant register, register.toml).
    study: PathBuf,
    /// The release folder to make (it must not exist).
    #[arg(long, value_name = "RELEASE_DIR")]
    out: PathBuf,
    /// The release key (any file of 16 bytes or more): pseudonyms are keyed hashes under it.
    /// Without it, the key in RELEASE_DIR.key beside the release, made (mode 0600) if there is
    /// none; keep it out of the release, and reuse it for the same pseudonyms later.
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
    /// The participant register (default: STUDY/register.toml): every name in it is scrubbed.
    #[arg(long, value_name = "FILE")]
    register: Option<PathBuf>,
    /// Only these kinds of data (and what is always released), comma-separated:
    /// video, depth, audio, transcript, hand, robot. Consent still applies.
    #[arg(long, value_delimiter = ',', value_name = "KINDS")]
    streams: Option<Vec<String>>,
    /// Participants (their recorded ids, comma-separated) who withdrew after recording:
    /// nothing of theirs is released.
    #[arg(long, value_delimiter = ',', value_name = "IDS")]
    withdrawn: Vec<String>,
    /// Blur every face in the RGB video (MediaPipe's face detector through ONNX Runtime; its
    /// model comes from `just setup`). Compressed video, which it cannot look into, is left out.
    #[arg(long)]
    blur_faces: bool,
    /// Where the face detector's model is (default: `just setup`'s, or DEIXIS_MEDIAPIPE).
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// Move every date by this many days (one offset for the whole release).
    #[arg(long, value_name = "DAYS", allow_hyphen_values = true)]
    shift_dates: Option<i64>,
}

#[derive(Args, Debug)]
pub struct ValidateArgs {
    /// The release folder.
    release: PathBuf,
    /// Also check that no name of this participant register appears anywhere in the release.
    #[arg(long, value_name = "FILE")]
    register: Option<PathBuf>,
}

fn new_key(path: &Path) -> anyhow::Result<Vec<u8>> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut bytes = [0_u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("reading /dev/urandom for a release key")?;
    let hex = bytes.iter().fold(String::new(), |mut out, b| {
        use std::fmt::Write as _;
        let _ = write!(out, "{b:02x}");
        out
    });
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("{}: cannot write the release key", path.display()))?;
    writeln!(file, "{hex}").with_context(|| format!("{}", path.display()))?;
    Ok(hex.into_bytes())
}

pub fn run_export(args: &ExportArgs) -> anyhow::Result<ExitCode> {
    // The study is checked before anything is made (a release key included).
    match std::fs::metadata(&args.study) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => anyhow::bail!(
            "{}: a file; export takes the study's folder (what `deixis study generate --out` wrote)",
            args.study.display()
        ),
        Err(e) => anyhow::bail!("{}: {e}", args.study.display()),
    }
    if let Some(kinds) = &args.streams {
        for kind in kinds {
            anyhow::ensure!(
                deixis_release::CONSENT_KINDS.contains(&kind.as_str()),
                "--streams {kind}: not a kind of data ({})",
                deixis_release::CONSENT_KINDS.join(", ")
            );
        }
    }
    let key = if let Some(path) = &args.key {
        let text = std::fs::read(path)
            .with_context(|| format!("--key {}: cannot read it", path.display()))?;
        text.trim_ascii().to_vec()
    } else {
        anyhow::ensure!(
            !args.out.exists(),
            "{} exists: a release is never written over",
            args.out.display()
        );
        // A key left by an earlier attempt at this release is used again: same pseudonyms.
        let path = PathBuf::from(format!("{}.key", args.out.display()));
        if path.exists() {
            eprintln!("export: using the release key in {}", path.display());
            std::fs::read(&path)
                .with_context(|| format!("{}: cannot read the release key", path.display()))?
                .trim_ascii()
                .to_vec()
        } else {
            let key = new_key(&path)?;
            eprintln!(
                "export: a new release key in {} (keep it out of the release)",
                path.display()
            );
            key
        }
    };
    let options = ExportOptions {
        study: args.study.clone(),
        out: args.out.clone(),
        key,
        register: args.register.clone(),
        streams: args.streams.clone(),
        shift_days: args.shift_dates,
        split: (0.7, 0.15),
        withdrawn: args.withdrawn.clone(),
    };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("export {bar:30} {pos}/{len} sessions {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut detector = if args.blur_faces {
        let dir = args
            .models
            .clone()
            .unwrap_or_else(deixis_grounding::mediapipe::default_dir);
        Some(
            deixis_grounding::face::FaceDetector::load(&dir)
                .map_err(|e| anyhow::anyhow!("--blur-faces: {e} (run `just setup`)"))?,
        )
    } else {
        None
    };
    let mut blur = |image: &mut deixis_schemas::CameraImage| -> Result<usize, String> {
        let Some(detector) = detector.as_mut() else {
            return Ok(0);
        };
        let faces = detector.detect(image).map_err(|e| e.to_string())?;
        deixis_grounding::face::blur(image, &faces);
        Ok(faces.len())
    };
    let faces: Option<&mut deixis_release::FaceBlur<'_>> = if args.blur_faces {
        Some(&mut blur)
    } else {
        None
    };
    let summary = export(&options, faces, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    println!(
        "released {} sessions of {} participants into {}: {} messages ({} left out: no consent, \
         not asked for, or the lab's own; {} image chunks copied whole), {} names scrubbed, {} \
         faces blurred, {} table rows, {:.1} MB; {} sessions of withdrawn participants left out",
        summary.sessions,
        summary.participants,
        args.out.display(),
        summary.messages,
        summary.dropped_messages,
        summary.copied_chunks,
        summary.scrubbed,
        summary.faces_blurred,
        summary.table_rows,
        summary.bytes as f64 / 1e6,
        summary.withdrawn_sessions,
    );
    Ok(ExitCode::SUCCESS)
}

pub fn run_validate(args: &ValidateArgs) -> anyhow::Result<ExitCode> {
    let problems = validate(&args.release, args.register.as_deref())?;
    if problems.is_empty() {
        println!("{}: valid", args.release.display());
        return Ok(ExitCode::SUCCESS);
    }
    for p in &problems {
        eprintln!("{}: {p}", args.release.display());
    }
    eprintln!("{} problems", problems.len());
    Ok(ExitCode::from(1))
}
