//! The simulated participant: runs the protocol, speaks (with ASR errors), moves and points
//! with a person-specific error, is seen by three calibrated RGB-D cameras, and answers the
//! robot's confirmation questions from the trial's ground truth.
//!
//! This file is the protocol's state machine (trials, timeouts, answers, the trial markers);
//! [`pose`] moves the person and renders what the cameras see, [`speech`] words the
//! instruction, and [`outcome`] tells what became of a request.

mod outcome;
mod pose;
mod speech;

pub use outcome::{pointed_at, Outcome};
use pose::same_joints;
pub use pose::{static_bodies, target_position};
use speech::CONFUSIONS;

use deixis_panda::kinematics::{forward, Joints, READY};
use deixis_panda::world::World;
use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::{streams, EventKind};
use deixis_schemas::{
    Answer, Calibration, Condition, Envelope, ParticipantAnswer, RobotSay, RobotState, SayKind,
    SpeechWords, StudyTrial, Target, TrialPhase, Word,
};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::Rng;

use crate::camera::{Body, Camera, Renderer};
use crate::failure::TrialWatch;
use crate::hand::{gaussian, DetectorModel};
use crate::scene::Scene;
use crate::voice::{Microphone, Voice, MIC_ID};

/// Version of the participant's behaviour, part of its build id. 3: with a voice, answers
/// are said aloud too. 4: trial markers carry what was said and why a trial failed.
pub const COMPONENT_VERSION: u32 = 4;

/// Who the participant is: drawn once per participant from the study seed.
#[derive(Clone, Debug, PartialEq)]
pub struct Person {
    /// Pseudonym (`P03`).
    pub pseudonym: String,
    /// Native English speaker.
    pub native: bool,
    /// Pointing error (standard deviation of the ray's angle), radians, late in the session.
    pub pointing_std_rad: f64,
    /// A vague pointer points roughly and relies on language.
    pub vague: bool,
    /// Lacks the words for specialised tools: says an object's `vague_description`.
    pub lacks_tool_names: bool,
}

/// What makes naming a target in words alone hard (the paper's language-only difficulty:
/// naming the exact row and column of one of 64 drawers). All zero: exact language.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LanguageModel {
    /// Probability that a person miscounts a drawer's row or column by one when first naming it.
    pub miscount_rate: f64,
    /// Probability that, told the robot picked the wrong drawer, they recount it right for the
    /// next trial (otherwise they say the same row and column again).
    pub recount_fix: f64,
}

/// The protocol and the rates to reproduce.
#[derive(Clone, Debug, PartialEq)]
pub struct Protocol {
    /// Condition of this session.
    pub condition: Condition,
    /// Targets, in order.
    pub targets: Vec<Target>,
    /// Trials per target at most.
    pub max_trials: u32,
    /// Probability that an instruction is misrecognised, native speakers.
    pub asr_error_native: f64,
    /// Same, non-native speakers.
    pub asr_error_non_native: f64,
    /// Camera frame rate, Hz.
    pub rate_hz: f64,
    /// How long the participant waits for the robot's question before the trial ends, s.
    pub response_timeout_s: f64,
    /// The detector's noise and failure model.
    pub detector: DetectorModel,
    /// Miscounting, in condition M.
    pub language: LanguageModel,
}

impl Protocol {
    /// One pointing trial (condition N) at `target` with a perfect recogniser: the fixture of
    /// grounding tests and benchmarks.
    pub fn pointing_at(target: Target, response_timeout_s: f64) -> Self {
        Self {
            condition: Condition::N,
            targets: vec![target],
            max_trials: 1,
            asr_error_native: 0.0,
            asr_error_non_native: 0.0,
            rate_hz: 15.0,
            response_timeout_s,
            detector: DetectorModel::default(),
            language: LanguageModel::default(),
        }
    }
}

