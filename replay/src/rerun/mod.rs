//! The deterministic re-run of one recorded session.
//!
//! The recording is read in order and its messages are sorted into three kinds:
//! - inputs kept as recorded (sensor frames, calibration, speech, and the outputs of
//!   components that are not re-run): fed to the re-run components at their recorded times
//!   and copied into the output byte for byte;
//! - trial markers: fed to the replay-mode participant ([`Responder`](deixis_participant::responder::Responder)), which republishes them
//!   and decides each trial's outcome anew;
//! - outputs of components that run anew (and the participant's answers): dropped, to be
//!   produced again.
//!
//! Its parts: what runs anew ([`anew`]), what is read ahead ([`prescan`]), the output and its
//! provenance ([`output`]) and the comparison with the recording as the events arrive
//! ([`diff`]). Everything runs on the virtual-clock driver, one session on one thread: the
//! output bytes depend only on the inputs and the components. [`replay_all`] runs sessions on
//! a pool of workers, one session each, and returns their results in input order.

mod anew;
mod diff;
mod output;
mod prescan;

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::path::{Path, PathBuf};

use deixis_participant::{Scene, StudyConfig};
use deixis_recordings::{
    ChannelClass, MappedFile, SessionMeta, SessionWriter, WriteOptions, SESSION_METADATA,
};
use deixis_runtime::SimDriver;
use deixis_schemas::{streams, EventKind};

pub use diff::{Divergence, SessionDiff, TrialDiff, TrialSummary};

use crate::clock::{ClockMode, Correction};
use crate::pipeline::Swaps;
use anew::Anew;
use diff::{align, Collector};
use output::Out;
use prescan::{prescan, Prescan};

/// Metadata record holding a re-run's provenance.
pub const REPLAY_METADATA: &str = "deixis.replay";

/// Why a re-run could not be done.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The input is not a readable session.
    #[error(transparent)]
    Recording(#[from] deixis_recordings::RecordingError),
    /// The input lacks what a re-run needs.
    #[error("{path}: {reason}")]
    Input {
        /// The input.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The output could not be written.
    #[error("{path}: {reason}")]
    Output {
        /// The output.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// The pool of replay workers could not be started.
    #[error("cannot start the replay workers: {0}")]
    Workers(String),
}

/// With the corrected clock, how much later than its corrected time a message may arrive and
/// still take its place: what the way from a host to the recorder may take, beyond the
/// clock offset.
const CORRECTED_MARGIN_NS: u64 = 2_000_000_000;

/// A recorded message waiting for its turn, ordered by its time on the chosen clock, then by
/// its place in the file.
#[derive(PartialEq, Eq)]
struct Pending {
    at: u64,
    index: u64,
    stream: String,
    topic: String,
    unknown: bool,
    data: Vec<u8>,
    publish_time: u64,
    sequence: u32,
}

impl Ord for Pending {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.at, self.index).cmp(&(other.at, other.index))
    }
}

impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// Hands one recorded message to the re-run at `at`: the components run up to it, then it is
/// fed to those that subscribe (unless its producer runs anew) and copied as recorded.
fn feed(
    p: Pending,
    at: u64,
    sim: &mut SimDriver,
    out: &mut Out,
    recorded: &mut Collector,
    calibration: &mut Option<(Vec<u8>, u64)>,
    runs: &dyn Fn(&str) -> bool,
) {
    recorded.see(&p.stream, &p.data, at);
    sim.run_until(at.saturating_sub(1), &mut |o| out.component(o));
    align(recorded, &mut out.replayed, &mut out.first_divergence, runs);
    if streams::STUDY_TRIAL.is(&p.stream) {
        if sim
            .inject(streams::RECORDED_TRIALS.name(), p.data, at)
            .is_err()
        {
            out.rejected += 1;
        }
        return;
    }
    if runs(&p.stream) {
        return;
    }
    if streams::CALIBRATION.is(&p.stream) && calibration.is_none() {
        *calibration = Some((p.data.clone(), at));
    }
    // Kept: fed to the components that run, and copied as recorded.
    if !p.unknown && sim.wanted(&p.stream) && sim.inject(&p.stream, p.data.clone(), at).is_err() {
        out.rejected += 1;
    }
    let class = if p.unknown {
        ChannelClass::Unknown
    } else {
        EventKind::of_stream(&p.stream).map_or(ChannelClass::Unknown, ChannelClass::Known)
    };
    out.replayed.see(&p.stream, &p.data, at);
    out.kept(
        &p.topic,
        class,
        &p.data,
        p.publish_time,
        at,
        u64::from(p.sequence),
    );
}

