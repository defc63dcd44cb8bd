//! The table of streams: every fact about a stream, declared once.
//!
//! Each row gives a stream's pattern (relative to the session; `*` is one chunk, a camera's
//! or a host's id), its type and schema name, the agent kinds that produce and consume it, how
//! it travels (congestion, priority, latched), whose it is (a session's, the lab's own, or
//! replay's), and the consent class of each of its fields. The event kinds ([`EventKind`]),
//! the typed constants agents publish and subscribe with ([`crate::streams`]), the lab's
//! access control, replay's producer map, the release's consent rules, the JSON Schemas and
//! README's table of streams are all read from it.

use std::fmt::Write as _;
use std::marker::PhantomData;

use crate::consent::{AgentKind, Consent};
use crate::Event;

/// What zenoh does with a message a link or subscriber cannot take yet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Congestion {
    /// Dropped (camera frames: the recorder counts each gap).
    Drop,
    /// The publisher waits: a command, a result or a plan is never lost.
    Block,
}

/// Zenoh's priority queue the stream goes through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Priority {
    /// Robot commands and results: never behind frames.
    RealTime,
    /// Everything else, in one queue (a camera's hands never overtake its depth image).
    Data,
}

/// Whose a stream is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// A session's: recorded, replayed, released by consent.
    Session,
    /// The lab's own (supervisors, clocks): recorded, never released.
    Lab,
    /// Fed to a component by replay only; never on the bus.
    Replay,
}

/// One row of the table.
#[derive(Debug)]
pub struct StreamSpec {
    /// The event kind.
    pub kind: EventKind,
    /// Session-relative pattern (`camera/*/rgb`).
    pub pattern: &'static str,
    /// Schema name as stored in MCAP.
    pub schema: &'static str,
    /// Who publishes it.
    pub producers: &'static [AgentKind],
    /// Who subscribes to it (the recorder, which takes everything, is not listed).
    pub consumers: &'static [AgentKind],
    /// Drop or block.
    pub congestion: Congestion,
    /// Zenoh priority.
    pub priority: Priority,
    /// Whether its latest message is kept and served to late joiners.
    pub latched: bool,
    /// Whose it is.
    pub scope: Scope,
    /// Each top-level field of its JSON and the consent classes it needs, all of them (a
    /// robot command can be words the robot says: robot and transcript). A nested field goes
    /// with its parent.
    pub fields: &'static [(&'static str, &'static [Consent])],
}

impl StreamSpec {
    /// The consent classes a top-level field needs; `None` for a field the table does not
    /// know (a release refuses it).
    pub fn field_classes(&self, field: &str) -> Option<&'static [Consent]> {
        self.fields
            .iter()
            .find(|(name, _)| *name == field)
            .map(|(_, classes)| *classes)
    }

    /// The classes the fields beside the envelope need, each once, in [`Consent`] order.
    pub fn classes(&self) -> Vec<Consent> {
        let mut classes: Vec<Consent> = self
            .fields
            .iter()
            .filter(|(name, _)| *name != "envelope")
            .flat_map(|(_, classes)| classes.iter().copied())
            .collect();
        classes.sort_unstable();
        classes.dedup();
        classes
    }

    /// Whether `kind` produces it.
    pub fn produced_by(&self, kind: AgentKind) -> bool {
        self.producers.contains(&kind)
    }

    /// Whether `kind` consumes it.
    pub fn consumed_by(&self, kind: AgentKind) -> bool {
        self.consumers.contains(&kind)
    }

    /// Whether the pattern has a `*` chunk (a camera's, a microphone's or a host's id).
    pub fn is_family(&self) -> bool {
        self.pattern.split('/').any(|chunk| chunk == "*")
    }
}

/// A stream of `T` with a fixed name (`robot/state`).
pub struct Stream<T> {
    spec: &'static StreamSpec,
    _type: PhantomData<fn() -> T>,
}

