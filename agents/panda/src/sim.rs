//! The simulated arm: its physical state, the motion primitives planned on a scratch copy of
//! that state (so a failing command never moves the arm), and stepping one control period at a
//! time.

use std::collections::VecDeque;

use deixis_schemas::{CommandFailure, Primitive};
use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::collision::{
    arm_capsules, self_collision, BodyTag, CollisionWorld, HeldBox, LINK_NAMES,
};
use crate::ik::{solve, IkOptions, IkTarget};
use crate::kinematics::{forward, top_down, Joints, FINGER_MAX, GRIPPER_SPEED, READY};
use crate::trajectory::{cartesian_line, joint_line, SpeedLimits, DT_S};
use crate::world::{Placement, World, CABINET_FRONT_X, DRAWER_TRAVEL, HANDLE_DEPTH, TABLE_TOP_Z};

/// How far from the base (horizontally) the robot reaches out to hand an object over.
const HAND_OVER_REACH_M: f64 = 0.75;

/// The box no TCP target or trajectory may leave, and the speed limits, whatever the planner
/// asks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Safety {
    /// Lower corner of the workspace box, base frame, metres.
    pub workspace_min: [f64; 3],
    /// Upper corner, metres.
    pub workspace_max: [f64; 3],
    /// Speed limits.
    pub speed: SpeedLimits,
}

impl Default for Safety {
    fn default() -> Self {
        Self {
            workspace_min: [-0.2, -0.7, TABLE_TOP_Z],
            workspace_max: [0.85, 0.7, 1.0],
            speed: SpeedLimits::default(),
        }
    }
}

impl Safety {
    /// Whether a point is inside the workspace box.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.workspace_min[i] - 1e-9 && p[i] <= self.workspace_max[i] + 1e-9)
    }
}

/// How far below its top a tall object is grasped, metres: the hand's body is 26 mm above the
/// TCP, so the object's top stays clear of it.
pub const GRASP_DEPTH: f64 = 0.02;

/// A grasped object and where it sits relative to the TCP.
#[derive(Clone, Debug, PartialEq)]
pub struct Grasp {
    /// Index into `World::objects`.
    pub object: usize,
    /// Object pose in the TCP frame.
    pub tcp_from_object: Isometry3<f64>,
}

/// A squeeze of a held object.
#[derive(Clone, Debug, PartialEq)]
pub struct Squeeze {
    /// Object id.
    pub object: String,
    /// Where the object's centre was, metres.
    pub at: [f64; 3],
}

/// A completed hand-over.
#[derive(Clone, Debug, PartialEq)]
pub struct HandOver {
    /// Object id.
    pub object: String,
    /// Where the TCP was when the gripper opened, metres.
    pub at: [f64; 3],
}

/// Everything physical about the arm and its world.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmState {
    /// Joint positions.
    pub q: Joints,
    /// Gripper opening (both fingers), metres.
    pub gripper: f64,
    /// The world.
    pub world: World,
    /// What the gripper holds.
    pub held: Option<Grasp>,
    /// The drawer whose handle the gripper holds.
    pub handle: Option<usize>,
    /// Hand-overs so far, in order.
    pub handovers: Vec<HandOver>,
    /// The door whose handle the gripper holds.
    pub door: Option<usize>,
    /// The object the open fingers push along (it sits between them).
    pub pushing: Option<usize>,
    /// Whether the held pen is down on the surface.
    pub pen_down: bool,
    /// What the held pen drew: one polyline of pen-tip positions per stroke, in order.
    pub strokes: Vec<Vec<[f64; 3]>>,
    /// Squeezes so far, in order.
    pub squeezes: Vec<Squeeze>,
}

/// One control period's change.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    /// Move the joints to this sample.
    Joints(Joints),
    /// Move the gripper to this opening.
    Gripper(f64),
    /// Attach the object between the fingers.
    Grasp(usize),
    /// Take hold of a drawer handle.
    GraspHandle(usize),
    /// Let go of the held object or handle; the object settles on the surface below.
    Release,
    /// Let go of the held object into the person's hand.
    HandOver([f64; 3]),
    /// Take hold of a door's handle.
    GraspDoor(usize),
    /// Start (`Some`) or stop (`None`) pushing an object between the open fingers.
    Push(Option<usize>),
    /// Put the held pen down on the surface (true) or lift it (false).
    Pen(bool),
    /// Press the held object between the fingers.
    Squeeze,
    /// Pour from the held container into another until the liquid there stands this high.
    Pour {
        /// Index of the receiving container.
        into: usize,
        /// Liquid height wanted in it, metres.
        height: f64,
    },
}

/// Whether a step takes no time (it shares a control period with the next motion sample).
fn instant(step: &Step) -> bool {
    !matches!(step, Step::Joints(_) | Step::Gripper(_))
}

fn yaw_of(rotation: &UnitQuaternion<f64>) -> f64 {
    let x = rotation * Vector3::x();
    x.y.atan2(x.x)
}