/// The session's stream of a topic `deixis/<study>/<session>/<stream>`.
pub(crate) fn stream_of(topic: &str) -> Option<&str> {
    deixis_schemas::Key::stream_of(topic)
}

fn scene_of(meta: &SessionMeta, path: &Path) -> Result<Scene, ReplayError> {
    let name = meta.scene.as_ref().ok_or_else(|| ReplayError::Input {
        path: path.into(),
        reason: "no scene in the session metadata: not a deixis study session".into(),
    })?;
    if let Some(config) = &meta.config {
        if let Ok(c) = StudyConfig::parse(config, "recorded study config") {
            if let Some(s) = c.scenes.into_iter().find(|s| &s.name == name) {
                return Ok(s);
            }
        }
    }
    Scene::built_in(name).ok_or_else(|| ReplayError::Input {
        path: path.into(),
        reason: format!("scene {name:?} is neither in the recorded config nor built in"),
    })
}

/// Replays `files` into `out` on `threads` workers (one session each); results in input
/// order. `progress` sees each session's result as it finishes (on the calling thread).
pub fn replay_all(
    files: &[PathBuf],
    out: &Path,
    swaps: &Swaps,
    threads: usize,
    mut progress: impl FnMut(usize, usize, &SessionDiff),
) -> Result<Vec<SessionDiff>, ReplayError> {
    // Outputs are named by their input's file name: two inputs of one name (`a/s.mcap`,
    // `b/s.mcap`) would be written into one output, by two workers at once.
    let mut names: BTreeMap<&std::ffi::OsStr, &Path> = BTreeMap::new();
    for file in files {
        let Some(name) = file.file_name() else {
            continue;
        };
        if let Some(first) = names.insert(name, file) {
            return Err(ReplayError::Output {
                path: out.join(name),
                reason: format!(
                    "{} and {} would both be replayed into it: replay them into different --out folders",
                    first.display(),
                    file.display()
                ),
            });
        }
    }
    let total = files.len();
    let mut done = 0;
    let results = deixis_runtime::pool::ordered(
        files,
        threads,
        |file| replay_session(file, out, swaps),
        |_| false,
        |_, r| {
            done += 1;
            if let Ok(d) = r {
                progress(done, total, d);
            }
        },
    )
    .map_err(ReplayError::Workers)?;
    results
        .into_iter()
        .map(|r| {
            r.unwrap_or_else(|| Err(ReplayError::Workers("a session was not replayed".into())))
        })
        .collect()
}

/// The session's name and metadata, and the scene it was recorded in.
fn session_of(
    input: &Path,
    info: &deixis_recordings::FileInfo,
) -> Result<(SessionMeta, Scene), ReplayError> {
    let meta = info.session().ok_or_else(|| ReplayError::Input {
        path: input.into(),
        reason: "no deixis.session metadata".into(),
    })?;
    let scene = scene_of(&meta, input)?;
    Ok((meta, scene))
}

