//! The deterministic re-run of one recorded session.
//!
//! The recording is read in order and its messages are sorted into three kinds:
//! - inputs kept as recorded (sensor frames, calibration, speech, and the outputs of
//!   components that are not re-run): fed to the re-run components at their recorded times
//!   and copied into the output byte for byte;
//! - trial markers: fed to the replay-mode participant ([`Responder`]), which republishes them
//!   and decides each trial's outcome anew;
//! - outputs of components that run anew (and the participant's answers): dropped, to be
//!   produced again.
//!
//! A component runs anew when it is swapped, when anything upstream of it runs anew (hand and
//! scene feed the planner, the planner feeds the robot), or when the recording lacks its
//! outputs (a raw session). The simulated Panda and the responder always run. Everything runs
//! on the virtual-clock driver, one session on one thread: the output bytes depend only on the
//! inputs and the components.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet, BinaryHeap};
use std::fmt::Write as _;
use std::io::Read;
use std::path::{Path, PathBuf};

use deixis_grounding::referent::Method;
use deixis_participant::responder::{Responder, RECORDED_TRIALS};
use deixis_participant::{Scene, StudyConfig};
use deixis_recordings::{ChannelClass, MappedFile, SessionWriter, WriteOptions, SESSION_METADATA};
use deixis_runtime::{Component, SimDriver};
use deixis_schemas::{
    decode, Answer, EventKind, ParticipantAnswer, PlanProgram, Primitive, RobotCommand, StudyTrial,
    TrialPhase,
};
use serde::Serialize;
use sha2::Digest;

use crate::clock::{ClockMode, Correction};
use crate::pipeline::{self, PlannerImpl, Swaps};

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
}

/// What one trial did in the recording or the re-run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TrialSummary {
    /// The program planned.
    pub program: Option<String>,
    /// Where the robot pointed to confirm (the referent).
    pub pointed_m: Option<[f64; 3]>,
    /// The person confirmed the referent.
    pub planning_ok: Option<bool>,
    /// The goal was carried out.
    pub execution_ok: Option<bool>,
    /// An answer in the trial is counterfactual.
    pub counterfactual: bool,
    /// Why the trial failed, as its end marker says.
    pub failure: Option<deixis_schemas::TrialFailure>,
}

/// One trial compared.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrialDiff {
    /// Trial number in the session.
    pub trial: u64,
    /// Target index and attempt.
    pub target_index: u32,
    /// Attempt at this target (0-based).
    pub attempt: u32,
    /// In the recording.
    pub recorded: TrialSummary,
    /// In the re-run.
    pub replayed: TrialSummary,
    /// The program changed.
    pub program_changed: bool,
    /// The referent changed (the robot pointed elsewhere, by more than 1 cm).
    pub referent_changed: bool,
    /// The outcome changed.
    pub outcome_changed: bool,
}

impl TrialDiff {
    /// Succeeded in the recording, fails now.
    pub fn regressed(&self) -> bool {
        self.recorded.planning_ok == Some(true) && self.replayed.planning_ok != Some(true)
            || self.recorded.execution_ok == Some(true) && self.replayed.execution_ok != Some(true)
    }

    /// Failed in the recording, succeeds now.
    pub fn improved(&self) -> bool {
        !self.regressed()
            && (self.recorded.planning_ok != Some(true) && self.replayed.planning_ok == Some(true)
                || self.recorded.execution_ok != Some(true)
                    && self.replayed.execution_ok == Some(true))
    }
}

/// The first event of the re-run that differs from the recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Divergence {
    /// Stream.
    pub stream: String,
    /// Time, ns.
    pub stamp_ns: u64,
    /// The ids of the events that caused it (`stream#seq`).
    pub causes: Vec<String>,
    /// The recorded event's content at that position (no envelope), if any.
    pub recorded: Option<String>,
    /// The re-run's.
    pub replayed: String,
}