/// A family of streams of `T`, one per id (`camera/*/rgb`: one per camera).
pub struct Family<T> {
    spec: &'static StreamSpec,
    _type: PhantomData<fn() -> T>,
}

/// One named stream of `T`: a [`Stream`], or a member of a [`Family`].
#[derive(Debug)]
pub struct Topic<T> {
    name: String,
    _type: PhantomData<fn() -> T>,
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        Self {
            name: self.name.clone(),
            _type: PhantomData,
        }
    }
}

impl<T> PartialEq for Topic<T> {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

impl<T> Clone for Stream<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Stream<T> {}
impl<T> Clone for Family<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Family<T> {}

impl<T> std::fmt::Debug for Stream<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Stream({})", self.spec.pattern)
    }
}

impl<T> std::fmt::Debug for Family<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Family({})", self.spec.pattern)
    }
}

impl<T: Event> Stream<T> {
    /// Its name, relative to the session.
    pub fn name(self) -> &'static str {
        self.spec.pattern
    }

    /// Its row of the table.
    pub fn spec(self) -> &'static StreamSpec {
        self.spec
    }

    /// Whether a session-relative stream is this one.
    pub fn is(self, stream: &str) -> bool {
        stream == self.spec.pattern
    }

    /// What a component subscribes with to receive it.
    pub fn subscription(self) -> String {
        self.spec.pattern.to_string()
    }
}

impl<T: Event> Family<T> {
    /// Its pattern, relative to the session (what a subscriber to all of them asks for).
    pub fn pattern(self) -> &'static str {
        self.spec.pattern
    }

    /// Its row of the table.
    pub fn spec(self) -> &'static StreamSpec {
        self.spec
    }

    /// What a component subscribes with to receive every member.
    pub fn subscription(self) -> String {
        self.spec.pattern.to_string()
    }

    /// The member for one id (`camera/2/rgb` for camera `2`).
    pub fn of(self, id: impl std::fmt::Display) -> Topic<T> {
        let id = id.to_string();
        let name = self
            .spec
            .pattern
            .split('/')
            .map(|chunk| if chunk == "*" { id.as_str() } else { chunk })
            .collect::<Vec<_>>()
            .join("/");
        Topic {
            name,
            _type: PhantomData,
        }
    }

    /// The id of a member (`2` of `camera/2/rgb`); `None` for a stream not of this family.
    pub fn id_of(self, stream: &str) -> Option<&str> {
        crate::key::capture(self.spec.pattern, stream)?.0
    }
}

impl<T> Topic<T> {
    /// Its name, relative to the session.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// A topic outside the table: for tests of the runtime, with streams of their own.
    #[doc(hidden)]
    pub fn unlisted(name: &str) -> Self {
        Self {
            name: name.to_string(),
            _type: PhantomData,
        }
    }
}

/// Something a message of `T` can be published on: a [`Stream`] or a [`Topic`].
pub trait OnStream<T> {
    /// The session-relative name.
    fn stream_name(&self) -> &str;

    /// It as an owned [`Topic`] (kept by a job that publishes later).
    fn topic(&self) -> Topic<T> {
        Topic {
            name: self.stream_name().to_string(),
            _type: PhantomData,
        }
    }
}

impl<T: Event> OnStream<T> for Stream<T> {
    fn stream_name(&self) -> &str {
        self.spec.pattern
    }
}

impl<T> OnStream<T> for Topic<T> {
    fn stream_name(&self) -> &str {
        &self.name
    }
}

impl<T> OnStream<T> for &Topic<T> {
    fn stream_name(&self) -> &str {
        &self.name
    }
}

macro_rules! typed {
    ($ty:ty) => { Stream<$ty> };
    ($ty:ty, family) => { Family<$ty> };
}

macro_rules! make {
    ($kind:ident) => {
        Stream {
            spec: &SPECS[EventKind::$kind as usize],
            _type: PhantomData,
        }
    };
    ($kind:ident, family) => {
        Family {
            spec: &SPECS[EventKind::$kind as usize],
            _type: PhantomData,
        }
    };
}