/// Re-runs one session into `out_dir` (same file name); compares it with the recording.
pub fn replay_session(
    input: &Path,
    out_dir: &Path,
    swaps: &Swaps,
) -> Result<SessionDiff, ReplayError> {
    let info = deixis_recordings::info(input)?;
    info.check_schema_versions(input)?;
    let (meta, scene) = session_of(input, &info)?;
    let study = meta.study.clone().unwrap_or_else(|| "study".into());
    let session = meta.session.clone().unwrap_or_else(|| {
        input
            .file_stem()
            .map_or("session".into(), |s| s.to_string_lossy().into_owned())
    });
    let seed: u64 = meta.seed.unwrap_or(0);
    let streams: Vec<String> = info
        .channels
        .iter()
        .filter(|c| c.messages > 0)
        .filter_map(|c| stream_of(&c.topic).map(str::to_string))
        .collect();
    let anew = Anew::decide(input, swaps, &streams)?;
    let file = MappedFile::open(input)?;
    // Read once: the pre-scan and the ordered read both go by its chunk index.
    let summary = mcap::Summary::read(file.bytes()).ok().flatten();
    let Prescan {
        recorded_planner,
        answers,
        exchanges,
        asr,
        mut correction,
    } = prescan(
        file.bytes(),
        summary.as_ref(),
        input,
        Correction::new(swaps.clock, &meta.entries),
    )?;
    let (names, components) = anew.components(
        input,
        swaps,
        &scene,
        anew::Recorded {
            planner: recorded_planner,
            answers,
            exchanges,
            asr,
        },
    )?;
    let runs = |stream: &str| anew.runs(stream);
    let mut builds = BTreeMap::new();
    // The virtual clock starts at the recording's first message.
    let mut sim = SimDriver::new(seed, info.start_ns.unwrap_or(0));
    for c in components {
        builds.insert(c.id().to_string(), c.build());
        sim.add(c).map_err(|e| ReplayError::Input {
            path: input.into(),
            reason: e.to_string(),
        })?;
    }
    std::fs::create_dir_all(out_dir).map_err(|e| ReplayError::Output {
        path: out_dir.into(),
        reason: e.to_string(),
    })?;
    let name = input.file_name().map_or_else(
        || format!("{session}.mcap"),
        |n| n.to_string_lossy().into_owned(),
    );
    let output = out_dir.join(&name);
    if output.canonicalize().ok() == input.canonicalize().ok() {
        return Err(ReplayError::Output {
            path: output,
            reason: "the output would overwrite the input".into(),
        });
    }
    let partial = out_dir.join(format!("{name}.partial"));
    let fail = |reason: String| ReplayError::Output {
        path: partial.clone(),
        reason,
    };
    let mut writer = SessionWriter::create(&partial, WriteOptions::default())
        .map_err(|e| fail(e.to_string()))?;
    // The recorded images go over whole when nothing that runs needs them (the common case:
    // a planner or referent swap) and this version wrote the file (its image chunks hold
    // image messages only).
    let images_wanted = info.channels.iter().any(|c| {
        deixis_schemas::Key::stream_of(&c.topic).is_some_and(|s| {
            EventKind::of_stream(s).is_some_and(EventKind::is_image) && sim.wanted(s)
        })
    });
    let copy_images = !images_wanted && info.library == deixis_recordings::LIBRARY;
    let mut source = summary
        .as_ref()
        .and_then(|s| crate::source::Source::new(file.bytes(), s, copy_images));
    if source.is_none() && info.library == deixis_recordings::LIBRARY {
        // This library writes images and events in chunks of their own, so its files are not
        // in time order: read in file order, the re-run would see the session out of order.
        return Err(ReplayError::Input {
            path: input.into(),
            reason: format!(
                "its chunk index is missing or points outside the file, and its two lanes are not in time order without it; rebuild it with `deixis recover {} --out FIXED.mcap`",
                input.display()
            ),
        });
    }
    if let Some((_, declared)) = &source {
        for (id, topic, class) in declared {
            writer
                .channel_with_id(*id, topic, *class)
                .map_err(|e| fail(e.to_string()))?;
        }
    }
    writer
        .metadata(SESSION_METADATA, &meta.entries)
        .map_err(|e| fail(e.to_string()))?;
    writer
        .metadata(
            REPLAY_METADATA,
            &output::provenance(input, swaps, &names, &builds)?,
        )
        .map_err(|e| fail(e.to_string()))?;

    let mut recorded = Collector::default();
    let mut out = Out {
        writer,
        replayed: Collector::default(),
        first_divergence: None,
        error: None,
        rejected: 0,
        prefix: deixis_schemas::Key::session_prefix(&study, &session),
    };
    let mut calibration: Option<(Vec<u8>, u64)> = None;
    let mut last_ns = 0_u64;
    let hold_ns = match swaps.clock {
        ClockMode::Receive => 0,
        ClockMode::Corrected => correction.max_offset_ns() + CORRECTED_MARGIN_NS,
    };
    let mut pending: BinaryHeap<Reverse<Pending>> = BinaryHeap::new();
    let (mut read, mut released_ns) = (0_u64, 0_u64);

    let mut stream_in_file_order = match &source {
        Some(_) => None,
        None => Some(
            mcap::MessageStream::new(file.bytes()).map_err(|e| ReplayError::Input {
                path: input.into(),
                reason: e.to_string(),
            })?,
        ),
    };
    if let Some(end) = source.as_ref().and_then(|(s, _)| s.copied_end_ns()) {
        last_ns = end;
    }
    // Hands the pending messages whose time plus the hold is at most `until` to the re-run,
    // in order of their time.
    let mut release = |pending: &mut BinaryHeap<Reverse<Pending>>, out: &mut Out, until: u64| {
        while pending
            .peek()
            .is_some_and(|Reverse(p)| p.at.saturating_add(hold_ns) <= until)
        {
            let Some(Reverse(p)) = pending.pop() else {
                break;
            };
            released_ns = p.at.max(released_ns);
            feed(
                p,
                released_ns,
                &mut sim,
                out,
                &mut recorded,
                &mut calibration,
                &runs,
            );
        }
    };
    let mut file_checked: Option<bool> = None;
    loop {
        let next = match (&mut source, &mut stream_in_file_order) {
            (Some((s, _)), _) => s.next(),
            (None, Some(stream)) => stream.next().map(|m| {
                m.map(crate::source::Item::Message)
                    .map_err(|e| e.to_string())
            }),
            (None, None) => None,
        };
        // At the end of the file, everything pending is released.
        let Some(next) = next else {
            release(&mut pending, &mut out, u64::MAX);
            break;
        };
        let m = match next {
            Ok(crate::source::Item::Message(m)) => m,
            Ok(crate::source::Item::Copy(raw)) => {
                // The file's CRC is checked once, at the first chunk copied: when it holds,
                // no chunk is decompressed to be checked (that was half the re-run's time);
                // when it does not, each chunk is, so the corrupt one is named.
                let checked = *file_checked.get_or_insert_with(|| {
                    deixis_recordings::check_data_section(file.bytes())
                        == deixis_recordings::DataSection::Holds
                });
                let copied = if checked {
                    out.writer.copy_chunk_of_checked_file(&raw)
                } else {
                    out.writer.copy_chunk(&raw)
                };
                if let Err(e) = copied {
                    let _ = std::fs::remove_file(&partial);
                    // A chunk that cannot be copied is the input's fault, unless writing
                    // failed.
                    return Err(match e {
                        deixis_recordings::RecordingError::Write { reason, .. } => {
                            let at = (raw.record.as_ptr() as usize)
                                .saturating_sub(file.bytes().as_ptr() as usize);
                            ReplayError::Input {
                                path: input.into(),
                                reason: format!("the chunk at byte {at}: {reason}"),
                            }
                        }
                        other => fail(other.to_string()),
                    });
                }
                continue;
            }
            Err(e) => {
                let _ = std::fs::remove_file(&partial);
                return Err(ReplayError::Input {
                    path: input.into(),
                    reason: format!("{e} (a cut file can be recovered with `deixis recover`)"),
                });
            }
        };
        let Some(stream) = stream_of(&m.channel.topic).map(str::to_string) else {
            continue;
        };
        let unknown = m
            .channel
            .metadata
            .contains_key(deixis_recordings::UNKNOWN_KEY);
        // Ordered by the chosen clock: held back until nothing received later can come
        // before it (by the largest host offset and a margin for the way; with the receive
        // clock, no wait at all).
        let at = correction.time(&m.data, m.log_time);
        pending.push(Reverse(Pending {
            at,
            index: read,
            stream,
            topic: m.channel.topic.clone(),
            unknown,
            data: m.data.into_owned(),
            publish_time: m.publish_time,
            sequence: m.sequence,
        }));
        read += 1;
        // Released: everything whose time plus the hold is past this message's log time.
        release(&mut pending, &mut out, m.log_time);
    }
    last_ns = last_ns.max(released_ns);
    // Let the last trial's robot finish what it was doing.
    sim.run_until(last_ns.saturating_add(2_000_000_000), &mut |o| {
        out.component(o);
    });
    align(
        &mut recorded,
        &mut out.replayed,
        &mut out.first_divergence,
        &runs,
    );
    let Out {
        mut writer,
        mut replayed,
        error: write_error,
        rejected,
        mut first_divergence,
        ..
    } = out;
    // The re-run said more than the recording: its first extra event diverges.
    let extra = replayed.first_extra(&runs);
    first_divergence = first_divergence.or(extra);
    if let Some(e) = write_error {
        let _ = std::fs::remove_file(&partial);
        return Err(fail(e));
    }
    if let Some(e) = sim.errors().first() {
        let _ = std::fs::remove_file(&partial);
        return Err(ReplayError::Input {
            path: input.into(),
            reason: e.to_string(),
        });
    }
    if let Some((payload, at)) = calibration {
        writer
            .attach(
                deixis_recordings::CALIBRATION_ATTACHMENT,
                "application/json",
                &payload,
                at,
            )
            .map_err(|e| fail(e.to_string()))?;
    }
    if let Err(e) = writer.finish_synced() {
        let _ = std::fs::remove_file(&partial);
        return Err(fail(e.to_string()));
    }
    deixis_recordings::rename_synced(&partial, &output).map_err(|e| fail(e.to_string()))?;

    // Compared (in `align`, as the events came): the streams of the components that ran anew
    // (kept ones are equal by construction).
    Ok(SessionDiff {
        session,
        input: input.into(),
        output,
        anew: names,
        trials: diff::trial_diffs(&recorded, &replayed),
        first_divergence,
        rejected_inputs: rejected,
    })
}
