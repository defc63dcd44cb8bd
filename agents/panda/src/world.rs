//! The world the arm works in: the table, the 8 x 8 drawer cabinet of the open-drawers task,
//! a tool rack, and table-top objects. Everything is a box (cuboid) with a pose; drawers are
//! prismatic joints along the cabinet's outward normal.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Height of the table top in the base frame (the robot stands on it), metres.
pub const TABLE_TOP_Z: f64 = 0.0;
/// Rows and columns of drawers.
pub const DRAWER_GRID: usize = 8;
/// Width and height of one drawer front, metres.
pub const DRAWER_SIZE: f64 = 0.075;
/// The cabinet's front face is the plane x = this, facing the robot (-x), metres.
pub const CABINET_FRONT_X: f64 = 0.65;
/// Depth of the cabinet along x, metres.
pub const CABINET_DEPTH: f64 = 0.30;
/// Height of the bottom of the lowest drawer above the table, metres.
pub const CABINET_BOTTOM_Z: f64 = 0.15;
/// How far a handle stands out of the drawer front, metres.
pub const HANDLE_DEPTH: f64 = 0.025;
/// Width of a handle (a pull grasped from its sides), metres.
pub const HANDLE_WIDTH: f64 = 0.03;
/// Height of a handle (what the fingers close on when they close vertically), metres.
pub const HANDLE_HEIGHT: f64 = 0.02;
/// How far a drawer opens at most, metres.
pub const DRAWER_TRAVEL: f64 = 0.20;
/// A drawer counts as open from this opening on, metres.
pub const DRAWER_OPEN_AT: f64 = 0.10;

/// A static box: table, cabinet carcass, rack.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fixture {
    /// Name (`table`).
    pub name: String,
    /// Centre, base frame, metres.
    pub center: [f64; 3],
    /// Half extents along x, y, z, metres.
    pub half_extents: [f64; 3],
}

/// Where an object is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Placement {
    /// Resting in the world at its pose.
    Resting,
    /// In the gripper.
    Held,
    /// Handed over: the person took it at this position.
    WithPerson {
        /// Where the hand-over happened, metres.
        at: [f64; 3],
    },
}

/// A movable object (a tool, a cup).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Object {
    /// Stable id (`obj-3`).
    pub id: String,
    /// Label (`hex_screwdriver`).
    pub label: String,
    /// Centre, base frame, metres.
    pub center: [f64; 3],
    /// Rotation about z, radians.
    pub yaw: f64,
    /// Half extents along the object's own axes, metres.
    pub half_extents: [f64; 3],
    /// Where it is.
    pub placement: Placement,
    /// An open-topped container (a cup, a jug, a bin): what is released over its opening
    /// falls in, and liquid can be poured into it.
    #[serde(default, skip_serializing_if = "is_false")]
    pub container: bool,
    /// Height of the liquid in it above its floor, metres (a container's).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub fill_m: f64,
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if passes a reference
fn is_false(b: &bool) -> bool {
    !*b
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if passes a reference
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// An angle brought into (-pi, pi], radians.
pub fn wrap_pi(mut a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    while a > PI {
        a -= TAU;
    }
    while a <= -PI {
        a += TAU;
    }
    a
}

/// Thickness of a container's walls and floor, metres.
pub const CONTAINER_WALL: f64 = 0.005;

impl Object {
    /// A resting object that is not a container, with no liquid in it.
    pub fn resting(
        id: &str,
        label: &str,
        center: [f64; 3],
        yaw: f64,
        half_extents: [f64; 3],
    ) -> Self {
        Self {
            id: id.into(),
            label: label.into(),
            center,
            yaw,
            half_extents,
            placement: Placement::Resting,
            container: false,
            fill_m: 0.0,
        }
    }

    /// Its footprint's axis-aligned half extents (x, y).
    pub fn footprint(&self) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [
            (c * self.half_extents[0]).abs() + (s * self.half_extents[1]).abs(),
            (s * self.half_extents[0]).abs() + (c * self.half_extents[1]).abs(),
        ]
    }

    /// Whether a point's (x, y) lies inside its footprint, `margin` metres in from the edge.
    pub fn covers(&self, x: f64, y: f64, margin: f64) -> bool {
        let f = self.footprint();
        (x - self.center[0]).abs() <= f[0] - margin && (y - self.center[1]).abs() <= f[1] - margin
    }

    /// Height of its top, metres.
    pub fn top(&self) -> f64 {
        self.center[2] + self.half_extents[2]
    }

    /// A container's inner cross-section inside its walls, square metres (liquid height times
    /// this is its volume).
    pub fn inner_area(&self) -> f64 {
        4.0 * (self.half_extents[0] - CONTAINER_WALL) * (self.half_extents[1] - CONTAINER_WALL)
    }

    /// Pose of the object's centre.
    pub fn pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.center[0], self.center[1], self.center[2]),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw),
        )
    }
}

