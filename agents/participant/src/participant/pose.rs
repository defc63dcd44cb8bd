//! The person's pose and bodies: where the shoulder, arm and hand are over a trial, the
//! bodies the cameras see (the person, the robot, the scene), and the frames they render.

use deixis_panda::collision::arm_capsules;
use deixis_panda::kinematics::{forward, Joints};
use deixis_panda::world::Drawer;
use deixis_panda::world::World;
use deixis_runtime::{ComponentError, Context};
use deixis_schemas::streams;
use deixis_schemas::{
    CameraHands, CameraImage, Condition, Envelope, FoxgloveCalibration, FoxgloveTime,
    FrameTransform, FrameTransforms, Handedness, Target, BASE_FRAME, DEPTH_ENCODING, RGB_ENCODING,
};
use nalgebra::{Rotation3, Vector3};

use super::{Participant, Phase, SKIN, SLEEVE};

use crate::camera::{Body, Shape};
use crate::hand::{detect, Hand, HandShape};
use crate::scene::{HandSide, Scene};

/// Static bodies of a world, coloured from its scene.
pub fn static_bodies(scene: &Scene, world: &World) -> Vec<Body> {
    let mut out = Vec::new();
    for (i, f) in world.fixtures.iter().enumerate() {
        let color = if i == 0 {
            [205, 190, 160]
        } else {
            [150, 150, 155]
        };
        out.push(Body {
            shape: Shape::Box {
                center: f.center,
                half: f.half_extents,
                yaw: 0.0,
            },
            color,
        });
    }
    for d in &world.drawers {
        for (center, half) in d.boxes() {
            out.push(Body {
                shape: Shape::Box {
                    center,
                    half,
                    yaw: 0.0,
                },
                color: [110, 75, 40],
            });
        }
    }
    for o in &world.objects {
        out.push(Body {
            shape: Shape::Box {
                center: o.center,
                half: o.half_extents,
                yaw: o.yaw,
            },
            color: scene.color(&o.id),
        });
    }
    out
}

/// Where a target is, metres.
pub fn target_position(world: &World, target: &Target) -> Option<Vector3<f64>> {
    match target {
        Target::Drawer { row, col } => world
            .drawer(*row as usize, *col as usize)
            .map(Drawer::handle),
        Target::Object { id, .. } => world.object(id).map(|o| Vector3::from(o.center)),
    }
}

impl Participant {
    pub(super) fn shoulder(&self) -> Vector3<f64> {
        let p = &self.scene.person;
        let side = if p.hand == HandSide::Right {
            -0.18
        } else {
            0.18
        };
        // Facing the robot's workspace: the right shoulder is to the person's right.
        let to_work = (Vector3::new(0.5, 0.0, 0.0)
            - Vector3::new(p.standing_m[0], p.standing_m[1], 0.0))
        .normalize();
        let right = to_work.cross(&Vector3::z());
        Vector3::new(p.standing_m[0], p.standing_m[1], p.shoulder_height_m) - right * side
    }

    /// The hand at time `t` into the trial: at rest, reaching, holding, retracting.
    pub(super) fn hand_at(&self, t: f64) -> Hand {
        let shoulder = self.shoulder();
        let side = if self.scene.person.hand == HandSide::Right {
            Handedness::Right
        } else {
            Handedness::Left
        };
        let rest = shoulder + Vector3::new(0.0, 0.0, -0.55);
        let pointing = self.protocol.condition == Condition::N && self.phase != Phase::Idle;
        let extended = self.extended_wrist();
        // Reach 0.6..1.4 s, hold to 3.4 s, retract to 4.2 s.
        let s = if !pointing || t < 0.6 {
            0.0
        } else if t < 1.4 {
            smooth((t - 0.6) / 0.8)
        } else if t < 3.4 {
            1.0
        } else {
            1.0 - smooth(((t - 3.4) / 0.8).min(1.0))
        };
        let wrist = rest + (extended - rest) * s;
        let (aim_forward, aim_normal) = self.point_axes;
        let forward = (Vector3::new(0.0, 0.0, -1.0) * (1.0 - s) + aim_forward * s).normalize();
        let shape = if s > 0.3 {
            HandShape::Pointing
        } else {
            HandShape::Relaxed
        };
        let mut hand = Self::hand_pose(wrist, forward, shape, side);
        // Turn the palm with the reach into the sighted pose (exact once the arm is out).
        let normal = hand.normal * (1.0 - s) + aim_normal * s;
        let normal = normal - forward * normal.dot(&forward);
        if normal.norm() > 1e-6 {
            hand.normal = normal.normalize();
        }
        hand
    }

    /// Where the wrist is with the arm stretched towards the aim: fully (0.55 m), or bent so
    /// that the fingertip stays short of a target within reach.
    pub(super) fn extended_wrist(&self) -> Vector3<f64> {
        let shoulder = self.shoulder();
        let to_aim = self.aim - shoulder;
        shoulder + to_aim.normalize() * (to_aim.norm() - 0.35).clamp(0.3, 0.55)
    }

