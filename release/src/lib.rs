//! Dataset releases of deixis studies, and their validation.
//!
//! [`export`] turns a folder of session files into a release folder:
//! - `sessions/<pseudonym>-<task>-<condition>.mcap`: only the streams each participant
//!   consented to (`consent/<kind>` in the session's metadata; a withdrawn participant's
//!   sessions are left out whole), participant ids replaced by pseudonyms (HMAC-SHA256 of the
//!   id under a release key that stays out of the release), every name of the participant
//!   register scrubbed from every text (payloads and metadata), and with `shift_days` every
//!   absolute time moved by one offset;
//! - `tables/<stream>.parquet`: one row per event of the sparse event streams (words,
//!   gestures, rays, scene objects, plans, LLM exchanges, robot commands, results and speech,
//!   trial markers, answers) with its session, pseudonym, trial and times;
//! - `manifest.json` (sessions, participants, trials with outcomes, streams, counts, sizes,
//!   splits, the SHA-256 of every file), `README.md` (a Hugging Face dataset card) and
//!   `DATASHEET.md` (after Datasheets for Datasets).
//!
//! The release is built in a hidden sibling folder and renamed into place at the end, so a
//! failed export leaves nothing that looks like a release. [`validate`] re-checks a release.

mod consent;
mod tables;
mod text;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use deixis_recordings::{
    ChannelClass, MappedFile, RawChunk, SessionWriter, WriteOptions, SESSION_METADATA,
};
use deixis_schemas::{Consent, EventKind};
use hmac::Mac as _;
use serde::{Deserialize, Serialize};
use sha2::Digest as _;

pub use text::Scrubber;

/// Name of the metadata record a release adds to each session file.
pub const RELEASE_METADATA: &str = "deixis.release";

/// A failed export or an unreadable release.
#[derive(Debug, thiserror::Error)]
pub enum ReleaseError {
    /// A file could not be read or written.
    #[error("{}: {reason}", path.display())]
    File {
        /// Which.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The request is impossible (the output exists, no sessions, a bad register).
    #[error("{0}")]
    Invalid(String),
}

// Errors are moved in at every call site: shorter than borrowing each.
#[allow(clippy::needless_pass_by_value)]
fn file_error(path: &Path, reason: impl ToString) -> ReleaseError {
    ReleaseError::File {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

/// One participant of the register.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RegisterEntry {
    #[allow(dead_code)] // read so a register without ids is refused
    id: String,
    name: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RegisterFile {
    #[serde(default)]
    participant: Vec<RegisterEntry>,
}

/// The names of a participant register (`register.toml`: `[[participant]] id, name`).
pub fn register_names(path: &Path) -> Result<Vec<String>, ReleaseError> {
    let text = std::fs::read_to_string(path).map_err(|e| file_error(path, e))?;
    let file: RegisterFile = toml::from_str(&text)
        .map_err(|e| file_error(path, deixis_runtime::toml_error(&text, &e)))?;
    Ok(file.participant.into_iter().map(|p| p.name).collect())
}

/// What to export.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// Folder of session files (and, by default, its `register.toml`).
    pub study: PathBuf,
    /// The release folder to make (must not exist).
    pub out: PathBuf,
    /// The release key (pseudonyms are keyed hashes under it); it stays out of the release.
    pub key: Vec<u8>,
    /// The participant register; default `<study>/register.toml` when it exists.
    pub register: Option<PathBuf>,
    /// Release without a register (no name scrubbed); without it and without a register the
    /// export is refused.
    pub no_register: bool,
    /// Only these consent kinds (and the always-released fields); `None`: all consented.
    pub streams: Option<Vec<Consent>>,
    /// Move every absolute time by this many days.
    pub shift_days: Option<i64>,
    /// Fractions of participants in train and validation; the rest is test.
    pub split: (f64, f64),
    /// Participants (by their recorded id) who withdrew after their sessions were recorded:
    /// left out as if their sessions said so.
    pub withdrawn: Vec<String>,
}

/// What an export did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ExportSummary {
    /// Sessions written.
    pub sessions: usize,
    /// Participants released.
    pub participants: usize,
    /// Sessions left out because their participant withdrew.
    pub withdrawn_sessions: usize,
    /// Messages written.
    pub messages: u64,
    /// Messages left out (no consent, not asked for, unreadable).
    pub dropped_messages: u64,
    /// Names scrubbed (occurrences).
    pub scrubbed: u64,
    /// Faces blurred (with `--blur-faces`).
    pub faces_blurred: u64,
    /// Compressed camera frames (H.264 video, JPEG/PNG images) left out because faces were to
    /// be blurred and a compressed frame is not looked into (counted in `dropped_messages` too).
    pub unblurred_frames_left_out: u64,
    /// Rows in all tables.
    pub table_rows: u64,
    /// Bytes in the release.
    pub bytes: u64,
    /// Chunks of camera images copied whole, compressed as they were (nothing changed them).
    pub copied_chunks: u64,
    /// Attachments left out (not the calibration, or the calibration without consent).
    pub dropped_attachments: u64,
}

/// A session file's camera images as whole chunks to copy, and the chunks left to read.
struct ImageChunks<'a> {
    /// Image channels: (id, stream, class: a recording's JSON frames stay JSON).
    channels: Vec<(u16, String, ChannelClass)>,
    /// The image chunks, in file order.
    chunks: Vec<RawChunk<'a>>,
    /// The other chunks, in file order.
    events: Vec<&'a mcap::records::ChunkIndex>,
    /// Images per stream.
    counts: BTreeMap<String, u64>,
    /// First and last log time of the images.
    span: Option<(u64, u64)>,
}