macro_rules! table {
    ($(
        $(#[doc = $doc:literal])*
        $name:ident $(($family:ident))? / $kind:ident: $ty:ty = $pattern:literal as $schema:literal,
        by [$($by:ident),*], to [$($to:ident),*],
        $congestion:ident, $priority:ident, $scope:ident, latched $latched:literal,
        { $($field:ident: $class:ident $(& $more:ident)*),* $(,)? };
    )*) => {
        /// Every kind of event deixis knows: one per row of the table of streams.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum EventKind {
            $(#[doc = concat!("`", $pattern, "` (", $schema, ")")] $kind,)*
        }

        /// The table, in declaration order (`EventKind as usize` indexes it).
        pub static SPECS: &[StreamSpec] = &[$(StreamSpec {
            kind: EventKind::$kind,
            pattern: $pattern,
            schema: $schema,
            producers: &[$(AgentKind::$by),*],
            consumers: &[$(AgentKind::$to),*],
            congestion: Congestion::$congestion,
            priority: Priority::$priority,
            latched: $latched,
            scope: Scope::$scope,
            fields: &[$((stringify!($field), &[Consent::$class $(, Consent::$more)*])),*],
        },)*];

        /// The typed streams agents publish and subscribe with: one constant per row of the
        /// table of streams, a [`Stream`] or (with an id chunk) a [`Family`].
        pub mod streams {
            #[allow(unused_imports)]
            use super::{EventKind, Family, Stream, SPECS};
            use std::marker::PhantomData;
            $($(#[doc = $doc])* pub const $name: typed!($ty $(, $family)?) = make!($kind $(, $family)?);)*
        }

        impl EventKind {
            /// All kinds, in declaration order.
            pub const ALL: &'static [EventKind] = &[$(EventKind::$kind,)*];

            /// Its row of the table of streams.
            pub fn spec(self) -> &'static StreamSpec {
                &SPECS[self as usize]
            }

            /// Schema name as stored in MCAP (Foxglove names for images and 3D).
            pub fn schema_name(self) -> &'static str {
                self.spec().schema
            }

            /// Stream pattern relative to the session (`*` is one chunk).
            pub fn stream_pattern(self) -> &'static str {
                self.spec().pattern
            }

            /// The JSON Schema of this kind's type.
            pub fn json_schema(self) -> serde_json::Value {
                match self {
                    $(EventKind::$kind => {
                        let mut schema = schemars::schema_for!($ty).to_value();
                        if let Some(obj) = schema.as_object_mut() {
                            obj.insert("title".into(), $schema.into());
                            obj.insert("$id".into(), concat!("https://deixis.invalid/schemas/", $schema, ".json").into());
                        }
                        schema
                    })*
                }
            }

            /// Encodes a JSON value (an event edited as JSON: scrubbed, re-timed) as this
            /// kind's type, so its fields keep their order (the envelope first); an error if
            /// it no longer fits the type.
            pub fn reencode(self, value: serde_json::Value) -> Result<Vec<u8>, String> {
                match self {
                    $(EventKind::$kind => serde_json::from_value::<$ty>(value)
                        .map(|event| crate::encode(&event))
                        .map_err(|e| e.to_string()),)*
                }
            }

            /// A payload of this kind as JSON (a camera frame's pixels in base64), whatever
            /// its encoding: what a person or a JSON tool reads of it.
            pub fn to_json(self, payload: &[u8]) -> Result<serde_json::Value, crate::DecodeError> {
                match self {
                    $(EventKind::$kind => crate::decode::<$ty>(payload)
                        .map(|event| serde_json::to_value(&event).unwrap_or_default()),)*
                }
            }

            pub(crate) fn validate_whole(self, payload: &[u8]) -> Result<crate::Envelope, crate::DecodeError> {
                match self {
                    $(EventKind::$kind => crate::decode::<$ty>(payload)
                        .map(|event| event.envelope),)*
                }
            }
        }

        $(const _: () = { let _ = <$ty as Event>::KIND; };)*
    };
}