/// The orientation whose z axis is `z` and y axis is `y` (both unit, orthogonal).
pub fn facing(z: Vector3<f64>, y: Vector3<f64>) -> UnitQuaternion<f64> {
    let x = y.cross(&z);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

fn wrap_half_pi(mut yaw: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    while yaw > FRAC_PI_2 {
        yaw -= PI;
    }
    while yaw <= -FRAC_PI_2 {
        yaw += PI;
    }
    yaw
}

impl ArmState {
    /// The arm at the ready pose, gripper open, in a world.
    pub fn new(world: World) -> Self {
        Self {
            q: READY,
            gripper: 2.0 * FINGER_MAX,
            world,
            held: None,
            handle: None,
            handovers: Vec::new(),
            door: None,
            pushing: None,
            pen_down: false,
            strokes: Vec::new(),
            squeezes: Vec::new(),
        }
    }

    /// Where the held object's lowest point is (a pen's tip), metres.
    pub fn pen_tip(&self) -> Option<[f64; 3]> {
        let held = self.held_box()?;
        let axis = held.pose.rotation * Vector3::z();
        let tip = held.pose.translation.vector - axis * held.half_extents[2] * axis.z.signum();
        Some(tip.into())
    }

    /// TCP pose.
    pub fn tcp(&self) -> Isometry3<f64> {
        forward(&self.q).tcp
    }

    /// Pose of the held object, if any.
    pub fn held_box(&self) -> Option<HeldBox> {
        self.held.as_ref().map(|g| HeldBox {
            pose: self.tcp() * g.tcp_from_object,
            half_extents: self.world.objects[g.object].half_extents,
        })
    }

    /// Id of the held object.
    pub fn held_id(&self) -> Option<&str> {
        self.held
            .as_ref()
            .map(|g| self.world.objects[g.object].id.as_str())
    }

    /// Applies one step.
    pub fn apply(&mut self, step: &Step) {
        match step {
            Step::Joints(q) => {
                let before = self.tcp();
                self.q = *q;
                let tcp = self.tcp();
                if let Some(i) = self.pushing {
                    // The finger behind the object pushes it across the fingers' gap; along the
                    // fingers' faces they slide past it.
                    let across = before.rotation * Vector3::y();
                    let across = Vector3::new(across.x, across.y, 0.0);
                    if across.norm() > 1e-6 {
                        let across = across.normalize();
                        let moved = tcp.translation.vector - before.translation.vector;
                        let push = across * moved.dot(&across);
                        let o = &mut self.world.objects[i];
                        o.center[0] += push.x;
                        o.center[1] += push.y;
                    }
                }
                if let Some(d) = self.door {
                    let door = &mut self.world.doors[d];
                    door.angle = door.angle_for(&tcp.translation.vector);
                }
                if let Some(g) = &self.held {
                    let pose = tcp * g.tcp_from_object;
                    let o = &mut self.world.objects[g.object];
                    o.center = pose.translation.vector.into();
                    o.yaw = yaw_of(&pose.rotation);
                }
                if let Some(d) = self.handle {
                    let x = tcp.translation.vector.x;
                    let opening =
                        (CABINET_FRONT_X - HANDLE_DEPTH / 2.0 - x).clamp(0.0, DRAWER_TRAVEL);
                    self.world.drawers[d].opening = opening;
                }
                if self.pen_down {
                    if let (Some(tip), Some(stroke)) = (self.pen_tip(), self.strokes.last_mut()) {
                        stroke.push(tip);
                    }
                }
            }
            Step::Gripper(w) => self.gripper = w.clamp(0.0, 2.0 * FINGER_MAX),
            Step::Grasp(i) => {
                let tcp = self.tcp();
                let o = &mut self.world.objects[*i];
                o.placement = Placement::Held;
                self.held = Some(Grasp {
                    object: *i,
                    tcp_from_object: tcp.inverse() * o.pose(),
                });
            }
            Step::GraspHandle(d) => self.handle = Some(*d),
            Step::Release => {
                self.handle = None;
                self.door = None;
                if let Some(g) = self.held.take() {
                    let (x, y, half, yaw) = {
                        let o = &self.world.objects[g.object];
                        (o.center[0], o.center[1], o.half_extents, o.yaw)
                    };
                    let z = self.world.support_z(x, y, half, yaw, Some(g.object));
                    let o = &mut self.world.objects[g.object];
                    o.center[2] = z + half[2];
                    o.placement = Placement::Resting;
                }
            }
            Step::GraspDoor(d) => self.door = Some(*d),
            Step::Push(i) => self.pushing = *i,
            Step::Pen(down) => {
                self.pen_down = *down;
                if *down {
                    self.strokes.push(self.pen_tip().into_iter().collect());
                }
            }
            Step::Squeeze => {
                if let Some(g) = &self.held {
                    let o = &self.world.objects[g.object];
                    self.squeezes.push(Squeeze {
                        object: o.id.clone(),
                        at: o.center,
                    });
                }
            }
            Step::Pour { into, height } => {
                let Some(g) = &self.held else { return };
                let (from, into) = (g.object, *into);
                let (a_from, a_into) = (
                    self.world.objects[from].inner_area(),
                    self.world.objects[into].inner_area(),
                );
                let want = (height - self.world.objects[into].fill_m).max(0.0) * a_into;
                let have = self.world.objects[from].fill_m * a_from;
                let poured = want.min(have);
                self.world.objects[from].fill_m -= poured / a_from;
                self.world.objects[into].fill_m += poured / a_into;
            }
            Step::HandOver(at) => {
                if let Some(g) = self.held.take() {
                    let o = &mut self.world.objects[g.object];
                    o.placement = Placement::WithPerson { at: *at };
                    self.handovers.push(HandOver {
                        object: o.id.clone(),
                        at: *at,
                    });
                }
            }
        }
    }
}

/// A command failure with its detail line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Failure {
    /// Why.
    pub reason: CommandFailure,
    /// Detail, naming the target or the contact.
    pub detail: String,
}

fn fail<T>(reason: CommandFailure, detail: impl Into<String>) -> Result<T, Failure> {
    Err(Failure {
        reason,
        detail: detail.into(),
    })
}

/// Plans primitives on a scratch copy of the arm, checking every sample.
pub struct Planner<'a> {
    scratch: ArmState,
    safety: &'a Safety,
    steps: Vec<Step>,
    collisions: CollisionWorld,
    ignore: Vec<BodyTag>,
}

fn fmt_pos(p: &Vector3<f64>) -> String {
    format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z)
}

