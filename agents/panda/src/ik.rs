//! Inverse kinematics: damped least squares on the TCP pose, joint limits enforced at every
//! step, and a null-space pull toward the ready posture. Deterministic: the same target and
//! seed give the same answer; restarts come from a fixed list of seeds, never a clock or RNG.

use nalgebra::{Isometry3, SMatrix, SVector, UnitQuaternion, Vector3};

use crate::kinematics::{clamp, forward, jacobian, Joints, DOF, Q_MAX, Q_MIN, READY};

/// What IK is asked for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkTarget {
    /// TCP position in the base frame, metres.
    pub position: Vector3<f64>,
    /// TCP orientation in the base frame.
    pub rotation: UnitQuaternion<f64>,
}

impl IkTarget {
    /// A target from an isometry.
    pub fn from_pose(pose: &Isometry3<f64>) -> Self {
        Self {
            position: pose.translation.vector,
            rotation: pose.rotation,
        }
    }
}

/// Tolerances and iteration budget.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkOptions {
    /// Largest accepted position error, metres.
    pub pos_tol_m: f64,
    /// Largest accepted orientation error, radians.
    pub rot_tol_rad: f64,
    /// Iterations per seed.
    pub max_iters: usize,
    /// Gain of the null-space pull toward the ready pose.
    pub null_gain: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            pos_tol_m: 1e-4,
            rot_tol_rad: 1e-3,
            max_iters: 150,
            null_gain: 0.1,
        }
    }
}

/// A solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    /// Joint positions, within limits.
    pub q: Joints,
    /// Remaining position error, metres.
    pub pos_err_m: f64,
    /// Remaining orientation error, radians.
    pub rot_err_rad: f64,
    /// Iterations used, over all seeds tried.
    pub iterations: usize,
}

/// Fixed restart seeds tried after the caller's seed and the ready pose.
const RESTARTS: [Joints; 6] = [
    // The gripper pointing forward, fingers closing vertically; off the symmetric plane, where
    // the planar solutions run into joint 6's limit.
    [0.3, -0.5, -0.3, -2.2, 0.6, 3.0, 2.356],
    [-0.3, -0.5, 0.3, -2.2, -0.6, 3.0, -0.785],
    [0.8, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785],
    [-0.8, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785],
    [0.0, 0.4, 0.0, -1.6, 0.0, 2.4, 0.785],
    [0.0, -1.0, 0.0, -2.8, 0.0, 1.6, -0.785],
];

fn error(q: &Joints, target: &IkTarget) -> (SVector<f64, 6>, f64, f64, crate::kinematics::Frames) {
    let f = forward(q);
    let dp = target.position - f.tcp.translation.vector;
    let dr = (target.rotation * f.tcp.rotation.inverse()).scaled_axis();
    let e = SVector::<f64, 6>::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
    (e, dp.norm(), dr.norm(), f)
}

fn solve_from(
    seed: &Joints,
    target: &IkTarget,
    opts: &IkOptions,
    iters: &mut usize,
) -> Option<IkSolution> {
    let mut q = *seed;
    clamp(&mut q);
    let mut lambda = 0.05_f64;
    let (mut e, mut pe, mut re, mut f) = error(&q, target);
    for _ in 0..opts.max_iters {
        *iters += 1;
        if pe < opts.pos_tol_m && re < opts.rot_tol_rad {
            return Some(IkSolution {
                q,
                pos_err_m: pe,
                rot_err_rad: re,
                iterations: *iters,
            });
        }
        let j = jacobian(&f);
        let mut pull = SVector::<f64, 7>::zeros();
        for i in 0..DOF {
            // Normalised by the joint's range so every joint is pulled alike.
            let range = Q_MAX[i] - Q_MIN[i];
            pull[i] = opts.null_gain * (READY[i] - q[i]) / range * 2.0;
        }
        // Joints held at a limit by the step are taken out of the problem (an active set),
        // so the others do the work instead of the step being clamped away.
        let mut free = [true; DOF];
        let mut dq = SVector::<f64, 7>::zeros();
        for _pass in 0..DOF {
            let mut jm = j;
            for (i, _) in free.iter().enumerate().filter(|(_, f)| !**f) {
                jm.column_mut(i).fill(0.0);
            }
            let jt = jm.transpose();
            let jjt = jm * jt + SMatrix::<f64, 6, 6>::identity() * (lambda * lambda);
            let chol = jjt.cholesky()?;
            let j_pinv = jt * chol.inverse();
            let n = SMatrix::<f64, 7, 7>::identity() - j_pinv * jm;
            let mut masked_pull = pull;
            for i in 0..DOF {
                if !free[i] {
                    masked_pull[i] = 0.0;
                }
            }
            dq = j_pinv * e + n * masked_pull;
            let mut changed = false;
            for i in 0..DOF {
                if free[i]
                    && ((q[i] <= Q_MIN[i] + 1e-9 && dq[i] < 0.0)
                        || (q[i] >= Q_MAX[i] - 1e-9 && dq[i] > 0.0))
                {
                    free[i] = false;
                    changed = true;
                }
            }
            for i in 0..DOF {
                if !free[i] {
                    dq[i] = 0.0;
                }
            }
            if !changed {
                break;
            }
        }
        // Limit the step so linearisation holds.
        let step = dq.amax();
        if step > 0.4 {
            dq *= 0.4 / step;
        }
        let mut candidate = q;
        for i in 0..DOF {
            candidate[i] += dq[i];
        }
        clamp(&mut candidate);
        let (e2, pe2, re2, f2) = error(&candidate, target);
        if e2.norm_squared() < e.norm_squared() {
            q = candidate;
            e = e2;
            pe = pe2;
            re = re2;
            f = f2;
            lambda = (lambda * 0.5).max(1e-3);
        } else {
            lambda = (lambda * 3.0).min(2.0);
        }
    }
    (pe < opts.pos_tol_m && re < opts.rot_tol_rad).then_some(IkSolution {
        q,
        pos_err_m: pe,
        rot_err_rad: re,
        iterations: *iters,
    })
}

