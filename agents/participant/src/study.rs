//! Study configs and the generator: a whole synthetic study under the deterministic driver,
//! one MCAP file per session.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions};
use deixis_runtime::SimDriver;
use deixis_schemas::{streams, Condition, Consent, EventKind, Target};
use rand::seq::SliceRandom as _;
use rand::{Rng as _, SeedableRng as _};
use serde::{Deserialize, Serialize};

use crate::hand::DetectorModel;
use crate::participant::{LanguageModel, Participant, Person, Protocol};
use crate::scene::{Scene, Task};

/// The default study: the paper's protocol (11 participants, 6 native speakers, 2 tasks, 2
/// conditions, 3 targets, up to 3 trials each).
pub const DEFAULT_STUDY: &str = include_str!("../study/giraf.toml");

/// Camera settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// The RGB lane: `h264` (the default; H.264 video on `camera/<id>/video`) or `raw`
    /// (`rgb8` frames on `camera/<id>/rgb`).
    #[serde(default)]
    pub rgb: deixis_video::RgbLane,
    /// The depth lane: `rvl` (the default; lossless RVL on `camera/<id>/compressed_depth`) or
    /// `raw` (`16UC1` frames on `camera/<id>/depth`).
    #[serde(default)]
    pub depth: deixis_video::DepthLane,
    /// Seconds between H.264 keyframes at most.
    #[serde(default = "default_keyframe_interval_s")]
    pub keyframe_interval_s: f64,
    /// The H.264 quantiser, 0 (best) to 51.
    #[serde(default = "default_qp")]
    pub qp: u8,
}

fn default_keyframe_interval_s() -> f64 {
    deixis_video::LaneConfig::default().keyframe_interval_s
}

fn default_qp() -> u8 {
    deixis_video::DEFAULT_QP
}

impl CameraConfig {
    /// The lane these settings describe.
    pub fn lane(&self) -> deixis_video::LaneConfig {
        deixis_video::LaneConfig {
            rgb: self.rgb,
            depth: self.depth,
            keyframe_interval_s: self.keyframe_interval_s,
            qp: self.qp,
        }
    }
}

/// Speech recognition error rates per instruction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeechConfig {
    /// Native speakers.
    pub asr_error_native: f64,
    /// Non-native speakers.
    pub asr_error_non_native: f64,
    /// Each instruction is spoken aloud too (espeak-ng, a voice and rate per participant) on
    /// the microphone stream `audio/mic0`, for re-runs through a real recogniser
    /// (`deixis replay --swap speech=whisper`). Off unless set.
    #[serde(default)]
    pub audio: bool,
    /// The room's noise on the microphone, RMS in dB below full scale.
    #[serde(default = "default_room_noise_dbfs")]
    pub room_noise_dbfs: f64,
}

fn default_room_noise_dbfs() -> f64 {
    -55.0
}

/// How people point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointingConfig {
    /// Smallest per-person angular error (standard deviation), degrees.
    pub std_deg_min: f64,
    /// Largest, degrees.
    pub std_deg_max: f64,
    /// Fraction of participants who point only vaguely.
    pub vague_fraction: f64,
}

/// What makes naming a target in words alone hard (condition M; the paper's language-only
/// difficulty). Absent from a config: exact language.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LanguageConfig {
    /// Probability that a person miscounts a drawer's row or column by one when first naming it.
    pub miscount_rate: f64,
    /// Probability that, after the robot picked the wrong drawer, they recount it right.
    pub recount_fix: f64,
    /// Fraction of participants who lack the words for specialised tools and say an object's
    /// `vague_description` (scene files) instead.
    pub lacks_tool_names_fraction: f64,
}