impl<'a> Planner<'a> {
    /// A planner starting from the arm's current state.
    pub fn new(state: &ArmState, safety: &'a Safety) -> Self {
        let collisions = CollisionWorld::new(&state.world);
        Self {
            scratch: state.clone(),
            safety,
            steps: Vec::new(),
            collisions,
            ignore: Vec::new(),
        }
    }

    /// Plans a primitive into steps. `Say` and `Stop` are not motions: they plan to nothing.
    pub fn plan(mut self, primitive: &Primitive) -> Result<Vec<Step>, Failure> {
        check_finite(primitive)?;
        match primitive {
            Primitive::MoveGripperToPos { pos_m } => {
                let target = Vector3::from(*pos_m);
                let yaw = yaw_of(&self.scratch.tcp().rotation);
                self.move_joint(&target, top_down(yaw))?;
            }
            Primitive::OpenGripper => self.gripper_to(2.0 * FINGER_MAX, true),
            Primitive::CloseGripper => {
                let width = self.width_between_fingers();
                self.gripper_to(width.map_or(0.0, |(w, _)| w), false);
                if let Some((_, i)) = width {
                    if self.scratch.held.is_none() {
                        self.push(Step::Grasp(i));
                    }
                }
            }
            Primitive::PickUpObjAtPos { pos_m } => self.pick(&Vector3::from(*pos_m))?,
            Primitive::PlaceObjAtPos { pos_m } => self.place(&Vector3::from(*pos_m))?,
            Primitive::HandOverAtPos { pos_m } => self.hand_over(&Vector3::from(*pos_m))?,
            Primitive::OpenDrawerAtPos { pos_m } => self.open_drawer(&Vector3::from(*pos_m))?,
            Primitive::MoveInDirection {
                direction,
                distance_m,
            } => {
                let d = Vector3::from(*direction);
                if d.norm() < 1e-9 || !(0.0..=1.5).contains(distance_m) {
                    return fail(
                        CommandFailure::InvalidArgument,
                        format!("direction {} and distance {distance_m} m", fmt_pos(&d)),
                    );
                }
                let tcp = self.scratch.tcp();
                let target = tcp.translation.vector + d.normalize() * *distance_m;
                // An object between the open fingers is pushed along.
                let pushed = match self.scratch.held {
                    None => self.width_between_fingers().map(|(_, i)| i),
                    Some(_) => None,
                };
                if let Some(i) = pushed {
                    self.ignore.push(BodyTag::Object(i));
                    self.push(Step::Push(Some(i)));
                }
                self.move_line(&target, tcp.rotation)?;
                if pushed.is_some() {
                    self.push(Step::Push(None));
                    self.ignore.clear();
                }
            }
            Primitive::PointAtPos { pos_m } => self.point_at(&Vector3::from(*pos_m))?,
            Primitive::TwistGripper { angle_rad } => self.twist(*angle_rad)?,
            Primitive::Squeeze => self.squeeze()?,
            Primitive::PourIntoObjAtPos { pos_m, height_m } => {
                self.pour(&Vector3::from(*pos_m), *height_m)?;
            }
            Primitive::DrawPath { points_m } => self.draw(points_m)?,
            Primitive::OpenDoorAtPos { pos_m } => self.open_door(&Vector3::from(*pos_m))?,
            Primitive::RotateInPlace { angle_rad } => self.rotate_base(*angle_rad)?,
            Primitive::Stop | Primitive::Say { .. } => {}
        }
        Ok(self.steps)
    }

    /// Undoes a failed attempt: the scratch state and the steps as they were before it.
    fn rewind(&mut self, to: &ArmState, steps: usize) {
        self.scratch = to.clone();
        self.steps.truncate(steps);
        self.collisions = CollisionWorld::new(&self.scratch.world);
    }

    fn push(&mut self, step: Step) {
        self.scratch.apply(&step);
        if matches!(
            step,
            Step::Release | Step::HandOver(_) | Step::Grasp(_) | Step::Push(None)
        ) {
            self.collisions = CollisionWorld::new(&self.scratch.world);
        }
        self.steps.push(step);
    }

    fn check_target(&self, target: &Vector3<f64>) -> Result<(), Failure> {
        if self.safety.contains(target) {
            Ok(())
        } else {
            fail(
                CommandFailure::OutOfWorkspace,
                format!("target {} is outside the workspace box", fmt_pos(target)),
            )
        }
    }

    fn check_samples(&self, samples: &[Joints]) -> Result<(), Failure> {
        let mut scratch_world_held = self.scratch.clone();
        for q in samples {
            scratch_world_held.apply(&Step::Joints(*q));
            let frames = forward(q);
            let p = frames.tcp.translation.vector;
            if !self.safety.contains(&p) {
                return fail(
                    CommandFailure::OutOfWorkspace,
                    format!("the path leaves the workspace box at {}", fmt_pos(&p)),
                );
            }
            let caps = arm_capsules(&frames, scratch_world_held.gripper);
            if let Some((a, b)) = self_collision(&caps) {
                return fail(
                    CommandFailure::Collision,
                    format!("{} would hit {}", LINK_NAMES[b], LINK_NAMES[a]),
                );
            }
            let held = scratch_world_held.held_box();
            let ignore = &self.ignore;
            if let Some(c) = self
                .collisions
                .check(&caps, held.as_ref(), &|t| ignore.contains(&t))
            {
                let part = c.link.map_or("the held object", |l| LINK_NAMES[l]);
                let what = match c.with {
                    BodyTag::Fixture(i) => self.scratch.world.fixtures[i].name.clone(),
                    BodyTag::Drawer(i) => {
                        let d = &self.scratch.world.drawers[i];
                        format!("drawer ({}, {})", d.row, d.col)
                    }
                    BodyTag::Object(i) => self.scratch.world.objects[i].id.clone(),
                    BodyTag::Door(i) => self.scratch.world.doors[i].name.clone(),
                };
                return fail(
                    CommandFailure::Collision,
                    format!("{part} would hit {what} at {}", fmt_pos(&p)),
                );
            }
        }
        Ok(())
    }