/// The image chunks of a file to copy whole, if every image channel under `prefix` is
/// `released`, each image chunk holds images only and its message indexes follow it (as this
/// version's writer puts them); `None` when the images must be read one by one.
fn image_chunks<'a>(
    bytes: &'a [u8],
    index: &'a mcap::Summary,
    prefix: &str,
    released: &dyn Fn(&str) -> bool,
) -> Option<ImageChunks<'a>> {
    let counts_by_id = &index.stats.as_ref()?.channel_message_counts;
    let mut channels = Vec::new();
    let mut counts = BTreeMap::new();
    for c in index.channels.values() {
        if c.metadata.contains_key(deixis_recordings::UNKNOWN_KEY) {
            continue;
        }
        let Some(stream) = c.topic.strip_prefix(prefix) else {
            continue;
        };
        let Some(kind) = EventKind::of_stream(stream).filter(|k| k.is_image()) else {
            continue;
        };
        if !released(stream) {
            return None;
        }
        let class = if c.message_encoding == "json" {
            ChannelClass::Legacy(kind)
        } else {
            ChannelClass::Known(kind)
        };
        channels.push((c.id, stream.to_string(), class));
        let n = counts_by_id.get(&c.id).copied().unwrap_or(0);
        *counts.entry(stream.to_string()).or_insert(0) += n;
    }
    // The summary's channels are a hash map: declare them in id order.
    channels.sort_by_key(|c| c.0);
    let ids: BTreeSet<u16> = channels.iter().map(|c| c.0).collect();
    let mut all: Vec<&mcap::records::ChunkIndex> = index.chunk_indexes.iter().collect();
    all.sort_by_key(|c| c.chunk_start_offset);
    let (mut chunks, mut events, mut span) = (Vec::new(), Vec::new(), None::<(u64, u64)>);
    for c in all {
        if c.message_index_offsets.is_empty() {
            return None;
        }
        if !c.message_index_offsets.keys().all(|id| ids.contains(id)) {
            events.push(c);
            continue;
        }
        chunks.push(RawChunk::at(bytes, c)?);
        span = Some(
            span.map_or((c.message_start_time, c.message_end_time), |(a, b)| {
                (a.min(c.message_start_time), b.max(c.message_end_time))
            }),
        );
    }
    Some(ImageChunks {
        channels,
        chunks,
        events,
        counts,
        span,
    })
}

/// A message the stream reader owns, as one that borrows the file (so both readers' messages
/// are of one type).
fn shorten<'a>(m: mcap::McapResult<mcap::Message<'static>>) -> mcap::McapResult<mcap::Message<'a>> {
    m
}

/// The messages of `chunks`, in order.
fn chunk_messages<'a>(
    bytes: &'a [u8],
    index: &'a mcap::Summary,
    chunks: Vec<&'a mcap::records::ChunkIndex>,
) -> impl Iterator<Item = mcap::McapResult<mcap::Message<'a>>> + 'a {
    type Messages<'a> = Box<dyn Iterator<Item = mcap::McapResult<mcap::Message<'a>>> + 'a>;
    chunks.into_iter().flat_map(move |c| -> Messages<'a> {
        match index.stream_chunk(bytes, c) {
            Ok(messages) => Box::new(messages),
            Err(e) => Box::new(std::iter::once(Err(e))),
        }
    })
}

/// HMAC-SHA256 under the release key of `parts`, one after the other: what every keyed
/// value of a release (pseudonyms, splits, re-keyed hashes) is made from.
pub(crate) fn keyed(key: &[u8], parts: &[&[u8]]) -> [u8; 32] {
    let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(key)
        .unwrap_or_else(|_| unreachable!("HMAC takes a key of any length"));
    for part in parts {
        mac.update(part);
    }
    mac.finalize().into_bytes().into()
}

/// A participant's pseudonym: `p` and 10 hex digits of HMAC-SHA256(key, id).
pub fn pseudonym(key: &[u8], participant: &str) -> String {
    format!("p{}", hex(&keyed(key, &[participant.as_bytes()])[..5]))
}