table! {
    /// A camera's RGB frames.
    CAMERA_RGB(family) / CameraImage: crate::CameraImage = "camera/*/rgb" as "foxglove.RawImage",
        by [Participant, FakeSensors], to [Landmarks, Scene], Drop, Data, Session, latched false,
        { envelope: Always, timestamp: Video, frame_id: Video, width: Video, height: Video,
          encoding: Video, step: Video, data: Video, intrinsics: Video };
    /// A camera's depth frames (16-bit millimetres).
    CAMERA_DEPTH(family) / DepthImage: crate::CameraImage = "camera/*/depth" as "foxglove.RawImage",
        by [Participant, FakeSensors], to [Hand, Scene], Drop, Data, Session, latched false,
        { envelope: Always, timestamp: Depth, frame_id: Depth, width: Depth, height: Depth,
          encoding: Depth, step: Depth, data: Depth, intrinsics: Depth };
    /// A camera's depth frames as RVL (the lossless depth lane; deixis-video).
    CAMERA_COMPRESSED_DEPTH(family) / CompressedDepth: crate::CompressedImage = "camera/*/compressed_depth" as "foxglove.CompressedImage",
        by [Participant, FakeSensors], to [Hand, Scene], Drop, Data, Session, latched false,
        { envelope: Always, timestamp: Depth, frame_id: Depth, format: Depth, data: Depth,
          intrinsics: Depth };
    /// A camera's compressed frames (imported sessions).
    CAMERA_COMPRESSED(family) / CompressedImage: crate::CompressedImage = "camera/*/compressed" as "foxglove.CompressedImage",
        by [], to [], Drop, Data, Session, latched false,
        { envelope: Always, timestamp: Video, frame_id: Video, format: Video, data: Video,
          intrinsics: Video };
    /// A camera's RGB as H.264 video (the compressed lane; deixis-video).
    CAMERA_VIDEO(family) / CompressedVideo: crate::CompressedVideo = "camera/*/video" as "foxglove.CompressedVideo",
        by [Participant, FakeSensors], to [Landmarks, Scene], Drop, Data, Session, latched false,
        { envelope: Always, timestamp: Video, frame_id: Video, data: Video, format: Video,
          intrinsics: Video };
    /// The 2D hand landmarks found in a camera's frame.
    CAMERA_HANDS(family) / CameraHands: crate::CameraHands = "camera/*/hands" as "deixis.CameraHands",
        by [Landmarks, Participant, FakeSensors], to [Hand], Block, Data, Session, latched false,
        { envelope: Always, camera_id: Hand, frame_stamp_ns: Hand, hands: Hand };
    /// A camera's calibration in Foxglove's form, beside each frame.
    CAMERA_CALIBRATION(family) / FoxgloveCalibration: crate::FoxgloveCalibration = "camera/*/calibration" as "foxglove.CameraCalibration",
        by [Participant], to [], Block, Data, Session, latched false,
        { envelope: Always, timestamp: Video, frame_id: Video, width: Video, height: Video,
          distortion_model: Video, D: Video, K: Video, R: Video, P: Video };
    /// Where the cameras are.
    CAMERA_TF / CameraTransforms: crate::FrameTransforms = "camera/tf" as "foxglove.FrameTransforms",
        by [Participant], to [], Block, Data, Session, latched false,
        { envelope: Always, transforms: Video };
    /// Where the robot's links are.
    ROBOT_TF / RobotTransforms: crate::FrameTransforms = "robot/tf" as "foxglove.FrameTransforms",
        by [Panda], to [], Block, Data, Session, latched false,
        { envelope: Always, transforms: Robot };
    /// The robot in 3D.
    ROBOT_3D / RobotScene: crate::SceneUpdate = "robot/3d" as "foxglove.SceneUpdate",
        by [Panda], to [], Block, Data, Session, latched false,
        { envelope: Always, deletions: Robot, entities: Robot };
    /// The scene's objects in 3D.
    SCENE_3D / ObjectScene: crate::SceneUpdate = "scene/3d" as "foxglove.SceneUpdate",
        by [Scene], to [], Block, Data, Session, latched false,
        { envelope: Always, deletions: Always, entities: Always };
    /// The hands and the pointing ray in 3D.
    HAND_3D / RayScene: crate::SceneUpdate = "hand/3d" as "foxglove.SceneUpdate",
        by [Hand], to [], Block, Data, Session, latched false,
        { envelope: Always, deletions: Hand, entities: Hand };
    /// Every camera's intrinsics and pose, latched for late joiners.
    CALIBRATION / Calibration: crate::Calibration = "calibration" as "deixis.Calibration",
        by [Participant, FakeSensors], to [Hand, Scene], Block, Data, Session, latched true,
        { envelope: Always, cameras: Always };
    /// The hands in 3D, triangulated.
    HAND_STATE / HandState: crate::HandState = "hand/state" as "deixis.HandState",
        by [Hand, FakeSensors], to [Planner], Block, Data, Session, latched false,
        { envelope: Always, frame_stamp_ns: Hand, hands: Hand };
    /// A recognised gesture.
    HAND_GESTURE / Gesture: crate::Gesture = "hand/gesture" as "deixis.Gesture",
        by [Hand, FakeSensors], to [Planner, Participant, Responder], Block, Data, Session, latched false,
        { envelope: Always, handedness: Hand, label: Hand, confidence: Hand, start_ns: Hand,
          end_ns: Hand, size_m: Hand };
    /// The steadied pointing ray.
    HAND_RAY / PointingRay: crate::PointingRay = "hand/ray" as "deixis.PointingRay",
        by [Hand], to [Planner], Block, Data, Session, latched false,
        { envelope: Always, frame_stamp_ns: Hand, handedness: Hand, origin_base_m: Hand,
          direction_base: Hand, angular_std_rad: Hand };
    /// The objects the scene agent sees.
    SCENE_OBJECTS / SceneObjects: crate::SceneObjects = "scene/objects" as "deixis.SceneObjects",
        by [Scene], to [Planner], Block, Data, Session, latched false,
        { envelope: Always, frame_stamp_ns: Always, objects: Always };
    /// Labels from a lab's own object detector, an outside client: no deixis agent
    /// publishes it, and a secured lab's access control grants it to none.
    DETECTOR_OBJECTS / DetectedObjects: crate::SceneObjects = "detector/objects" as "deixis.SceneObjects",
        by [], to [Scene], Block, Data, Session, latched false,
        { envelope: Always, frame_stamp_ns: Always, objects: Always };
    /// Recognised words.
    SPEECH_WORDS / SpeechWords: crate::SpeechWords = "speech/words" as "deixis.SpeechWords",
        by [Participant, FakeSensors, Speech], to [Planner, Participant, Responder], Block, Data, Session, latched false,
        { envelope: Always, utterance: Transcript, words: Transcript, text: Transcript,
          is_final: Transcript };
    /// A microphone's sound (one stream per microphone).
    AUDIO(family) / AudioChunk: crate::AudioChunk = "audio/*" as "deixis.AudioChunk",
        by [Participant, Mic], to [Speech], Block, Data, Session, latched false,
        { envelope: Always, stamp_ns: Audio, sample_rate_hz: Audio, channels: Audio, data: Audio };
    /// One transcription: the words and the audio they came from.
    ASR_EXCHANGE / AsrExchange: crate::AsrExchange = "asr/exchange" as "deixis.AsrExchange",
        by [Speech], to [], Block, Data, Session, latched false,
        { envelope: Always, endpoint: Transcript, model: Transcript, audio_hash: Transcript,
          utterance_start_ns: Transcript, words: Transcript };
    /// What the planner was asked: the instruction quotes the participant.
    PLAN_REQUEST / PlanRequest: crate::PlanRequest = "plan/request" as "deixis.PlanRequest",
        by [Planner], to [], Block, Data, Session, latched false,
        { envelope: Always, trial: Transcript, instruction: Transcript, gesture: Transcript,
          scene_labels: Transcript };
    /// The program the planner wrote; a written program and its detail can quote the
    /// instruction.
    PLAN_PROGRAM / PlanProgram: crate::PlanProgram = "plan/program" as "deixis.PlanProgram",
        by [Planner], to [Participant, Responder], Block, Data, Session, latched false,
        { envelope: Always, trial: Always, planner: Always, program: Transcript,
          failure: Always, detail: Transcript };
    /// One LLM call: its prompt quotes the instruction.
    LLM_EXCHANGE / LlmExchange: crate::LlmExchange = "llm/exchange" as "deixis.LlmExchange",
        by [Planner], to [], Block, Data, Session, latched false,
        { envelope: Always, endpoint: Transcript, model: Transcript, parameters: Transcript,
          prompt: Transcript, request_hash: Transcript, response: Transcript, error: Transcript,
          latency_ms: Transcript };
    /// A motion primitive for the robot; `say` is words for the person, which can quote what
    /// they said (the planner's "I heard ... but"), so a command needs transcript consent too.
    ROBOT_COMMAND / RobotCommand: crate::RobotCommand = "robot/command" as "deixis.RobotCommand",
        by [Planner], to [Panda, Participant, Responder], Block, RealTime, Session, latched false,
        { envelope: Always, command_id: Robot, primitive: Robot & Transcript };
    /// How a command ended.
    ROBOT_RESULT / RobotResult: crate::RobotResult = "robot/result" as "deixis.RobotResult",
        by [Panda], to [Planner, Participant, Responder], Block, RealTime, Session, latched false,
        { envelope: Always, command_id: Robot, ok: Robot, failure: Robot, detail: Robot };
    /// The robot's joints, gripper and what it holds.
    ROBOT_STATE / RobotState: crate::RobotState = "robot/state" as "deixis.RobotState",
        by [Panda], to [Participant, Responder, Scene], Block, Data, Session, latched false,
        { envelope: Always, joint_pos_rad: Robot, tcp_pos_base_m: Robot,
          tcp_rot_base_xyzw: Robot, gripper_width_m: Robot, held_object: Robot,
          active_command: Robot };
    /// What the robot says; its text can quote what the participant said.
    ROBOT_SAY / RobotSay: crate::RobotSay = "robot/say" as "deixis.RobotSay",
        by [Panda], to [Participant, Responder], Block, Data, Session, latched false,
        { envelope: Always, kind: Robot, text: Transcript };
    /// The participant's yes or no.
    PARTICIPANT_ANSWER / ParticipantAnswer: crate::ParticipantAnswer = "participant/answer" as "deixis.ParticipantAnswer",
        by [Participant, Responder], to [Planner], Block, Data, Session, latched false,
        { envelope: Always, answer: Always, counterfactual: Always };
    /// A trial's start and end; `said` is what the participant said.
    STUDY_TRIAL / StudyTrial: crate::StudyTrial = "study/trial" as "deixis.StudyTrial",
        by [Participant, Responder], to [Experimenter], Block, Data, Session, latched false,
        { envelope: Always, trial: Always, task: Always, condition: Always, phase: Always,
          target: Always, target_index: Always, attempt: Always, said: Transcript,
          planning_ok: Always, execution_ok: Always, failure: Always };
    /// The experimenter's foot pedal: the next trial.
    STUDY_PEDAL / Pedal: crate::Pedal = "study/pedal" as "deixis.Pedal",
        by [Experimenter], to [Participant], Block, Data, Session, latched false,
        { envelope: Always, by: Always };
    /// A supervisor's agents starting, exiting, restarting (one stream per host).
    LAB_AGENT(family) / LabAgent: crate::LabAgent = "lab/*/agent" as "deixis.LabAgent",
        by [Supervisor], to [], Block, Data, Lab, latched false,
        { envelope: Always, host: Never, agent: Never, kind: Never, change: Never, pid: Never,
          exit_code: Never, signal: Never, restarts: Never, backoff_ms: Never };
    /// A host's clock against the recorder's (one stream per host).
    LAB_CLOCK(family) / ClockSample: crate::ClockSample = "lab/*/clock" as "deixis.ClockSample",
        by [Recorder], to [], Block, Data, Lab, latched false,
        { envelope: Always, host: Never, offset_ns: Never, rtt_ns: Never, over_bound: Never };
    /// The recorded trial markers, fed by replay to the responder.
    RECORDED_TRIALS / RecordedTrial: crate::StudyTrial = "recorded/study/trial" as "deixis.StudyTrial",
        by [], to [Responder], Block, Data, Replay, latched false,
        { envelope: Always, trial: Never, task: Never, condition: Never, phase: Never,
          target: Never, target_index: Never, attempt: Never, said: Never,
          planning_ok: Never, execution_ok: Never, failure: Never };
}

