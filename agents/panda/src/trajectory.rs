//! Joint trajectories sampled on the control period: synchronised trapezoidal profiles in joint
//! space, and straight TCP lines in Cartesian space, both within velocity and acceleration
//! limits (scaled by the safety speed factor).

use nalgebra::{Isometry3, Vector3};

use crate::ik::{solve, IkOptions, IkTarget};
use crate::kinematics::{tcp, Joints, A_MAX, DOF, V_MAX};

/// Control period: the arm is stepped and its state published at 100 Hz.
pub const DT_S: f64 = 0.01;
/// Control period, ns.
pub const DT_NS: u64 = 10_000_000;

/// Speed limits no trajectory may exceed, whatever was asked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedLimits {
    /// Fraction of the joints' velocity and acceleration limits to use (0, 1].
    pub joint_scale: f64,
    /// Largest TCP speed, m/s.
    pub tcp_speed_m_s: f64,
    /// TCP acceleration for Cartesian lines, m/s^2.
    pub tcp_accel_m_s2: f64,
}

impl Default for SpeedLimits {
    fn default() -> Self {
        Self {
            joint_scale: 0.5,
            tcp_speed_m_s: 0.5,
            tcp_accel_m_s2: 1.0,
        }
    }
}

/// Duration and peak of a normalised trapezoid from 0 to 1 with speed `v` and acceleration `a`.
fn trapezoid(v: f64, a: f64) -> (f64, f64, f64) {
    // Returns (total time, acceleration time, peak speed).
    if v * v / a >= 1.0 {
        let ta = (1.0 / a).sqrt();
        (2.0 * ta, ta, a * ta)
    } else {
        let ta = v / a;
        (1.0 / v + ta, ta, v)
    }
}

fn trapezoid_at(t: f64, total: f64, ta: f64, peak: f64) -> f64 {
    let a = peak / ta;
    if t <= 0.0 {
        0.0
    } else if t >= total {
        1.0
    } else if t < ta {
        0.5 * a * t * t
    } else if t <= total - ta {
        0.5 * a * ta * ta + peak * (t - ta)
    } else {
        let r = total - t;
        1.0 - 0.5 * a * r * r
    }
}

fn sample_profile(total: f64, ta: f64, peak: f64) -> Vec<f64> {
    let steps = (total / DT_S).ceil().max(1.0) as usize;
    (1..=steps)
        .map(|k| trapezoid_at(k as f64 * DT_S, total, ta, peak))
        .collect()
}

/// A synchronised straight line in joint space from `from` to `to`: every joint starts and
/// stops together; returns the samples after `from`, one per control period, ending at `to`.
pub fn joint_line(from: &Joints, to: &Joints, limits: &SpeedLimits) -> Vec<Joints> {
    let mut v = f64::INFINITY;
    let mut a = f64::INFINITY;
    for i in 0..DOF {
        let d = (to[i] - from[i]).abs();
        if d > 1e-12 {
            v = v.min(V_MAX[i] * limits.joint_scale / d);
            a = a.min(A_MAX[i] * limits.joint_scale / d);
        }
    }
    if !v.is_finite() {
        return Vec::new();
    }
    let (total, ta, peak) = trapezoid(v, a);
    let mut out: Vec<Joints> = sample_profile(total, ta, peak)
        .into_iter()
        .map(|s| std::array::from_fn(|i| from[i] + (to[i] - from[i]) * s))
        .collect();
    // The last sample is the target exactly, not within rounding.
    if let Some(last) = out.last_mut() {
        *last = *to;
    }
    enforce_tcp_speed(from, &mut out, limits);
    out
}

/// Stretches a sampled path in time until the TCP never moves faster than the limit.
fn enforce_tcp_speed(from: &Joints, samples: &mut Vec<Joints>, limits: &SpeedLimits) {
    let mut prev = tcp(from).translation.vector;
    let mut worst = 0.0_f64;
    for q in samples.iter() {
        let p = tcp(q).translation.vector;
        worst = worst.max((p - prev).norm() / DT_S);
        prev = p;
    }
    if worst <= limits.tcp_speed_m_s || samples.is_empty() {
        return;
    }
    let stretch = worst / limits.tcp_speed_m_s;
    let n = samples.len();
    let m = ((n as f64) * stretch).ceil() as usize;
    let mut resampled = Vec::with_capacity(m);
    for k in 1..=m {
        let s = k as f64 / m as f64 * n as f64; // position along the old samples, 0..n
        let lo = s.floor() as usize;
        let frac = s - lo as f64;
        let a = if lo == 0 { *from } else { samples[lo - 1] };
        let b = samples[lo.min(n - 1)];
        resampled.push(std::array::from_fn(|i| a[i] + (b[i] - a[i]) * frac));
    }
    *samples = resampled;
}

/// Why a Cartesian line could not be followed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineError {
    /// A point on the line has no IK solution near the previous one.
    Unreachable,
}