/// A study config file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// Study name (key expressions `deixis/<name>/<session>/...`).
    pub name: String,
    /// Seed of everything random in the study.
    pub seed: u64,
    /// Participants.
    pub participants: u32,
    /// How many of them are native English speakers.
    pub native_speakers: u32,
    /// Scenes (built-in names), one task each.
    pub tasks: Vec<String>,
    /// Conditions: M (language only), N (language and pointing).
    pub conditions: Vec<Condition>,
    /// Targets per task.
    pub targets_per_task: u32,
    /// Trials per target at most.
    pub max_trials_per_target: u32,
    /// How long the participant waits for the robot's confirmation question, seconds.
    pub response_timeout_s: f64,
    /// Cameras.
    pub cameras: CameraConfig,
    /// Speech.
    pub speech: SpeechConfig,
    /// Pointing.
    pub pointing: PointingConfig,
    /// Naming targets in words alone.
    #[serde(default)]
    pub language: LanguageConfig,
    /// What each participant agreed to release, and who withdrew.
    #[serde(default)]
    pub consent: ConsentConfig,
    /// The scenes of `tasks`, resolved when the config is parsed.
    #[serde(skip)]
    pub scenes: Vec<Scene>,
}

/// Consent per participant (by pseudonym, `P01`): everyone consents to everything unless
/// listed. Recorded in each session's metadata (`consent/<kind>`, `consent/withdrawn`);
/// `deixis export` releases only what was consented and nothing of who withdrew.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConsentConfig {
    /// No consent to release RGB video.
    pub no_video: Vec<String>,
    /// No consent to release depth images.
    pub no_depth: Vec<String>,
    /// No consent to release raw audio.
    pub no_audio: Vec<String>,
    /// No consent to release transcripts (what was said: words, plan requests, LLM prompts).
    pub no_transcript: Vec<String>,
    /// No consent to release hand data (landmarks, rays, gestures).
    pub no_hand: Vec<String>,
    /// No consent to release the robot's data.
    pub no_robot: Vec<String>,
    /// Withdrew: nothing of theirs is released.
    pub withdrawn: Vec<String>,
}

impl ConsentConfig {
    /// Whether `participant` consented to releasing `kind` (one of [`Consent::ASKED`]; never
    /// for `never`, always for `always`).
    pub fn allows(&self, participant: &str, kind: Consent) -> bool {
        let list = match kind {
            Consent::Video => &self.no_video,
            Consent::Depth => &self.no_depth,
            Consent::Audio => &self.no_audio,
            Consent::Transcript => &self.no_transcript,
            Consent::Hand => &self.no_hand,
            Consent::Robot => &self.no_robot,
            Consent::Always => return true,
            Consent::Never => return false,
        };
        !list.iter().any(|p| p == participant)
    }

    /// The `consent/...` metadata of a participant's sessions.
    pub fn metadata(&self, participant: &str) -> BTreeMap<String, String> {
        let mut meta: BTreeMap<String, String> = Consent::ASKED
            .into_iter()
            .map(|k| {
                (
                    format!("consent/{k}"),
                    self.allows(participant, k).to_string(),
                )
            })
            .collect();
        meta.insert(
            "consent/withdrawn".into(),
            self.withdrawn.iter().any(|p| p == participant).to_string(),
        );
        meta
    }
}

/// Synthetic names for the participant register (`register.toml`): personal data that lives
/// beside a study, never inside its session files.
const FIRST_NAMES: [&str; 12] = [
    "Avery", "Jordan", "Mireille", "Tobias", "Ingrid", "Rafael", "Sunniva", "Kwame", "Leonie",
    "Dmitri", "Yasmin", "Casimir",
];
const LAST_NAMES: [&str; 12] = [
    "Lindqvist",
    "Okafor",
    "Brennan",
    "Takahashi",
    "Moreau",
    "Castellano",
    "Haugen",
    "Mensah",
    "Wojcik",
    "Delacroix",
    "Farouk",
    "Ellingsen",
];

/// The register of a study's participants: pseudonym and (synthetic) name, as TOML.
pub fn register_text(config: &StudyConfig) -> String {
    let mut text = String::from(
        "# The participant register: who each pseudonym is. Personal data: it lives beside the\n\
         # study and never inside a session file; `deixis export` scrubs every name in it from\n\
         # what it writes, and `deixis validate --register` checks a release for them.\n",
    );
    for person in config.people() {
        let i = person.pseudonym[1..].parse::<usize>().unwrap_or(0) + config.seed as usize;
        let _ = std::fmt::Write::write_fmt(
            &mut text,
            format_args!(
                "\n[[participant]]\nid = \"{}\"\nname = \"{} {}\"\n",
                person.pseudonym,
                FIRST_NAMES[i % FIRST_NAMES.len()],
                LAST_NAMES[(i * 5 + 3) % LAST_NAMES.len()]
            ),
        );
    }
    text
}