    fn ik(&self, target: &Vector3<f64>, rotation: UnitQuaternion<f64>) -> Result<Joints, Failure> {
        solve(
            &IkTarget {
                position: *target,
                rotation,
            },
            &self.scratch.q,
            &IkOptions::default(),
        )
        .map(|s| s.q)
        .ok_or_else(|| Failure {
            reason: CommandFailure::Unreachable,
            detail: format!("no joint configuration reaches {}", fmt_pos(target)),
        })
    }

    fn move_joint(
        &mut self,
        target: &Vector3<f64>,
        rotation: UnitQuaternion<f64>,
    ) -> Result<(), Failure> {
        self.check_target(target)?;
        let q = self.ik(target, rotation)?;
        let samples = joint_line(&self.scratch.q, &q, &self.safety.speed);
        match self.check_samples(&samples) {
            Ok(()) => {
                for s in samples {
                    self.push(Step::Joints(s));
                }
                Ok(())
            }
            Err(direct) if direct.reason == CommandFailure::Collision => {
                // Around the obstacle: back off toward the robot, cross over, come in straight.
                let (start, steps_before) = (self.scratch.clone(), self.steps.len());
                self.detour(target, rotation).map_err(|_| {
                    self.rewind(&start, steps_before);
                    direct
                })
            }
            Err(e) => Err(e),
        }
    }

    fn detour(
        &mut self,
        target: &Vector3<f64>,
        rotation: UnitQuaternion<f64>,
    ) -> Result<(), Failure> {
        let back = |p: &Vector3<f64>| {
            let h = Vector3::new(p.x, p.y, 0.0);
            let toward_base = if h.norm() > 1e-6 {
                -h.normalize()
            } else {
                -Vector3::x()
            };
            p + toward_base * 0.15 + Vector3::new(0.0, 0.0, 0.05)
        };
        let tcp = self.scratch.tcp();
        let from = back(&tcp.translation.vector);
        self.move_line(&from, tcp.rotation)?;
        let to = back(target);
        let q = self.ik(&to, rotation)?;
        let samples = joint_line(&self.scratch.q, &q, &self.safety.speed);
        self.check_samples(&samples)?;
        for s in samples {
            self.push(Step::Joints(s));
        }
        self.move_line(target, rotation)
    }

    fn move_line(
        &mut self,
        target: &Vector3<f64>,
        rotation: UnitQuaternion<f64>,
    ) -> Result<(), Failure> {
        self.check_target(target)?;
        let goal = Isometry3::from_parts((*target).into(), rotation);
        let samples =
            cartesian_line(&self.scratch.q, &goal, &self.safety.speed).map_err(|_| Failure {
                reason: CommandFailure::Unreachable,
                detail: format!("no straight path reaches {}", fmt_pos(target)),
            })?;
        self.check_samples(&samples)?;
        for s in samples {
            self.push(Step::Joints(s));
        }
        Ok(())
    }

    fn gripper_to(&mut self, width: f64, release: bool) {
        let from = self.scratch.gripper;
        let steps = ((width - from).abs() / (GRIPPER_SPEED * DT_S)).ceil() as usize;
        for k in 1..steps {
            self.push(Step::Gripper(
                from + (width - from) * k as f64 / steps as f64,
            ));
        }
        if steps > 0 {
            self.push(Step::Gripper(width));
        }
        let holding = self.scratch.held.is_some()
            || self.scratch.handle.is_some()
            || self.scratch.door.is_some();
        if release && holding {
            self.push(Step::Release);
        }
    }