impl Person {
    /// A native speaker who points steadily (2 degrees).
    pub fn steady(pseudonym: &str) -> Self {
        Self {
            pseudonym: pseudonym.into(),
            native: true,
            pointing_std_rad: 0.02,
            vague: false,
            lacks_tool_names: false,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Idle,
    Instructing,
    Waiting,
    Done,
}

const TIMER_FRAME: u64 = 1;
const TIMER_TRIAL: u64 = 2;
const TIMER_SPEECH_END: u64 = 4;
const TIMER_AUDIO: u64 = 5;
/// How long after the end of speech a recogniser on the microphone reports its words: the
/// speech agent's endpointer waits for 0.6 s of silence, and audio comes in 100 ms chunks.
const ENDPOINT_DELAY_NS: u64 = 700_000_000;
/// How long after the robot's question the person starts to say their answer aloud.
const ANSWER_REACTION_NS: u64 = 400_000_000;
/// Trial timeouts carry their trial's number above this, so a stale one is ignored.
const TIMER_TIMEOUT_BASE: u64 = 1 << 32;
/// The person waits at most this long after the instruction, however busy the robot is.
const MAX_TRIAL_WAIT_NS: u64 = 40_000_000_000;
/// After the robot reports the goal's result, the trial ends this much later.
const END_AFTER_RESULT_NS: u64 = 500_000_000;
const SKIN: [u8; 3] = [224, 172, 140];
const SLEEVE: [u8; 3] = [60, 90, 150];

/// The participant agent.
pub struct Participant {
    id: String,
    scene: Scene,
    world: World,
    person: Person,
    protocol: Protocol,
    cameras: Vec<Renderer>,
    statics: Vec<Body>,
    robot_q: Joints,
    robot_gripper: f64,
    target_index: usize,
    attempt: u32,
    /// The row and column the person believes the current drawer target is at (condition M).
    counted: Option<(u32, u32)>,
    trial: u64,
    utterance: u64,
    phase: Phase,
    trial_start_ns: u64,
    aim: Vector3<f64>,
    /// The hand's forward axis while pointing, turned so that the index finger's ray (PIP to
    /// tip, what a detector sees) passes through `aim`, as a person sights along the finger.
    point_axes: (Vector3<f64>, Vector3<f64>),
    robot_tcp: Option<(Vector3<f64>, Vector3<f64>)>,
    robot_static_q: Option<Joints>,
    robot_moved_ns: u64,
    /// When the robot last said something.
    robot_said_ns: u64,
    /// When this trial's instruction ended.
    speech_end_ns: u64,
    /// The recogniser's next words and when it reports them, ns.
    pending_words: Option<(SpeechWords, u64)>,
    answered: Option<Answer>,
    /// The command that carries out the goal after a "yes", and how it went.
    outcome: Outcome,
    /// What the parts reported in this trial, for its failure cause.
    watch: TrialWatch,
    /// This trial's instruction as meant, before any mishearing.
    said: Option<String>,
    /// The answer was no, to a target the robot showed (`true`) or to nothing the person
    /// could tell (`false`).
    answer_no: Option<bool>,
    frame_period_ns: u64,
    /// How long after its start the first trial opens.
    first_trial_after_ns: u64,
    /// Trials open on the experimenter's foot pedal (`study/pedal`), not on a timer.
    pedal: bool,
    /// Heard on a microphone too ([`Participant::with_voice`]): the voice, then the
    /// microphone once the session has started.
    voice: Option<Voice>,
    /// The cameras' H.264 encoders (`None`: raw RGB frames).
    video: Option<deixis_video::VideoPublisher>,
    rvl_depth: bool,
    mic: Option<Microphone>,
}

impl Participant {
    /// One pointing trial in the fetch-tools scene: a steady native speaker (P01) points at
    /// the object `id` and the trial ends `response_timeout_s` after the instruction; the study
    /// rig renders at `width` x `height`. The fixture of grounding tests and benchmarks; `None`
    /// when the scene has no such object.
    pub fn pointing_trial(
        id: &str,
        width: u32,
        height: u32,
        response_timeout_s: f64,
    ) -> Option<Self> {
        let scene = Scene::built_in("fetch_tools")?;
        let object = scene.objects.iter().find(|o| o.id == id)?;
        let target = Target::Object {
            id: object.id.clone(),
            label: object.label.clone(),
        };
        Some(Self::new(
            scene,
            Person::steady("P01"),
            Protocol::pointing_at(target, response_timeout_s),
            Camera::study_rig(width, height),
        ))
    }

    /// A participant in a scene, seen by cameras.
    pub fn new(scene: Scene, person: Person, protocol: Protocol, cameras: Vec<Camera>) -> Self {
        let world = scene.world();
        let statics = static_bodies(&scene, &world);
        let renderers = cameras
            .into_iter()
            .map(|c| Renderer::new(c, &statics))
            .collect();
        let frame_period_ns = (1e9 / protocol.rate_hz).round() as u64;
        let mut participant = Self {
            id: "participant".into(),
            scene,
            world,
            person,
            protocol,
            cameras: renderers,
            statics,
            robot_q: READY,
            robot_gripper: 0.08,
            target_index: 0,
            attempt: 0,
            counted: None,
            trial: 0,
            utterance: 0,
            phase: Phase::Idle,
            trial_start_ns: 0,
            aim: Vector3::zeros(),
            point_axes: (-Vector3::z(), Vector3::x()),
            robot_tcp: None,
            robot_static_q: None,
            robot_moved_ns: 0,
            robot_said_ns: 0,
            speech_end_ns: 0,
            pending_words: None,
            answered: None,
            outcome: Outcome::default(),
            watch: TrialWatch::new(),
            said: None,
            answer_no: None,
            frame_period_ns,
            first_trial_after_ns: 1_000_000_000,
            pedal: false,
            voice: None,
            video: None,
            rvl_depth: false,
            mic: None,
        };
        participant.refresh_static(true);
        participant
    }

    /// Opens the first trial this long after the start (1 s by default). A live session gives
    /// the other agents time to join, as an experimenter waits before the first instruction.
    pub fn with_first_trial_after_ns(mut self, ns: u64) -> Self {
        self.first_trial_after_ns = ns;
        self
    }

    /// Opens each trial when the experimenter presses the foot pedal (`deixis session trial`
    /// publishes `study/pedal`), as in the paper's study, instead of on its own timer.
    pub fn with_pedal(mut self) -> Self {
        self.pedal = true;
        self
    }

    /// Speaks each instruction aloud as well, in `voice` (espeak-ng), on a microphone that
    /// hears the room's noise from the session's start (`audio/mic0`): what a re-run through
    /// a speech recogniser listens to. The simulated recogniser's `speech/words` stay.
    pub fn with_voice(mut self, voice: Voice) -> Self {
        self.voice = Some(voice);
        self
    }

    /// Its cameras' RGB as H.264 video on `camera/<id>/video` (deixis-video) instead of raw
    /// frames on `camera/<id>/rgb`.
    pub fn with_video(mut self, settings: deixis_video::H264Settings) -> Self {
        self.video = Some(deixis_video::VideoPublisher::new(settings));
        self
    }

    /// Its cameras' depth as lossless RVL on `camera/<id>/compressed_depth` (deixis-video)
    /// instead of raw `16UC1` frames on `camera/<id>/depth`.
    pub fn with_rvl_depth(mut self) -> Self {
        self.rvl_depth = true;
        self
    }

    fn target(&self) -> &Target {
        &self.protocol.targets[self.target_index]
    }

    fn start_trial(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let now = ctx.now_ns();
        self.trial_start_ns = now;
        self.phase = Phase::Instructing;
        self.answered = None;
        self.outcome = Outcome::default();
        self.watch = TrialWatch::new();
        self.answer_no = None;
        let target = self.target().clone();
        let truth =
            target_position(&self.world, &target).unwrap_or_else(|| Vector3::new(0.5, 0.0, 0.0));
        // Sight the target along the finger, then turn the hand about the wrist by the
        // person's error (larger early in the session and for vague pointers): the finger's
        // ray misses by that angle, whatever the target's distance or the surface's slant.
        self.aim = truth;
        let (forward, normal) = self.sighted_axes();
        let early = 1.0 + 0.5 * (-(self.trial as f64) / 6.0).exp();
        let std = self.person.pointing_std_rad * early * if self.person.vague { 3.0 } else { 1.0 };
        let (a, b): (f64, f64) = (gaussian(ctx.rng()) * std, gaussian(ctx.rng()) * std);
        let side = forward.cross(&Vector3::z());
        let side = if side.norm() < 1e-6 {
            Vector3::y()
        } else {
            side.normalize()
        };
        let down = side.cross(&forward).normalize();
        let error = Rotation3::from_axis_angle(&Unit::new_normalize(down), a)
            * Rotation3::from_axis_angle(&Unit::new_normalize(side), b);
        self.point_axes = ((error * forward).normalize(), (error * normal).normalize());
        if let (Condition::M, Target::Drawer { row, col }) = (self.protocol.condition, &target) {
            self.count_drawer(*row, *col, ctx);
        }
        // Speech: the words, with a mishearing at the speaker's rate.
        let mut words = self.instruction();
        self.said = Some(words.join(" "));
        let mut marker = self.trial_marker(target, TrialPhase::Start, None);
        marker.said.clone_from(&self.said);
        ctx.publish(streams::STUDY_TRIAL, marker);
        let start = now + 500_000_000;
        // Heard on the microphone too: said as meant (a recogniser may mishear it); when it
        // ends there is when the words end.
        let spoken_until = match &mut self.mic {
            Some(mic) => Some(mic.say(&words.join(" "), start).map_err(|e| {
                ComponentError::new(&self.id, format!("trial {}: {e}", self.trial))
            })?),
            None => None,
        };
        let rate = if self.person.native {
            self.protocol.asr_error_native
        } else {
            self.protocol.asr_error_non_native
        };
        let misheard = ctx.rng().gen_range(0.0..1.0) < rate;
        let pick: usize = ctx.rng().gen_range(0..words.len().max(1));
        // The word the recogniser got wrong, which is the one it is unsure of.
        let mut swapped = None;
        if misheard {
            let swap = words
                .iter()
                .position(|w| CONFUSIONS.iter().any(|(a, _)| a == w))
                .unwrap_or(pick);
            let replacement = CONFUSIONS
                .iter()
                .find(|(a, _)| *a == words[swap])
                .map_or("uh", |(_, b)| *b);
            words[swap] = replacement.to_string();
            swapped = Some(swap);
        }
        // Without a voice, 0.32 s a word; with one, the words share the time it spoke.
        let per_word = spoken_until.map_or(320_000_000_u64, |until| {
            (until - start + 60_000_000) / (words.len().max(1) as u64)
        });
        let timed: Vec<Word> = words
            .iter()
            .enumerate()
            .map(|(i, w)| Word {
                text: w.clone(),
                start_ns: start + i as u64 * per_word,
                end_ns: start + i as u64 * per_word + per_word - 60_000_000,
                confidence: if swapped == Some(i) { 0.55 } else { 0.93 },
            })
            .collect();
        let end = timed.last().map_or(start, |w| w.end_ns);
        self.utterance += 1;
        // The recogniser reports when the utterance ends.
        let text = words.join(" ");
        let words = SpeechWords {
            envelope: Envelope::default(),
            utterance: self.utterance,
            words: timed,
            text,
            is_final: true,
        };
        // The recogniser reports when the utterance ends; one listening to the microphone, once
        // its endpointer has heard 0.6 s of silence after it (in 100 ms chunks): about when
        // a real recogniser re-run on the recorded audio reports.
        let reported = spoken_until.map_or(end, |until| until + ENDPOINT_DELAY_NS);
        self.pending_words = Some((words, reported));
        ctx.set_timer(reported, TIMER_SPEECH_END);
        self.speech_end_ns = end;
        ctx.set_timer(
            end.max(now + 4_200_000_000) + self.wait_ns(),
            TIMER_TIMEOUT_BASE + self.trial,
        );
        Ok(())
    }

    fn wait_ns(&self) -> u64 {
        (self.protocol.response_timeout_s * 1e9) as u64
    }

    /// A trial's timeout: the person waits while the robot is at work (it moved or spoke
    /// within the response timeout), up to [`MAX_TRIAL_WAIT_NS`] after the instruction; the
    /// trial ends once the robot has reported the goal's result, or has been idle that long
    /// (without a robot, the response timeout after the instruction).
    fn timeout(&mut self, ctx: &mut Context<'_>) {
        let now = ctx.now_ns();
        let done = self.outcome.finished();
        let busy_until = self.robot_moved_ns.max(self.robot_said_ns) + self.wait_ns();
        let cap = self.speech_end_ns + MAX_TRIAL_WAIT_NS;
        if !done && now < busy_until && now < cap {
            ctx.set_timer(busy_until.min(cap), TIMER_TIMEOUT_BASE + self.trial);
        } else {
            self.end_trial(ctx);
        }
    }

    fn trial_marker(
        &self,
        target: Target,
        phase: TrialPhase,
        planning_ok: Option<bool>,
    ) -> StudyTrial {
        StudyTrial {
            envelope: Envelope::default(),
            trial: self.trial,
            task: self.scene.task.name().into(),
            condition: self.protocol.condition,
            target_index: self.target_index as u32,
            attempt: self.attempt,
            target,
            phase,
            planning_ok,
            execution_ok: None,
            said: None,
            failure: None,
        }
    }

    /// Where the person believes the drawer at (`row`, `col`) is: on its first trial,
    /// miscounted by one row or column at the model's rate; on a retry after a miscount,
    /// recounted right at the model's rate, or else the same again.
    fn count_drawer(&mut self, row: u32, col: u32, ctx: &mut Context<'_>) {
        let model = self.protocol.language;
        let truth = (row, col);
        self.counted = match self.counted {
            Some(counted) if self.attempt > 0 => {
                if counted != truth && chance(ctx, model.recount_fix) {
                    Some(truth)
                } else {
                    Some(counted)
                }
            }
            _ if chance(ctx, model.miscount_rate) => {
                let along_row = ctx.rng().gen_range(0.0..1.0) < 0.5;
                let up = ctx.rng().gen_range(0.0..1.0) < 0.5;
                // Rows and columns are 0 to 7: at an edge the miscount goes inwards.
                let off = |v: u32| match (up, v) {
                    (_, 0) => 1,
                    (_, 7) => 6,
                    (true, v) => v + 1,
                    (false, v) => v - 1,
                };
                Some(if along_row {
                    (off(row), col)
                } else {
                    (row, off(col))
                })
            }
            _ => Some(truth),
        };
    }

    fn end_trial(&mut self, ctx: &mut Context<'_>) {
        let planning_ok = self.answered.map(|a| a == Answer::Yes);
        let mut marker = self.trial_marker(self.target().clone(), TrialPhase::End, planning_ok);
        marker.execution_ok = self.outcome.execution_ok();
        marker.failure = self.watch.failure(
            planning_ok == Some(true),
            marker.execution_ok == Some(true),
            self.said.as_deref(),
            self.protocol.condition == Condition::N,
            self.answer_no,
        );
        ctx.publish(streams::STUDY_TRIAL, marker);
        self.trial += 1;
        if planning_ok == Some(true) || self.attempt + 1 >= self.protocol.max_trials {
            self.target_index += 1;
            self.attempt = 0;
        } else {
            self.attempt += 1;
        }
        if self.target_index >= self.protocol.targets.len() {
            self.phase = Phase::Done;
        } else {
            self.phase = Phase::Idle;
            if !self.pedal {
                ctx.set_timer(ctx.now_ns() + 1_000_000_000, TIMER_TRIAL);
            }
        }
    }
}

/// True with probability `p`; draws from the RNG only when `p` is strictly between 0 and 1, so
/// a model with the rate at 0 leaves the session's random draws as they were.
fn chance(ctx: &mut Context<'_>, p: f64) -> bool {
    p >= 1.0 || (p > 0.0 && ctx.rng().gen_range(0.0..1.0) < p)
}

impl Component for Participant {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self) -> String {
        format!(
            "deixis-participant/{}+c{COMPONENT_VERSION}",
            env!("CARGO_PKG_VERSION")
        )
    }

    fn subscriptions(&self) -> Vec<String> {
        let mut streams = vec![
            streams::ROBOT_STATE.subscription(),
            streams::ROBOT_SAY.subscription(),
            streams::ROBOT_COMMAND.subscription(),
            streams::ROBOT_RESULT.subscription(),
            streams::SPEECH_WORDS.subscription(),
            streams::PLAN_PROGRAM.subscription(),
            streams::HAND_GESTURE.subscription(),
        ];
        if self.pedal {
            streams.push(streams::STUDY_PEDAL.subscription());
        }
        streams
    }

    fn start(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let calibration = Calibration {
            envelope: Envelope::default(),
            cameras: self
                .cameras
                .iter()
                .map(|r| r.camera().calibration())
                .collect(),
        };
        ctx.publish(streams::CALIBRATION, calibration);
        if self.protocol.targets.is_empty() {
            self.phase = Phase::Done;
            return Ok(());
        }
        if !self.pedal {
            ctx.set_timer(ctx.now_ns() + self.first_trial_after_ns, TIMER_TRIAL);
        }
        ctx.set_timer(ctx.now_ns() + self.frame_period_ns, TIMER_FRAME);
        if let Some(voice) = self.voice.clone() {
            let mic = Microphone::new(voice, ctx.now_ns());
            ctx.set_timer(mic.next_due_ns(), TIMER_AUDIO);
            self.mic = Some(mic);
        }
        Ok(())
    }

    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        self.watch.observe(input);
        let kind = input.kind();
        if kind == Some(EventKind::Pedal) {
            if self.pedal && self.phase == Phase::Idle {
                self.start_trial(ctx)?;
            }
        } else if kind == Some(EventKind::RobotState) {
            let s: RobotState = input.decode().map_err(|e| {
                ComponentError::new(
                    &self.id,
                    format!("{} message {}: {e}", input.stream, input.envelope.seq),
                )
            })?;
            if s.joint_pos_rad.iter().all(|v| v.is_finite()) {
                if !same_joints(&s.joint_pos_rad, &self.robot_q) {
                    self.robot_moved_ns = ctx.now_ns();
                }
                self.robot_q = s.joint_pos_rad;
                self.robot_gripper = s.gripper_width_m;
                let f = forward(&self.robot_q).tcp;
                self.robot_tcp = Some((f.translation.vector, f.rotation * Vector3::z()));
            }
        } else if matches!(kind, Some(EventKind::RobotCommand | EventKind::RobotResult)) {
            let was = self.outcome.finished();
            self.outcome.observe(input);
            if !was && self.outcome.finished() && self.phase == Phase::Waiting {
                ctx.set_timer(
                    ctx.now_ns() + END_AFTER_RESULT_NS,
                    TIMER_TIMEOUT_BASE + self.trial,
                );
            }
        } else if kind == Some(EventKind::RobotSay) {
            self.robot_said_ns = ctx.now_ns();
            let say: RobotSay = input.decode().map_err(|e| {
                ComponentError::new(
                    &self.id,
                    format!("{} message {}: {e}", input.stream, input.envelope.seq),
                )
            })?;
            if say.kind == SayKind::Question
                && self.phase == Phase::Waiting
                && self.answered.is_none()
            {
                // The robot points, then asks: answer from the ground truth.
                let pointed = self
                    .robot_tcp
                    .and_then(|(p, z)| pointed_at(&self.world, &p, &z));
                let answer = if pointed.as_ref() == Some(self.target()) {
                    Answer::Yes
                } else {
                    Answer::No
                };
                self.answer_no = (answer == Answer::No).then_some(pointed.is_some());
                self.answered = Some(answer);
                self.outcome.answer(answer);
                ctx.publish(
                    streams::PARTICIPANT_ANSWER,
                    ParticipantAnswer {
                        envelope: Envelope::default(),
                        answer,
                        counterfactual: false,
                    },
                );
                self.say_answer(answer, ctx)?;
            }
        }
        Ok(())
    }