/// One drawer of the cabinet.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Drawer {
    /// Row, 0 at the top.
    pub row: usize,
    /// Column, 0 at +y (the robot's left).
    pub col: usize,
    /// How far it is pulled out, metres, 0..[`DRAWER_TRAVEL`].
    pub opening: f64,
}

impl Drawer {
    /// Centre of the drawer front's face when closed (y, z), metres.
    pub fn face_yz(row: usize, col: usize) -> (f64, f64) {
        let half = DRAWER_GRID as f64 * DRAWER_SIZE / 2.0;
        let y = half - (col as f64 + 0.5) * DRAWER_SIZE;
        let z = CABINET_BOTTOM_Z + (DRAWER_GRID as f64 - row as f64 - 0.5) * DRAWER_SIZE;
        (y, z)
    }

    /// Where the handle is (its outer face centre), metres.
    pub fn handle(&self) -> Vector3<f64> {
        let (y, z) = Self::face_yz(self.row, self.col);
        Vector3::new(CABINET_FRONT_X - self.opening - HANDLE_DEPTH / 2.0, y, z)
    }

    /// Whether it counts as open.
    pub fn is_open(&self) -> bool {
        self.opening >= DRAWER_OPEN_AT
    }

    /// The boxes of this drawer that stand out of the cabinet: the pulled-out body (if any)
    /// and the handle. `(center, half_extents)`.
    pub fn boxes(&self) -> Vec<([f64; 3], [f64; 3])> {
        let (y, z) = Self::face_yz(self.row, self.col);
        let h = DRAWER_SIZE / 2.0 - 0.002;
        let mut out = Vec::with_capacity(2);
        if self.opening > 1e-6 {
            out.push((
                [CABINET_FRONT_X - self.opening / 2.0, y, z],
                [self.opening / 2.0, h, h],
            ));
        }
        let handle = self.handle();
        out.push((
            [handle.x, handle.y, handle.z],
            [HANDLE_DEPTH / 2.0, HANDLE_WIDTH / 2.0, HANDLE_HEIGHT / 2.0],
        ));
        out
    }
}

/// How far a door's handle stands out of its face, metres.
pub const DOOR_HANDLE_DEPTH: f64 = 0.025;
/// Width of a door's handle (a vertical bar grasped from its sides), metres.
pub const DOOR_HANDLE_WIDTH: f64 = 0.03;
/// Height of a door's handle bar, metres.
pub const DOOR_HANDLE_HEIGHT: f64 = 0.10;
/// Thickness of a door panel, metres.
pub const DOOR_THICKNESS: f64 = 0.02;
/// How far a door swings at most, radians.
pub const DOOR_MAX_RAD: f64 = 1.6;

/// A hinged door (a cupboard's) facing the robot (-x): it swings about a vertical hinge at one
/// edge, opening toward the robot. At angle 0 its front face lies in the plane x = `hinge[0]`
/// and it spans `width` along +y from the hinge (or along -y when `width` is negative).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Door {
    /// Name (`door`).
    pub name: String,
    /// The hinge axis's (x, y), metres.
    pub hinge: [f64; 2],
    /// From the hinge to the free edge along +y when closed, metres (negative: along -y).
    pub width: f64,
    /// Bottom and top of the panel, metres.
    pub z: [f64; 2],
    /// How far it is open, radians, 0..[`DOOR_MAX_RAD`].
    pub angle: f64,
}

