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
    /// The release key (any file of 16 bytes or more): pseudonyms, splits and re-keyed hashes
    /// are keyed under it; reuse it for the same pseudonyms later. It must lie outside the
    /// folder the release is made in (what gets uploaded).
    #[arg(
        long,
        value_name = "FILE",
        required_unless_present = "new_key",
        conflicts_with = "new_key"
    )]
    key: Option<PathBuf>,
    /// Make a new release key in FILE (mode 0600; never over an existing file), outside the
    /// folder the release is made in, and release under it.
    #[arg(long, value_name = "FILE")]
    new_key: Option<PathBuf>,
    /// The participant register (default: STUDY/register.toml): every name in it is scrubbed.
    #[arg(long, value_name = "FILE", conflicts_with = "no_register")]
    register: Option<PathBuf>,
    /// Release a study that has no register: no name is scrubbed (the datasheet says so).
    /// Without a register and without this, export refuses.
    #[arg(long)]
    no_register: bool,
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

/// Refuses a key inside the folder the release is made in: uploading that folder (a Hugging
/// Face repository, an archive of it) would publish the key with the release.
fn outside_release(flag: &str, key: &Path, out: &Path) -> anyhow::Result<()> {
    let absolute = |p: &Path| -> anyhow::Result<PathBuf> {
        let p = std::path::absolute(p).with_context(|| format!("{}", p.display()))?;
        // Resolve what exists (symbolic links, `..`), keep the rest as written.
        let mut existing = p.as_path();
        let mut rest = Vec::new();
        while !existing.exists() {
            let (Some(parent), Some(name)) = (existing.parent(), existing.file_name()) else {
                break;
            };
            rest.push(name.to_os_string());
            existing = parent;
        }
        let mut resolved = existing
            .canonicalize()
            .unwrap_or_else(|_| existing.to_path_buf());
        resolved.extend(rest.iter().rev());
        Ok(resolved)
    };
    let folder = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let (key_at, folder_at) = (absolute(key)?, absolute(folder)?);
    anyhow::ensure!(
        !key_at.starts_with(&folder_at),
        "{flag} {}: inside {}, the folder the release is made in (whoever gets that folder gets the key): keep the key elsewhere",
        key.display(),
        folder_at.display()
    );
    Ok(())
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
    let streams = match &args.streams {
        None => None,
        Some(kinds) => Some(
            kinds
                .iter()
                .map(|kind| {
                    deixis_schemas::Consent::asked(kind).ok_or_else(|| {
                        anyhow::anyhow!(
                            "--streams {kind}: not a kind of data ({})",
                            deixis_schemas::Consent::asked_list()
                        )
                    })
                })
                .collect::<anyhow::Result<Vec<_>>>()?,
        ),
    };
    anyhow::ensure!(
        !args.out.exists(),
        "{} exists: a release is never written over",
        args.out.display()
    );
    let (flag, path) = match (&args.key, &args.new_key) {
        (Some(path), _) => ("--key", path),
        (None, Some(path)) => ("--new-key", path),
        (None, None) => anyhow::bail!("export needs --key FILE, or --new-key FILE to make one"),
    };
    outside_release(flag, path, &args.out)?;
    let key = if args.key.is_some() {
        let text = std::fs::read(path)
            .with_context(|| format!("--key {}: cannot read it", path.display()))?;
        text.trim_ascii().to_vec()
    } else {
        anyhow::ensure!(
            !path.exists(),
            "--new-key {}: exists; a key is never written over (reuse it with --key)",
            path.display()
        );
        let key = new_key(path)?;
        eprintln!("export: a new release key in {}", path.display());
        key
    };
    let options = ExportOptions {
        study: args.study.clone(),
        out: args.out.clone(),
        key,
        register: args.register.clone(),
        no_register: args.no_register,
        streams,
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
    if summary.unblurred_frames_left_out > 0 {
        println!(
            "{} compressed camera frames (the RGB video) left out: faces were to be blurred, and \
             compressed frames are not blurred; the release holds no RGB of those cameras",
            summary.unblurred_frames_left_out
        );
    }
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
