//! Collision checks with parry3d: the arm as capsules, the world and held objects as boxes,
//! with an axis-aligned bounding-box prefilter. This module is the one boundary between the
//! nalgebra maths of the rest of the crate and parry3d's glam types.

use nalgebra::{Isometry3, Vector3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Rot3, Vector};
use parry3d::query::intersection_test;
use parry3d::shape::{Capsule, Cuboid, Shape};

use crate::kinematics::{Frames, FINGER_MAX};
use crate::world::{Placement, World};

fn v(p: &Vector3<f64>) -> Vector {
    Vector::new(p.x as f32, p.y as f32, p.z as f32)
}

fn pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        v(&iso.translation.vector),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// What a world body is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum BodyTag {
    /// A fixture (index into `World::fixtures`).
    Fixture(usize),
    /// A drawer's pulled-out body or handle (index into `World::drawers`).
    Drawer(usize),
    /// A resting object (index into `World::objects`).
    Object(usize),
    /// A door's panel or handle (index into `World::doors`).
    Door(usize),
}

/// Names of the arm's collision capsules, in order.
pub const LINK_NAMES: [&str; 9] = [
    "link0",
    "upper_arm",
    "elbow",
    "forearm",
    "wrist",
    "flange",
    "hand",
    "finger_left",
    "finger_right",
];

/// Number of capsules that form the arm.
pub const ARM_CAPSULES: usize = LINK_NAMES.len();

/// One arm capsule in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkCapsule {
    /// End points, metres.
    pub a: Vector3<f64>,
    /// End points, metres.
    pub b: Vector3<f64>,
    /// Radius, metres.
    pub radius: f64,
}

/// The arm's capsules for a pose and gripper width (both fingers, metres).
pub fn arm_capsules(frames: &Frames, gripper_width: f64) -> [LinkCapsule; ARM_CAPSULES] {
    let o = |i: usize| frames.links[i].translation.vector;
    let hand = &frames.hand;
    let hz = hand.rotation * Vector3::z();
    let hy = hand.rotation * Vector3::y();
    let hand_o = hand.translation.vector;
    let half = gripper_width.clamp(0.0, 2.0 * FINGER_MAX) / 2.0 + 0.008;
    let tcp = frames.tcp.translation.vector;
    let cap = |a: Vector3<f64>, b: Vector3<f64>, radius: f64| LinkCapsule { a, b, radius };
    [
        cap(Vector3::new(0.0, 0.0, 0.10), o(0), 0.08),
        cap(o(1), o(2), 0.065),
        cap(o(2), o(3), 0.065),
        cap(o(3), o(4), 0.06),
        cap(o(4), o(6), 0.055),
        cap(o(6), frames.flange.translation.vector, 0.05),
        cap(
            hand_o + hz * 0.045 - hy * 0.08,
            hand_o + hz * 0.045 + hy * 0.08,
            0.032,
        ),
        // Fingertips reach 6 mm past the TCP (the centre of the finger pads).
        cap(
            hand_o + hz * 0.075 + hy * half,
            tcp - hz * 0.003 + hy * half,
            0.009,
        ),
        cap(
            hand_o + hz * 0.075 - hy * half,
            tcp - hz * 0.003 - hy * half,
            0.009,
        ),
    ]
}

fn capsule_aabb(c: &LinkCapsule) -> Aabb {
    let r = Vector::splat(c.radius as f32);
    let (a, b) = (v(&c.a), v(&c.b));
    Aabb::new(a.min(b) - r, a.max(b) + r)
}

struct Body {
    tag: BodyTag,
    shape: Cuboid,
    pose: Pose,
    aabb: Aabb,
}

fn body(tag: BodyTag, center: [f64; 3], half: [f64; 3], yaw: f64) -> Body {
    let iso = Isometry3::from_parts(
        nalgebra::Translation3::new(center[0], center[1], center[2]),
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
    let shape = Cuboid::new(Vector::new(half[0] as f32, half[1] as f32, half[2] as f32));
    let pose = pose(&iso);
    let aabb = shape.compute_aabb(&pose);
    Body {
        tag,
        shape,
        pose,
        aabb,
    }
}

/// The world's bodies, ready for queries. Rebuild it when the world changes.
pub struct CollisionWorld {
    bodies: Vec<Body>,
}

/// A contact found by a check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Contact {
    /// The arm part (index into [`LINK_NAMES`]), or `None` for the held object.
    pub link: Option<usize>,
    /// What it touched.
    pub with: BodyTag,
}

/// The held object as a box in the base frame, for collision checks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeldBox {
    /// Its pose.
    pub pose: Isometry3<f64>,
    /// Its half extents, metres.
    pub half_extents: [f64; 3],
}

impl CollisionWorld {
    /// Builds the bodies of a world: fixtures, drawers (bodies and handles), doors (panels and
    /// handles) and resting objects.
    pub fn new(world: &World) -> Self {
        let mut bodies = Vec::new();
        for (i, f) in world.fixtures.iter().enumerate() {
            bodies.push(body(BodyTag::Fixture(i), f.center, f.half_extents, 0.0));
        }
        for (i, d) in world.drawers.iter().enumerate() {
            for (center, half) in d.boxes() {
                bodies.push(body(BodyTag::Drawer(i), center, half, 0.0));
            }
        }
        for (i, d) in world.doors.iter().enumerate() {
            for (center, half, yaw) in d.boxes() {
                bodies.push(body(BodyTag::Door(i), center, half, yaw));
            }
        }
        for (i, o) in world.objects.iter().enumerate() {
            if o.placement == Placement::Resting {
                bodies.push(body(BodyTag::Object(i), o.center, o.half_extents, o.yaw));
            }
        }
        Self { bodies }
    }