/// Why a study could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The config is malformed, has unknown keys, or an impossible value.
    #[error("study config {path}: {reason}")]
    Config {
        /// Path.
        path: String,
        /// What, naming the key.
        reason: String,
    },
    /// A session failed.
    #[error("session {session}: {reason}")]
    Session {
        /// Session name.
        session: String,
        /// Why.
        reason: String,
    },
}

/// What a generated study holds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StudyReport {
    /// Session files, in order.
    pub sessions: Vec<SessionReport>,
}

/// One generated session.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SessionReport {
    /// Session name.
    pub session: String,
    /// File.
    pub path: PathBuf,
    /// Messages written.
    pub messages: u64,
    /// Trials run.
    pub trials: u64,
    /// Virtual duration, seconds.
    pub duration_s: f64,
}

impl StudyConfig {
    /// Parses and checks a config; `path` names it in errors. A partial config (only the keys
    /// that differ) is merged onto the default study ([`DEFAULT_STUDY`]): tables key by key,
    /// arrays and values replaced whole.
    pub fn parse(text: &str, path: &str) -> Result<Self, StudyError> {
        Self::resolve(text, path).map(|(config, _)| config)
    }

    /// [`Self::parse`], and the config's effective text: `text` itself when it sets every
    /// key, else the merged config (what a session records, so it stands on its own).
    pub fn resolve(text: &str, path: &str) -> Result<(Self, String), StudyError> {
        let toml_error = |text: &str, e: toml::de::Error| StudyError::Config {
            path: path.into(),
            reason: deixis_runtime::toml_error(text, &e),
        };
        let (config, effective) = match toml::from_str::<Self>(text) {
            Ok(config) => (config, text.to_string()),
            // Unknown keys, wrong types and syntax are reported as they are met, with their
            // place in the file; a missing key only at the end: that one the defaults fill.
            Err(e) if e.message().starts_with("missing field") => {
                let (config, effective) = Self::merged(
                    DEFAULT_STUDY,
                    text,
                    path,
                    &format!(
                        "{path}, merged onto the default study config of deixis {}",
                        env!("CARGO_PKG_VERSION")
                    ),
                )?;
                (config, effective)
            }
            Err(e) => return Err(toml_error(text, e)),
        };
        Ok((Self::check(config, path)?, effective))
    }

    /// `over` (a partial config, `what` names it) merged onto the complete config `base` read
    /// from `base_path` (scene files are found beside it), checked; and the merged text.
    pub fn resolve_over(
        base: &str,
        base_path: &str,
        over: &str,
        what: &str,
    ) -> Result<(Self, String), StudyError> {
        let (config, text) = Self::merged(base, over, what, &format!("{base_path}, with {what}"))?;
        Ok((Self::check(config, base_path)?, text))
    }

    fn merged(
        base: &str,
        over: &str,
        path: &str,
        header: &str,
    ) -> Result<(Self, String), StudyError> {
        let toml_error = |text: &str, e: toml::de::Error| StudyError::Config {
            path: path.into(),
            reason: deixis_runtime::toml_error(text, &e),
        };
        let over_table: toml::Table = toml::from_str(over).map_err(|e| toml_error(over, e))?;
        let mut merged: toml::Table = toml::from_str(base).map_err(|e| toml_error(base, e))?;
        merge_tables(&mut merged, over_table);
        let body = toml::to_string(&merged).map_err(|e| StudyError::Config {
            path: path.into(),
            reason: e.to_string(),
        })?;
        let effective = format!("# {header}\n{body}");
        let config = toml::from_str::<Self>(&effective).map_err(|e| toml_error(&effective, e))?;
        Ok((config, effective))
    }