    fn on_timer(&mut self, token: u64, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        match token {
            TIMER_FRAME => {
                self.publish_frames(ctx)?;
                if self.phase != Phase::Done {
                    ctx.set_timer(ctx.now_ns() + self.frame_period_ns, TIMER_FRAME);
                }
            }
            TIMER_TRIAL if self.phase == Phase::Idle => self.start_trial(ctx)?,
            TIMER_AUDIO => {
                if let Some(mic) = &mut self.mic {
                    ctx.publish(streams::AUDIO.of(MIC_ID), mic.chunk());
                    if self.phase != Phase::Done {
                        ctx.set_timer(mic.next_due_ns(), TIMER_AUDIO);
                    }
                }
            }
            TIMER_SPEECH_END => {
                // Each utterance has its own timer: an earlier one's leaves a later one due.
                if let Some((words, _)) =
                    self.pending_words.take_if(|(_, due)| *due <= ctx.now_ns())
                {
                    // The person's own recogniser: heard as published (a bus does not send a
                    // message back to its publisher).
                    self.watch.heard(&words);
                    ctx.publish(streams::SPEECH_WORDS, words);
                }
                if self.phase == Phase::Instructing {
                    self.phase = Phase::Waiting;
                }
            }
            t if t >= TIMER_TIMEOUT_BASE
                && t - TIMER_TIMEOUT_BASE == self.trial
                && (self.phase == Phase::Waiting || self.phase == Phase::Instructing) =>
            {
                self.timeout(ctx);
            }
            _ => {}
        }
        Ok(())
    }

