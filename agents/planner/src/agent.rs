//! The planner agent: turns each final instruction into a program (from its backend), runs
//! it in the sandboxed interpreter against the perception and motion API, and drives the
//! robot through the confirmation protocol.
//!
//! An instruction is planned a moment after the recogniser's final words
//! ([`GROUNDING_DELAY_NS`]), so the pointing hold that goes with it has been seen.
//!
//! Programs block on the robot (a motion's result) and on the person (an answer). The
//! interpreter does not suspend; instead every call's result is journaled, and when the awaited
//! event arrives the program runs again from the top, the journal answering the calls made
//! before. Perception and `say` run once; each blocking call is issued once. Deterministic,
//! and a replay with the same events takes the same path.

use deixis_grounding::referent::Method;
use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::{streams, EventKind};
use deixis_schemas::{
    Answer, Envelope, Gesture, HandState, LlmExchange, ParticipantAnswer, PlanFailure, PlanProgram,
    PlanRequest, PointingRay, Primitive, RobotCommand, RobotResult, SceneObjects, SpeechWords,
};

use crate::perception::{Perception, World};

use crate::lang::{check, parse, parser::Stmt, Host, Interpreter, Limits, Signature, Value};

/// Version of the planner agent's behaviour, part of its build id. 2: a spoken yes or no
/// answers the robot's question, and is never planned as an instruction. 3: why there is no
/// program, or why the program stopped, is typed on `plan/program`. 4: the API has twisting,
/// squeezing, pouring, drawing, doors and turning in place, and the traced and drawn paths.
/// 5: clusters the scene agent could not name are referents only when nothing in view is
/// named; a deictic instruction whose hand was not called pointing is typed as pointing not
/// detected.
pub const COMPONENT_VERSION: u32 = 5;