/// The split of a participant (by pseudonym): the key's HMAC of it as a fraction in [0, 1),
/// against the train and validation fractions. A participant's split depends on the key and
/// the pseudonym only, never on who else is released.
fn split_of(key: &[u8], pseudonym: &str, (train, validation): (f64, f64)) -> &'static str {
    let digest = keyed(key, &[b"split:", pseudonym.as_bytes()]);
    let mut first = [0_u8; 8];
    first.copy_from_slice(&digest[..8]);
    let at = (u64::from_be_bytes(first) >> 11) as f64 / (1_u64 << 53) as f64;
    if at < train {
        "train"
    } else if at < train + validation {
        "validation"
    } else {
        "test"
    }
}

/// Bytes as lower-case hex.
pub(crate) fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    bytes.iter().fold(String::new(), |mut out, b| {
        let _ = write!(out, "{b:02x}");
        out
    })
}

/// The SHA-256 of a file, hex.
pub fn sha256_file(path: &Path) -> Result<String, ReleaseError> {
    let bytes = std::fs::read(path).map_err(|e| file_error(path, e))?;
    Ok(hex(&sha2::Sha256::digest(bytes)))
}

/// One session of a release, as the manifest lists it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SessionEntry {
    /// File, relative to the release.
    pub file: String,
    /// Session name.
    pub session: String,
    /// The participant's pseudonym.
    pub participant: String,
    /// Task.
    pub task: String,
    /// Condition.
    pub condition: String,
    /// Split (train, validation, test).
    pub split: String,
    /// From the first message to the last, seconds.
    pub duration_s: f64,
    /// Trials with their outcomes.
    pub trials: Vec<TrialEntry>,
    /// Messages per stream.
    pub streams: BTreeMap<String, u64>,
    /// What the participant consented to (`video`: true, ...).
    pub consent: BTreeMap<String, bool>,
    /// File size.
    pub bytes: u64,
}

/// A trial's outcome.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrialEntry {
    /// Trial number in the session.
    pub trial: u64,
    /// Target index.
    pub target_index: u32,
    /// Attempt at the target.
    pub attempt: u32,
    /// Whether the robot found the right target.
    pub planning_ok: Option<bool>,
    /// Whether the task was done.
    pub execution_ok: Option<bool>,
}

/// `manifest.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Release name (the folder's).
    pub release: String,
    /// deixis version that made it.
    pub deixis_version: String,
    /// Event schema version.
    pub schema_version: u32,
    /// Studies it comes from.
    pub studies: Vec<String>,
    /// Whether times were shifted (not by how much).
    pub dates_shifted: bool,
    /// Sessions.
    pub sessions: Vec<SessionEntry>,
    /// Participant pseudonym → split.
    pub splits: BTreeMap<String, String>,
    /// Table file → rows.
    pub tables: BTreeMap<String, u64>,
    /// Sessions left out because their participant withdrew.
    pub withdrawn_sessions_left_out: usize,
    /// Names in the participant register that was scrubbed from every text (0: released
    /// without a register, `--no-register`).
    #[serde(default)]
    pub register_names: usize,
    /// Compressed camera frames (the RGB video among them) left out because faces were to be
    /// blurred and compressed frames are not blurred: a release made so has no RGB of those
    /// cameras.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub unblurred_frames_left_out: u64,
    /// Every file of the release but this one → SHA-256.
    pub files: BTreeMap<String, String>,
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if passes a reference
fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Hides the faces in one `rgb8` frame in place; how many it hid.
pub type FaceBlur<'a> = dyn FnMut(&mut deixis_schemas::CameraImage) -> Result<usize, String> + 'a;