/// A session's re-run compared with its recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SessionDiff {
    /// Session name.
    pub session: String,
    /// The input file.
    pub input: PathBuf,
    /// The output file.
    pub output: PathBuf,
    /// Components that ran anew, with their implementations.
    pub anew: Vec<String>,
    /// Per trial.
    pub trials: Vec<TrialDiff>,
    /// The first diverging event, if any.
    pub first_divergence: Option<Divergence>,
    /// Recorded inputs that were not fed to the components because they did not decode
    /// (copied into the output all the same).
    pub rejected_inputs: u64,
}

/// Streams each component publishes.
fn producer(stream: &str) -> &'static str {
    match stream {
        "hand/state" | "hand/gesture" | "hand/ray" | "hand/3d" => "hand",
        "scene/objects" | "scene/3d" => "scene",
        "plan/request" | "plan/program" | "llm/exchange" | "robot/command" => "planner",
        "robot/result" | "robot/state" | "robot/say" | "robot/tf" | "robot/3d" => "robot",
        "participant/answer" | "study/trial" => "responder",
        "speech/words" | "asr/exchange" => "speech",
        s if s.starts_with("camera/") && s.ends_with("/hands") => "landmarks",
        _ => "sensors",
    }
}

/// Streams compared for the first divergence (robot state is implied by commands; per-frame
/// landmarks by the gestures they make).
fn compared(stream: &str) -> bool {
    !matches!(
        stream,
        "robot/state" | "hand/state" | "robot/tf" | "robot/3d" | "scene/3d" | "hand/3d"
    ) && !matches!(producer(stream), "sensors" | "landmarks")
}

fn content(payload: &[u8]) -> String {
    let mut v: serde_json::Value = serde_json::from_slice(payload).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("envelope");
    }
    v.to_string()
}

/// A compared event: (stream, stamp, causes, content without the envelope).
type Compared = (String, u64, Vec<String>, String);

#[derive(Default)]
struct Collector {
    trials: BTreeMap<u64, (StudyTrial, TrialSummary)>,
    current: Option<u64>,
    /// Compared events not yet matched against the other side's (see [`align`]).
    events: std::collections::VecDeque<Compared>,
    /// The first divergence is found: compared events are no longer kept.
    done: bool,
}

fn divergence(recorded: Option<&Compared>, replayed: &Compared) -> Divergence {
    Divergence {
        stream: replayed.0.clone(),
        stamp_ns: replayed.1,
        causes: replayed.2.clone(),
        recorded: recorded.map(|r| format!("{}: {}", r.0, r.3)),
        replayed: replayed.3.clone(),
    }
}

/// Matches the i-th compared event of the recording (of the streams that ran anew) against
/// the i-th of the re-run's, as they arrive; the first pair that differs is the first
/// divergence. Memory holds only what one side is ahead of the other, not the session.
fn align(
    recorded: &mut Collector,
    replayed: &mut Collector,
    first: &mut Option<Divergence>,
    runs: &dyn Fn(&str) -> bool,
) {
    while first.is_none() {
        for side in [&mut *recorded, &mut *replayed] {
            while side.events.front().is_some_and(|e| !runs(&e.0)) {
                side.events.pop_front();
            }
        }
        let (Some(r), Some(p)) = (recorded.events.front(), replayed.events.front()) else {
            return;
        };
        if r.0 != p.0 || r.3 != p.3 {
            *first = Some(divergence(Some(r), p));
        }
        recorded.events.pop_front();
        replayed.events.pop_front();
    }
    for side in [recorded, replayed] {
        side.events.clear();
        side.done = true;
    }
}