impl Door {
    fn side(&self) -> f64 {
        self.width.signum()
    }

    /// Unit vector along the panel from the hinge toward the free edge, at an angle.
    fn along(&self, angle: f64) -> Vector3<f64> {
        let a = self.side() * angle;
        Vector3::new(-a.sin() * self.side(), a.cos() * self.side(), 0.0)
    }

    /// Unit normal of the panel's front face (toward the robot when closed), at an angle.
    pub fn outward(&self, angle: f64) -> Vector3<f64> {
        let a = self.side() * angle;
        Vector3::new(-a.cos(), -a.sin(), 0.0)
    }

    /// The handle's grasp point (the bar's centre) when the door stands at `angle`.
    pub fn handle_at(&self, angle: f64) -> Vector3<f64> {
        let hinge = Vector3::new(
            self.hinge[0],
            self.hinge[1],
            f64::midpoint(self.z[0], self.z[1]),
        );
        hinge
            + self.along(angle) * (self.width.abs() - 0.04)
            + self.outward(angle) * (DOOR_HANDLE_DEPTH / 2.0)
    }

    /// Where the handle is now.
    pub fn handle(&self) -> Vector3<f64> {
        self.handle_at(self.angle)
    }

    /// The door's angle with the handle's grasp point at `p` (its horizontal position about
    /// the hinge), clamped to its range.
    pub fn angle_for(&self, p: &Vector3<f64>) -> f64 {
        let closed = self.handle_at(0.0);
        let phase = |q: &Vector3<f64>| (q.y - self.hinge[1]).atan2(q.x - self.hinge[0]);
        (wrap_pi(phase(p) - phase(&closed)) * self.side()).clamp(0.0, DOOR_MAX_RAD)
    }

    /// The panel and the handle as boxes: `(center, half_extents, yaw)`.
    pub fn boxes(&self) -> Vec<([f64; 3], [f64; 3], f64)> {
        let zc = f64::midpoint(self.z[0], self.z[1]);
        let hinge = Vector3::new(self.hinge[0], self.hinge[1], zc);
        let yaw = self.side() * self.angle;
        let panel = hinge + self.along(self.angle) * (self.width.abs() / 2.0)
            - self.outward(self.angle) * (DOOR_THICKNESS / 2.0);
        let handle = self.handle();
        vec![
            (
                panel.into(),
                [
                    DOOR_THICKNESS / 2.0,
                    self.width.abs() / 2.0,
                    (self.z[1] - self.z[0]) / 2.0,
                ],
                yaw,
            ),
            (
                handle.into(),
                [
                    DOOR_HANDLE_DEPTH / 2.0,
                    DOOR_HANDLE_WIDTH / 2.0,
                    DOOR_HANDLE_HEIGHT / 2.0,
                ],
                yaw,
            ),
        ]
    }
}

/// The whole world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct World {
    /// Static boxes.
    pub fixtures: Vec<Fixture>,
    /// Drawers, row-major; empty when the scene has no cabinet.
    pub drawers: Vec<Drawer>,
    /// Movable objects, sorted by id.
    pub objects: Vec<Object>,
    /// Hinged doors.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub doors: Vec<Door>,
}

/// A tool of the fetch-tools task: id, label, (x, y) on the table, yaw, full size.
pub type ToolSpec<'a> = (&'a str, &'a str, [f64; 2], f64, [f64; 3]);

/// The default tools: similar, specialised ones, as in the paper's fetch-tools task.
pub const DEFAULT_TOOLS: [ToolSpec<'static>; 6] = [
    (
        "obj-1",
        "hex_screwdriver",
        [0.40, 0.25],
        0.0,
        [0.18, 0.025, 0.025],
    ),
    (
        "obj-2",
        "cross_screwdriver",
        [0.40, 0.10],
        0.0,
        [0.18, 0.025, 0.025],
    ),
    (
        "obj-3",
        "flat_screwdriver",
        [0.40, -0.05],
        0.0,
        [0.18, 0.025, 0.025],
    ),
    ("obj-4", "pliers", [0.55, 0.20], 0.0, [0.16, 0.05, 0.02]),
    ("obj-5", "wrench", [0.55, 0.0], 0.0, [0.20, 0.035, 0.01]),
    (
        "obj-6",
        "tape_measure",
        [0.55, -0.20],
        0.0,
        [0.07, 0.07, 0.04],
    ),
];