/// A straight TCP line from the current pose to `to`, keeping the orientation of `to`,
/// with a trapezoidal speed profile; joint velocities are checked and the line slowed down
/// where they would exceed the limits.
pub fn cartesian_line(
    from: &Joints,
    to: &Isometry3<f64>,
    limits: &SpeedLimits,
) -> Result<Vec<Joints>, LineError> {
    let start = tcp(from);
    let p0 = start.translation.vector;
    let p1 = to.translation.vector;
    let length = (p1 - p0).norm();
    if length < 1e-6 {
        return Ok(Vec::new());
    }
    let mut speed = limits.tcp_speed_m_s;
    // No null-space pull along a path: posture drift would show up as joint speed.
    let opts = IkOptions {
        max_iters: 60,
        null_gain: 0.0,
        ..IkOptions::default()
    };
    for _attempt in 0..6 {
        let (total, ta, peak) = trapezoid(speed / length, limits.tcp_accel_m_s2 / length);
        let mut out = Vec::new();
        let mut q = *from;
        let mut ok = true;
        let mut too_fast = false;
        for s in sample_profile(total, ta, peak) {
            let position: Vector3<f64> = p0 + (p1 - p0) * s;
            let rotation = start.rotation.slerp(&to.rotation, s);
            let Some(sol) = solve_local(&IkTarget { position, rotation }, &q, &opts) else {
                ok = false;
                break;
            };
            for i in 0..DOF {
                if (sol[i] - q[i]).abs() > V_MAX[i] * limits.joint_scale * DT_S * 1.0001 {
                    too_fast = true;
                }
            }
            q = sol;
            out.push(q);
        }
        if !ok {
            return Err(LineError::Unreachable);
        }
        if !too_fast {
            return Ok(out);
        }
        speed *= 0.5;
    }
    Err(LineError::Unreachable)
}

/// IK that only follows from the seed (no restarts): a path must stay on one branch.
fn solve_local(target: &IkTarget, seed: &Joints, opts: &IkOptions) -> Option<Joints> {
    let sol = solve(target, seed, opts)?;
    let jump = sol
        .q
        .iter()
        .zip(seed.iter())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    (jump < 0.5).then_some(sol.q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{top_down, READY};

    fn check_limits(from: &Joints, samples: &[Joints], limits: &SpeedLimits) {
        let mut prev = *from;
        let mut prev_v = [0.0; DOF];
        for q in samples {
            for i in 0..DOF {
                let v = (q[i] - prev[i]) / DT_S;
                assert!(
                    v.abs() <= V_MAX[i] * limits.joint_scale * 1.001,
                    "joint {i} speed {v}"
                );
                let a = (v - prev_v[i]) / DT_S;
                // Sampling a trapezoid puts at most one period's worth of error on the
                // acceleration at the phase switches.
                assert!(
                    a.abs() <= A_MAX[i] * limits.joint_scale * 2.0 + 1e-6,
                    "joint {i} acc {a}"
                );
                prev_v[i] = v;
            }
            prev = *q;
        }
    }

    #[test]
    fn joint_line_ends_at_target_within_limits() {
        let to = [1.0, 0.2, -0.5, -1.5, 0.7, 2.5, 0.0];
        let limits = SpeedLimits::default();
        let s = joint_line(&READY, &to, &limits);
        assert!(s
            .last()
            .unwrap()
            .iter()
            .zip(to.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        check_limits(&READY, &s, &limits);
        // Synchronised: every joint is at the same fraction of its distance at every sample.
        let mid = s[s.len() / 2];
        let f0 = (mid[0] - READY[0]) / (to[0] - READY[0]);
        for i in 1..DOF {
            let fi = (mid[i] - READY[i]) / (to[i] - READY[i]);
            assert!((f0 - fi).abs() < 1e-9);
        }
    }

    #[test]
    fn tcp_speed_is_capped() {
        let to = [1.5, 0.2, -0.5, -1.5, 0.7, 2.5, 0.0];
        let limits = SpeedLimits {
            joint_scale: 1.0,
            tcp_speed_m_s: 0.1,
            tcp_accel_m_s2: 1.0,
        };
        let s = joint_line(&READY, &to, &limits);
        let mut prev = tcp(&READY).translation.vector;
        for q in &s {
            let p = tcp(q).translation.vector;
            assert!((p - prev).norm() / DT_S <= 0.1 * 1.01);
            prev = p;
        }
        assert!(s
            .last()
            .unwrap()
            .iter()
            .zip(to.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn cartesian_line_is_straight() {
        let limits = SpeedLimits::default();
        let start = tcp(&READY);
        let goal = Isometry3::from_parts(
            (start.translation.vector + Vector3::new(0.0, 0.0, -0.2)).into(),
            top_down(0.0),
        );
        let s = cartesian_line(&READY, &goal, &limits).unwrap();
        for q in &s {
            let p = tcp(q).translation.vector;
            assert!((p.x - start.translation.vector.x).abs() < 1e-3);
            assert!((p.y - start.translation.vector.y).abs() < 1e-3);
        }
        let end = tcp(s.last().unwrap()).translation.vector;
        assert!((end - goal.translation.vector).norm() < 1e-3);
        check_limits(&READY, &s, &limits);
    }
}
