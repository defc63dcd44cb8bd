//! What became of a trial: which candidate the robot pointed at, and whether the goal's
//! command succeeded.

use deixis_panda::world::World;
use deixis_runtime::Incoming;
use deixis_schemas::{streams, Answer, Primitive, RobotCommand, RobotResult, Target};
use nalgebra::Vector3;

/// Which candidate the robot's gripper points at: the one nearest the line along the
/// gripper's z axis, in front of it.
pub fn pointed_at(world: &World, tcp: &Vector3<f64>, axis: &Vector3<f64>) -> Option<Target> {
    let mut candidates: Vec<(Target, Vector3<f64>)> = world
        .objects
        .iter()
        .map(|o| {
            (
                Target::Object {
                    id: o.id.clone(),
                    label: o.label.clone(),
                },
                Vector3::from(o.center),
            )
        })
        .collect();
    candidates.extend(world.drawers.iter().map(|d| {
        (
            Target::Drawer {
                row: d.row as u32,
                col: d.col as u32,
            },
            d.handle(),
        )
    }));
    let mut best: Option<(f64, Target)> = None;
    for (t, p) in candidates {
        let along = (p - tcp).dot(axis);
        if along <= 0.0 {
            continue;
        }
        let off = ((p - tcp) - axis * along).norm();
        if best.as_ref().is_none_or(|(d, _)| off < *d) {
            best = Some((off, t));
        }
    }
    best.map(|(_, t)| t)
}

/// What became of a trial's request once the person said "yes": the command that carries
/// out the goal (opening the drawer, handing the object over) and whether it succeeded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Outcome {
    answered_yes: bool,
    goal: Option<u64>,
    executed: Option<bool>,
}

impl Outcome {
    /// The person answered.
    pub fn answer(&mut self, answer: Answer) {
        self.answered_yes = answer == Answer::Yes;
    }

    /// A robot command or result (other streams and undecodable messages are ignored).
    pub fn observe(&mut self, input: &Incoming) {
        if streams::ROBOT_COMMAND.is(&input.stream) {
            if let Ok(c) = input.decode::<RobotCommand>() {
                let goal = matches!(
                    c.primitive,
                    Primitive::OpenDrawerAtPos { .. } | Primitive::HandOverAtPos { .. }
                );
                if self.answered_yes && goal {
                    self.goal = Some(c.command_id);
                    self.executed = None;
                }
            }
        } else if let Ok(r) = input.decode::<RobotResult>() {
            if self.goal == Some(r.command_id) {
                self.executed = Some(r.ok);
            }
        }
    }

    /// The person said "yes" and the robot has reported the goal's result.
    pub fn finished(&self) -> bool {
        self.answered_yes && self.executed.is_some()
    }

    /// Execution success: `None` unless the person said "yes".
    pub fn execution_ok(&self) -> Option<bool> {
        self.answered_yes.then_some(self.executed == Some(true))
    }
}
