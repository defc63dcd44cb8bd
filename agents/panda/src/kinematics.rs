//! Forward kinematics of the Franka Emika Panda from its published modified-DH parameters
//! (Franka's "Robot and interface specifications"; Craig's convention,
//! `T(i-1, i) = RotX(alpha) * TransX(a) * RotZ(theta) * TransZ(d)`).

use nalgebra::{Isometry3, Matrix4, Translation3, UnitQuaternion, Vector3};

/// Number of arm joints.
pub const DOF: usize = 7;

/// Joint vector, radians.
pub type Joints = [f64; DOF];

/// Modified-DH `(a, d, alpha)` of joints 1..7, metres and radians.
pub const DH: [(f64, f64, f64); DOF] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.316, std::f64::consts::FRAC_PI_2),
    (0.0825, 0.0, std::f64::consts::FRAC_PI_2),
    (-0.0825, 0.384, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.0, std::f64::consts::FRAC_PI_2),
    (0.088, 0.0, std::f64::consts::FRAC_PI_2),
];

/// Flange offset along joint 7's z axis, metres.
pub const FLANGE_D: f64 = 0.107;
/// The hand is mounted on the flange rotated by this about z, radians.
pub const HAND_YAW: f64 = -std::f64::consts::FRAC_PI_4;
/// TCP offset along the hand's z axis (between the fingertips), metres.
pub const TCP_D: f64 = 0.1034;

/// Lower joint position limits, radians.
pub const Q_MIN: Joints = [
    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
];
/// Upper joint position limits, radians.
pub const Q_MAX: Joints = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
/// Joint velocity limits, rad/s.
pub const V_MAX: Joints = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];
/// Joint acceleration limits, rad/s^2.
pub const A_MAX: Joints = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];
/// Largest opening of one finger, metres (the gripper opens to twice this).
pub const FINGER_MAX: f64 = 0.04;
/// Gripper speed (both fingers together), m/s.
pub const GRIPPER_SPEED: f64 = 0.1;

/// Franka's "ready" pose: the comfortable posture IK prefers.
pub const READY: Joints = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

/// Every frame of the arm for one joint vector, in the base frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frames {
    /// Frames of joints 1..7 (`links[i]` is frame i+1; its z axis is joint i+1's axis).
    pub links: [Isometry3<f64>; DOF],
    /// The flange.
    pub flange: Isometry3<f64>,
    /// The hand (flange rotated by [`HAND_YAW`]).
    pub hand: Isometry3<f64>,
    /// The tool centre point between the fingertips.
    pub tcp: Isometry3<f64>,
}

fn dh(a: f64, d: f64, alpha: f64, theta: f64) -> Isometry3<f64> {
    let rot_x = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
    );
    let trans_x = Isometry3::translation(a, 0.0, 0.0);
    let rot_z = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    );
    let trans_z = Isometry3::translation(0.0, 0.0, d);
    rot_x * trans_x * rot_z * trans_z
}

/// Forward kinematics for every link.
pub fn forward(q: &Joints) -> Frames {
    let mut links = [Isometry3::identity(); DOF];
    let mut t = Isometry3::identity();
    for (i, &(a, d, alpha)) in DH.iter().enumerate() {
        t *= dh(a, d, alpha, q[i]);
        links[i] = t;
    }
    let flange = t * Isometry3::translation(0.0, 0.0, FLANGE_D);
    let hand = flange
        * Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), HAND_YAW),
        );
    let tcp = hand * Isometry3::translation(0.0, 0.0, TCP_D);
    Frames {
        links,
        flange,
        hand,
        tcp,
    }
}

/// The TCP pose only.
pub fn tcp(q: &Joints) -> Isometry3<f64> {
    forward(q).tcp
}

/// The 6 x 7 geometric Jacobian of the TCP (rows: linear velocity, then angular velocity).
pub fn jacobian(frames: &Frames) -> nalgebra::SMatrix<f64, 6, 7> {
    let p = frames.tcp.translation.vector;
    let mut j = nalgebra::SMatrix::<f64, 6, 7>::zeros();
    for (i, link) in frames.links.iter().enumerate() {
        let z = link.rotation * Vector3::z();
        let o = link.translation.vector;
        let v = z.cross(&(p - o));
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
    }
    j
}

/// Whether every joint is within its position limits (with a tolerance, radians).
pub fn within_limits(q: &Joints, tol: f64) -> bool {
    q.iter()
        .zip(Q_MIN.iter().zip(Q_MAX.iter()))
        .all(|(v, (lo, hi))| *v >= lo - tol && *v <= hi + tol)
}

/// Clamps a joint vector into the position limits.
pub fn clamp(q: &mut Joints) {
    for i in 0..DOF {
        q[i] = q[i].clamp(Q_MIN[i], Q_MAX[i]);
    }
}

/// A homogeneous matrix of an isometry (for tests and rendering).
pub fn matrix(iso: &Isometry3<f64>) -> Matrix4<f64> {
    iso.to_homogeneous()
}

/// The TCP orientation that points the gripper straight down, fingers closing along the
/// base frame's direction at `yaw` radians from the y axis.
pub fn top_down(yaw: f64) -> UnitQuaternion<f64> {
    // Rotation diag(1, -1, -1) (x forward, z down), then yaw about the base z axis.
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * down
}