    /// Number of bodies.
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    /// Whether there are no bodies.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// The first contact between the arm (and the held object) and the world, skipping bodies
    /// for which `ignore` is true. Deterministic: bodies in world order, links in arm order.
    pub fn check(
        &self,
        capsules: &[LinkCapsule; ARM_CAPSULES],
        held: Option<&HeldBox>,
        ignore: &dyn Fn(BodyTag) -> bool,
    ) -> Option<Contact> {
        let shapes: Vec<(Capsule, Aabb)> = capsules
            .iter()
            .map(|c| {
                (
                    Capsule::new(v(&c.a), v(&c.b), c.radius as f32),
                    capsule_aabb(c),
                )
            })
            .collect();
        let held = held.map(|h| {
            let shape = Cuboid::new(Vector::new(
                (h.half_extents[0] - 0.003).max(0.001) as f32,
                (h.half_extents[1] - 0.003).max(0.001) as f32,
                (h.half_extents[2] - 0.003).max(0.001) as f32,
            ));
            let p = pose(&h.pose);
            let aabb = shape.compute_aabb(&p);
            (shape, p, aabb)
        });
        let identity = Pose::IDENTITY;
        for b in &self.bodies {
            if ignore(b.tag) {
                continue;
            }
            for (link, (shape, aabb)) in shapes.iter().enumerate() {
                // The base is bolted to the table.
                if link == 0 && matches!(b.tag, BodyTag::Fixture(0)) {
                    continue;
                }
                if !aabb.intersects(&b.aabb) {
                    continue;
                }
                if intersection_test(&identity, shape, &b.pose, &b.shape)
                    .is_ok_and(|r| r.intersecting)
                {
                    return Some(Contact {
                        link: Some(link),
                        with: b.tag,
                    });
                }
            }
            if let Some((shape, p, aabb)) = &held {
                if aabb.intersects(&b.aabb)
                    && intersection_test(p, shape, &b.pose, &b.shape).is_ok_and(|r| r.intersecting)
                {
                    return Some(Contact {
                        link: None,
                        with: b.tag,
                    });
                }
            }
        }
        None
    }
}

/// Self-collision between the hand end (hand, fingers) and the base and upper arm, the only
/// pairs the Panda's geometry lets meet. Returns the pair of link indices.
pub fn self_collision(capsules: &[LinkCapsule; ARM_CAPSULES]) -> Option<(usize, usize)> {
    let shape = |c: &LinkCapsule| Capsule::new(v(&c.a), v(&c.b), c.radius as f32);
    for near in [0, 1] {
        for far in 6..ARM_CAPSULES {
            let (a, b) = (&capsules[near], &capsules[far]);
            if !capsule_aabb(a).intersects(&capsule_aabb(b)) {
                continue;
            }
            if intersection_test(&Pose::IDENTITY, &shape(a), &Pose::IDENTITY, &shape(b))
                .is_ok_and(|r| r.intersecting)
            {
                return Some((near, far));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{forward, READY};
    use crate::world::DEFAULT_TOOLS;

    #[test]
    fn ready_pose_is_free_in_both_task_worlds() {
        let caps = arm_capsules(&forward(&READY), 0.08);
        for world in [
            World::open_drawers_task(),
            World::fetch_tools_task(&DEFAULT_TOOLS),
        ] {
            let cw = CollisionWorld::new(&world);
            assert_eq!(cw.check(&caps, None, &|_| false), None);
        }
        assert_eq!(self_collision(&caps), None);
    }

    #[test]
    fn arm_reaching_into_the_table_collides_with_it() {
        // Shoulder forward and down: the hand goes below the table top.
        // IK knows nothing of the table: ask it for a TCP 5 cm below the table top.
        let target = crate::ik::IkTarget {
            position: Vector3::new(0.5, 0.0, -0.05),
            rotation: crate::kinematics::top_down(0.0),
        };
        let q = crate::ik::solve(&target, &READY, &crate::ik::IkOptions::default())
            .unwrap()
            .q;
        let frames = forward(&q);
        assert!(
            frames.tcp.translation.vector.z < -0.04,
            "the pose reaches below the table top"
        );
        let caps = arm_capsules(&frames, 0.08);
        let cw = CollisionWorld::new(&World::empty());
        let contact = cw.check(&caps, None, &|_| false).expect("collides");
        assert_eq!(contact.with, BodyTag::Fixture(0));
        // Ignoring the table, nothing is hit.
        assert_eq!(cw.check(&caps, None, &|t| t == BodyTag::Fixture(0)), None);
    }

    #[test]
    fn held_object_counts() {
        let world = World::empty();
        let cw = CollisionWorld::new(&world);
        let caps = arm_capsules(&forward(&READY), 0.08);
        let held = HeldBox {
            pose: Isometry3::translation(0.3, 0.0, 0.0),
            half_extents: [0.05, 0.05, 0.05],
        };
        let c = cw
            .check(&caps, Some(&held), &|_| false)
            .expect("box in the table");
        assert_eq!(c.link, None);
    }
}
