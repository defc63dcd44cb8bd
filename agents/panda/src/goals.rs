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
    /// The TCP moved no more than `max_m` from where it started (nothing was done).
    GripperStill {
        /// Most displacement, metres.
        max_m: f64,
    },
    /// The arm came to rest at least `min_m` short of a point it was moving to (it stopped).
    StoppedShort {
        /// The point, metres.
        point_m: [f64; 3],
        /// Least distance left, metres.
        min_m: f64,
    },
    /// A resting object moved at least `min_m` along a direction (it was pushed).
    ObjectMoved {
        /// Object id.
        object: String,
        /// The direction (normalised here).
        direction: [f64; 3],
        /// Least displacement along it, metres.
        min_m: f64,
    },
    /// The object rests inside a container (below its rim, within its walls).
    ObjectInside {
        /// Object id.
        object: String,
        /// The container's id.
        container: String,
    },
    /// The liquid in a container stands within `tolerance_m` of a height above its floor.
    Filled {
        /// The container's id.
        object: String,
        /// The height, metres.
        height_m: f64,
        /// Tolerance, metres.
        tolerance_m: f64,
    },
    /// The object turned at least `min_rad` counter-clockwise seen from above (a cap or lid
    /// unscrewed: in the box world the held object turns as one).
    Turned {
        /// Object id.
        object: String,
        /// Least turn, radians.
        min_rad: f64,
    },
    /// The held object was squeezed above a container's opening.
    SqueezedOver {
        /// Object id.
        object: String,
        /// The container's id.
        container: String,
    },
    /// The door is open at least `min_rad`.
    DoorOpen {
        /// The door's name.
        door: String,
        /// Least angle, radians.
        min_rad: f64,
    },
    /// The arm turned at least `min_rad` about its base's vertical axis (joint 1), either way.
    BaseTurned {
        /// Least turn, radians.
        min_rad: f64,
    },
    /// What the pen drew since the start has the shape of a path: every drawn point lies
    /// within `tolerance_m` of the path and every corner of the path within `tolerance_m` of
    /// a drawn point, once the two are centred on each other (the shape may be drawn anywhere);
    /// and all of it lies on an object (the paper).
    Drew {
        /// The shape, a polyline of (x, y) points, metres.
        shape: Vec<[f64; 2]>,
        /// The object drawn on.
        on: String,
        /// Tolerance, metres.
        tolerance_m: f64,
    },
}

/// Distance from a point to a segment, in the plane.
fn to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (x, y) = (a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
    (x * x + y * y).sqrt()
}

/// The centre of a set of points' bounding box.
fn centre(points: &[[f64; 2]]) -> [f64; 2] {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for i in 0..2 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    [f64::midpoint(lo[0], hi[0]), f64::midpoint(lo[1], hi[1])]
}

/// Whether drawn points have a shape (see [`Goal::Drew`]).
pub fn same_shape(drawn: &[[f64; 2]], shape: &[[f64; 2]], tolerance: f64) -> bool {
    if drawn.is_empty() || shape.is_empty() {
        return false;
    }
    let (cd, cs) = (centre(drawn), centre(shape));
    let moved: Vec<[f64; 2]> = shape
        .iter()
        .map(|p| [p[0] - cs[0] + cd[0], p[1] - cs[1] + cd[1]])
        .collect();
    let near_path = |p: [f64; 2]| {
        if moved.len() == 1 {
            to_segment(p, moved[0], moved[0]) <= tolerance
        } else {
            moved
                .windows(2)
                .any(|w| to_segment(p, w[0], w[1]) <= tolerance)
        }
    };
    drawn.iter().all(|p| near_path(*p))
        && moved.iter().all(|c| {
            drawn
                .iter()
                .any(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt() <= tolerance)
        })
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
            Self::GripperStill { max_m } => {
                (end.tcp().translation.vector - start.tcp().translation.vector).norm() <= *max_m
            }
            Self::ObjectMoved {
                object,
                direction,
                min_m,
            } => {
                let d = Vector3::from(*direction);
                match (start.world.object(object), end.world.object(object)) {
                    (Some(a), Some(b)) if d.norm() > 1e-9 && b.placement == Placement::Resting => {
                        (Vector3::from(b.center) - Vector3::from(a.center)).dot(&d.normalize())
                            >= *min_m
                    }
                    _ => false,
                }
            }
            Self::Turned { object, min_rad } => {
                match (start.world.object(object), end.world.object(object)) {
                    (Some(a), Some(b)) => crate::world::wrap_pi(b.yaw - a.yaw) >= *min_rad,
                    _ => false,
                }
            }
            Self::BaseTurned { min_rad } => (end.q[0] - start.q[0]).abs() >= *min_rad,
            Self::Drew {
                shape,
                on,
                tolerance_m,
            } => {
                let Some(paper) = end.world.object(on) else {
                    return false;
                };
                let drawn: Vec<[f64; 2]> = end.strokes
                    [start.strokes.len().min(end.strokes.len())..]
                    .iter()
                    .flatten()
                    .map(|p| [p[0], p[1]])
                    .collect();
                drawn.iter().all(|p| paper.covers(p[0], p[1], 0.0))
                    && same_shape(&drawn, shape, *tolerance_m)
            }
            other => other.holds(end),
        }
    }

    /// Whether the goal holds in a state. The goals about change ([`Goal::GripperMoved`],
    /// [`Goal::GripperStill`], [`Goal::ObjectMoved`], [`Goal::Turned`], [`Goal::BaseTurned`],
    /// [`Goal::Drew`]) need a start: they never hold on one state alone (see
    /// [`Goal::achieved`]).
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
            Self::GripperMoved { .. }
            | Self::GripperStill { .. }
            | Self::ObjectMoved { .. }
            | Self::Turned { .. }
            | Self::BaseTurned { .. }
            | Self::Drew { .. } => false,
            Self::StoppedShort { point_m, min_m } => {
                (state.tcp().translation.vector - Vector3::from(*point_m)).norm() >= *min_m
            }
            Self::ObjectInside { object, container } => {
                match (state.world.object(object), state.world.object(container)) {
                    (Some(o), Some(c)) => {
                        o.placement == Placement::Resting
                            && c.covers(o.center[0], o.center[1], crate::world::CONTAINER_WALL)
                            && o.center[2] < c.top()
                            && o.center[2] > c.center[2] - c.half_extents[2]
                    }
                    _ => false,
                }
            }
            Self::Filled {
                object,
                height_m,
                tolerance_m,
            } => state
                .world
                .object(object)
                .is_some_and(|o| (o.fill_m - height_m).abs() <= *tolerance_m),
            Self::SqueezedOver { object, container } => {
                state.world.object(container).is_some_and(|c| {
                    state.squeezes.iter().any(|s| {
                        &s.object == object && c.covers(s.at[0], s.at[1], 0.0) && s.at[2] > c.top()
                    })
                })
            }
            Self::DoorOpen { door, min_rad } => state
                .world
                .doors
                .iter()
                .any(|d| &d.name == door && d.angle >= *min_rad),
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