    /// A hand at `wrist` whose fingers point along `forward`, palm turned down and inwards.
    pub(super) fn hand_pose(
        wrist: Vector3<f64>,
        forward: Vector3<f64>,
        shape: HandShape,
        side: Handedness,
    ) -> Hand {
        let sideways = forward.cross(&Vector3::z());
        let sideways = if sideways.norm() < 1e-6 {
            Vector3::y()
        } else {
            sideways.normalize()
        };
        let normal = sideways.cross(&forward).normalize() * -1.0;
        Hand {
            wrist,
            forward,
            normal,
            shape,
            side,
            flex: [0.0; 5],
        }
    }

    /// The hand's axes (forward, palm normal) for which the pointing hand's index ray (PIP to
    /// tip) passes through the aim: the finger is offset from the hand's axis and not quite
    /// parallel to it, so the whole hand is turned about the wrist until the finger's ray lands
    /// where the person means. Exact in one step: the point of the finger's line (wrist-centred)
    /// as far from the wrist as the aim is turned onto the aim.
    pub(super) fn sighted_axes(&self) -> (Vector3<f64>, Vector3<f64>) {
        let wrist = self.extended_wrist();
        let side = if self.scene.person.hand == HandSide::Right {
            Handedness::Right
        } else {
            Handedness::Left
        };
        let hand = Self::hand_pose(
            wrist,
            (self.aim - self.shoulder()).normalize(),
            HandShape::Pointing,
            side,
        );
        let (tip, dir) = hand.pointing_ray();
        let p = tip - wrist;
        let a = self.aim - wrist;
        // |p + t dir| = |a| for t > 0 (dir is a unit vector).
        let b = p.dot(&dir);
        let disc = b * b - (p.norm_squared() - a.norm_squared());
        let on_line = if disc >= 0.0 {
            p + dir * (-b + disc.sqrt()).max(0.0)
        } else {
            p + dir
        };
        match Rotation3::rotation_between(&on_line, &a) {
            Some(r) => (
                (r * hand.forward).normalize(),
                (r * hand.normal).normalize(),
            ),
            None => (hand.forward, hand.normal),
        }
    }

    pub(super) fn person_bodies(&self, hand: &Hand) -> Vec<Body> {
        let shoulder = self.shoulder();
        let elbow = (shoulder + hand.wrist) / 2.0 + Vector3::new(0.0, 0.0, -0.06);
        let mut out = vec![
            Body {
                shape: Shape::Capsule {
                    a: shoulder.into(),
                    b: elbow.into(),
                    radius: 0.045,
                },
                color: SLEEVE,
            },
            Body {
                shape: Shape::Capsule {
                    a: elbow.into(),
                    b: hand.wrist.into(),
                    radius: 0.035,
                },
                color: SKIN,
            },
        ];
        out.extend(hand.bodies(SKIN));
        out
    }

    /// The torso: it stands still, so it is part of the static layer.
    pub(super) fn torso(&self) -> Body {
        let p = &self.scene.person;
        Body {
            shape: Shape::Capsule {
                a: [p.standing_m[0], p.standing_m[1], p.shoulder_height_m - 0.05],
                b: [p.standing_m[0], p.standing_m[1], -0.4],
                radius: 0.17,
            },
            color: SLEEVE,
        }
    }

    /// The static layer: the world, the torso and, while it stands still, the robot.
    pub(super) fn refresh_static(&mut self, with_robot: bool) {
        let mut statics = static_bodies(&self.scene, &self.world);
        statics.push(self.torso());
        if with_robot {
            statics.extend(self.robot_bodies());
        }
        for r in &mut self.cameras {
            r.set_static(&statics);
        }
        self.statics = statics;
        self.robot_static_q = with_robot.then_some(self.robot_q);
    }

    pub(super) fn robot_bodies(&self) -> Vec<Body> {
        arm_capsules(&forward(&self.robot_q), self.robot_gripper)
            .iter()
            .map(|c| Body {
                shape: Shape::Capsule {
                    a: c.a.into(),
                    b: c.b.into(),
                    radius: c.radius,
                },
                color: [235, 235, 235],
            })
            .collect()
    }