fn table() -> Fixture {
    Fixture {
        name: "table".into(),
        center: [0.45, 0.0, TABLE_TOP_Z - 0.025],
        half_extents: [0.75, 0.9, 0.025],
    }
}

impl World {
    /// A table and nothing else.
    pub fn empty() -> Self {
        Self {
            fixtures: vec![table()],
            drawers: Vec::new(),
            objects: Vec::new(),
            doors: Vec::new(),
        }
    }

    /// The open-drawers task: the table and the 8 x 8 cabinet in front of the robot.
    pub fn open_drawers_task() -> Self {
        let height = DRAWER_GRID as f64 * DRAWER_SIZE + CABINET_BOTTOM_Z;
        let half_width = DRAWER_GRID as f64 * DRAWER_SIZE / 2.0 + 0.02;
        let mut world = Self::empty();
        world.fixtures.push(Fixture {
            name: "cabinet".into(),
            center: [CABINET_FRONT_X + CABINET_DEPTH / 2.0, 0.0, height / 2.0],
            half_extents: [CABINET_DEPTH / 2.0, half_width, height / 2.0],
        });
        for row in 0..DRAWER_GRID {
            for col in 0..DRAWER_GRID {
                world.drawers.push(Drawer {
                    row,
                    col,
                    opening: 0.0,
                });
            }
        }
        world
    }

    /// The fetch-tools task: the table, a tool rack behind, and tools lying on the table.
    pub fn fetch_tools_task(tools: &[ToolSpec<'_>]) -> Self {
        let mut world = Self::empty();
        world.fixtures.push(Fixture {
            name: "tool_rack".into(),
            center: [0.80, 0.0, 0.15],
            half_extents: [0.03, 0.35, 0.15],
        });
        for &(id, label, xy, yaw, size) in tools {
            world.objects.push(Object::resting(
                id,
                label,
                [xy[0], xy[1], TABLE_TOP_Z + size[2] / 2.0],
                yaw,
                [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
            ));
        }
        world.objects.sort_by(|a, b| a.id.cmp(&b.id));
        world
    }

    /// The drawer at (row, col).
    pub fn drawer(&self, row: usize, col: usize) -> Option<&Drawer> {
        self.drawers.iter().find(|d| d.row == row && d.col == col)
    }

    /// The object with an id.
    pub fn object(&self, id: &str) -> Option<&Object> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// Index of the resting object whose centre is nearest `p` within `radius` metres.
    pub fn object_near(&self, p: &Vector3<f64>, radius: f64) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (i, o) in self.objects.iter().enumerate() {
            if o.placement != Placement::Resting {
                continue;
            }
            let d = (Vector3::from(o.center) - p).norm();
            if d <= radius && best.is_none_or(|(_, bd)| d < bd) {
                best = Some((i, d));
            }
        }
        best.map(|(i, _)| i)
    }

    /// Index of the drawer whose handle is nearest `p` within `radius` metres.
    pub fn drawer_near(&self, p: &Vector3<f64>, radius: f64) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (i, d) in self.drawers.iter().enumerate() {
            let dist = (d.handle() - p).norm();
            if dist <= radius && best.is_none_or(|(_, bd)| dist < bd) {
                best = Some((i, dist));
            }
        }
        best.map(|(i, _)| i)
    }