    fn check(config: Self, path: &str) -> Result<Self, StudyError> {
        let bad = |reason: String| {
            Err(StudyError::Config {
                path: path.into(),
                reason,
            })
        };
        if config.participants == 0 || config.participants > 999 {
            return bad(format!(
                "participants = {}: must be 1..=999",
                config.participants
            ));
        }
        if config.native_speakers > config.participants {
            return bad(format!(
                "native_speakers = {} exceeds participants = {}",
                config.native_speakers, config.participants
            ));
        }
        if config.tasks.is_empty() || config.conditions.is_empty() {
            return bad("tasks and conditions must not be empty".into());
        }
        let base = Path::new(path).parent().unwrap_or_else(|| Path::new("."));
        let mut scenes = Vec::new();
        for (i, t) in config.tasks.iter().enumerate() {
            // A built-in scene by name, or a scene file relative to the config.
            let is_file = Path::new(t)
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
            let scene = if is_file {
                Scene::load(&base.join(t)).map_err(|e| StudyError::Config {
                    path: path.into(),
                    reason: format!("tasks[{i}]: {e}"),
                })?
            } else {
                let Some(scene) = Scene::built_in(t) else {
                    return bad(format!("tasks[{i}] = {t:?}: no such scene (built in: fetch_tools, open_drawers, referent_compact, referent_neutral, referent_sparse; or a path ending in .toml)"));
                };
                scene
            };
            let available = available_targets(&scene);
            if config.targets_per_task == 0 || config.targets_per_task as usize > available {
                return bad(format!(
                    "targets_per_task = {}: scene {t} has {available} targets",
                    config.targets_per_task
                ));
            }
            scenes.push(scene);
        }
        let mut config = config;
        config.scenes = scenes;
        if config.max_trials_per_target == 0 {
            return bad("max_trials_per_target must be at least 1".into());
        }
        let c = &config.cameras;
        if !(8..=1920).contains(&c.width)
            || !(8..=1080).contains(&c.height)
            || c.rate_hz.is_nan()
            || c.rate_hz <= 0.0
            || c.rate_hz > 120.0
        {
            return bad("cameras: width 8..=1920, height 8..=1080, rate_hz in (0, 120]".into());
        }
        if let Err(e) = c.lane().check() {
            return bad(format!("cameras: {e}"));
        }
        if c.rgb == deixis_video::RgbLane::H264 {
            if let Err(e) = deixis_video::check_size(c.width, c.height) {
                return bad(format!(
                    "cameras: rgb = \"h264\" with {e} (or rgb = \"raw\")"
                ));
            }
        }
        for (key, v) in [
            ("speech.asr_error_native", config.speech.asr_error_native),
            (
                "speech.asr_error_non_native",
                config.speech.asr_error_non_native,
            ),
            ("pointing.vague_fraction", config.pointing.vague_fraction),
            ("language.miscount_rate", config.language.miscount_rate),
            ("language.recount_fix", config.language.recount_fix),
            (
                "language.lacks_tool_names_fraction",
                config.language.lacks_tool_names_fraction,
            ),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(format!("{key} = {v}: must be a probability"));
            }
        }
        if !(config.speech.room_noise_dbfs >= -120.0 && config.speech.room_noise_dbfs <= -20.0) {
            return bad(format!(
                "speech.room_noise_dbfs = {}: must be in [-120, -20] (dB below full scale; speech is about -20)",
                config.speech.room_noise_dbfs
            ));
        }
        let p = &config.pointing;
        if !(p.std_deg_min >= 0.0 && p.std_deg_min <= p.std_deg_max && p.std_deg_max < 90.0) {
            return bad("pointing: need 0 <= std_deg_min <= std_deg_max < 90".into());
        }
        if !(config.response_timeout_s > 0.0 && config.response_timeout_s < 600.0) {
            return bad("response_timeout_s must be in (0, 600)".into());
        }
        let c = &config.consent;
        for id in c
            .no_video
            .iter()
            .chain(&c.no_depth)
            .chain(&c.no_audio)
            .chain(&c.no_transcript)
            .chain(&c.no_hand)
            .chain(&c.no_robot)
            .chain(&c.withdrawn)
        {
            // Ids past `participants` are allowed (one consent list for a smaller run of the
            // same study) and match no one; anything not shaped like an id is a mistake.
            let id_like = id.len() >= 3
                && id
                    .strip_prefix('P')
                    .and_then(|n| n.parse::<u32>().ok())
                    .is_some_and(|n| n >= 1);
            if !id_like {
                return bad(format!(
                    "consent: {id:?} is not a participant id (P01, P02, ...)"
                ));
            }
        }
        Ok(config)
    }

    /// Reads a config file.
    pub fn load(path: &Path) -> Result<Self, StudyError> {
        Self::load_resolved(path).map(|(config, _)| config)
    }

    /// Reads a config file: the config and its effective text ([`Self::resolve`]).
    pub fn load_resolved(path: &Path) -> Result<(Self, String), StudyError> {
        let text = std::fs::read_to_string(path).map_err(|e| StudyError::Config {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::resolve(&text, &path.display().to_string())
    }

    /// The participants, drawn from the seed.
    pub fn people(&self) -> Vec<Person> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed ^ 0x7065_6f70_6c65);
        // A stream of its own, so adding the language model left everyone's pointing as it was.
        let mut words = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed ^ 0x0077_6f72_6473);
        (0..self.participants)
            .map(|i| {
                let std_deg = rng.gen_range(self.pointing.std_deg_min..=self.pointing.std_deg_max);
                let vague = rng.gen_range(0.0..1.0) < self.pointing.vague_fraction;
                Person {
                    pseudonym: format!("P{:02}", i + 1),
                    native: i < self.native_speakers,
                    pointing_std_rad: std_deg.to_radians(),
                    vague,
                    lacks_tool_names: words.gen_range(0.0..1.0)
                        < self.language.lacks_tool_names_fraction,
                }
            })
            .collect()
    }
}