    fn finished(&self) -> bool {
        self.phase == Phase::Done
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With no pointing error, the held hand's index ray (what a detector sees: PIP to tip)
    /// passes through every drawer the person means, near and far; and the error turns the
    /// ray by the angle drawn, whatever the drawer.
    #[test]
    fn the_index_ray_is_sighted_on_the_target() {
        let scene = Scene::built_in("open_drawers").unwrap();
        let target = Target::Drawer { row: 0, col: 0 };
        let mut p = Participant::new(
            scene.clone(),
            Person::steady("P01"),
            Protocol::pointing_at(target, 2.0),
            scene.cameras(320, 240),
        );
        p.phase = Phase::Instructing;
        for (row, col) in [(0, 0), (0, 7), (3, 4), (7, 0), (7, 7)] {
            let truth = target_position(&p.world, &Target::Drawer { row, col }).unwrap();
            p.aim = truth;
            p.point_axes = p.sighted_axes();
            let hand = p.hand_at(2.0);
            let (tip, dir) = hand.pointing_ray();
            let miss = dir.angle(&(truth - tip)).to_degrees();
            assert!(
                miss < 0.01,
                "drawer ({row}, {col}): the ray misses by {miss} deg"
            );
            assert!(
                (truth - tip).norm() > 0.1,
                "the fingertip reaches the drawer"
            );
            // Half a degree of error about an axis across the ray: the ray turns by it.
            let (f, n) = p.point_axes;
            let across = Unit::new_normalize(dir.cross(&Vector3::z()));
            let turn = Rotation3::from_axis_angle(&across, 0.5_f64.to_radians());
            p.point_axes = (turn * f, turn * n);
            let (_, turned) = p.hand_at(2.0).pointing_ray();
            let off = turned.angle(&dir).to_degrees();
            assert!((off - 0.5).abs() < 0.01, "turned by {off} deg");
        }
    }
}