    pub(super) fn publish_frames(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let now = ctx.now_ns();
        // The robot is drawn with the static layer while it stands still, and over it while it
        // moves (re-rendering the static layer every frame would cost a full ray cast).
        match self.robot_static_q {
            Some(q) if !same_joints(&q, &self.robot_q) => self.refresh_static(false),
            None if now.saturating_sub(self.robot_moved_ns) > 1_000_000_000 => {
                self.refresh_static(true);
            }
            _ => {}
        }
        let t = now.saturating_sub(self.trial_start_ns) as f64 / 1e9;
        let hand = self.hand_at(t);
        let mut moving = self.person_bodies(&hand);
        let person = moving.len();
        if self.robot_static_q.is_none() {
            moving.extend(self.robot_bodies());
        }
        let occluders = arm_occluders(&moving, person);
        for r in &self.cameras {
            let cam = r.camera();
            let frame = r.render(&moving);
            let k = cam.intrinsics;
            let image = |encoding: &str, step: u32, data: Vec<u8>| CameraImage {
                envelope: Envelope::default(),
                timestamp: FoxgloveTime::from_ns(now),
                frame_id: format!("camera_{}", cam.id),
                width: k.width,
                height: k.height,
                encoding: encoding.into(),
                step,
                data,
                intrinsics: k,
            };
            if let Some(video) = &mut self.video {
                let frame_id = format!("camera_{}", cam.id);
                let encoded = video
                    .encode(&cam.id, now, &frame_id, k, &frame.rgb)
                    .map_err(|e| {
                        ComponentError::new("participant", format!("camera {}: {e}", cam.id))
                    })?;
                ctx.publish(streams::CAMERA_VIDEO.of(&cam.id), encoded);
            } else {
                ctx.publish(
                    streams::CAMERA_RGB.of(&cam.id),
                    image(RGB_ENCODING, k.width * 3, frame.rgb),
                );
            }
            if self.rvl_depth {
                let frame_id = format!("camera_{}", cam.id);
                let rvl = deixis_video::rvl::compressed(now, &frame_id, k, &frame.depth_mm)
                    .map_err(|e| {
                        ComponentError::new("participant", format!("camera {}: {e}", cam.id))
                    })?;
                ctx.publish(streams::CAMERA_COMPRESSED_DEPTH.of(&cam.id), rvl);
            } else {
                let mut depth = Vec::with_capacity(frame.depth_mm.len() * 2);
                for d in &frame.depth_mm {
                    depth.extend_from_slice(&d.to_le_bytes());
                }
                ctx.publish(
                    streams::CAMERA_DEPTH.of(&cam.id),
                    image(DEPTH_ENCODING, k.width * 2, depth),
                );
            }
            // Foxglove's 3D panel places the images through the camera's calibration, sent
            // beside each image as ROS does with camera_info.
            ctx.publish(
                streams::CAMERA_CALIBRATION.of(&cam.id),
                FoxgloveCalibration::pinhole(&format!("camera_{}", cam.id), &k, now),
            );
            // Hidden from this camera by the scene, the robot, or the person's own arm (the
            // forearm up to 6 cm short of the wrist, so it does not hide the wrist it ends at).
            let statics = &self.statics;
            let arm = &occluders;
            let occluded = |p: &Vector3<f64>| r.occluded(p, statics) || r.occluded(p, arm);
            let seen =
                if hand.shape == HandShape::Relaxed && self.protocol.condition == Condition::M {
                    None
                } else {
                    detect(cam, &hand, &self.protocol.detector, &occluded, ctx.rng())
                };
            ctx.publish(
                streams::CAMERA_HANDS.of(&cam.id),
                CameraHands {
                    envelope: Envelope::default(),
                    camera_id: cam.id.clone(),
                    frame_stamp_ns: now,
                    hands: seen.into_iter().collect(),
                },
            );
        }
        // Where the cameras are (calibrated, so fixed), with every frame set so a viewer that
        // opens the file anywhere has them.
        ctx.publish(
            streams::CAMERA_TF,
            FrameTransforms {
                envelope: Envelope::default(),
                transforms: self
                    .cameras
                    .iter()
                    .map(|r| {
                        let c = r.camera().calibration();
                        FrameTransform::new(BASE_FRAME, &c.frame_id, c.base_from_camera, now)
                    })
                    .collect(),
            },
        );
        Ok(())
    }
}

/// What can hide the hand from a camera besides the scene, from the frame's moving bodies (the
/// first `person` of them the person's: upper arm, forearm, then the hand): the upper arm, the
/// forearm short of the wrist, and the robot when it moves (the bodies after the person's).
pub(super) fn arm_occluders(moving: &[Body], person: usize) -> Vec<Body> {
    let mut out = Vec::new();
    if let Some(upper) = moving.first() {
        out.push(*upper);
    }
    if let Some(Body {
        shape: Shape::Capsule { a, b, radius },
        color,
    }) = moving.get(1).copied()
    {
        let (a3, b3) = (Vector3::from(a), Vector3::from(b));
        let len = (b3 - a3).norm();
        if len > 0.07 {
            let end = a3 + (b3 - a3) * ((len - 0.06) / len);
            out.push(Body {
                shape: Shape::Capsule {
                    a,
                    b: end.into(),
                    radius,
                },
                color,
            });
        }
    }
    out.extend(moving.iter().skip(person).copied());
    out
}

/// Exactly the same joint values (bit for bit: the state stream is deterministic).
pub(super) fn same_joints(a: &Joints, b: &Joints) -> bool {
    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

pub(super) fn smooth(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}