    /// The resting object between the open fingers, if any: (its width across the fingers,
    /// its index).
    fn width_between_fingers(&self) -> Option<(f64, usize)> {
        let tcp = self.scratch.tcp();
        let i = self
            .scratch
            .world
            .object_near(&tcp.translation.vector, 0.03)?;
        let o = &self.scratch.world.objects[i];
        let across = tcp.rotation * Vector3::y();
        let local = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), o.yaw).inverse() * across;
        let width = 2.0 * (local.x.abs() * o.half_extents[0] + local.y.abs() * o.half_extents[1]);
        (width < self.scratch.gripper).then_some((width, i))
    }

    fn pick(&mut self, pos: &Vector3<f64>) -> Result<(), Failure> {
        if let Some(id) = self.scratch.held_id() {
            return fail(
                CommandFailure::GripperNotEmpty,
                format!("the gripper already holds {id}"),
            );
        }
        self.check_target(pos)?;
        let Some(i) = self.scratch.world.object_near(pos, 0.06) else {
            return fail(
                CommandFailure::NothingToGrasp,
                format!("no object within 6 cm of {}", fmt_pos(pos)),
            );
        };
        let o = self.scratch.world.objects[i].clone();
        // Close across the object's narrower side.
        let (yaw, width) = if o.half_extents[1] <= o.half_extents[0] {
            (o.yaw, 2.0 * o.half_extents[1])
        } else {
            (o.yaw + std::f64::consts::FRAC_PI_2, 2.0 * o.half_extents[0])
        };
        if width > 2.0 * FINGER_MAX - 0.01 {
            return fail(
                CommandFailure::NothingToGrasp,
                format!(
                    "{} is {:.3} m wide, more than the gripper opens",
                    o.id, width
                ),
            );
        }
        let rot = top_down(wrap_half_pi(yaw));
        let center = Vector3::from(o.center);
        // Low objects are taken at their middle; a tall one (a jug, a bottle) near its top,
        // so no more than the fingers' length of it is between them.
        let grasp_z = center
            .z
            .max(center.z + o.half_extents[2] - GRASP_DEPTH)
            .max(TABLE_TOP_Z + 0.012);
        let grasp = Vector3::new(center.x, center.y, grasp_z);
        let above = grasp + Vector3::new(0.0, 0.0, 0.10 + o.half_extents[2]);
        self.gripper_to(2.0 * FINGER_MAX, false);
        self.move_joint(&above, rot)?;
        self.ignore.push(BodyTag::Object(i));
        self.move_line(&grasp, rot)?;
        self.gripper_to(width, false);
        self.push(Step::Grasp(i));
        self.ignore.clear();
        self.move_line(&above, rot)?;
        Ok(())
    }

    fn place(&mut self, pos: &Vector3<f64>) -> Result<(), Failure> {
        let Some(g) = self.scratch.held.clone() else {
            return fail(
                CommandFailure::GripperEmpty,
                "the gripper holds nothing to place",
            );
        };
        self.check_target(pos)?;
        let o = self.scratch.world.objects[g.object].clone();
        let world = &self.scratch.world;
        let z = world.support_z(pos.x, pos.y, o.half_extents, o.yaw, Some(g.object));
        // Into a container: let go 2 cm above its rim, and the object falls in.
        let z = match world.container_under(pos.x, pos.y, o.half_extents, o.yaw, Some(g.object)) {
            Some(c) => world.objects[c].top() + 0.02,
            None => z,
        };
        let object_at = Vector3::new(pos.x, pos.y, z + o.half_extents[2] + 0.002);
        let tcp = self.scratch.tcp();
        // Keep the grasp: the TCP goes where it must for the object to land at the point.
        let offset = tcp.translation.vector - Vector3::from(o.center);
        let down = object_at + offset;
        let above = down + Vector3::new(0.0, 0.0, 0.10);
        self.move_joint(&above, tcp.rotation)?;
        self.move_line(&down, tcp.rotation)?;
        self.gripper_to(2.0 * FINGER_MAX, true);
        self.move_line(&above, tcp.rotation)?;
        Ok(())
    }

    #[allow(clippy::needless_range_loop)] // x, y, z of three arrays at once
    fn hand_over(&mut self, pos: &Vector3<f64>) -> Result<(), Failure> {
        if self.scratch.held.is_none() {
            return fail(
                CommandFailure::GripperEmpty,
                "the gripper holds nothing to hand over",
            );
        }
        // The robot meets the person's hand: a hand beyond the robot's reach or the workspace
        // box is met at the edge (5 cm inside the box, at most 0.75 m out from the base); the
        // person reaches the rest of the way.
        let mut meet = *pos;
        for i in 0..3 {
            meet[i] = meet[i].clamp(
                self.safety.workspace_min[i] + 0.05,
                self.safety.workspace_max[i] - 0.05,
            );
        }
        let out = Vector3::new(meet.x, meet.y, 0.0);
        if out.norm() > HAND_OVER_REACH_M {
            let scaled = out.normalize() * HAND_OVER_REACH_M;
            meet.x = scaled.x;
            meet.y = scaled.y;
        }
        let pos = &meet;
        let rot = self.scratch.tcp().rotation;
        self.move_joint(pos, rot)?;
        let from = self.scratch.gripper;
        let steps = ((2.0 * FINGER_MAX - from) / (GRIPPER_SPEED * DT_S)).ceil() as usize;
        for k in 1..=steps {
            self.push(Step::Gripper(
                from + (2.0 * FINGER_MAX - from) * k as f64 / steps as f64,
            ));
        }
        let at = self.scratch.tcp().translation.vector;
        self.push(Step::HandOver(at.into()));
        Ok(())
    }

    fn open_drawer(&mut self, pos: &Vector3<f64>) -> Result<(), Failure> {
        if let Some(id) = self.scratch.held_id() {
            return fail(
                CommandFailure::GripperNotEmpty,
                format!("the gripper holds {id}"),
            );
        }
        self.check_target(pos)?;
        let Some(d) = self.scratch.world.drawer_near(pos, 0.04) else {
            return fail(
                CommandFailure::NothingToGrasp,
                format!("no drawer handle within 4 cm of {}", fmt_pos(pos)),
            );
        };
        if self.scratch.world.drawers[d].is_open() {
            return Ok(());
        }
        let handle = self.scratch.world.drawers[d].handle();
        self.first_that_works(handle_approaches(Vector3::x()), |p, (rot, standoff)| {
            p.open_drawer_with(d, &handle, rot, standoff)
        })
    }

    /// Tries each way in turn until one plans, undoing each failed try; the first try's
    /// failure when none does.
    fn first_that_works<A>(
        &mut self,
        ways: impl IntoIterator<Item = A>,
        mut attempt: impl FnMut(&mut Self, A) -> Result<(), Failure>,
    ) -> Result<(), Failure> {
        let (start, steps_before) = (self.scratch.clone(), self.steps.len());
        let mut first_failure = None;
        for way in ways {
            match attempt(self, way) {
                Ok(()) => return Ok(()),
                Err(f) => {
                    first_failure.get_or_insert(f);
                    self.rewind(&start, steps_before);
                    self.ignore.clear();
                }
            }
        }
        Err(first_failure.unwrap_or(Failure {
            reason: CommandFailure::Unreachable,
            detail: String::new(),
        }))
    }

    fn open_drawer_with(
        &mut self,
        d: usize,
        handle: &Vector3<f64>,
        rot: UnitQuaternion<f64>,
        standoff: f64,
    ) -> Result<(), Failure> {
        let before = handle - Vector3::new(standoff, 0.0, 0.0);
        let pulled = handle - Vector3::new(DRAWER_PULL, 0.0, 0.0);
        let clear = pulled - Vector3::new(0.06, 0.0, 0.0);
        self.gripper_to(2.0 * FINGER_MAX, false);
        self.move_joint(&before, rot)?;
        self.ignore.push(BodyTag::Drawer(d));
        self.move_line(handle, rot)?;
        self.gripper_to(crate::world::HANDLE_WIDTH, false);
        self.push(Step::GraspHandle(d));
        self.move_line(&pulled, rot)?;
        self.gripper_to(2.0 * FINGER_MAX, true);
        self.move_line(&clear, rot)?;
        self.ignore.clear();
        self.collisions = CollisionWorld::new(&self.scratch.world);
        Ok(())
    }

    /// Joint samples from the current joints to `q`, checked, then pushed.
    fn move_joints_to(&mut self, q: Joints) -> Result<(), Failure> {
        let samples = joint_line(&self.scratch.q, &q, &self.safety.speed);
        self.check_samples(&samples)?;
        for s in samples {
            self.push(Step::Joints(s));
        }
        Ok(())
    }

    /// One joint turned by `angle` (within its limits), the others kept.
    fn turn_joint(&mut self, joint: usize, angle: f64, what: &str) -> Result<(), Failure> {
        use crate::kinematics::{Q_MAX, Q_MIN};
        if !(-2.0 * std::f64::consts::PI..=2.0 * std::f64::consts::PI).contains(&angle) {
            return fail(
                CommandFailure::InvalidArgument,
                format!("{what} by {angle:.3} rad: more than a full turn"),
            );
        }
        let mut q = self.scratch.q;
        q[joint] += angle;
        if q[joint] < Q_MIN[joint] || q[joint] > Q_MAX[joint] {
            return fail(
                CommandFailure::Unreachable,
                format!(
                    "{what} by {angle:.3} rad needs joint {} at {:.3} rad, beyond its limits",
                    joint + 1,
                    q[joint]
                ),
            );
        }
        self.move_joints_to(q)
    }

    fn twist(&mut self, angle: f64) -> Result<(), Failure> {
        // Joint 7 turns the hand about the flange axis, the TCP's z: counter-clockwise seen
        // from above is a negative turn about it when the gripper points down.
        let z = self.scratch.tcp().rotation * Vector3::z();
        if z.z.abs() < 0.9 {
            return fail(
                CommandFailure::Unreachable,
                "twist_gripper needs the gripper pointing up or down",
            );
        }
        self.turn_joint(6, angle * z.z.signum(), "twisting the gripper")
    }

    fn rotate_base(&mut self, angle: f64) -> Result<(), Failure> {
        // Joint 1's axis is the base's vertical.
        self.turn_joint(0, angle, "turning the arm")
    }

    fn squeeze(&mut self) -> Result<(), Failure> {
        if self.scratch.held.is_none() {
            return fail(
                CommandFailure::GripperEmpty,
                "the gripper holds nothing to squeeze",
            );
        }
        let width = self.scratch.gripper;
        let pressed = (width - 0.01).max(0.0);
        self.gripper_to(pressed, false);
        self.push(Step::Squeeze);
        self.gripper_to(width, false);
        Ok(())
    }

    fn pour(&mut self, pos: &Vector3<f64>, height: f64) -> Result<(), Failure> {
        let Some(g) = self.scratch.held.clone() else {
            return fail(
                CommandFailure::GripperEmpty,
                "the gripper holds nothing to pour from",
            );
        };
        self.check_target(pos)?;
        let world = &self.scratch.world;
        let from = world.objects[g.object].clone();
        if !from.container || from.fill_m <= 0.0 {
            return fail(
                CommandFailure::InvalidArgument,
                format!("{} holds nothing to pour", from.id),
            );
        }
        let Some(i) = world.object_near(pos, 0.06) else {
            return fail(
                CommandFailure::NothingToGrasp,
                format!("no object within 6 cm of {} to pour into", fmt_pos(pos)),
            );
        };
        let into = world.objects[i].clone();
        if !into.container {
            return fail(
                CommandFailure::InvalidArgument,
                format!("{} is not a container", into.id),
            );
        }
        let inner = 2.0 * into.half_extents[2] - crate::world::CONTAINER_WALL;
        if !(0.0..=inner).contains(&height) {
            return fail(
                CommandFailure::InvalidArgument,
                format!(
                    "{} is {:.3} m deep inside: no level of {height:.3} m",
                    into.id, inner
                ),
            );
        }
        let need = (height - into.fill_m).max(0.0) * into.inner_area() / from.inner_area();
        if need > from.fill_m + 1e-9 {
            return fail(
                CommandFailure::InvalidArgument,
                format!(
                    "{} holds {:.3} m of liquid, {:.3} m short of filling {} to {height:.3} m",
                    from.id,
                    from.fill_m,
                    need - from.fill_m,
                    into.id
                ),
            );
        }
        // Beside the container on the robot's side, its bottom 3 cm above the rim; then
        // tilted toward the container about the horizontal through the TCP, and back.
        let toward_base = {
            let h = Vector3::new(into.center[0], into.center[1], 0.0);
            if h.norm() > 1e-6 {
                -h.normalize()
            } else {
                -Vector3::x()
            }
        };
        let beside = into.footprint()[0].max(into.footprint()[1])
            + from.footprint()[0].max(from.footprint()[1])
            + 0.01;
        let jug_at = Vector3::new(into.center[0], into.center[1], 0.0)
            + toward_base * beside
            + Vector3::new(0.0, 0.0, into.top() + 0.03 + from.half_extents[2]);
        let tcp = self.scratch.tcp();
        let offset = tcp.translation.vector - Vector3::from(from.center);
        let upright = jug_at + offset;
        self.move_joint(&upright, tcp.rotation)?;
        let axis = toward_base.cross(&Vector3::z()).normalize();
        let tilt = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), POUR_TILT)
            * tcp.rotation;
        let tilted = self.ik(&upright, tilt)?;
        self.move_joints_to(tilted)?;
        self.push(Step::Pour { into: i, height });
        let back = self.ik(&upright, tcp.rotation)?;
        self.move_joints_to(back)?;
        Ok(())
    }

    fn draw(&mut self, points: &[[f64; 3]]) -> Result<(), Failure> {
        let Some(g) = self.scratch.held.clone() else {
            return fail(
                CommandFailure::GripperEmpty,
                "the gripper holds no pen to draw with",
            );
        };
        if points.is_empty() || points.len() > MAX_PATH_POINTS {
            return fail(
                CommandFailure::InvalidArgument,
                format!("a path of {} points (1 to {MAX_PATH_POINTS})", points.len()),
            );
        }
        let tip = Vector3::from(self.scratch.pen_tip().unwrap_or_default());
        let tcp = self.scratch.tcp();
        let offset = tcp.translation.vector - tip;
        let surface = |p: &[f64; 3], world: &World| {
            let z = world.support_z(p[0], p[1], [0.002, 0.002, 0.0], 0.0, Some(g.object));
            Vector3::new(p[0], p[1], z + PEN_CLEARANCE)
        };
        let first = surface(&points[0], &self.scratch.world);
        for p in points {
            self.check_target(&(surface(p, &self.scratch.world) + offset))?;
        }
        self.move_joint(
            &(first + offset + Vector3::new(0.0, 0.0, 0.03)),
            tcp.rotation,
        )?;
        self.move_line(&(first + offset), tcp.rotation)?;
        self.push(Step::Pen(true));
        for p in &points[1..] {
            let at = surface(p, &self.scratch.world);
            self.move_line(&(at + offset), tcp.rotation)?;
        }
        self.push(Step::Pen(false));
        let last = self.scratch.tcp().translation.vector;
        self.move_line(&(last + Vector3::new(0.0, 0.0, 0.03)), tcp.rotation)?;
        Ok(())
    }

    fn open_door(&mut self, pos: &Vector3<f64>) -> Result<(), Failure> {
        if let Some(id) = self.scratch.held_id() {
            return fail(
                CommandFailure::GripperNotEmpty,
                format!("the gripper holds {id}"),
            );
        }
        self.check_target(pos)?;
        let Some(d) = self.scratch.world.door_near(pos, 0.05) else {
            return fail(
                CommandFailure::NothingToGrasp,
                format!("no door handle within 5 cm of {}", fmt_pos(pos)),
            );
        };
        let door = self.scratch.world.doors[d].clone();
        if door.angle >= DOOR_OPEN_RAD {
            return Ok(());
        }
        self.first_that_works(0..2, |p, roll| p.open_door_with(d, &door, roll))
    }

    fn open_door_with(
        &mut self,
        d: usize,
        door: &crate::world::Door,
        roll: usize,
    ) -> Result<(), Failure> {
        // Into the handle along the face's inward normal, as at a drawer; then around the
        // hinge in steps, the hand turning with the door; let go and back off.
        let rot_at = |angle: f64| approach(-door.outward(angle))[roll];
        let handle = door.handle();
        let before = handle + door.outward(door.angle) * 0.10;
        self.gripper_to(2.0 * FINGER_MAX, false);
        self.move_joint(&before, rot_at(door.angle))?;
        self.ignore.push(BodyTag::Door(d));
        self.move_line(&handle, rot_at(door.angle))?;
        self.gripper_to(crate::world::DOOR_HANDLE_WIDTH, false);
        self.push(Step::GraspDoor(d));
        let steps = ((DOOR_SWING_RAD - door.angle) / DOOR_STEP_RAD)
            .ceil()
            .max(1.0) as usize;
        for k in 1..=steps {
            let angle = door.angle + (DOOR_SWING_RAD - door.angle) * k as f64 / steps as f64;
            self.move_line(&door.handle_at(angle), rot_at(angle))?;
        }
        self.gripper_to(2.0 * FINGER_MAX, true);
        let out = door.handle_at(DOOR_SWING_RAD) + door.outward(DOOR_SWING_RAD) * 0.06;
        self.move_line(&out, rot_at(DOOR_SWING_RAD))?;
        self.ignore.clear();
        self.collisions = CollisionWorld::new(&self.scratch.world);
        Ok(())
    }

    fn point_at(&mut self, pos: &Vector3<f64>) -> Result<(), Failure> {
        self.check_target(pos)?;
        let yaw = yaw_of(&self.scratch.tcp().rotation);
        // From above, the gripper pointing down at it; else from the robot's side.
        let dir = Vector3::new(pos.x, pos.y, 0.0);
        let dir = if dir.norm() > 1e-6 {
            dir.normalize()
        } else {
            Vector3::x()
        };
        let [a, b] = approach(dir);
        // A held object stays in the gripper and keeps its length clear of the target.
        let held = self
            .scratch
            .held
            .as_ref()
            .map(|g| 2.0 * self.scratch.world.objects[g.object].half_extents[2]);
        let standoff = 0.15 + held.unwrap_or(0.0);
        let tries = [
            (pos + Vector3::new(0.0, 0.0, standoff), top_down(yaw)),
            (pos - (a * Vector3::z()) * standoff, a),
            (pos - (b * Vector3::z()) * standoff, b),
        ];
        self.first_that_works(tries, |p, (at, rot)| {
            if held.is_none() {
                p.gripper_to(0.0, false);
            }
            p.move_joint(&at, rot)
        })
    }
}