/// Merges `over` onto `base`: tables key by key, everything else replaced.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// The rows and columns of the cabinet's highlighted area, where drawer targets are drawn.
const DRAWER_TARGET_SPAN: std::ops::RangeInclusive<u32> = 2..=5;

/// How many distinct targets a scene offers: the highlighted drawers, or its objects.
fn available_targets(scene: &Scene) -> usize {
    if scene.task == Task::OpenDrawers {
        DRAWER_TARGET_SPAN.count().pow(2)
    } else {
        scene.objects.len()
    }
}

fn targets(scene: &Scene, n: u32, rng: &mut rand_chacha::ChaCha8Rng) -> Vec<Target> {
    if scene.task == Task::OpenDrawers {
        // Distinct drawers inside the highlighted area (rows and columns 2..=5).
        let mut cells: Vec<(u32, u32)> = DRAWER_TARGET_SPAN
            .flat_map(|r| DRAWER_TARGET_SPAN.map(move |c| (r, c)))
            .collect();
        cells.shuffle(rng);
        cells
            .into_iter()
            .take(n as usize)
            .map(|(row, col)| Target::Drawer { row, col })
            .collect()
    } else {
        let mut objects = scene.objects.clone();
        objects.shuffle(rng);
        objects
            .into_iter()
            .take(n as usize)
            .map(|o| Target::Object {
                id: o.id,
                label: o.label,
            })
            .collect()
    }
}

/// Virtual start time of every session (2023-11-06, the conference).
pub const START_NS: u64 = 1_699_228_800_000_000_000;

/// Generates the study into `out`, one `<session>.mcap` per participant, task and condition.
/// `progress(done, total, line)` is called after each session.
pub fn generate(
    config: &StudyConfig,
    config_text: &str,
    out: &Path,
    progress: &mut dyn FnMut(usize, usize, &SessionReport),
) -> Result<StudyReport, StudyError> {
    generate_with(config, config_text, out, &|_| Vec::new(), progress)
}

/// Components to run beside the participant in each session (a robot and a planner), made
/// for the session's scene.
pub type Extra<'a> = dyn Fn(&Scene) -> Vec<Box<dyn deixis_runtime::Component>> + Sync + 'a;

