//! Goal predicates for evaluation: what must hold after a trial for it to count as executed.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::sim::ArmState;
use crate::world::Placement;

/// A goal a trial can have.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "goal", rename_all = "snake_case", deny_unknown_fields)]
pub enum Goal {
    /// The drawer at (row, col) is open.
    DrawerOpen {
        /// Row, 0 at the top.
        row: usize,
        /// Column, 0 at +y.
        col: usize,
    },
    /// The gripper holds the object.
    ObjectHeld {
        /// Object id.
        object: String,
    },
    /// The object rests (or is held) within `radius_m` of a point.
    ObjectNear {
        /// Object id.
        object: String,
        /// The point, metres.
        point_m: [f64; 3],
        /// Radius, metres.
        radius_m: f64,
    },
    /// The object was held at the person's hand position and released there.
    HandedOver {
        /// Object id.
        object: String,
        /// Where the hand was, metres.
        hand_m: [f64; 3],
        /// How close the release had to be, metres.
        radius_m: f64,
    },
    /// The robot took the object: it is in the gripper or was handed to the person.
    ObjectTaken {
        /// Object id.
        object: String,
    },
    /// The object was let go of and rests in the world (not held, not with the person).
    Released {
        /// Object id.
        object: String,
    },
    /// The TCP is within `radius_m` of a point.
    GripperNear {
        /// The point, metres.
        point_m: [f64; 3],
        /// Radius, metres.
        radius_m: f64,
    },
    /// The TCP moved at least `min_m` along a direction from where it started.
    GripperMoved {
        /// The direction (normalised here).
        direction: [f64; 3],
        /// Least displacement along it, metres.
        min_m: f64,
    },
}

impl Goal {
    /// Whether the goal was reached by going from `start` to `end` (the goals about motion
    /// compare the two; the others look at `end` only).
    pub fn achieved(&self, start: &ArmState, end: &ArmState) -> bool {
        match self {
            Self::GripperMoved { direction, min_m } => {
                let d = Vector3::from(*direction);
                let moved = end.tcp().translation.vector - start.tcp().translation.vector;
                d.norm() > 1e-9 && moved.dot(&d.normalize()) >= *min_m
            }
            other => other.holds(end),
        }
    }

    /// Whether the goal holds in a state. A [`Goal::GripperMoved`] needs a start: it never
    /// holds on one state alone (see [`Goal::achieved`]).
    pub fn holds(&self, state: &ArmState) -> bool {
        match self {
            Self::ObjectTaken { object } => state.world.object(object).is_some_and(|o| {
                matches!(o.placement, Placement::Held | Placement::WithPerson { .. })
            }),
            Self::Released { object } => state
                .world
                .object(object)
                .is_some_and(|o| o.placement == Placement::Resting),
            Self::GripperNear { point_m, radius_m } => {
                (state.tcp().translation.vector - Vector3::from(*point_m)).norm() <= *radius_m
            }
            Self::GripperMoved { .. } => false,
            Self::DrawerOpen { row, col } => state
                .world
                .drawer(*row, *col)
                .is_some_and(crate::world::Drawer::is_open),
            Self::ObjectHeld { object } => state.held_id() == Some(object.as_str()),
            Self::ObjectNear {
                object,
                point_m,
                radius_m,
            } => state.world.object(object).is_some_and(|o| {
                !matches!(o.placement, Placement::WithPerson { .. })
                    && (Vector3::from(o.center) - Vector3::from(*point_m)).norm() <= *radius_m
            }),
            Self::HandedOver {
                object,
                hand_m,
                radius_m,
            } => state.handovers.iter().any(|h| {
                &h.object == object
                    && (Vector3::from(h.at) - Vector3::from(*hand_m)).norm() <= *radius_m
            }),
        }
    }
}