/// How far the pourer tilts, radians.
pub const POUR_TILT: f64 = 1.0;
/// Most points in a drawn path.
pub const MAX_PATH_POINTS: usize = 256;
/// How far above the surface the pen tip runs, metres (the pen's collision box stops 3 mm
/// short of its tip, so the tip touches the paper).
pub const PEN_CLEARANCE: f64 = 0.0005;
/// How far a door is swung open, radians.
pub const DOOR_SWING_RAD: f64 = 1.2;
/// A door counts as open from this angle on, radians.
pub const DOOR_OPEN_RAD: f64 = 1.0;
/// The door is swung in steps of at most this, radians.
pub const DOOR_STEP_RAD: f64 = 0.1;

/// How far a drawer is pulled open, metres.
pub const DRAWER_PULL: f64 = 0.12;
/// The gripper approaches vertical faces pitched down by this much, radians: level
/// approaches run joint 6 into its limit near the robot's plane of symmetry.
pub const APPROACH_PITCH: f64 = 0.35;

/// The two orientations (fingers closing horizontally, either roll) that point the gripper
/// along the horizontal direction `dir`, pitched down by [`APPROACH_PITCH`].
pub fn approach(dir: Vector3<f64>) -> [UnitQuaternion<f64>; 2] {
    approach_pitched(dir, APPROACH_PITCH)
}

