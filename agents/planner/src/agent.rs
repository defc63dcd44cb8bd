//! The planner agent: turns each final instruction into a program (here from the
//! language-only baseline), runs it in the sandboxed interpreter, and drives the robot through
//! the confirmation protocol.
//!
//! Programs block on the robot (a motion's result) and on the person (an answer). The
//! interpreter does not suspend; instead every call's result is journaled, and when the awaited
//! event arrives the program runs again from the top, the journal answering the calls made
//! before. Perception and `say` run once; each blocking call is issued once. Deterministic,
//! and a replay with the same events takes the same path.

use deixis_panda::world::Drawer;
use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::{
    Answer, Envelope, ParticipantAnswer, PlanProgram, Primitive, RobotCommand, RobotResult,
    SpeechWords,
};

use crate::lang::{check, parse, parser::Stmt, Host, Interpreter, Limits, Signature, Value};

/// Version of the planner agent's behaviour, part of its build id.
pub const COMPONENT_VERSION: u32 = 1;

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
    journal: &'a mut Vec<Value>,
    index: usize,
    effects: Vec<Effect>,
    blocked: bool,
}

const API: [(&str, usize, usize); 14] = [
    ("get_drawer_pos", 2, 2),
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
    ("stop", 0, 0),
    ("wait", 0, 0),
];

fn pos_arg(args: &[Value], name: &str) -> Result<[f64; 3], String> {
    args.first()
        .and_then(Value::as_vec3)
        .ok_or_else(|| format!("{name} needs a position [x, y, z]"))
}

impl Host for JournalHost<'_> {
    fn signature(&self, name: &str) -> Option<Signature> {
        API.iter().find(|a| a.0 == name).map(|a| Signature {
            min_args: a.1,
            max_args: a.2,
            keywords: Vec::new(),
        })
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
        let value = match name {
            "get_drawer_pos" => {
                let (Some(r), Some(c)) = (args[0].as_f64(), args[1].as_f64()) else {
                    return Err("row and column must be numbers".into());
                };
                if !(1.0..=8.0).contains(&r)
                    || !(1.0..=8.0).contains(&c)
                    || r.fract() != 0.0
                    || c.fract() != 0.0
                {
                    return Err(format!(
                        "there is no drawer at row {r}, column {c} (1 to 8)"
                    ));
                }
                let d = Drawer {
                    row: r as usize - 1,
                    col: c as usize - 1,
                    opening: 0.0,
                };
                Value::Vec3(d.handle().into())
            }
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
                let primitive = match name {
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
                        distance_m: args[1].as_f64().ok_or("distance must be a number")?,
                    },
                    _ => return Ok(Value::None),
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
}

/// The planner agent (backend: the language-only baseline).
pub struct PlannerAgent {
    id: String,
    next_command: u64,
    utterances: u64,
    run: Option<Run>,
}

impl Default for PlannerAgent {
    fn default() -> Self {
        Self::new()
    }
}

impl PlannerAgent {
    /// A planner with id `planner`.
    pub fn new() -> Self {
        Self {
            id: "planner".into(),
            next_command: 1,
            utterances: 0,
            run: None,
        }
    }

    fn command(&mut self, ctx: &mut Context<'_>, primitive: Primitive) -> u64 {
        let id = self.next_command;
        self.next_command += 1;
        ctx.publish(
            "robot/command",
            RobotCommand {
                envelope: Envelope::default(),
                command_id: id,
                primitive,
            },
        );
        id
    }

    fn say(&mut self, ctx: &mut Context<'_>, text: String) {
        self.command(ctx, Primitive::Say { text });
    }

    /// Runs the program from the top against the journal, until it ends, fails or blocks.
    fn advance(&mut self, ctx: &mut Context<'_>) {
        let Some(mut run) = self.run.take() else {
            return;
        };
        let mut host = JournalHost {
            journal: &mut run.journal,
            index: 0,
            effects: Vec::new(),
            blocked: false,
        };
        let result = Interpreter::new(&mut host, Limits::default()).run(&run.program);
        let (effects, blocked) = (std::mem::take(&mut host.effects), host.blocked);
        let mut waiting = None;
        for effect in effects {
            match effect {
                Effect::Say(text) => self.say(ctx, text),
                Effect::Ask(question) => {
                    self.say(ctx, question);
                    waiting = Some(Waiting::Answer);
                }
                Effect::Command(p) => waiting = Some(Waiting::Command(self.command(ctx, p))),
            }
        }
        match result {
            Err(_) if blocked => {
                run.waiting = waiting;
                self.run = Some(run);
            }
            Err(e) => self.say(ctx, format!("Sorry, my program failed at {e}.")),
            Ok(()) => {}
        }
    }
}

impl Component for PlannerAgent {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self) -> String {
        format!(
            "deixis-planner/{}+language-baseline+c{COMPONENT_VERSION}",
            env!("CARGO_PKG_VERSION")
        )
    }

    fn subscriptions(&self) -> Vec<String> {
        vec![
            "speech/words".into(),
            "robot/result".into(),
            "participant/answer".into(),
        ]
    }

    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let bad = |e: deixis_schemas::DecodeError| {
            ComponentError::new(
                "planner",
                format!("{} message {}: {e}", input.stream, input.envelope.seq),
            )
        };
        match input.stream.as_str() {
            "speech/words" => {
                let words: SpeechWords = input.decode().map_err(bad)?;
                if !words.is_final {
                    return Ok(());
                }
                self.utterances += 1;
                match crate::baseline::program(&words.text) {
                    Ok(text) => {
                        ctx.publish(
                            "plan/program",
                            PlanProgram {
                                envelope: Envelope::default(),
                                trial: self.utterances,
                                planner: "language-baseline".into(),
                                program: text.clone(),
                            },
                        );
                        let checked = parse(&text).and_then(|p| {
                            let mut journal = Vec::new();
                            let host = JournalHost {
                                journal: &mut journal,
                                index: 0,
                                effects: Vec::new(),
                                blocked: false,
                            };
                            check(&p, &host).map(|()| p)
                        });
                        match checked {
                            Ok(program) => {
                                self.run = Some(Run {
                                    program,
                                    journal: Vec::new(),
                                    waiting: None,
                                });
                                self.advance(ctx);
                            }
                            Err(e) => self.say(ctx, format!("Sorry, my program is wrong at {e}.")),
                        }
                    }
                    Err(reason) => self.say(ctx, format!("Sorry, I did not understand. {reason}")),
                }
            }
            "robot/result" => {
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
                    }
                }
            }
            "participant/answer" => {
                let answer: ParticipantAnswer = input.decode().map_err(bad)?;
                if self.run.as_ref().and_then(|r| r.waiting) == Some(Waiting::Answer) {
                    if let Some(run) = self.run.as_mut() {
                        run.journal.push(Value::Bool(answer.answer == Answer::Yes));
                        run.waiting = None;
                    }
                    self.advance(ctx);
                }
            }
            _ => {}
        }
        Ok(())
    }
}
