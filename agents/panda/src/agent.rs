//! The robot agent: consumes `robot/command`, executes primitives on the simulated arm, and
//! publishes `robot/state` at 100 Hz, `robot/result` per command and `robot/say`. The same
//! component runs live (real clock) and in the deterministic driver (virtual clock).

use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::{
    CommandFailure, Envelope, EventId, Primitive, RobotCommand, RobotResult, RobotSay, RobotState,
    SayKind,
};

use crate::sim::{Panda, Safety};
use crate::trajectory::DT_NS;
use crate::world::World;

/// Version of the robot agent's behaviour, part of its build id.
pub const COMPONENT_VERSION: u32 = 1;

const TICK: u64 = 1;

struct Active {
    command_id: u64,
    cause: EventId,
}

/// The robot agent.
pub struct RobotAgent {
    id: String,
    panda: Panda,
    active: Option<Active>,
}

impl RobotAgent {
    /// A robot agent with id `panda` in a world.
    pub fn new(world: World, safety: Safety) -> Self {
        Self {
            id: "panda".into(),
            panda: Panda::new(world, safety),
            active: None,
        }
    }

    /// The simulated arm (for goal predicates after a run).
    pub fn panda(&self) -> &Panda {
        &self.panda
    }

    fn result(
        ctx: &mut Context<'_>,
        cause: EventId,
        command_id: u64,
        outcome: Result<String, (CommandFailure, String)>,
    ) {
        let (ok, failure, detail) = match outcome {
            Ok(d) => (true, None, d),
            Err((f, d)) => (false, Some(f), d),
        };
        let envelope = Envelope {
            causes: vec![cause],
            ..Envelope::default()
        };
        ctx.publish(
            "robot/result",
            RobotResult {
                envelope,
                command_id,
                ok,
                failure,
                detail,
            },
        );
    }

    fn state(&self, ctx: &mut Context<'_>) {
        let s = &self.panda.state;
        let tcp = s.tcp();
        let q = tcp.rotation.quaternion();
        let event = RobotState {
            envelope: Envelope::default(),
            joint_pos_rad: s.q,
            tcp_pos_base_m: tcp.translation.vector.into(),
            tcp_rot_base_xyzw: [q.i, q.j, q.k, q.w],
            gripper_width_m: s.gripper,
            held_object: s.held_id().map(str::to_string),
            active_command: self.active.as_ref().map(|a| a.command_id),
        };
        ctx.publish("robot/state", event);
    }
}

impl Component for RobotAgent {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self) -> String {
        format!(
            "deixis-panda/{}+c{COMPONENT_VERSION}",
            env!("CARGO_PKG_VERSION")
        )
    }

    fn subscriptions(&self) -> Vec<String> {
        vec!["robot/command".into()]
    }

    fn start(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        self.state(ctx);
        ctx.set_timer(ctx.now_ns() + DT_NS, TICK);
        Ok(())
    }

    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let cmd: RobotCommand = input.decode().map_err(|e| {
            ComponentError::new(
                &self.id,
                format!("{} message {}: {e}", input.stream, input.envelope.seq),
            )
        })?;
        let cause = input.envelope.id();
        match &cmd.primitive {
            Primitive::Say { text } => {
                let kind = if text.trim_end().ends_with('?') {
                    SayKind::Question
                } else {
                    SayKind::Statement
                };
                let envelope = Envelope {
                    causes: vec![cause.clone()],
                    ..Envelope::default()
                };
                ctx.publish(
                    "robot/say",
                    RobotSay {
                        envelope,
                        text: text.clone(),
                        kind,
                    },
                );
                Self::result(ctx, cause, cmd.command_id, Ok("said".into()));
            }
            Primitive::Stop => {
                if let Some(a) = self.active.take() {
                    self.panda.stop();
                    Self::result(
                        ctx,
                        a.cause,
                        a.command_id,
                        Err((
                            CommandFailure::Stopped,
                            format!("stopped by command {}", cmd.command_id),
                        )),
                    );
                }
                Self::result(ctx, cause, cmd.command_id, Ok("stopped".into()));
            }
            primitive => {
                if let Some(a) = &self.active {
                    let detail = format!("command {} is still running", a.command_id);
                    Self::result(
                        ctx,
                        cause,
                        cmd.command_id,
                        Err((CommandFailure::Busy, detail)),
                    );
                } else if self.panda.busy() {
                    Self::result(
                        ctx,
                        cause,
                        cmd.command_id,
                        Err((CommandFailure::Busy, "the arm is still braking".into())),
                    );
                } else {
                    match self.panda.start(primitive) {
                        Ok(()) if self.panda.busy() => {
                            self.active = Some(Active {
                                command_id: cmd.command_id,
                                cause,
                            });
                        }
                        Ok(()) => {
                            Self::result(ctx, cause, cmd.command_id, Ok("nothing to do".into()));
                        }
                        Err(f) => {
                            Self::result(ctx, cause, cmd.command_id, Err((f.reason, f.detail)));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn on_timer(&mut self, _token: u64, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let done = self.panda.step();
        if done {
            if let Some(a) = self.active.take() {
                let tcp = self.panda.state.tcp().translation.vector;
                let detail = format!("done; TCP at ({:.3}, {:.3}, {:.3})", tcp.x, tcp.y, tcp.z);
                Self::result(ctx, a.cause, a.command_id, Ok(detail));
            }
        }
        self.state(ctx);
        ctx.set_timer(ctx.now_ns() + DT_NS, TICK);
        Ok(())
    }
}