/// [`approach`] pitched down by `pitch` (negative: up, from below).
pub fn approach_pitched(dir: Vector3<f64>, pitch: f64) -> [UnitQuaternion<f64>; 2] {
    let (s, c) = pitch.sin_cos();
    let z = Vector3::new(dir.x * c, dir.y * c, -s);
    let y = Vector3::new(-dir.y, dir.x, 0.0);
    [facing(z, y), facing(z, -y)]
}

/// The ways to approach a drawer handle along `dir`: (orientation, how far in front of the
/// handle it starts). [`approach`] first (pitched down, from 10 cm); then from below, pitched
/// up, the hand clear of a drawer pulled open above (a drawer open beside it leaves no room
/// for the wrist: the handle sits 12 cm deep between the drawers' sides).
fn handle_approaches(dir: Vector3<f64>) -> Vec<(UnitQuaternion<f64>, f64)> {
    [
        (APPROACH_PITCH, 0.10),
        (-APPROACH_PITCH, 0.10),
        (-APPROACH_PITCH, 0.14),
        (-0.6, 0.10),
    ]
    .into_iter()
    .flat_map(|(pitch, standoff)| approach_pitched(dir, pitch).map(|rot| (rot, standoff)))
    .collect()
}

fn check_finite(p: &Primitive) -> Result<(), Failure> {
    let values: Vec<f64> = match p {
        Primitive::MoveGripperToPos { pos_m }
        | Primitive::PickUpObjAtPos { pos_m }
        | Primitive::PlaceObjAtPos { pos_m }
        | Primitive::HandOverAtPos { pos_m }
        | Primitive::OpenDrawerAtPos { pos_m }
        | Primitive::OpenDoorAtPos { pos_m }
        | Primitive::PointAtPos { pos_m } => pos_m.to_vec(),
        Primitive::TwistGripper { angle_rad } | Primitive::RotateInPlace { angle_rad } => {
            vec![*angle_rad]
        }
        Primitive::PourIntoObjAtPos { pos_m, height_m } => {
            let mut v = pos_m.to_vec();
            v.push(*height_m);
            v
        }
        Primitive::DrawPath { points_m } => points_m.iter().flatten().copied().collect(),
        Primitive::MoveInDirection {
            direction,
            distance_m,
        } => {
            let mut v = direction.to_vec();
            v.push(*distance_m);
            v
        }
        _ => Vec::new(),
    };
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        fail(
            CommandFailure::InvalidArgument,
            "a coordinate is NaN or infinite",
        )
    }
}