impl Collector {
    fn see(&mut self, stream: &str, payload: &[u8], stamp_ns: u64) {
        if !self.done && compared(stream) {
            let causes = deixis_schemas::decode_envelope(payload)
                .map(|e| {
                    e.causes
                        .iter()
                        .map(|c| format!("{}#{}", c.stream, c.seq))
                        .collect()
                })
                .unwrap_or_default();
            self.events
                .push_back((stream.to_string(), stamp_ns, causes, content(payload)));
        }
        match stream {
            "study/trial" => {
                if let Ok(m) = decode::<StudyTrial>(payload) {
                    let key = m.trial;
                    match m.phase {
                        TrialPhase::Start => {
                            self.current = Some(key);
                            self.trials.insert(key, (m, TrialSummary::default()));
                        }
                        TrialPhase::End => {
                            if let Some((_, s)) = self.trials.get_mut(&key) {
                                s.planning_ok = m.planning_ok;
                                s.execution_ok = m.execution_ok;
                                s.failure = m.failure;
                            }
                            self.current = None;
                        }
                    }
                }
            }
            "plan/program" => {
                if let (Some(k), Ok(p)) = (self.current, decode::<PlanProgram>(payload)) {
                    // A planner's report of no program (or of its program's failure) is no
                    // program; the cause is on the trial's end marker.
                    if let (Some((_, s)), false) = (self.trials.get_mut(&k), p.program.is_empty()) {
                        s.program.get_or_insert(p.program);
                    }
                }
            }
            "robot/command" => {
                if let (Some(k), Ok(c)) = (self.current, decode::<RobotCommand>(payload)) {
                    if let (Some((_, s)), Primitive::PointAtPos { pos_m }) =
                        (self.trials.get_mut(&k), c.primitive)
                    {
                        s.pointed_m.get_or_insert(pos_m);
                    }
                }
            }
            "participant/answer" => {
                if let (Some(k), Ok(a)) = (self.current, decode::<ParticipantAnswer>(payload)) {
                    if let Some((_, s)) = self.trials.get_mut(&k) {
                        s.counterfactual |= a.counterfactual;
                    }
                }
            }
            _ => {}
        }
    }
}

/// A built-in planner as a fallback program source.
struct BuiltIn(deixis_planner::Backend);

impl deixis_planner::ProgramSource for BuiltIn {
    fn name(&self) -> String {
        self.0.name()
    }
    fn program(
        &mut self,
        request: &deixis_schemas::PlanRequest,
        _ctx: &mut deixis_runtime::Context<'_>,
    ) -> Result<String, String> {
        self.0
            .built_in_program(request)
            .unwrap_or_else(|| Err("not a built-in planner".into()))
    }
}

/// The output file and what the re-run produced.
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
    if p.stream == "study/trial" {
        if sim.inject(RECORDED_TRIALS, p.data, at).is_err() {
            out.rejected += 1;
        }
        return;
    }
    if runs(&p.stream) {
        return;
    }
    if p.stream == "calibration" && calibration.is_none() {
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

struct Out {
    writer: SessionWriter<std::io::BufWriter<std::fs::File>>,
    replayed: Collector,
    /// The first divergence of the compared streams, once found.
    first_divergence: Option<Divergence>,
    error: Option<String>,
    prefix: String,
    /// Recorded inputs the driver refused (they did not decode).
    rejected: u64,
}

impl Out {
    fn component(&mut self, m: &deixis_runtime::Outgoing) {
        self.replayed.see(&m.stream, &m.payload, m.stamp_ns);
        let class =
            EventKind::of_stream(&m.stream).map_or(ChannelClass::Unknown, ChannelClass::Known);
        let topic = format!("{}{}", self.prefix, m.stream);
        self.kept(&topic, class, &m.payload, m.stamp_ns, m.stamp_ns, m.id.seq);
    }

    fn kept(
        &mut self,
        topic: &str,
        class: ChannelClass,
        data: &[u8],
        publish: u64,
        log: u64,
        seq: u64,
    ) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self
            .writer
            .write(topic, class, data, log, publish, seq)
            .and_then(|()| self.writer.tick(log))
        {
            self.error = Some(e.to_string());
        }
    }
}