/// The streams a kind produces, as patterns, in table order.
pub fn produced_by(kind: AgentKind) -> Vec<&'static str> {
    SPECS
        .iter()
        .filter(|s| s.produced_by(kind))
        .map(|s| s.pattern)
        .collect()
}

/// The streams a kind consumes, as patterns, in table order.
pub fn consumed_by(kind: AgentKind) -> Vec<&'static str> {
    SPECS
        .iter()
        .filter(|s| s.consumed_by(kind))
        .map(|s| s.pattern)
        .collect()
}

/// The row of a session-relative stream (`camera/0/rgb`), if the table has one.
pub fn spec_of(stream: &str) -> Option<&'static StreamSpec> {
    EventKind::of_stream(stream).map(EventKind::spec)
}

/// README's table of streams, made from the table (a test keeps README's copy current).
pub fn markdown_table() -> String {
    let names = |kinds: &[AgentKind]| {
        if kinds.is_empty() {
            "-".to_string()
        } else {
            kinds
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    let mut out = String::from(
        "| stream | schema | produced by | consumed by | consent | qos |\n\
         | --- | --- | --- | --- | --- | --- |\n",
    );
    for spec in SPECS {
        // The fields grouped by the classes they need, in order of first appearance.
        let mut groups: Vec<(&[Consent], Vec<&str>)> = Vec::new();
        for (name, classes) in spec.fields.iter().filter(|(n, _)| *n != "envelope") {
            match groups.iter_mut().find(|(c, _)| c == classes) {
                Some((_, names)) => names.push(name),
                None => groups.push((classes, vec![name])),
            }
        }
        groups.sort_by(|a, b| a.0.cmp(b.0));
        let label = |classes: &[Consent]| {
            classes
                .iter()
                .map(|c| c.name())
                .collect::<Vec<_>>()
                .join(" & ")
        };
        let consent = if groups.len() == 1 {
            label(groups[0].0)
        } else {
            groups
                .iter()
                .map(|(classes, names)| format!("{}: {}", label(classes), names.join(", ")))
                .collect::<Vec<_>>()
                .join("; ")
        };
        let mut qos = vec![match spec.congestion {
            Congestion::Drop => "drop",
            Congestion::Block => "block",
        }];
        if spec.priority == Priority::RealTime {
            qos.push("real-time");
        }
        if spec.latched {
            qos.push("latched");
        }
        match spec.scope {
            Scope::Session => {}
            Scope::Lab => qos.push("the lab's own"),
            Scope::Replay => qos.push("replay only"),
        }
        let _ = writeln!(
            out,
            "| `{}` | {} | {} | {} | {} | {} |",
            spec.pattern,
            spec.schema,
            names(spec.producers),
            names(spec.consumers),
            consent,
            qos.join(", ")
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::streams;

    #[test]
    fn every_field_of_every_stream_has_a_consent_class() {
        // The JSON Schema's top-level properties are the type's fields: a field added to a
        // type without a class in the table fails here (and a class for a field that is gone).
        for spec in SPECS {
            let schema = spec.kind.json_schema();
            let mut fields: Vec<&str> = schema["properties"]
                .as_object()
                .unwrap_or_else(|| panic!("{}: no properties", spec.pattern))
                .keys()
                .map(String::as_str)
                .collect();
            fields.sort_unstable();
            let mut classed: Vec<&str> = spec.fields.iter().map(|(name, _)| *name).collect();
            classed.sort_unstable();
            assert_eq!(
                fields, classed,
                "{}: fields against their classes",
                spec.pattern
            );
            assert_eq!(spec.field_classes("envelope"), Some(&[Consent::Always][..]));
        }
    }

    #[test]
    fn the_labs_own_and_replays_streams_are_never_released() {
        // A lab's own stream (a supervisor's report, a clock) or replay's feed never leaves:
        // every field of it is classed never, so the release has no field of it to keep.
        for spec in SPECS.iter().filter(|s| s.scope != Scope::Session) {
            for (field, classes) in spec.fields {
                if *field != "envelope" {
                    assert_eq!(classes, &[Consent::Never], "{}.{field}", spec.pattern);
                }
            }
        }
    }

    #[test]
    fn the_table_is_indexed_by_kind_and_its_patterns_are_distinct() {
        for (i, spec) in SPECS.iter().enumerate() {
            assert_eq!(spec.kind as usize, i);
        }
        let mut patterns: Vec<_> = SPECS.iter().map(|s| s.pattern).collect();
        patterns.sort_unstable();
        let before = patterns.len();
        patterns.dedup();
        assert_eq!(before, patterns.len());
    }

    #[test]
    fn only_frames_drop_and_only_commands_and_results_jump_the_queue() {
        for spec in SPECS {
            assert_eq!(
                spec.congestion == Congestion::Drop,
                spec.kind.is_image(),
                "{}",
                spec.pattern
            );
        }
        assert_eq!(streams::ROBOT_COMMAND.spec().priority, Priority::RealTime);
        assert_eq!(streams::ROBOT_RESULT.spec().priority, Priority::RealTime);
    }

    #[test]
    fn every_consumed_session_stream_has_a_producer_or_says_who_publishes_it() {
        for spec in SPECS {
            let outside = spec.kind == EventKind::DetectedObjects || spec.scope == Scope::Replay;
            if !spec.consumers.is_empty() && !outside {
                assert!(
                    !spec.producers.is_empty(),
                    "{}: nobody produces it",
                    spec.pattern
                );
            }
        }
    }

    #[test]
    fn families_fill_and_read_their_id() {
        let topic = streams::CAMERA_RGB.of(2);
        assert_eq!(topic.name(), "camera/2/rgb");
        assert_eq!(streams::CAMERA_RGB.id_of("camera/2/rgb"), Some("2"));
        assert_eq!(streams::CAMERA_RGB.id_of("camera/2/depth"), None);
        assert_eq!(streams::CAMERA_RGB.id_of("camera/2/3/rgb"), None);
        assert_eq!(streams::CAMERA_RGB.id_of("camera//rgb"), None);
        assert_eq!(streams::AUDIO.of("mic0").name(), "audio/mic0");
        assert_eq!(streams::LAB_CLOCK.id_of("lab/rig1/clock"), Some("rig1"));
        assert!(streams::CAMERA_RGB.spec().is_family());
        assert!(!streams::ROBOT_STATE.spec().is_family());
        assert!(streams::ROBOT_STATE.is("robot/state"));
    }

    #[test]
    fn the_markdown_table_has_a_row_per_stream() {
        let table = markdown_table();
        assert_eq!(table.lines().count(), SPECS.len() + 2);
        assert!(table.contains(
            "| `study/trial` | deixis.StudyTrial | participant, responder | experimenter | transcript: said; always: trial,"
        ));
    }
}
