//! The robot agent: consumes `robot/command`, executes primitives on the simulated arm, and
//! publishes `robot/state` at 100 Hz, `robot/result` per command and `robot/say`; for
//! Foxglove's 3D panel, the arm's frames (`robot/tf`) and the arm and its world as shapes
//! (`robot/3d`) at 10 Hz. The same component runs live (real clock) and in the deterministic
//! driver (virtual clock).

use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::streams;
use deixis_schemas::{
    Color, CommandFailure, CubePrimitive, CylinderPrimitive, Envelope, EventId, FoxglovePose,
    FrameTransform, FrameTransforms, Pose, Primitive, Quaternion, RobotCommand, RobotResult,
    RobotSay, RobotState, SayKind, SceneEntity, SceneEntityDeletion, SceneUpdate, TextPrimitive,
    BASE_FRAME,
};
use nalgebra::Isometry3;

use crate::collision::arm_capsules;
use crate::kinematics::forward;
use crate::world::Placement;

use crate::sim::{Panda, Safety};
use crate::trajectory::DT_NS;
use crate::world::World;

/// Version of the robot agent's behaviour, part of its build id. 3: twisting, squeezing,
/// pouring, drawing, doors, turning in place, pushing with open fingers, and containers.
pub const COMPONENT_VERSION: u32 = 3;

const TICK: u64 = 1;
/// Ticks (of [`DT_NS`]) between two 3D updates: 10 Hz.
const SHOW_EVERY: u64 = 10;
/// Ticks between two full 3D updates of the world even when it did not change: 2 s, so a
/// viewer that opens a file anywhere has it.
const WORLD_EVERY: u64 = 200;

struct Active {
    command_id: u64,
    cause: EventId,
}

/// The robot agent.
pub struct RobotAgent {
    id: String,
    panda: Panda,
    active: Option<Active>,
    /// Ticks since start.
    ticks: u64,
    /// The world as last shown in 3D.
    shown: Option<World>,
}

impl RobotAgent {
    /// A robot agent with id `panda` in a world.
    pub fn new(world: World, safety: Safety) -> Self {
        Self {
            id: "panda".into(),
            panda: Panda::new(world, safety),
            active: None,
            ticks: 0,
            shown: None,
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
            streams::ROBOT_RESULT,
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
        ctx.publish(streams::ROBOT_STATE, event);
    }

    /// The arm's frames and the arm as cylinders; with the table, fixtures, drawers and
    /// objects when they changed (or every [`WORLD_EVERY`] ticks).
    fn show(&mut self, ctx: &mut Context<'_>) {
        let now = ctx.now_ns();
        let s = &self.panda.state;
        let frames = forward(&s.q);
        let mut transforms: Vec<FrameTransform> = frames
            .links
            .iter()
            .enumerate()
            .map(|(i, link)| {
                FrameTransform::new(BASE_FRAME, &format!("panda_link{}", i + 1), pose(link), now)
            })
            .collect();
        transforms.push(FrameTransform::new(
            BASE_FRAME,
            "panda_hand",
            pose(&frames.hand),
            now,
        ));
        transforms.push(FrameTransform::new(
            BASE_FRAME,
            "panda_tcp",
            pose(&frames.tcp),
            now,
        ));
        if let Some(table) = s.world.fixtures.iter().find(|f| f.name == "table") {
            let c = table.center;
            let top = Pose {
                translation_m: [c[0], c[1], c[2] + table.half_extents[2]],
                ..Pose::default()
            };
            transforms.push(FrameTransform::new(BASE_FRAME, "table", top, now));
        }
        ctx.publish(
            streams::ROBOT_TF,
            FrameTransforms {
                envelope: Envelope::default(),
                transforms,
            },
        );

        let mut arm = SceneEntity::new("arm", now).with("kind", "arm");
        let grey = Color::rgb8([235, 235, 235]);
        for c in arm_capsules(&frames, s.gripper) {
            arm.cylinders.push(CylinderPrimitive::between(
                c.a.into(),
                c.b.into(),
                c.radius,
                grey,
            ));
            for end in [c.a, c.b] {
                arm.spheres.push(CubePrimitive {
                    pose: FoxglovePose {
                        position: <[f64; 3]>::from(end).into(),
                        ..FoxglovePose::default()
                    },
                    size: [2.0 * c.radius; 3].into(),
                    color: grey,
                });
            }
        }
        let world_due =
            self.shown.as_ref() != Some(&s.world) || self.ticks.is_multiple_of(WORLD_EVERY);
        let mut update = SceneUpdate {
            envelope: Envelope::default(),
            deletions: Vec::new(),
            entities: vec![arm],
        };
        if world_due {
            update.deletions.push(SceneEntityDeletion::all(now));
            update.entities.extend(world_entities(&s.world, now));
            self.shown = Some(s.world.clone());
        }
        ctx.publish(streams::ROBOT_3D, update);
    }
}

fn pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose {
        translation_m: iso.translation.vector.into(),
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    }
}

fn cube(center: [f64; 3], half: [f64; 3], yaw: f64, color: Color) -> CubePrimitive {
    CubePrimitive {
        pose: FoxglovePose {
            position: center.into(),
            orientation: Quaternion::yaw(yaw),
        },
        size: half.map(|h| 2.0 * h).into(),
        color,
    }
}

/// The table, fixtures, drawers and the objects the arm can reach (not those handed over).
fn world_entities(world: &World, now: u64) -> Vec<SceneEntity> {
    let mut out = Vec::new();
    for f in &world.fixtures {
        let color = if f.name == "table" {
            Color::rgb8([170, 130, 90])
        } else {
            Color::rgb8([120, 120, 130])
        };
        let mut e = SceneEntity::new(&format!("fixture/{}", f.name), now).with("kind", "fixture");
        e.cubes.push(cube(f.center, f.half_extents, 0.0, color));
        out.push(e);
    }
    for d in &world.drawers {
        let mut e = SceneEntity::new(&format!("drawer/{}-{}", d.row, d.col), now)
            .with("kind", "drawer")
            .with("open", if d.is_open() { "true" } else { "false" });
        for (center, half) in d.boxes() {
            e.cubes
                .push(cube(center, half, 0.0, Color::rgb8([200, 200, 210])));
        }
        out.push(e);
    }
    for o in &world.objects {
        if matches!(o.placement, Placement::WithPerson { .. }) {
            continue;
        }
        let mut e = SceneEntity::new(&format!("object/{}", o.id), now)
            .with("kind", "object")
            .with("label", &o.label);
        e.cubes.push(cube(
            o.center,
            o.half_extents,
            o.yaw,
            Color::rgb8([60, 110, 200]),
        ));
        e.texts.push(TextPrimitive {
            pose: FoxglovePose {
                position: [
                    o.center[0],
                    o.center[1],
                    o.center[2] + o.half_extents[2] + 0.03,
                ]
                .into(),
                ..FoxglovePose::default()
            },
            billboard: true,
            font_size: 12.0,
            scale_invariant: true,
            color: Color::rgb8([255, 255, 255]),
            text: o.label.clone(),
        });
        out.push(e);
    }
    out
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
        vec![streams::ROBOT_COMMAND.subscription()]
    }

    fn start(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        self.state(ctx);
        self.show(ctx);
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
                    streams::ROBOT_SAY,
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
        self.ticks += 1;
        if self.ticks.is_multiple_of(SHOW_EVERY) {
            self.show(ctx);
        }
        ctx.set_timer(ctx.now_ns() + DT_NS, TICK);
        Ok(())
    }
}