/// Solves IK from `seed` (usually the current joints), then from the ready pose and fixed
/// restarts. `None` when no seed converges within limits.
pub fn solve(target: &IkTarget, seed: &Joints, opts: &IkOptions) -> Option<IkSolution> {
    if !target.position.iter().all(|v| v.is_finite()) {
        return None;
    }
    let mut iters = 0;
    // Last resort: the same postures turned by joint 1 to face the target.
    let heading = target.position.y.atan2(target.position.x);
    let turned: Vec<Joints> = std::iter::once(READY)
        .chain(RESTARTS)
        .map(|mut q| {
            q[0] = (q[0] + heading).clamp(Q_MIN[0], Q_MAX[0]);
            q
        })
        .collect();
    std::iter::once(seed)
        .chain(std::iter::once(&READY))
        .chain(RESTARTS.iter())
        .chain(turned.iter())
        .chain(SPREAD.iter())
        .find_map(|s| {
            solve_from(s, target, opts, &mut iters).or_else(|| staged(s, target, opts, &mut iters))
        })
}

/// Sixteen fixed postures spread over the joint space (a Halton sequence over the limits):
/// deterministic restarts for targets no posture above converges from.
static SPREAD: std::sync::LazyLock<Vec<Joints>> = std::sync::LazyLock::new(|| {
    const PRIMES: [u32; DOF] = [2, 3, 5, 7, 11, 13, 17];
    (1..=16_u32)
        .map(|n| {
            std::array::from_fn(|i| {
                let (mut f, mut r, mut k) = (1.0, 0.0, n);
                while k > 0 {
                    f /= f64::from(PRIMES[i]);
                    r += f * f64::from(k % PRIMES[i]);
                    k /= PRIMES[i];
                }
                Q_MIN[i] + (Q_MAX[i] - Q_MIN[i]) * r
            })
        })
        .collect()
});

/// For a seed whose orientation is far from the target's: reach the target orientation in
/// stages (a homotopy along the slerp), so no step asks for a rotation near pi, where the
/// axis of the error is ill-defined.
fn staged(
    seed: &Joints,
    target: &IkTarget,
    opts: &IkOptions,
    iters: &mut usize,
) -> Option<IkSolution> {
    let start = forward(seed).tcp;
    let angle = start.rotation.angle_to(&target.rotation);
    if angle < 1.0 {
        return None;
    }
    let stages = (angle / 0.6).ceil() as usize;
    let loose = IkOptions {
        pos_tol_m: 5e-3,
        rot_tol_rad: 5e-2,
        max_iters: 60,
        ..*opts
    };
    let mut q = *seed;
    for k in 1..stages {
        let t = k as f64 / stages as f64;
        let stage = IkTarget {
            position: start.translation.vector.lerp(&target.position, t),
            rotation: start.rotation.slerp(&target.rotation, t),
        };
        q = solve_from(&q, &stage, &loose, iters)?.q;
    }
    solve_from(&q, target, opts, iters)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{tcp, top_down, within_limits};

    #[test]
    fn round_trips_poses_of_known_joint_vectors() {
        let qs = [
            [0.3, -0.5, 0.2, -2.0, 0.4, 1.8, -0.3],
            [-1.0, 0.2, 0.5, -1.5, -0.4, 2.2, 1.0],
            [0.0, 0.0, 0.0, -1.2, 0.0, 1.2, 0.0],
        ];
        for q in qs {
            let target = IkTarget::from_pose(&tcp(&q));
            let sol = solve(&target, &READY, &IkOptions::default()).expect("reachable");
            assert!(within_limits(&sol.q, 1e-12));
            let reached = tcp(&sol.q);
            assert!((reached.translation.vector - target.position).norm() < 1e-4);
            assert!(reached.rotation.angle_to(&target.rotation) < 1e-3);
        }
    }

    #[test]
    fn top_down_table_targets_are_reached() {
        for (x, y, z) in [
            (0.4, 0.0, 0.05),
            (0.5, 0.3, 0.2),
            (0.3, -0.4, 0.1),
            (0.6, 0.0, 0.4),
        ] {
            let target = IkTarget {
                position: Vector3::new(x, y, z),
                rotation: top_down(0.0),
            };
            let sol = solve(&target, &READY, &IkOptions::default());
            assert!(sol.is_some(), "({x}, {y}, {z})");
        }
    }

    #[test]
    fn out_of_reach_is_none_not_a_wrong_answer() {
        let target = IkTarget {
            position: Vector3::new(1.5, 0.0, 0.3),
            rotation: top_down(0.0),
        };
        assert!(solve(&target, &READY, &IkOptions::default()).is_none());
        let nan = IkTarget {
            position: Vector3::new(f64::NAN, 0.0, 0.3),
            rotation: top_down(0.0),
        };
        assert!(solve(&nan, &READY, &IkOptions::default()).is_none());
    }

    #[test]
    fn is_deterministic() {
        let target = IkTarget {
            position: Vector3::new(0.45, 0.1, 0.15),
            rotation: top_down(0.3),
        };
        let a = solve(&target, &READY, &IkOptions::default());
        let b = solve(&target, &READY, &IkOptions::default());
        assert_eq!(a, b);
    }
}