/// The session's stream of a topic `deixis/<study>/<session>/<stream>`.
pub(crate) fn stream_of(topic: &str) -> Option<&str> {
    deixis_schemas::Key::stream_of(topic)
}

fn sha256(path: &Path) -> std::io::Result<String> {
    let mut f = std::fs::File::open(path)?;
    let mut h = sha2::Sha256::new();
    let mut buf = vec![0; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    }))
}

fn scene_of(meta: &BTreeMap<String, String>, path: &Path) -> Result<Scene, ReplayError> {
    let name = meta.get("scene").ok_or_else(|| ReplayError::Input {
        path: path.into(),
        reason: "no scene in the session metadata: not a deixis study session".into(),
    })?;
    if let Some(config) = meta.get("config") {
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

/// What a re-run needs to know before it starts: the recorded planner, the participant's
/// recorded answers per trial and the recorded LLM exchanges.
#[derive(Default)]
struct Prescan {
    recorded_planner: Option<String>,
    answers: BTreeMap<u64, Answer>,
    exchanges: Vec<deixis_schemas::LlmExchange>,
    /// The recorded recognition endpoint's answers.
    asr: Vec<deixis_schemas::AsrExchange>,
    /// The hosts' clock measurements (`lab/<host>/clock`).
    correction: Correction,
}

impl Prescan {
    fn see(&mut self, trial: &mut Option<u64>, stream: &str, data: &[u8]) {
        self.correction.see(stream, data);
        match stream {
            "study/trial" => {
                if let Ok(t) = decode::<StudyTrial>(data) {
                    *trial = (t.phase == TrialPhase::Start).then_some(t.trial);
                }
            }
            "participant/answer" => {
                if let (Some(t), Ok(a)) = (*trial, decode::<ParticipantAnswer>(data)) {
                    self.answers.entry(t).or_insert(a.answer);
                }
            }
            "llm/exchange" => {
                if let Ok(e) = decode::<deixis_schemas::LlmExchange>(data) {
                    self.exchanges.push(e);
                }
            }
            "asr/exchange" => {
                if let Ok(e) = decode::<deixis_schemas::AsrExchange>(data) {
                    self.asr.push(e);
                }
            }
            "plan/program" if self.recorded_planner.is_none() => {
                self.recorded_planner = decode::<PlanProgram>(data).ok().map(|p| p.planner);
            }
            _ => {}
        }
    }
}

/// The streams [`Prescan`] reads.
fn prescanned(stream: &str) -> bool {
    matches!(
        stream,
        "study/trial" | "participant/answer" | "llm/exchange" | "asr/exchange" | "plan/program"
    ) || (stream.starts_with("lab/") && stream.ends_with("/clock"))
}

/// Reads what the re-run needs up front. With a chunk index (every file deixis writes), only
/// the chunks that hold those sparse streams are decompressed; the camera frames in the rest
/// are read once, by the re-run itself. Without one (a recovered or foreign file), the whole
/// file is scanned.
fn prescan(
    bytes: &[u8],
    summary: Option<&mcap::Summary>,
    input: &Path,
    correction: Correction,
) -> Result<Prescan, ReplayError> {
    let mut found = Prescan {
        correction,
        ..Prescan::default()
    };
    let mut trial = None;
    if let Some(summary) = summary.filter(|s| {
        !s.chunk_indexes.is_empty()
            && s.chunk_indexes
                .iter()
                .all(|c| !c.message_index_offsets.is_empty())
    }) {
        let wanted: BTreeSet<u16> = summary
            .channels
            .values()
            .filter(|c| stream_of(&c.topic).is_some_and(prescanned))
            .map(|c| c.id)
            .collect();
        let mut chunks: Vec<_> = summary
            .chunk_indexes
            .iter()
            .filter(|c| c.message_index_offsets.keys().any(|id| wanted.contains(id)))
            .collect();
        chunks.sort_by_key(|c| c.chunk_start_offset);
        // A chunk index that does not match the file: the file needs rebuilding.
        let unindexed = |e: mcap::McapError| {
            ReplayError::Input {
            path: input.into(),
            reason: format!(
                "{e}: its chunk index does not match the file; rebuild it with `deixis recover {} --out FIXED.mcap`",
                input.display()
            ),
        }
        };
        for chunk in chunks {
            let messages = summary.stream_chunk(bytes, chunk).map_err(unindexed)?;
            for m in messages {
                let m = m.map_err(unindexed)?;
                if wanted.contains(&m.channel.id) {
                    if let Some(stream) = stream_of(&m.channel.topic) {
                        found.see(&mut trial, stream, &m.data);
                    }
                }
            }
        }
        return Ok(found);
    }
    for m in mcap::MessageStream::new(bytes).map_err(|e| ReplayError::Input {
        path: input.into(),
        reason: e.to_string(),
    })? {
        let Ok(m) = m else { break };
        if let Some(stream) = stream_of(&m.channel.topic) {
            found.see(&mut trial, stream, &m.data);
        }
    }
    Ok(found)
}

/// Re-runs one session into `out_dir` (same file name); compares it with the recording.
pub fn replay_session(
    input: &Path,
    out_dir: &Path,
    swaps: &Swaps,
) -> Result<SessionDiff, ReplayError> {
    let info = deixis_recordings::info(input)?;
    info.check_schema_versions(input)?;
    let meta: BTreeMap<String, String> = info
        .metadata
        .iter()
        .find(|(n, _)| n == SESSION_METADATA)
        .map(|(_, m)| m.clone())
        .ok_or_else(|| ReplayError::Input {
            path: input.into(),
            reason: "no deixis.session metadata".into(),
        })?;
    let scene = scene_of(&meta, input)?;
    let study = meta.get("study").cloned().unwrap_or_else(|| "study".into());
    let session = meta.get("session").cloned().unwrap_or_else(|| {
        input
            .file_stem()
            .map_or("session".into(), |s| s.to_string_lossy().into_owned())
    });
    let seed: u64 = meta.get("seed").and_then(|s| s.parse().ok()).unwrap_or(0);
    let streams: Vec<String> = info
        .channels
        .iter()
        .filter(|c| c.messages > 0)
        .filter_map(|c| stream_of(&c.topic).map(str::to_string))
        .collect();
    let has = |p: &str| streams.iter().any(|s| producer(s) == p);
    // What runs anew.
    let landmarks = swaps.landmarks.is_some();
    let speech = swaps.speech.is_some();
    let needs = |swap: &str, what: &str, prefix: &str, suffix: &str| {
        if streams
            .iter()
            .any(|s| s.starts_with(prefix) && s.ends_with(suffix))
        {
            Ok(())
        } else {
            Err(ReplayError::Input {
                path: input.into(),
                reason: format!("--swap {swap}: the recording holds no {what}"),
            })
        }
    };
    if landmarks {
        needs(
            "landmarks=mediapipe",
            "camera/*/rgb frames",
            "camera/",
            "/rgb",
        )?;
    }
    if let Some(s) = &swaps.speech {
        needs(
            &format!("speech={}", s.name()),
            "microphone audio (audio/*; a study records it with `[speech] audio = true`)",
            "audio/",
            "",
        )?;
    }
    let hand = swaps.hand.is_some() || landmarks || !has("hand");
    let scene_anew = swaps.scene || !has("scene");
    let planner = swaps.planner.is_some()
        || swaps.llm.is_some()
        || swaps.recorded.is_some()
        || swaps.referent.is_some()
        || hand
        || scene_anew
        || speech
        || !has("planner");
    let file = MappedFile::open(input)?;
    // Read once: the pre-scan and the ordered read both go by its chunk index.
    let summary = mcap::Summary::read(file.bytes()).ok().flatten();
    // The recorded planner, when it is re-run without being swapped; and the recorded answers.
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
        Correction::new(swaps.clock, &meta),
    )?;
    let planner_impl = swaps
        .planner
        .or_else(|| recorded_planner.as_deref().and_then(PlannerImpl::parse))
        .unwrap_or(PlannerImpl::Rules);
    let method = swaps.referent.unwrap_or(Method::Paper);
    let mut anew = vec!["participant=responder".to_string(), "robot=sim".to_string()];
    let mut components: Vec<Box<dyn Component>> = vec![
        Box::new(Responder::new(scene.world(), answers)),
        pipeline::robot(&scene),
    ];
    let component_error = |reason: String| ReplayError::Input {
        path: input.into(),
        reason,
    };
    if let Some(dir) = &swaps.landmarks {
        anew.push(format!("landmarks=mediapipe:{}", dir.display()));
        components.push(pipeline::landmarks_agent(dir).map_err(component_error)?);
    }
    if let Some(s) = &swaps.speech {
        anew.push(format!("speech={}", s.name()));
        components.push(pipeline::speech_agent(s, asr).map_err(component_error)?);
    }
    if hand {
        let implementation = swaps.hand.clone().unwrap_or(pipeline::HandImpl::Rules);
        anew.push(format!("hand={}", implementation.name()));
        components.push(pipeline::hand_with(&implementation).map_err(|reason| {
            ReplayError::Input {
                path: input.into(),
                reason,
            }
        })?);
    }
    if scene_anew {
        anew.push("scene=depth".into());
        components.push(pipeline::scene_agent(&scene));
    }
    if planner {
        let prompt = deixis_planner::llm::Prompt {
            template: deixis_planner::llm::GIRAF_PROMPT.to_string(),
            fidelity: deixis_planner::llm::Fidelity::Label,
        };
        let raycast = if method == Method::Raycast {
            "+raycast"
        } else {
            ""
        };
        if let Some(config) = &swaps.llm {
            let llm = deixis_planner::llm::Llm::new(config.clone(), prompt).map_err(|reason| {
                ReplayError::Input {
                    path: input.into(),
                    reason,
                }
            })?;
            anew.push(format!("planner=llm:{}{raycast}", config.model));
            components.push(pipeline::planner_llm(llm, method));
        } else if let Some(fallback) = swaps.recorded {
            let fallback_source = fallback.map(|f| {
                Box::new(BuiltIn(pipeline::backend(f))) as Box<dyn deixis_planner::ProgramSource>
            });
            let recorded =
                deixis_planner::llm::Recorded::from_exchanges(prompt, exchanges, fallback_source)
                    .ok_or_else(|| ReplayError::Input {
                    path: input.into(),
                    reason: "planner=recorded: the recording holds no llm/exchange events".into(),
                })?;
            anew.push(format!("planner=recorded{raycast}"));
            components.push(pipeline::planner_source(Box::new(recorded), method));
        } else {
            anew.push(format!("planner={}{raycast}", planner_impl.name()));
            components.push(pipeline::planner(planner_impl, method));
        }
    }
    let runs = |stream: &str| match producer(stream) {
        "hand" => hand,
        "scene" => scene_anew,
        "planner" => planner,
        "robot" | "responder" => true,
        "landmarks" => landmarks,
        "speech" => speech,
        _ => false,
    };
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
    let images_wanted = ["camera/0/rgb", "camera/0/depth", "camera/0/compressed"]
        .iter()
        .any(|s| sim.wanted(s));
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
        .metadata(SESSION_METADATA, &meta)
        .map_err(|e| fail(e.to_string()))?;
    let mut provenance = BTreeMap::new();
    provenance.insert(
        "input".to_string(),
        input
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
    );
    provenance.insert(
        "input_sha256".to_string(),
        sha256(input).map_err(|e| ReplayError::Input {
            path: input.into(),
            reason: e.to_string(),
        })?,
    );
    provenance.insert("swapped".to_string(), swaps.describe().join(","));
    provenance.insert("anew".to_string(), anew.join(","));
    for (id, build) in &builds {
        provenance.insert(format!("build.{id}"), build.clone());
    }
    provenance.insert(
        "replayer".to_string(),
        format!("deixis-replay/{}", env!("CARGO_PKG_VERSION")),
    );
    writer
        .metadata(REPLAY_METADATA, &provenance)
        .map_err(|e| fail(e.to_string()))?;

    let prefix = format!("deixis/{study}/{session}/");
    let mut recorded = Collector::default();
    let mut out = Out {
        writer,
        replayed: Collector::default(),
        first_divergence: None,
        error: None,
        rejected: 0,
        prefix,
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
    loop {
        let next = match (&mut source, &mut stream_in_file_order) {
            (Some((s, _)), _) => s.next(),
            (None, Some(stream)) => stream.next().map(|m| {
                m.map(crate::source::Item::Message)
                    .map_err(|e| e.to_string())
            }),
            (None, None) => None,
        };
        let Some(next) = next else { break };
        let m = match next {
            Ok(crate::source::Item::Message(m)) => m,
            Ok(crate::source::Item::Copy(raw)) => {
                if out.error.is_none() {
                    if let Err(e) = out.writer.copy_chunk(&raw) {
                        out.error = Some(e.to_string());
                    }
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
        // Released: everything whose time plus the hold is past this message's log time;
        // at the end of the file, everything.
        while pending
            .peek()
            .is_some_and(|Reverse(p)| p.at.saturating_add(hold_ns) <= m.log_time)
        {
            let Some(Reverse(p)) = pending.pop() else {
                break;
            };
            released_ns = p.at.max(released_ns);
            feed(
                p,
                released_ns,
                &mut sim,
                &mut out,
                &mut recorded,
                &mut calibration,
                &runs,
            );
        }
    }
    while let Some(Reverse(p)) = pending.pop() {
        released_ns = p.at.max(released_ns);
        feed(
            p,
            released_ns,
            &mut sim,
            &mut out,
            &mut recorded,
            &mut calibration,
            &runs,
        );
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
    if first_divergence.is_none() {
        first_divergence = replayed
            .events
            .iter()
            .find(|e| runs(&e.0))
            .map(|p| divergence(None, p));
    }
    replayed.events.clear();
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
            .attach("calibration.json", "application/json", &payload, at)
            .map_err(|e| fail(e.to_string()))?;
    }
    if let Err(e) = writer.finish_synced() {
        let _ = std::fs::remove_file(&partial);
        return Err(fail(e.to_string()));
    }
    deixis_recordings::rename_synced(&partial, &output).map_err(|e| fail(e.to_string()))?;

    let trials = recorded
        .trials
        .iter()
        .map(|(k, (marker, rec))| {
            let rep = replayed
                .trials
                .get(k)
                .map(|x| x.1.clone())
                .unwrap_or_default();
            let moved = match (rec.pointed_m, rep.pointed_m) {
                (Some(a), Some(b)) => {
                    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt() > 0.01
                }
                (a, b) => a.is_some() != b.is_some(),
            };
            TrialDiff {
                trial: *k,
                target_index: marker.target_index,
                attempt: marker.attempt,
                program_changed: rec.program != rep.program,
                referent_changed: moved,
                outcome_changed: rec.planning_ok != rep.planning_ok
                    || rec.execution_ok != rep.execution_ok,
                recorded: rec.clone(),
                replayed: rep,
            }
        })
        .collect();
    // Compared (in `align`, as the events came): the streams of the components that ran anew
    // (kept ones are equal by construction).
    Ok(SessionDiff {
        session,
        input: input.into(),
        output,
        anew,
        trials,
        first_divergence,
        rejected_inputs: rejected,
    })
}