/// The arm with a queue of planned steps: what the robot agent drives.
#[derive(Clone, Debug)]
pub struct Panda {
    /// The physical state.
    pub state: ArmState,
    /// Safety limits.
    pub safety: Safety,
    queue: VecDeque<Step>,
    prev_q: Joints,
}

impl Panda {
    /// The arm at the ready pose in a world.
    pub fn new(world: World, safety: Safety) -> Self {
        Self {
            state: ArmState::new(world),
            safety,
            queue: VecDeque::new(),
            prev_q: READY,
        }
    }

    /// Whether a motion is under way.
    pub fn busy(&self) -> bool {
        !self.queue.is_empty()
    }

    /// Plans a primitive and queues it; on failure nothing moves.
    pub fn start(&mut self, primitive: &Primitive) -> Result<(), Failure> {
        let steps = Planner::new(&self.state, &self.safety).plan(primitive)?;
        self.queue.extend(steps);
        Ok(())
    }

    /// Advances one control period. Returns true when the queued motion just finished.
    pub fn step(&mut self) -> bool {
        self.prev_q = self.state.q;
        let Some(step) = self.queue.pop_front() else {
            return false;
        };
        self.state.apply(&step);
        // Zero-time steps (grasp, release) share the period with the next motion sample.
        while self.queue.front().is_some_and(instant) {
            let s = self.queue.pop_front().unwrap_or(Step::Release);
            self.state.apply(&s);
        }
        self.queue.is_empty()
    }

    /// Stops now: the queued motion is replaced by a braking ramp within the acceleration
    /// limits, from the current joint velocity to rest. The gripper keeps what it holds.
    pub fn stop(&mut self) {
        self.queue.clear();
        let v: Joints = std::array::from_fn(|i| (self.state.q[i] - self.prev_q[i]) / DT_S);
        let scale = self.safety.speed.joint_scale;
        let n = (0..7)
            .map(|i| (v[i].abs() / (crate::kinematics::A_MAX[i] * scale * DT_S)).ceil() as usize)
            .max()
            .unwrap_or(0);
        let mut q = self.state.q;
        for k in 1..=n {
            let f = 1.0 - k as f64 / n as f64;
            for i in 0..7 {
                q[i] += v[i] * f * DT_S;
            }
            crate::kinematics::clamp(&mut q);
            self.queue.push_back(Step::Joints(q));
        }
    }

    /// Runs queued steps to the end (for tests and offline use). Returns the steps taken.
    pub fn run_to_end(&mut self) -> usize {
        let mut n = 0;
        while self.busy() {
            self.step();
            n += 1;
        }
        n
    }
}