/// Exports a study as a release; `progress(done, total)` after each session. With `faces`,
/// every RGB frame goes through it before it is written (a compressed frame, which it cannot
/// see into, is left out).
pub fn export(
    options: &ExportOptions,
    faces: Option<&mut FaceBlur<'_>>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ExportSummary, ReleaseError> {
    if options.out.exists() {
        return Err(ReleaseError::Invalid(format!(
            "{} exists: a release is never written over",
            options.out.display()
        )));
    }
    if options.key.len() < 16 {
        return Err(ReleaseError::Invalid(
            "the release key must be at least 16 bytes".into(),
        ));
    }
    let mut inputs: Vec<PathBuf> = std::fs::read_dir(&options.study)
        .map_err(|e| file_error(&options.study, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    inputs.sort();
    if inputs.is_empty() {
        return Err(ReleaseError::Invalid(format!(
            "{}: no session files (.mcap)",
            options.study.display()
        )));
    }
    let register = options.register.clone().or_else(|| {
        let p = options.study.join("register.toml");
        p.is_file().then_some(p)
    });
    let names = match (&register, options.no_register) {
        (Some(path), _) => register_names(path)?,
        (None, true) => Vec::new(),
        (None, false) => {
            return Err(ReleaseError::Invalid(format!(
                "{}: no participant register (register.toml), so no name could be scrubbed: give --register FILE, or --no-register to release without (the datasheet then says no name was scrubbed)",
                options.study.display()
            )))
        }
    };
    let scrubber = Scrubber::new(&names);
    let withdrawn = withdrawn_ids(options, &inputs)?;
    let options = &ExportOptions {
        withdrawn,
        ..options.clone()
    };
    let name = options
        .out
        .file_name()
        .map_or_else(|| "release".into(), |n| n.to_string_lossy().into_owned());
    let parent = options
        .out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let building = parent.join(format!(".{name}.partial"));
    let _ = std::fs::remove_dir_all(&building);
    std::fs::create_dir_all(building.join("sessions")).map_err(|e| file_error(&building, e))?;
    let result = build(
        options, &inputs, &scrubber, &name, &building, faces, progress,
    );
    match result {
        Ok(summary) => {
            std::fs::rename(&building, &options.out).map_err(|e| file_error(&options.out, e))?;
            Ok(summary)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&building);
            Err(e)
        }
    }
}

/// The recorded ids of `--withdrawn`: each must be a participant of the study (matched
/// without regard to case); an id that matches nobody is an error, never a silent no-op that
/// would release the participant it meant.
fn withdrawn_ids(options: &ExportOptions, inputs: &[PathBuf]) -> Result<Vec<String>, ReleaseError> {
    if options.withdrawn.is_empty() {
        return Ok(Vec::new());
    }
    let mut participants = BTreeSet::new();
    for input in inputs {
        let info = deixis_recordings::info(input).map_err(|e| file_error(input, e))?;
        if let Some(p) = info.session().and_then(|m| m.participant) {
            participants.insert(p);
        }
    }
    options
        .withdrawn
        .iter()
        .map(|id| {
            participants
                .iter()
                .find(|p| p.eq_ignore_ascii_case(id.trim()))
                .cloned()
                .ok_or_else(|| {
                    ReleaseError::Invalid(format!(
                        "--withdrawn {id}: no participant of the study has that id (they are: {})",
                        participants.iter().cloned().collect::<Vec<_>>().join(", ")
                    ))
                })
        })
        .collect()
}

fn build(
    options: &ExportOptions,
    inputs: &[PathBuf],
    scrubber: &Scrubber,
    name: &str,
    building: &Path,
    mut faces: Option<&mut FaceBlur<'_>>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ExportSummary, ReleaseError> {
    let shift_ns = options
        .shift_days
        .map_or(0, |d| d.saturating_mul(86_400_000_000_000));
    let mut summary = ExportSummary::default();
    let mut manifest = Manifest {
        release: name.to_string(),
        deixis_version: env!("CARGO_PKG_VERSION").into(),
        schema_version: deixis_schemas::SCHEMA_VERSION,
        dates_shifted: options.shift_days.is_some_and(|d| d != 0),
        ..Manifest::default()
    };
    let mut rows = tables::Rows::default();
    let mut studies = BTreeSet::new();
    for (done, input) in inputs.iter().enumerate() {
        let info = deixis_recordings::info(input).map_err(|e| file_error(input, e))?;
        let session_meta = info
            .session()
            .ok_or_else(|| file_error(input, "no deixis.session metadata"))?;
        let participant = session_meta.participant.clone().unwrap_or_default();
        let mut consent = BTreeMap::new();
        for kind in Consent::ASKED {
            let given = session_meta.consented(kind).ok_or_else(|| {
                file_error(
                    input,
                    format!(
                        "no consent/{kind} (true or false) in its metadata: a session without recorded consent is never released"
                    ),
                )
            })?;
            consent.insert(kind.to_string(), given);
        }
        if session_meta.withdrawn == Some(true) || options.withdrawn.contains(&participant) {
            summary.withdrawn_sessions += 1;
            progress(done + 1, inputs.len());
            continue;
        }
        let pseudonym = pseudonym(&options.key, &participant);
        let study = session_meta.study.clone().unwrap_or_else(|| "study".into());
        studies.insert(study.clone());
        let old_session = session_meta.session.clone().unwrap_or_default();
        let session = renamed_session(&old_session, &participant, &pseudonym);
        // A field of a consent class goes out if the participant consented and the export
        // asks for it; `always` always does, `never` (the lab's own streams) never.
        let wanted = |class: Consent| match class {
            Consent::Always => true,
            Consent::Never => false,
            asked => {
                consent.get(asked.name()).copied().unwrap_or(false)
                    && options.streams.as_ref().is_none_or(|s| s.contains(&asked))
            }
        };
        let keeps = |stream: &str| {
            deixis_schemas::stream::spec_of(stream)
                .map_or(consent::Keep::Nothing, |spec| consent::keep(spec, &wanted))
        };
        let file_name = format!("sessions/{session}.mcap");
        let path = building.join(&file_name);
        let mut writer = SessionWriter::create(&path, WriteOptions::default())
            .map_err(|e| file_error(&path, e))?;
        let file = MappedFile::open(input).map_err(|e| file_error(input, e))?;
        let prefix = deixis_schemas::Key::session_prefix(&study, &old_session);
        let index = mcap::Summary::read(file.bytes()).ok().flatten();
        // The camera images go over in their chunks, compressed as they are, when nothing
        // changes them: no faces to blur, no dates to shift, every image stream released, and
        // a file this version wrote (its image chunks hold images only).
        let copies = match &index {
            Some(index)
                if faces.is_none()
                    && shift_ns == 0
                    && info.library == deixis_recordings::LIBRARY =>
            {
                image_chunks(file.bytes(), index, &prefix, &|stream| {
                    keeps(stream) == consent::Keep::All
                })
            }
            _ => None,
        };
        if let Some(copies) = &copies {
            for (id, stream, class) in &copies.channels {
                writer
                    .channel_with_id(
                        *id,
                        &deixis_schemas::Key::topic(&study, &session, stream),
                        *class,
                    )
                    .map_err(|e| file_error(&path, e))?;
            }
        }
        // Metadata: what a dataset's user needs, renamed and scrubbed; nothing else (no host
        // names, no configs with paths, no recorder counts of streams that are gone).
        let mut out_meta = BTreeMap::new();
        for (k, v) in &session_meta.entries {
            let keep = matches!(
                k.as_str(),
                "study"
                    | "condition"
                    | "task"
                    | "scene"
                    | "seed"
                    | "native_speaker"
                    | "lacks_tool_names"
                    | "schema_version"
                    | "generator"
                    | "deixis_version"
                    | "lab"
            ) || k.starts_with("consent/");
            if keep {
                let (v, n) = scrubber.scrub(v);
                summary.scrubbed += n;
                out_meta.insert(k.clone(), v);
            }
        }
        out_meta.insert("session".into(), session.clone());
        out_meta.insert("participant".into(), pseudonym.clone());
        if let Some(started) = session_meta.started_ns {
            out_meta.insert(
                "started_ns".into(),
                started.saturating_add_signed(shift_ns).to_string(),
            );
        }
        writer
            .metadata(SESSION_METADATA, &out_meta)
            .map_err(|e| file_error(&path, e))?;
        let mut release_meta = BTreeMap::new();
        release_meta.insert("release".to_string(), name.to_string());
        release_meta.insert(
            "exporter".to_string(),
            format!("deixis-release/{}", env!("CARGO_PKG_VERSION")),
        );
        release_meta.insert(
            "dates_shifted".to_string(),
            manifest.dates_shifted.to_string(),
        );
        writer
            .metadata(RELEASE_METADATA, &release_meta)
            .map_err(|e| file_error(&path, e))?;
        let mut entry = SessionEntry {
            file: file_name.clone(),
            session: session.clone(),
            participant: pseudonym.clone(),
            task: session_meta.task.clone().unwrap_or_default(),
            condition: session_meta.condition.clone().unwrap_or_default(),
            consent: consent.clone(),
            ..SessionEntry::default()
        };
        // An event as the release makes it: refused when a field has no class; names scrubbed
        // and hashes re-keyed (not in images), times shifted, withheld fields blanked; with
        // the names it scrubbed. `None`: it cannot go out (left out). `at` names it in errors.
        let release_event = |kind: EventKind,
                             keep: &consent::Keep,
                             data: &[u8],
                             at: &str|
         -> Result<Option<(Vec<u8>, u64)>, ReleaseError> {
            let Ok(mut value) = kind.to_json(data) else {
                return Ok(None);
            };
            if let Some(field) = consent::unclassed(kind.spec(), &value) {
                return Err(file_error(
                    input,
                    format!(
                        "{at}: field `{field}` has no consent class in the table of streams; nothing is released that cannot be classified"
                    ),
                ));
            }
            let mut n = 0;
            if !kind.is_image() {
                n = text::scrub_value(&mut value, scrubber, &participant, &pseudonym);
                consent::rekey(&options.key, kind, &mut value);
            }
            text::shift_times(&mut value, shift_ns);
            let encoded = match keep {
                consent::Keep::Without(fields) => consent::withhold(kind, &value, fields),
                _ => kind.reencode(value).ok(),
            };
            Ok(encoded.map(|bytes| (bytes, n)))
        };
        let (mut first, mut last) = (u64::MAX, 0_u64);
        let mut trial: Option<u64> = None;
        // With image chunks to copy, only the other chunks are read (and decompressed).
        let (chunked, streamed) = match (&copies, &index) {
            (Some(copies), Some(index)) => (
                Some(chunk_messages(file.bytes(), index, copies.events.clone())),
                None,
            ),
            _ => (
                None,
                Some(mcap::MessageStream::new(file.bytes()).map_err(|e| file_error(input, e))?),
            ),
        };
        let messages = chunked
            .into_iter()
            .flatten()
            .chain(streamed.into_iter().flatten().map(shorten));
        for m in messages {
            let m = m.map_err(|e| file_error(input, e))?;
            let Some(stream) = m.channel.topic.strip_prefix(&prefix).map(str::to_string) else {
                summary.dropped_messages += 1;
                continue;
            };
            let kind = EventKind::of_stream(&stream);
            let unknown = m
                .channel
                .metadata
                .contains_key(deixis_recordings::UNKNOWN_KEY);
            let keep = keeps(&stream);
            let (Some(kind), false, false) = (kind, unknown, keep == consent::Keep::Nothing) else {
                summary.dropped_messages += 1;
                continue;
            };
            // Faces are looked for in camera images; the rest of the video kind (each camera's
            // calibration and transform) is kept as it is.
            let video = kind.is_image() && kind.spec().classes() == [Consent::Video];
            let blurring = video && faces.is_some();
            if blurring && kind != EventKind::CameraImage {
                // A compressed frame cannot be looked into for faces: it is not released.
                summary.dropped_messages += 1;
                summary.unblurred_frames_left_out += 1;
                continue;
            }
            let (payload, scrubbed) = if blurring {
                let Ok(mut image) = deixis_schemas::decode::<deixis_schemas::CameraImage>(&m.data)
                else {
                    summary.dropped_messages += 1;
                    continue;
                };
                if let Some(blur) = faces.as_mut() {
                    let hidden = blur(&mut image).map_err(|e| {
                        file_error(input, format!("{stream} message {}: {e}", m.sequence))
                    })?;
                    summary.faces_blurred += hidden as u64;
                }
                let mut value = serde_json::to_value(&image).map_err(|e| file_error(input, e))?;
                text::shift_times(&mut value, shift_ns);
                let Ok(bytes) = kind.reencode(value) else {
                    summary.dropped_messages += 1;
                    continue;
                };
                (bytes, 0)
            } else if kind.is_image()
                && shift_ns == 0
                && keep == consent::Keep::All
                && kind.validate(&m.data).is_ok()
            {
                // As recorded, once it is known to be the frame it says (an undecodable one, or
                // one with a field the type lacks, is left out below).
                (m.data.to_vec(), 0)
            } else {
                let at = format!("{stream} message {}", m.sequence);
                let Some(released) = release_event(kind, &keep, &m.data, &at)? else {
                    summary.dropped_messages += 1;
                    continue;
                };
                released
            };
            summary.scrubbed += scrubbed;
            let log = m.log_time.saturating_add_signed(shift_ns);
            let publish = m.publish_time.saturating_add_signed(shift_ns);
            writer
                .write(
                    &deixis_schemas::Key::topic(&study, &session, &stream),
                    ChannelClass::Known(kind),
                    &payload,
                    log,
                    publish,
                    u64::from(m.sequence),
                )
                .map_err(|e| file_error(&path, e))?;
            summary.messages += 1;
            first = first.min(log);
            last = last.max(log);
            *entry.streams.entry(stream.clone()).or_insert(0) += 1;
            if kind == EventKind::StudyTrial {
                if let Ok(t) = deixis_schemas::decode::<deixis_schemas::StudyTrial>(&payload) {
                    if t.phase == deixis_schemas::TrialPhase::Start {
                        trial = Some(t.trial);
                    } else {
                        entry.trials.push(TrialEntry {
                            trial: t.trial,
                            target_index: t.target_index,
                            attempt: t.attempt,
                            planning_ok: t.planning_ok,
                            execution_ok: t.execution_ok,
                        });
                    }
                }
            }
            rows.add(&stream, &session, &pseudonym, trial, log, &payload);
        }
        if let Some(copies) = &copies {
            for raw in &copies.chunks {
                writer.copy_chunk(raw).map_err(|e| file_error(&path, e))?;
                summary.copied_chunks += 1;
            }
            for (stream, n) in &copies.counts {
                *entry.streams.entry(stream.clone()).or_insert(0) += *n;
                summary.messages += n;
            }
            if let Some((start, end)) = copies.span {
                first = first.min(start);
                last = last.max(end);
            }
        }
        // The calibration attachment (camera intrinsics and poses): a message of the
        // calibration stream, released as one (its classes, its times shifted); any other
        // attachment is left out, as a stream the table does not know.
        if let Some(index) = &index {
            for attached in &index.attachment_indexes {
                if attached.name != deixis_recordings::CALIBRATION_ATTACHMENT {
                    summary.dropped_attachments += 1;
                    continue;
                }
                let attachment = mcap::read::attachment(file.bytes(), attached)
                    .map_err(|e| file_error(input, e))?;
                let calibration = deixis_schemas::streams::CALIBRATION.spec();
                let keep = keeps(calibration.pattern);
                let released = if keep == consent::Keep::Nothing {
                    None
                } else {
                    let at = format!("attachment {}", attachment.name);
                    release_event(calibration.kind, &keep, &attachment.data, &at)?
                };
                let Some((data, n)) = released else {
                    summary.dropped_attachments += 1;
                    continue;
                };
                summary.scrubbed += n;
                writer
                    .attach(
                        &attachment.name,
                        &attachment.media_type,
                        &data,
                        attachment.log_time.saturating_add_signed(shift_ns),
                    )
                    .map_err(|e| file_error(&path, e))?;
            }
        }
        writer.finish().map_err(|e| file_error(&path, e))?;
        entry.duration_s = if last >= first {
            (last - first) as f64 / 1e9
        } else {
            0.0
        };
        entry.bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
        manifest.sessions.push(entry);
        summary.sessions += 1;
        progress(done + 1, inputs.len());
    }
    if manifest.sessions.is_empty() {
        return Err(ReleaseError::Invalid(
            "nothing to release: every session's participant withdrew".into(),
        ));
    }
    // Splits by participant: each falls in a bucket drawn from the key alone, so no
    // participant is in two splits and withdrawing one moves nobody else.
    // By pseudonym: the manifest's order says nothing of the recorded ids.
    manifest
        .sessions
        .sort_by(|a, b| (&a.participant, &a.session).cmp(&(&b.participant, &b.session)));
    let people: BTreeSet<String> = manifest
        .sessions
        .iter()
        .map(|s| s.participant.clone())
        .collect();
    let n = people.len();
    for p in &people {
        manifest
            .splits
            .insert(p.clone(), split_of(&options.key, p, options.split).into());
    }
    for s in &mut manifest.sessions {
        s.split = manifest.splits[&s.participant].clone();
    }
    summary.participants = n;
    manifest.studies = studies.into_iter().collect();
    manifest.withdrawn_sessions_left_out = summary.withdrawn_sessions;
    manifest.register_names = scrubber.len();
    manifest.unblurred_frames_left_out = summary.unblurred_frames_left_out;
    std::fs::create_dir_all(building.join("tables")).map_err(|e| file_error(building, e))?;
    for (file, count) in rows.write(&building.join("tables"))? {
        summary.table_rows += count;
        manifest.tables.insert(format!("tables/{file}"), count);
    }
    std::fs::write(
        building.join("README.md"),
        text::dataset_card(&manifest, summary.messages),
    )
    .map_err(|e| file_error(building, e))?;
    std::fs::write(building.join("DATASHEET.md"), text::datasheet(&manifest))
        .map_err(|e| file_error(building, e))?;
    for path in walk(building) {
        let relative = relative(building, &path);
        summary.bytes += std::fs::metadata(&path).map_or(0, |m| m.len());
        manifest.files.insert(relative, sha256_file(&path)?);
    }
    let text = serde_json::to_string_pretty(&manifest).map_err(|e| file_error(building, e))?;
    std::fs::write(building.join("manifest.json"), text + "\n")
        .map_err(|e| file_error(building, e))?;
    Ok(summary)
}

/// `p01-fetch-tools-n` → `<pseudonym>-fetch-tools-n`.
fn renamed_session(session: &str, participant: &str, pseudonym: &str) -> String {
    let lower = participant.to_lowercase();
    match session.strip_prefix(&lower) {
        Some(rest) if !lower.is_empty() => format!("{pseudonym}{rest}"),
        _ => format!("{pseudonym}-{}", &pseudonym_of_text(session)[1..7]),
    }
}

fn pseudonym_of_text(text: &str) -> String {
    hex(&sha2::Sha256::digest(text.as_bytes()))
}

/// Every file under `dir`, sorted.
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = entry.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

fn relative(root: &Path, path: &Path) -> String {
    path.strip_prefix(root)
        .unwrap_or(path)
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

/// Re-checks a release: checksums, that every file reads and every payload fits its schema
/// (and every RVL depth frame decodes),
/// splits disjoint by participant, no stream without consent, no withdrawn participant, and
/// (with a register) no name of it anywhere. The problems found, each naming where.
pub fn validate(release: &Path, register: Option<&Path>) -> Result<Vec<String>, ReleaseError> {
    let manifest_path = release.join("manifest.json");
    let text =
        std::fs::read_to_string(&manifest_path).map_err(|e| file_error(&manifest_path, e))?;
    let manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| file_error(&manifest_path, e))?;
    let mut problems = Vec::new();
    let names = match register {
        Some(path) => register_names(path)?,
        None => Vec::new(),
    };
    let scrubber = Scrubber::new(&names);
    let on_disk: BTreeSet<String> = walk(release)
        .iter()
        .map(|p| relative(release, p))
        .filter(|p| p != "manifest.json")
        .collect();
    for (file, sum) in &manifest.files {
        if !on_disk.contains(file) {
            problems.push(format!("{file}: listed in the manifest, missing"));
            continue;
        }
        let path = release.join(file);
        match sha256_file(&path) {
            Ok(got) if &got == sum => {}
            Ok(got) => problems.push(format!("{file}: SHA-256 {got} is not the manifest's {sum}")),
            Err(e) => problems.push(e.to_string()),
        }
    }
    for file in on_disk.difference(&manifest.files.keys().cloned().collect()) {
        problems.push(format!("{file}: not in the manifest"));
    }
    // Splits: each participant in one split, each session in its participant's.
    let mut split_of: BTreeMap<&str, &str> = BTreeMap::new();
    for s in &manifest.sessions {
        match split_of.insert(&s.participant, &s.split) {
            Some(other) if other != s.split => problems.push(format!(
                "participant {} is in two splits ({other} and {})",
                s.participant, s.split
            )),
            _ => {}
        }
        if manifest.splits.get(&s.participant) != Some(&s.split) {
            problems.push(format!(
                "{}: split {} is not its participant's in the manifest",
                s.file, s.split
            ));
        }
    }
    for s in &manifest.sessions {
        let path = release.join(&s.file);
        check_session(&path, &s.file, &scrubber, &mut problems);
    }
    // Every other file as text (Parquet pages are written uncompressed, so their strings are
    // there as bytes).
    if !names.is_empty() {
        let mcap = |f: &String| {
            Path::new(f)
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
        };
        for file in on_disk.iter().filter(|f| !mcap(f)) {
            let bytes = std::fs::read(release.join(file)).unwrap_or_default();
            for name in scrubber.found(&String::from_utf8_lossy(&bytes)) {
                problems.push(format!("{file}: holds the register's name {name:?}"));
            }
        }
        for name in scrubber.found(&text) {
            problems.push(format!("manifest.json: holds the register's name {name:?}"));
        }
    }
    Ok(problems)
}

fn check_session(path: &Path, file: &str, scrubber: &Scrubber, problems: &mut Vec<String>) {
    let info = match deixis_recordings::info(path) {
        Ok(i) => i,
        Err(e) => {
            problems.push(format!("{file}: {e}"));
            return;
        }
    };
    let meta = info.session().unwrap_or_default();
    if meta.withdrawn != Some(false) {
        problems.push(format!(
            "{file}: its participant withdrew, or its consent is not recorded"
        ));
    }
    for (record, values) in &info.metadata {
        for (k, v) in values {
            for name in scrubber.found(v) {
                problems.push(format!(
                    "{file}: metadata {record} {k} holds the register's name {name:?}"
                ));
            }
        }
    }
    let Ok(mapped) = MappedFile::open(path) else {
        problems.push(format!("{file}: unreadable"));
        return;
    };
    let stream = match mcap::MessageStream::new(mapped.bytes()) {
        Ok(s) => s,
        Err(e) => {
            problems.push(format!("{file}: {e}"));
            return;
        }
    };
    let mut reported = BTreeSet::new();
    for (i, m) in stream.enumerate() {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                problems.push(format!("{file}: message {i}: {e}"));
                return;
            }
        };
        let stream = deixis_schemas::Key::stream_of(&m.channel.topic)
            .unwrap_or("")
            .to_string();
        match EventKind::of_stream(&stream) {
            Some(kind) => {
                if let Err(e) = kind.validate(&m.data) {
                    problems.push(format!(
                        "{file}: {stream} message {i} does not fit its schema: {e}"
                    ));
                } else if kind == EventKind::CompressedDepth {
                    // A depth frame is what its bytes decode to: RVL that does not decode to its
                    // camera's size is no frame, whatever its protobuf says.
                    let decoded =
                        deixis_schemas::decode::<deixis_schemas::CompressedImage>(&m.data)
                            .map_err(|e| e.to_string())
                            .and_then(|f| {
                                deixis_video::rvl::decompress(&f)
                                    .map(drop)
                                    .map_err(|e| e.to_string())
                            });
                    if let Err(e) = decoded {
                        problems.push(format!(
                            "{file}: {stream} message {i}: its depth does not decode: {e}"
                        ));
                    }
                }
                if !kind.is_image() {
                    for name in scrubber.found(&String::from_utf8_lossy(&m.data)) {
                        problems.push(format!(
                            "{file}: {stream} message {i} holds the register's name {name:?}"
                        ));
                    }
                }
            }
            None => problems.push(format!("{file}: {stream} is not a deixis stream")),
        }
        let Some(spec) = deixis_schemas::stream::spec_of(&stream) else {
            continue;
        };
        let consented = |class: Consent| match class {
            Consent::Always => true,
            Consent::Never => false,
            asked => meta.consented(asked) == Some(true),
        };
        let withheld = match consent::keep(spec, &consented) {
            consent::Keep::All => continue,
            consent::Keep::Nothing => None,
            consent::Keep::Without(fields) => Some(fields),
        };
        let value = spec.kind.to_json(&m.data).unwrap_or_default();
        let leaked: Vec<&str> = match &withheld {
            None => vec![],
            Some(fields) => fields
                .iter()
                .copied()
                .filter(|f| value.get(*f).is_some_and(|v| !consent::is_blank(v)))
                .collect(),
        };
        let class_of = |field: &str| {
            spec.field_classes(field)
                .map_or("?".to_string(), |classes| {
                    classes
                        .iter()
                        .map(|c| c.name())
                        .collect::<Vec<_>>()
                        .join(" and ")
                })
        };
        if withheld.is_none() && reported.insert(stream.clone()) {
            let classes: Vec<&str> = spec.classes().into_iter().map(Consent::name).collect();
            problems.push(format!(
                "{file}: {stream} is released without consent to {}",
                classes.join(", ")
            ));
        }
        for field in leaked {
            if reported.insert(format!("{stream}.{field}")) {
                problems.push(format!(
                    "{file}: {stream}.{field} is released without consent to {}",
                    class_of(field)
                ));
            }
        }
    }
}