/// [`generate`], with more components in every session. Sessions with extra components run for
/// a bounded virtual time (the robot publishes its state for ever): long enough for every trial
/// the protocol allows.
pub fn generate_with(
    config: &StudyConfig,
    config_text: &str,
    out: &Path,
    extra: &Extra<'_>,
    progress: &mut dyn FnMut(usize, usize, &SessionReport),
) -> Result<StudyReport, StudyError> {
    std::fs::create_dir_all(out).map_err(|e| StudyError::Session {
        session: out.display().to_string(),
        reason: e.to_string(),
    })?;
    let register = out.join("register.toml");
    std::fs::write(&register, register_text(config)).map_err(|e| StudyError::Session {
        session: register.display().to_string(),
        reason: e.to_string(),
    })?;
    let people = config.people();
    let mut plan = Vec::new();
    for person in &people {
        for scene in &config.scenes {
            for condition in &config.conditions {
                plan.push((person.clone(), scene.clone(), *condition));
            }
        }
    }
    let total = plan.len();
    let workers = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let mut done = 0;
    let results = deixis_runtime::pool::ordered(
        &plan,
        workers,
        |(person, scene, condition)| {
            session(config, config_text, out, person, scene, *condition, extra)
        },
        Result::is_err,
        |_, result| {
            if let Ok(report) = result {
                done += 1;
                progress(done, total, report);
            }
        },
    )
    .map_err(|reason| StudyError::Session {
        session: out.display().to_string(),
        reason,
    })?;
    // The first failure in plan order (sessions after a failure may not have started).
    let mut sessions = Vec::with_capacity(total);
    let mut first_error = None;
    for result in results.into_iter().flatten() {
        match result {
            Ok(report) => sessions.push(report),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    if let Some(e) = first_error {
        return Err(e);
    }
    // Sessions run in parallel but each is seeded and written on its own: the files do not
    // depend on the number of workers, and the report is in plan order.
    Ok(StudyReport { sessions })
}

/// The participant of session `name` of a study, with the session's seed: its targets are
/// drawn from that seed, so a live session of the same name asks for the same targets as a
/// generated one.
pub fn session_participant(
    config: &StudyConfig,
    name: &str,
    person: &Person,
    scene: &Scene,
    condition: Condition,
) -> (u64, Participant) {
    let session_seed =
        deixis_runtime::stable_hash(&[&config.seed.to_le_bytes()[..], name.as_bytes()].concat());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(session_seed);
    let protocol = Protocol {
        condition,
        targets: targets(scene, config.targets_per_task, &mut rng),
        max_trials: config.max_trials_per_target,
        asr_error_native: config.speech.asr_error_native,
        asr_error_non_native: config.speech.asr_error_non_native,
        rate_hz: config.cameras.rate_hz,
        response_timeout_s: config.response_timeout_s,
        detector: DetectorModel::default(),
        language: LanguageModel {
            miscount_rate: config.language.miscount_rate,
            recount_fix: config.language.recount_fix,
        },
    };
    let cameras = scene.cameras(config.cameras.width, config.cameras.height);
    let mut participant = Participant::new(scene.clone(), person.clone(), protocol, cameras);
    if config.cameras.rgb == deixis_video::RgbLane::H264 {
        participant =
            participant.with_video(config.cameras.lane().settings(config.cameras.rate_hz));
    }
    if config.cameras.depth == deixis_video::DepthLane::Rvl {
        participant = participant.with_rvl_depth();
    }
    if config.speech.audio {
        let index = person.pseudonym[1..]
            .parse::<usize>()
            .unwrap_or(1)
            .saturating_sub(1);
        participant = participant.with_voice(crate::voice::Voice::of(
            index,
            person.native,
            config.speech.room_noise_dbfs,
            session_seed ^ 0x006e_6f69_7365,
        ));
    }
    (session_seed, participant)
}

/// Generates one session file.
fn session(
    config: &StudyConfig,
    config_text: &str,
    out: &Path,
    person: &Person,
    scene: &Scene,
    condition: Condition,
    extra: &Extra<'_>,
) -> Result<SessionReport, StudyError> {
    let task = scene.name.clone();
    let name = format!(
        "{}-{}-{:?}",
        person.pseudonym.to_lowercase(),
        task.replace('_', "-"),
        condition
    )
    .to_lowercase();
    let fail = |reason: String| StudyError::Session {
        session: name.clone(),
        reason,
    };
    let (session_seed, participant) = session_participant(config, &name, person, scene, condition);
    let mut sim = SimDriver::new(session_seed, START_NS);
    sim.add(Box::new(participant))
        .map_err(|e| fail(e.to_string()))?;
    let others = extra(scene);
    let bounded = !others.is_empty();
    for c in others {
        sim.add(c).map_err(|e| fail(e.to_string()))?;
    }
    // With other components (a robot, which never finishes), the session runs until the
    // participant has finished its last trial and the robot has had 2 s to finish what it was
    // doing; at most 60 s per possible trial.
    let trials = u64::from(config.targets_per_task * config.max_trials_per_target);
    let end_ns = if bounded {
        START_NS + trials * 60_000_000_000
    } else {
        u64::MAX
    };
    let path = out.join(format!("{name}.mcap"));
    let partial = out.join(format!("{name}.mcap.partial"));
    let mut writer = SessionWriter::create(&partial, WriteOptions::default())
        .map_err(|e| fail(e.to_string()))?;
    let mut meta = BTreeMap::new();
    meta.insert("study".to_string(), config.name.clone());
    meta.insert("session".to_string(), name.clone());
    meta.insert("participant".to_string(), person.pseudonym.clone());
    meta.insert("native_speaker".to_string(), person.native.to_string());
    meta.insert(
        "lacks_tool_names".to_string(),
        person.lacks_tool_names.to_string(),
    );
    meta.insert("condition".to_string(), format!("{condition:?}"));
    meta.insert("task".to_string(), scene.task.name().to_string());
    meta.insert("scene".to_string(), scene.name.clone());
    meta.insert("seed".to_string(), session_seed.to_string());
    meta.insert(
        "generator".to_string(),
        format!("deixis-participant/{}", env!("CARGO_PKG_VERSION")),
    );
    meta.insert(
        "schema_version".to_string(),
        deixis_schemas::SCHEMA_VERSION.to_string(),
    );
    meta.insert("config".to_string(), config_text.to_string());
    meta.insert(
        "camera/rgb".to_string(),
        config.cameras.lane().describe(config.cameras.rate_hz),
    );
    meta.insert(
        "camera/depth".to_string(),
        config.cameras.depth.describe().to_string(),
    );
    meta.extend(config.consent.metadata(&person.pseudonym));
    if let Err(e) = writer.metadata(deixis_recordings::SESSION_METADATA, &meta) {
        let _ = std::fs::remove_file(&partial);
        return Err(fail(e.to_string()));
    }
    let mut messages = 0_u64;
    let mut trials = 0_u64;
    let mut calibration: Option<(Vec<u8>, u64)> = None;
    let mut last_ns = START_NS;
    let mut write_error = None;
    let mut sink = |m: &deixis_runtime::Outgoing| {
        if write_error.is_some() {
            return;
        }
        let topic = deixis_schemas::Key::topic(&config.name, &name, &m.stream);
        let class =
            EventKind::of_stream(&m.stream).map_or(ChannelClass::Unknown, ChannelClass::Known);
        if streams::CALIBRATION.is(&m.stream) && calibration.is_none() {
            calibration = Some((m.payload.clone(), m.stamp_ns));
        }
        if streams::STUDY_TRIAL.is(&m.stream)
            && m.payload.windows(13).any(|w| w == b"\"phase\":\"end\"")
        {
            trials += 1;
        }
        if let Err(e) = writer
            .write(&topic, class, &m.payload, m.stamp_ns, m.stamp_ns, m.id.seq)
            .and_then(|()| writer.tick(m.stamp_ns))
        {
            write_error = Some(e.to_string());
        }
        messages += 1;
        last_ns = m.stamp_ns;
    };
    if bounded {
        let step = 1_000_000_000;
        let mut until = START_NS;
        while until < end_ns && !sim.finished("participant") {
            until = (until + step).min(end_ns);
            sim.run_until(until, &mut sink);
        }
        sim.run_until((until + 2 * step).min(end_ns), &mut sink);
    } else {
        sim.run_until(end_ns, &mut sink);
    }
    // A failed session leaves no `.partial` behind.
    let failed = |e: String| {
        let _ = std::fs::remove_file(&partial);
        fail(e)
    };
    if let Some(e) = write_error {
        return Err(failed(e));
    }
    if let Some(e) = sim.errors().first() {
        return Err(failed(e.to_string()));
    }
    if let Some((payload, at)) = calibration {
        writer
            .attach(
                deixis_recordings::CALIBRATION_ATTACHMENT,
                "application/json",
                &payload,
                at,
            )
            .map_err(|e| failed(e.to_string()))?;
    }
    writer.finish_synced().map_err(|e| failed(e.to_string()))?;
    deixis_recordings::rename_synced(&partial, &path).map_err(|e| failed(e.to_string()))?;
    Ok(SessionReport {
        session: name,
        path,
        messages,
        trials,
        duration_s: (last_ns - START_NS) as f64 / 1e9,
    })
}