/// The TCP orientation that points the gripper horizontally along `dir` (its xy part), the
/// fingers closing horizontally.
pub fn horizontal(dir_xy: [f64; 2]) -> UnitQuaternion<f64> {
    let heading = dir_xy[1].atan2(dir_xy[0]);
    // z along +x, y along -y... built from axes: z = dir, x = down, y = z cross x.
    let z = Vector3::new(heading.cos(), heading.sin(), 0.0);
    let x = Vector3::new(0.0, 0.0, -1.0);
    let y = z.cross(&x);
    let m = nalgebra::Matrix3::from_columns(&[x, y, z]);
    UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() < tol
    }

    #[test]
    fn ready_pose_flange_and_hand_match_franka_documentation() {
        let f = forward(&READY);
        let p = f.flange.translation.vector;
        assert!(close(p.x, 0.306_891, 1e-6), "x {}", p.x);
        assert!(close(p.y, 0.0, 1e-6), "y {}", p.y);
        assert!(close(p.z, 0.590_282, 1e-6), "z {}", p.z);
        // The documented rotation is the hand's: q7 = pi/4 and the hand's -pi/4 cancel.
        assert!((f.hand.translation.vector - p).norm() < 1e-12);
        let r = f.hand.rotation.to_rotation_matrix();
        let expected = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        assert!((r.matrix() - expected).abs().max() < 1e-6, "{r}");
    }

    #[test]
    fn zero_pose_is_straight_up_with_the_offsets() {
        // q = 0: the arm stands up; x collects a4 + a5 + a7 = 0.088, z = 0.333+0.316+0.384-0.107.
        let f = forward(&[0.0; 7]);
        let p = f.flange.translation.vector;
        assert!(close(p.x, 0.088, 1e-9), "x {}", p.x);
        assert!(close(p.y, 0.0, 1e-9));
        assert!(close(p.z, 0.333 + 0.316 + 0.384 - 0.107, 1e-9), "z {}", p.z);
        // The TCP hangs a further 0.1034 below the flange.
        assert!(close(f.tcp.translation.vector.z, p.z - TCP_D, 1e-9));
    }

    /// The same arm in franka_description's URDF form (each joint: translate, roll-pitch-yaw,
    /// then rotate about z): a second, independent formulation of the kinematics.
    fn urdf_flange(q: &Joints) -> Isometry3<f64> {
        use std::f64::consts::FRAC_PI_2 as H;
        const JOINTS: [([f64; 3], f64); 7] = [
            ([0.0, 0.0, 0.333], 0.0),
            ([0.0, 0.0, 0.0], -H),
            ([0.0, -0.316, 0.0], H),
            ([0.0825, 0.0, 0.0], H),
            ([-0.0825, 0.384, 0.0], -H),
            ([0.0, 0.0, 0.0], H),
            ([0.088, 0.0, 0.0], H),
        ];
        let mut t = Isometry3::identity();
        for (i, (xyz, roll)) in JOINTS.iter().enumerate() {
            t = t
                * Isometry3::translation(xyz[0], xyz[1], xyz[2])
                * Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_euler_angles(*roll, 0.0, 0.0),
                )
                * Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i]),
                );
        }
        t * Isometry3::translation(0.0, 0.0, FLANGE_D)
    }

    #[test]
    fn agrees_with_the_urdf_formulation_on_many_poses() {
        // A deterministic spread of poses within the limits.
        for k in 0..50 {
            let q: Joints = std::array::from_fn(|i| {
                let f = ((k * 7 + i * 13) % 17) as f64 / 16.0;
                Q_MIN[i] + (Q_MAX[i] - Q_MIN[i]) * f
            });
            let a = forward(&q).flange;
            let b = urdf_flange(&q);
            assert!(
                (a.translation.vector - b.translation.vector).norm() < 1e-9,
                "pose {k}: {q:?}"
            );
            assert!(a.rotation.angle_to(&b.rotation) < 1e-9, "pose {k}");
        }
    }

    #[test]
    fn joint_one_rotates_the_whole_arm_about_z() {
        let mut q = READY;
        q[0] = std::f64::consts::FRAC_PI_2;
        let p = forward(&q).flange.translation.vector;
        assert!(
            close(p.x, 0.0, 1e-6) && close(p.y, 0.306_891, 1e-6) && close(p.z, 0.590_282, 1e-6)
        );
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let q = [0.3, -0.5, 0.2, -2.0, 0.4, 1.8, -0.3];
        let f = forward(&q);
        let j = jacobian(&f);
        let h = 1e-7;
        for i in 0..DOF {
            let mut qh = q;
            qh[i] += h;
            let fh = forward(&qh);
            let dp = (fh.tcp.translation.vector - f.tcp.translation.vector) / h;
            for r in 0..3 {
                assert!(close(j[(r, i)], dp[r], 1e-5), "joint {i} row {r}");
            }
            let dr = (fh.tcp.rotation * f.tcp.rotation.inverse()).scaled_axis() / h;
            for r in 0..3 {
                assert!(close(j[(3 + r, i)], dr[r], 1e-5), "joint {i} row {}", 3 + r);
            }
        }
    }

    #[test]
    fn top_down_points_z_down() {
        let r = top_down(0.0);
        let z = r * Vector3::z();
        assert!(close(z.z, -1.0, 1e-12));
        let h = horizontal([1.0, 0.0]);
        let z = h * Vector3::z();
        assert!(close(z.x, 1.0, 1e-12));
        assert!((h.to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-12);
    }
}