    /// The door whose handle is nearest `p` within `radius` metres.
    pub fn door_near(&self, p: &Vector3<f64>, radius: f64) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (i, d) in self.doors.iter().enumerate() {
            let dist = (d.handle() - p).norm();
            if dist <= radius && best.is_none_or(|(_, bd)| dist < bd) {
                best = Some((i, dist));
            }
        }
        best.map(|(i, _)| i)
    }

    /// The resting container whose opening a box centred at (x, y) with the given half
    /// extents and yaw fits into (its footprint inside the container's walls), ignoring
    /// object `skip`.
    pub fn container_under(
        &self,
        x: f64,
        y: f64,
        half: [f64; 3],
        yaw: f64,
        skip: Option<usize>,
    ) -> Option<usize> {
        let (s, c) = yaw.sin_cos();
        let fx = (c * half[0]).abs() + (s * half[1]).abs();
        let fy = (s * half[0]).abs() + (c * half[1]).abs();
        self.objects.iter().enumerate().position(|(i, o)| {
            let f = o.footprint();
            Some(i) != skip
                && o.container
                && o.placement == Placement::Resting
                && (x - o.center[0]).abs() + fx <= f[0] - CONTAINER_WALL
                && (y - o.center[1]).abs() + fy <= f[1] - CONTAINER_WALL
        })
    }

    /// Height of the highest surface under the footprint of a box centred at (x, y) with the
    /// given half extents and yaw, ignoring object `skip`: where a released object comes to
    /// rest. Returns the z of that surface. Over a container's opening that the box fits into,
    /// the surface is the container's floor (or what already lies in it), not its rim.
    pub fn support_z(&self, x: f64, y: f64, half: [f64; 3], yaw: f64, skip: Option<usize>) -> f64 {
        let inside = self.container_under(x, y, half, yaw, skip);
        let (s, c) = yaw.sin_cos();
        // The footprint's axis-aligned half extents.
        let fx = (c * half[0]).abs() + (s * half[1]).abs();
        let fy = (s * half[0]).abs() + (c * half[1]).abs();
        let overlaps = |center: [f64; 3], h: [f64; 3]| {
            (center[0] - x).abs() < h[0] + fx && (center[1] - y).abs() < h[1] + fy
        };
        let mut top = f64::NEG_INFINITY;
        for f in &self.fixtures {
            if overlaps(f.center, f.half_extents) {
                top = top.max(f.center[2] + f.half_extents[2]);
            }
        }
        for d in &self.drawers {
            for (center, h) in d.boxes() {
                if overlaps(center, h) {
                    top = top.max(center[2] + h[2]);
                }
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            if Some(i) == skip || o.placement != Placement::Resting {
                continue;
            }
            let f = o.footprint();
            let h = [f[0], f[1], o.half_extents[2]];
            if Some(i) == inside {
                top = top.max(o.center[2] - o.half_extents[2] + CONTAINER_WALL);
            } else if overlaps(o.center, h) {
                top = top.max(o.center[2] + h[2]);
            }
        }
        // Off every surface: it falls to the floor, one metre below the table.
        if top.is_finite() {
            top
        } else {
            TABLE_TOP_Z - 1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawer_grid_is_row_major_top_left_first() {
        let w = World::open_drawers_task();
        assert_eq!(w.drawers.len(), 64);
        let top_left = w.drawer(0, 0).unwrap().handle();
        let bottom_right = w.drawer(7, 7).unwrap().handle();
        assert!(top_left.y > 0.0 && top_left.z > bottom_right.z && bottom_right.y < 0.0);
        assert!((top_left.y - bottom_right.y - 7.0 * DRAWER_SIZE).abs() < 1e-12);
        assert_eq!(w.drawer_near(&top_left, 0.01), Some(0));
        assert_eq!(w.drawer_near(&bottom_right, 0.01), Some(63));
    }

    #[test]
    fn support_is_the_table_or_an_object_below() {
        let w = World::fetch_tools_task(&DEFAULT_TOOLS);
        let small = [0.02, 0.02, 0.02];
        assert!((w.support_z(0.3, -0.4, small, 0.0, None) - TABLE_TOP_Z).abs() < 1e-12);
        // On top of the tape measure (4 cm tall).
        assert!((w.support_z(0.55, -0.20, small, 0.0, None) - 0.04).abs() < 1e-12);
        // Off the table's edge.
        assert!(w.support_z(2.0, 0.0, small, 0.0, None) < -0.5);
    }
}
