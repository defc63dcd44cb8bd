//! Statistics over participants: the gain of condition N (language and pointing) over M
//! (language only) with a 95 % bootstrap interval, and a paired sign-flip permutation test
//! across participants (the paper's hypothesis H2). Participants, not trials, are the unit:
//! one person's trials are not independent. Seeded, so a report is the same on every run.

use std::collections::BTreeMap;

use rand::{Rng as _, SeedableRng as _};
use serde::Serialize;

use crate::eval::Trial;

/// Bootstrap resamples.
pub const RESAMPLES: usize = 2000;
/// Random sign flips when there are too many participants to enumerate them all.
pub const FLIPS: usize = 20_000;
const SEED: u64 = 0x6769_7261_665f_4832;

/// N against M on one measure.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Gain {
    /// `planning` or `execution`.
    pub measure: &'static str,
    /// Success rate over M's targets.
    pub m_rate: f64,
    /// Over N's.
    pub n_rate: f64,
    /// (N - M) / M; `None` when M's rate is 0.
    pub gain: Option<f64>,
    /// 95 % bootstrap interval of the gain (percentiles over participants resampled).
    pub interval: Option<(f64, f64)>,
    /// Participants with targets in both conditions.
    pub paired_participants: usize,
    /// Two-sided p-value of the paired sign-flip test on per-participant N - M rates.
    pub p_value: Option<f64>,
    /// Whether the p-value is exact (every sign pattern) or from [`FLIPS`] random ones.
    pub exact: bool,
}

/// Per participant and condition: (targets, planned, executed).
type Counts = BTreeMap<String, BTreeMap<String, (u32, u32, u32)>>;

fn counts(trials: &[Trial]) -> Counts {
    // A target succeeds if any of its trials does.
    let mut targets: BTreeMap<(String, String, String, u32), (bool, bool)> = BTreeMap::new();
    for t in trials {
        let e = targets
            .entry((
                t.participant.clone(),
                t.condition.clone(),
                t.task.clone(),
                t.target_index,
            ))
            .or_default();
        e.0 |= t.planning_ok;
        e.1 |= t.execution_ok;
    }
    let mut out: Counts = BTreeMap::new();
    for ((participant, condition, ..), (planned, executed)) in targets {
        let c = out
            .entry(participant)
            .or_default()
            .entry(condition)
            .or_default();
        c.0 += 1;
        c.1 += u32::from(planned);
        c.2 += u32::from(executed);
    }
    out
}

fn pooled(sample: &[&BTreeMap<String, (u32, u32, u32)>], condition: &str, execution: bool) -> f64 {
    let (mut n, mut ok) = (0_u32, 0_u32);
    for p in sample {
        if let Some(c) = p.get(condition) {
            n += c.0;
            ok += if execution { c.2 } else { c.1 };
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        f64::from(ok) / f64::from(n)
    }
}

fn gain_of(m: f64, n: f64) -> Option<f64> {
    (m > 0.0 && m.is_finite() && n.is_finite()).then(|| (n - m) / m)
}

/// N against M on planning and on execution success; `None` without both conditions.
pub fn gains(trials: &[Trial]) -> Option<[Gain; 2]> {
    let per = counts(trials);
    let people: Vec<&BTreeMap<String, (u32, u32, u32)>> = per.values().collect();
    let has = |c: &str| people.iter().any(|p| p.contains_key(c));
    if !has("M") || !has("N") {
        return None;
    }
    Some([false, true].map(|execution| {
        let m = pooled(&people, "M", execution);
        let n = pooled(&people, "N", execution);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED);
        let mut boot: Vec<f64> = (0..RESAMPLES)
            .filter_map(|_| {
                let sample: Vec<_> = (0..people.len())
                    .map(|_| people[rng.gen_range(0..people.len())])
                    .collect();
                gain_of(
                    pooled(&sample, "M", execution),
                    pooled(&sample, "N", execution),
                )
            })
            .collect();
        boot.sort_by(f64::total_cmp);
        // An interval only when nearly every resample has a gain (M's rate above 0).
        let interval = (boot.len() * 20 >= RESAMPLES * 19).then(|| {
            let at =
                |q: f64| boot[((q * (boot.len() - 1) as f64).round() as usize).min(boot.len() - 1)];
            (at(0.025), at(0.975))
        });
        let diffs: Vec<f64> = people
            .iter()
            .filter_map(|p| {
                let (Some(cm), Some(cn)) = (p.get("M"), p.get("N")) else {
                    return None;
                };
                let rate = |c: &(u32, u32, u32)| {
                    f64::from(if execution { c.2 } else { c.1 }) / f64::from(c.0.max(1))
                };
                Some(rate(cn) - rate(cm))
            })
            .collect();
        let (p_value, exact) = sign_flip(&diffs);
        Gain {
            measure: if execution { "execution" } else { "planning" },
            m_rate: m,
            n_rate: n,
            gain: gain_of(m, n),
            interval,
            paired_participants: diffs.len(),
            p_value,
            exact,
        }
    }))
}

/// Two-sided paired sign-flip test of mean(d) = 0: the share of sign patterns whose mean is at
/// least as far from 0 as the observed one. Exact up to 16 pairs, else [`FLIPS`] seeded draws.
pub fn sign_flip(d: &[f64]) -> (Option<f64>, bool) {
    if d.is_empty() {
        return (None, true);
    }
    let observed = d.iter().sum::<f64>().abs();
    // A tolerance so that patterns equal to the observed sum count despite rounding.
    let tol = 1e-9 * (1.0 + observed);
    let sum_with = |bits: u64| -> f64 {
        d.iter()
            .enumerate()
            .map(|(i, v)| if bits >> i & 1 == 1 { -v } else { *v })
            .sum::<f64>()
            .abs()
    };
    if d.len() <= 16 {
        let total = 1_u64 << d.len();
        let hits = (0..total)
            .filter(|b| sum_with(*b) >= observed - tol)
            .count();
        (Some(hits as f64 / total as f64), true)
    } else {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED ^ 1);
        let hits = (0..FLIPS)
            .filter(|_| {
                let s: f64 = d
                    .iter()
                    .map(|v| if rng.gen_bool(0.5) { -v } else { *v })
                    .sum::<f64>()
                    .abs();
                s >= observed - tol
            })
            .count();
        // The observed pattern counts as one of the draws.
        (Some((hits + 1) as f64 / (FLIPS + 1) as f64), false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sign_flip_is_exact_on_small_samples() {
        // Every participant better by the same amount: only the all-same-sign patterns (2 of
        // 2^5) are as extreme.
        let (p, exact) = sign_flip(&[0.5; 5]);
        assert!(exact);
        assert_eq!(p, Some(2.0 / 32.0));
        // No difference at all: every pattern is as extreme.
        assert_eq!(sign_flip(&[0.0; 4]).0, Some(1.0));
        assert_eq!(sign_flip(&[]).0, None);
        // Many participants: random flips, still decisive for a consistent effect.
        let (p, exact) = sign_flip(&[0.3; 30]);
        assert!(!exact && p.unwrap() < 0.001, "{p:?}");
    }
}