/// A yes or a no in words, as a recogniser writes it ("Yes.", "no, that's not it", "yeah"):
/// a short utterance (at most four words) that starts with one. Anything else is an
/// instruction.
pub fn spoken_answer(text: &str) -> Option<Answer> {
    const YES: [&str; 9] = [
        "yes", "yeah", "yep", "yup", "correct", "right", "sure", "okay", "ok",
    ];
    const NO: [&str; 4] = ["no", "nope", "nah", "wrong"];
    let words: Vec<String> = text
        .split_whitespace()
        .map(|w| {
            w.trim_matches(|c: char| !c.is_alphanumeric())
                .to_lowercase()
        })
        .filter(|w| !w.is_empty())
        .collect();
    let first = words.first()?;
    if words.len() > 4 {
        None
    } else if YES.contains(&first.as_str()) {
        Some(Answer::Yes)
    } else if NO.contains(&first.as_str()) {
        Some(Answer::No)
    } else {
        None
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Effect {
    Say(String),
    Command(Primitive),
    Ask(String),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Waiting {
    Command(u64),
    Answer,
}

struct JournalHost<'a> {
    perception: Perception<'a>,
    journal: &'a mut Vec<Value>,
    index: usize,
    effects: Vec<Effect>,
    blocked: bool,
    /// A `detect_referred_*` call failed for want of the pointing it needs.
    missed_pointing: bool,
}

/// Time between an instruction's final words and planning, ns.
pub const GROUNDING_DELAY_NS: u64 = 800_000_000;
const TIMER_PLAN: u64 = 1;

/// Motion functions: name, fewest and most arguments.
pub const MOTION: [(&str, usize, usize); 19] = [
    ("say", 1, 1),
    ("ask", 1, 1),
    ("point_at_pos", 1, 1),
    ("open_drawer_at_pos", 1, 1),
    ("move_gripper_to_pos", 1, 1),
    ("pick_up_obj_at_pos", 1, 1),
    ("place_obj_at_pos", 1, 1),
    ("hand_over_at_pos", 1, 1),
    ("open_gripper", 0, 0),
    ("close_gripper", 0, 0),
    ("move_in_direction", 2, 2),
    ("twist_gripper", 1, 1),
    ("squeeze", 0, 0),
    ("pour_into_obj_at_pos", 2, 2),
    ("draw_path", 2, 2),
    ("open_door_at_pos", 1, 1),
    ("rotate_in_place", 1, 1),
    ("stop", 0, 0),
    ("wait", 0, 0),
];

fn pos_arg(args: &[Value], name: &str) -> Result<[f64; 3], String> {
    let pos = args
        .first()
        .and_then(Value::as_vec3)
        .ok_or_else(|| format!("{name} needs a position [x, y, z]"))?;
    // An overflowed coordinate (`1e308 * 10`) is no place, and JSON cannot carry it to the arm.
    if pos.iter().all(|v| v.is_finite()) {
        Ok(pos)
    } else {
        Err(format!("a position that is not finite: {pos:?}"))
    }
}

fn number_arg(args: &[Value], i: usize, what: &str) -> Result<f64, String> {
    args.get(i)
        .and_then(Value::as_f64)
        .filter(|d| d.is_finite())
        .ok_or_else(|| format!("{what} must be a finite number"))
}

/// A path's points moved so the centre of their bounding box is at `at` (x, y); the pen
/// finds the surface, so the points keep their own heights.
fn path_at(args: &[Value]) -> Result<Vec<[f64; 3]>, String> {
    let Some(Value::List(items)) = args.first() else {
        return Err("draw_path needs a list of positions".into());
    };
    if items.is_empty() || items.len() > deixis_panda::sim::MAX_PATH_POINTS {
        return Err(format!(
            "draw_path takes 1 to {} points, not {}",
            deixis_panda::sim::MAX_PATH_POINTS,
            items.len()
        ));
    }
    let points = items
        .iter()
        .map(|v| {
            v.as_vec3()
                .filter(|p| p.iter().all(|c| c.is_finite()))
                .ok_or("draw_path's points must be finite positions [x, y, z]")
        })
        .collect::<Result<Vec<[f64; 3]>, _>>()?;
    let at = pos_arg(&args[1..], "draw_path")?;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &points {
        for i in 0..2 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    let shift = [
        at[0] - f64::midpoint(lo[0], hi[0]),
        at[1] - f64::midpoint(lo[1], hi[1]),
    ];
    Ok(points
        .iter()
        .map(|p| [p[0] + shift[0], p[1] + shift[1], at[2]])
        .collect())
}

/// The robot primitive a motion call asks for: `None` for calls that are not motions (`wait`,
/// perception), an error when the arguments are not what the primitive takes.
pub fn primitive(name: &str, args: &[Value]) -> Result<Option<Primitive>, String> {
    Ok(Some(match name {
        "point_at_pos" => Primitive::PointAtPos {
            pos_m: pos_arg(args, name)?,
        },
        "open_drawer_at_pos" => Primitive::OpenDrawerAtPos {
            pos_m: pos_arg(args, name)?,
        },
        "move_gripper_to_pos" => Primitive::MoveGripperToPos {
            pos_m: pos_arg(args, name)?,
        },
        "pick_up_obj_at_pos" => Primitive::PickUpObjAtPos {
            pos_m: pos_arg(args, name)?,
        },
        "place_obj_at_pos" => Primitive::PlaceObjAtPos {
            pos_m: pos_arg(args, name)?,
        },
        "hand_over_at_pos" => Primitive::HandOverAtPos {
            pos_m: pos_arg(args, name)?,
        },
        "open_gripper" => Primitive::OpenGripper,
        "close_gripper" => Primitive::CloseGripper,
        "stop" => Primitive::Stop,
        "move_in_direction" => Primitive::MoveInDirection {
            direction: pos_arg(args, name)?,
            distance_m: number_arg(args, 1, "distance")?,
        },
        "twist_gripper" => Primitive::TwistGripper {
            angle_rad: number_arg(args, 0, "the angle")?,
        },
        "rotate_in_place" => Primitive::RotateInPlace {
            angle_rad: number_arg(args, 0, "the angle")?,
        },
        "squeeze" => Primitive::Squeeze,
        "pour_into_obj_at_pos" => Primitive::PourIntoObjAtPos {
            pos_m: pos_arg(args, name)?,
            height_m: number_arg(args, 1, "the height")?,
        },
        "draw_path" => Primitive::DrawPath {
            points_m: path_at(args)?,
        },
        "open_door_at_pos" => Primitive::OpenDoorAtPos {
            pos_m: pos_arg(args, name)?,
        },
        _ => return Ok(None),
    }))
}

/// The signature of an API function (motion or perception), if `name` is one.
pub fn api_signature(name: &str) -> Option<Signature> {
    MOTION
        .iter()
        .chain(crate::perception::API.iter())
        .find(|a| a.0 == name)
        .map(|a| Signature {
            min_args: a.1,
            max_args: a.2,
            keywords: Vec::new(),
        })
}

impl Host for JournalHost<'_> {
    fn signature(&self, name: &str) -> Option<Signature> {
        api_signature(name)
    }

    fn call(
        &mut self,
        name: &str,
        args: &[Value],
        _kwargs: &[(String, Value)],
    ) -> Result<Value, String> {
        if self.index < self.journal.len() {
            self.index += 1;
            return Ok(self.journal[self.index - 1].clone());
        }
        let text = |args: &[Value]| match args.first() {
            Some(Value::Str(s)) => Ok(s.clone()),
            Some(other) => Err(format!("needs a string, not a {}", other.type_name())),
            None => Err("needs a string".to_string()),
        };
        if let Some(result) = self.perception.call(name, args) {
            if result.is_err()
                && name.starts_with("detect_referred")
                && !self.perception.pointing_seen(name)
            {
                self.missed_pointing = true;
            }
            let value = result?;
            self.journal.push(value.clone());
            self.index += 1;
            return Ok(value);
        }
        let value = match name {
            "say" => {
                self.effects.push(Effect::Say(text(args)?));
                Value::None
            }
            "ask" => {
                let mut q = text(args)?;
                if !q.trim_end().ends_with('?') {
                    q.push('?');
                }
                self.effects.push(Effect::Ask(q));
                self.blocked = true;
                return Err("waiting for the answer".into());
            }
            _ => {
                let Some(primitive) = primitive(name, args)? else {
                    return Ok(Value::None);
                };
                self.effects.push(Effect::Command(primitive));
                self.blocked = true;
                return Err("waiting for the robot".into());
            }
        };
        self.journal.push(value.clone());
        self.index += 1;
        Ok(value)
    }
}

struct Run {
    program: Vec<Stmt>,
    journal: Vec<Value>,
    waiting: Option<Waiting>,
    words: SpeechWords,
    /// The planner's trial number of the instruction.
    trial: u64,
}

/// Where programs come from.
pub enum Backend {
    /// The deterministic language-only baseline ([`crate::baseline`]).
    LanguageBaseline,
    /// The fixed gesture library ([`crate::rules`]).
    Rules,
    /// An LLM endpoint, asked off the event loop ([`Context::offload`]).
    Llm(std::sync::Arc<crate::llm::Llm>),
    /// Another source (recorded answers): given the request, the program or why not, at once.
    Other(Box<dyn ProgramSource>),
}

/// A source of programs other than the built-in planners.
pub trait ProgramSource: Send {
    /// Name recorded in plan events and build ids (`llm:model`, `recorded`).
    fn name(&self) -> String;
    /// The program for a request; may publish events (an LLM exchange) on `ctx`.
    fn program(&mut self, request: &PlanRequest, ctx: &mut Context<'_>) -> Result<String, String>;
}

impl Backend {
    /// The program of a built-in planner for a request (`None` for other sources).
    pub fn built_in_program(&self, request: &PlanRequest) -> Option<Result<String, String>> {
        match self {
            Self::LanguageBaseline => Some(crate::baseline::program(&request.instruction)),
            Self::Rules => Some(crate::rules::program(
                &request.instruction,
                request.gesture.as_deref(),
            )),
            Self::Llm(_) | Self::Other(_) => None,
        }
    }

    /// The backend's name.
    pub fn name(&self) -> String {
        match self {
            Self::LanguageBaseline => "language-baseline".into(),
            Self::Rules => "rules".into(),
            Self::Llm(llm) => llm.planner_name(),
            Self::Other(s) => s.name(),
        }
    }
}

/// The planner agent.
pub struct PlannerAgent {
    id: String,
    backend: Backend,
    world: World,
    next_command: u64,
    utterances: u64,
    pending: Option<(SpeechWords, deixis_schemas::EventId)>,
    last_motion: Option<Primitive>,
    /// The instruction being planned (the cause of what planning publishes).
    planning: Option<deixis_schemas::EventId>,
    run: Option<Run>,
    /// The instruction whose program an LLM is being asked for.
    awaiting: Option<AwaitedPlan>,
}

/// An instruction waiting for its program from an LLM.
struct AwaitedPlan {
    /// The `plan/request` the answer will name as its cause.
    request: deixis_schemas::EventId,
    words: SpeechWords,
    heard: deixis_schemas::EventId,
}

impl Default for PlannerAgent {
    fn default() -> Self {
        Self::new()
    }
}

impl PlannerAgent {
    /// A planner with id `planner` and the language-only baseline.
    pub fn new() -> Self {
        Self::with_backend(Backend::LanguageBaseline, Method::Paper)
    }

    /// A planner with a backend and a referent detection method.
    pub fn with_backend(backend: Backend, method: Method) -> Self {
        Self {
            id: "planner".into(),
            backend,
            world: World::new(true, method),
            next_command: 1,
            utterances: 0,
            pending: None,
            last_motion: None,
            planning: None,
            run: None,
            awaiting: None,
        }
    }

    /// The envelope of what the planner publishes: caused by the input being handled, or, on
    /// the planning timer (no input), by the instruction being planned.
    fn envelope(&self, ctx: &Context<'_>) -> Envelope {
        let causes = if ctx.cause().is_none() {
            self.planning.iter().cloned().collect()
        } else {
            Vec::new()
        };
        Envelope {
            causes,
            ..Envelope::default()
        }
    }

    fn command(&mut self, ctx: &mut Context<'_>, primitive: Primitive) -> u64 {
        let id = self.next_command;
        self.next_command += 1;
        ctx.publish(
            streams::ROBOT_COMMAND,
            RobotCommand {
                envelope: self.envelope(ctx),
                command_id: id,
                primitive,
            },
        );
        id
    }

    fn say(&mut self, ctx: &mut Context<'_>, text: String) {
        self.command(ctx, Primitive::Say { text });
    }

    /// Reports on `plan/program` that trial `trial`'s instruction has no program, or that its
    /// program stopped, and why (typed, for the trial's failure cause).
    fn failed(&mut self, ctx: &mut Context<'_>, trial: u64, failure: PlanFailure, detail: String) {
        ctx.publish(
            streams::PLAN_PROGRAM,
            PlanProgram {
                envelope: self.envelope(ctx),
                trial,
                planner: self.backend.name(),
                program: String::new(),
                failure: Some(failure),
                detail,
            },
        );
    }

    /// Runs the program from the top against the journal, until it ends, fails or blocks.
    /// The person answered: the program waiting for it goes on; an answer nothing waits for
    /// is dropped.
    fn answered(&mut self, answer: Answer, ctx: &mut Context<'_>) {
        if self.run.as_ref().and_then(|r| r.waiting) == Some(Waiting::Answer) {
            if let Some(run) = self.run.as_mut() {
                run.journal.push(Value::Bool(answer == Answer::Yes));
                run.waiting = None;
            }
            self.advance(ctx);
        }
    }

    fn advance(&mut self, ctx: &mut Context<'_>) {
        let Some(mut run) = self.run.take() else {
            return;
        };
        let mut host = JournalHost {
            perception: Perception {
                world: &self.world,
                words: &run.words,
            },
            journal: &mut run.journal,
            index: 0,
            effects: Vec::new(),
            blocked: false,
            missed_pointing: false,
        };
        let result = Interpreter::new(&mut host, Limits::default()).run(&run.program);
        let (effects, blocked) = (std::mem::take(&mut host.effects), host.blocked);
        let missed_pointing = host.missed_pointing;
        let mut waiting = None;
        for effect in effects {
            match effect {
                Effect::Say(text) => self.say(ctx, text),
                Effect::Ask(question) => {
                    self.say(ctx, question);
                    waiting = Some(Waiting::Answer);
                }
                Effect::Command(p) => {
                    if let Primitive::DrawPath { points_m } = &p {
                        self.world.drawn.clone_from(points_m);
                    }
                    self.last_motion = Some(p.clone());
                    waiting = Some(Waiting::Command(self.command(ctx, p)));
                }
            }
        }
        match result {
            Err(_) if blocked => {
                run.waiting = waiting;
                self.run = Some(run);
            }
            Err(e) => {
                let failure = if missed_pointing {
                    PlanFailure::GestureNotDetected
                } else {
                    PlanFailure::ProgramError
                };
                self.failed(ctx, run.trial, failure, e.to_string());
                self.say(ctx, format!("Sorry, my program failed at {e}."));
            }
            Ok(()) => {}
        }
    }
}

impl PlannerAgent {
    /// Plans the pending instruction: request, program, check, run.
    fn plan(&mut self, ctx: &mut Context<'_>) {
        let Some((words, heard)) = self.pending.take() else {
            return;
        };
        self.planning = Some(heard.clone());
        // Planned on a timer: the plan's cause is the instruction.
        let caused = || Envelope {
            causes: vec![heard.clone()],
            ..Envelope::default()
        };
        self.utterances += 1;
        let gesture = self.world.gesture_for(&words).map(|g| g.label.clone());
        let request = PlanRequest {
            envelope: caused(),
            trial: self.utterances,
            instruction: words.text.clone(),
            gesture: gesture.clone(),
            scene_labels: self.world.labels(),
        };
        let request_id = ctx.publish(streams::PLAN_REQUEST, request.clone());
        let program = match &mut self.backend {
            Backend::Llm(llm) => {
                // Asked off the event loop: the answer comes back as an `llm/exchange` event
                // caused by the request (`on_answer`), and meanwhile the planner keeps
                // handling what arrives. A newer instruction supersedes this one.
                let llm = llm.clone();
                let envelope = Envelope {
                    causes: vec![request_id.clone()],
                    ..Envelope::default()
                };
                let timed = !ctx.virtual_clock();
                ctx.offload(streams::LLM_EXCHANGE, move || {
                    Ok(Some(llm.exchange(&request, envelope, timed)))
                });
                self.awaiting = Some(AwaitedPlan {
                    request: request_id,
                    words,
                    heard,
                });
                return;
            }
            Backend::Other(source) => source.program(&request, ctx),
            built_in => built_in
                .built_in_program(&request)
                .unwrap_or_else(|| Err("not a built-in planner".into())),
        };
        self.proceed(words, &heard, program, ctx);
    }

    /// Goes on with a planned instruction once its program (or why there is none) is known:
    /// publishes the program, checks it and runs it.
    fn proceed(
        &mut self,
        words: SpeechWords,
        heard: &deixis_schemas::EventId,
        program: Result<String, String>,
        ctx: &mut Context<'_>,
    ) {
        let caused = || Envelope {
            causes: vec![heard.clone()],
            ..Envelope::default()
        };
        let text = match program {
            Ok(text) => text,
            Err(reason) => {
                let perception = Perception {
                    world: &self.world,
                    words: &words,
                };
                let failure = if perception.pointing_missing() {
                    PlanFailure::GestureNotDetected
                } else {
                    PlanFailure::NotUnderstood
                };
                self.failed(ctx, self.utterances, failure, reason.clone());
                self.say(ctx, format!("Sorry, I did not understand. {reason}"));
                return;
            }
        };
        let checked = parse(&text).and_then(|p| {
            let mut journal = Vec::new();
            let host = JournalHost {
                perception: Perception {
                    world: &self.world,
                    words: &words,
                },
                journal: &mut journal,
                index: 0,
                effects: Vec::new(),
                blocked: false,
                missed_pointing: false,
            };
            check(&p, &host).map(|()| p)
        });
        ctx.publish(
            streams::PLAN_PROGRAM,
            PlanProgram {
                envelope: caused(),
                trial: self.utterances,
                planner: self.backend.name(),
                program: text.clone(),
                failure: checked.is_err().then_some(PlanFailure::ProgramError),
                detail: checked
                    .as_ref()
                    .err()
                    .map(ToString::to_string)
                    .unwrap_or_default(),
            },
        );
        match checked {
            Ok(program) => {
                self.run = Some(Run {
                    program,
                    journal: Vec::new(),
                    waiting: None,
                    words,
                    trial: self.utterances,
                });
                self.advance(ctx);
            }
            Err(e) => self.say(ctx, format!("Sorry, my program is wrong at {e}.")),
        }
    }
}

impl Component for PlannerAgent {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self) -> String {
        format!(
            "deixis-planner/{}+{}+c{COMPONENT_VERSION}",
            env!("CARGO_PKG_VERSION"),
            self.backend.name()
        )
    }

    fn subscriptions(&self) -> Vec<String> {
        vec![
            streams::SPEECH_WORDS.subscription(),
            streams::ROBOT_RESULT.subscription(),
            streams::PARTICIPANT_ANSWER.subscription(),
            streams::SCENE_OBJECTS.subscription(),
            streams::HAND_RAY.subscription(),
            streams::HAND_GESTURE.subscription(),
            streams::HAND_STATE.subscription(),
        ]
    }

    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let bad = |e: deixis_schemas::DecodeError| {
            ComponentError::new(
                "planner",
                format!("{} message {}: {e}", input.stream, input.envelope.seq),
            )
        };
        match input.kind() {
            Some(EventKind::SpeechWords) => {
                let words: SpeechWords = input.decode().map_err(bad)?;
                if words.is_final {
                    // A spoken yes or no answers the question the robot asked (whichever comes
                    // first, it or `participant/answer`), and is never an instruction.
                    if let Some(answer) = spoken_answer(&words.text) {
                        self.answered(answer, ctx);
                    } else {
                        self.pending = Some((words, input.envelope.id()));
                        ctx.set_timer(ctx.now_ns() + GROUNDING_DELAY_NS, TIMER_PLAN);
                    }
                }
            }
            Some(EventKind::SceneObjects) => {
                self.world.objects = Some(input.decode::<SceneObjects>().map_err(bad)?);
            }
            Some(EventKind::HandState) => {
                self.world.hands = Some(input.decode::<HandState>().map_err(bad)?);
            }
            Some(EventKind::PointingRay) => {
                self.world.ray(input.decode::<PointingRay>().map_err(bad)?);
            }
            Some(EventKind::Gesture) => {
                self.world.gesture(input.decode::<Gesture>().map_err(bad)?);
            }
            Some(EventKind::RobotResult) => {
                let result: RobotResult = input.decode().map_err(bad)?;
                let waiting_for = self.run.as_ref().and_then(|r| r.waiting);
                if waiting_for == Some(Waiting::Command(result.command_id)) {
                    if result.ok {
                        if let Some(run) = self.run.as_mut() {
                            run.journal.push(Value::None);
                            run.waiting = None;
                        }
                        self.advance(ctx);
                    } else {
                        self.run = None;
                        self.say(
                            ctx,
                            format!("Sorry, I could not do that: {}.", result.detail),
                        );
                        // An object still in the gripper after a failed hand-over or place is
                        // let go where the arm is (it settles below), so the next request
                        // starts with an empty gripper.
                        if matches!(
                            self.last_motion,
                            Some(Primitive::HandOverAtPos { .. } | Primitive::PlaceObjAtPos { .. })
                        ) {
                            self.command(ctx, Primitive::OpenGripper);
                        }
                    }
                }
            }
            Some(EventKind::ParticipantAnswer) => {
                let answer: ParticipantAnswer = input.decode().map_err(bad)?;
                self.answered(answer.answer, ctx);
            }
            _ => {}
        }
        Ok(())
    }

    fn on_timer(&mut self, token: u64, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        if token == TIMER_PLAN {
            self.plan(ctx);
        }
        Ok(())
    }

    fn on_answer(
        &mut self,
        answer: &Incoming,
        ctx: &mut Context<'_>,
    ) -> Result<(), ComponentError> {
        if !streams::LLM_EXCHANGE.is(&answer.stream) {
            return Ok(());
        }
        let exchange: LlmExchange = answer.decode().map_err(|e| {
            ComponentError::new(
                "planner",
                format!("{} {}: {e}", answer.stream, answer.envelope.seq),
            )
        })?;
        let Some(awaited) = self
            .awaiting
            .take_if(|a| exchange.envelope.causes.contains(&a.request))
        else {
            return Ok(());
        };
        self.planning = Some(awaited.heard.clone());
        let program = crate::llm::exchange_program(&exchange).map_err(|e| e.to_string());
        self.proceed(awaited.words, &awaited.heard, program, ctx);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{spoken_answer, Answer};

    #[test]
    fn a_short_yes_or_no_is_an_answer_and_an_instruction_is_not() {
        for yes in ["Yes.", "yeah", "Yep, that one.", "Correct!", "OK"] {
            assert_eq!(spoken_answer(yes), Some(Answer::Yes), "{yes}");
        }
        for no in ["No.", "no, that's not it", "Nope", "Wrong one."] {
            assert_eq!(spoken_answer(no), Some(Answer::No), "{no}");
        }
        for instruction in [
            "give me the red cup",
            "no give me the one on the left please now",
            "",
            "...",
            "yesterday's cup",
        ] {
            assert_eq!(spoken_answer(instruction), None, "{instruction}");
        }
    }
}
