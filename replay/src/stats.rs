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

/// The 95 % percentile interval of bootstrap values, or `None` when fewer than 95 % of the
/// [`RESAMPLES`] gave one (the rest had nothing to measure).
fn percentile_interval(mut boot: Vec<f64>) -> Option<(f64, f64)> {
    if boot.len() * 20 < RESAMPLES * 19 {
        return None;
    }
    boot.sort_by(f64::total_cmp);
    let at = |q: f64| boot[((q * (boot.len() - 1) as f64).round() as usize).min(boot.len() - 1)];
    Some((at(0.025), at(0.975)))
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
        let boot: Vec<f64> = (0..RESAMPLES)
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
        // An interval only when nearly every resample has a gain (M's rate above 0).
        let interval = percentile_interval(boot);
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

/// The paper's figures (Lin et al., GIRAF, CoRL 2023: section 4.1 and the appendix's "Failure
/// Modes"), printed beside deixis's own.
pub mod paper {
    /// Share of native speakers' instructions the recogniser got wrong.
    pub const ASR_NATIVE: f64 = 0.27;
    /// Of non-native speakers'.
    pub const ASR_NON_NATIVE: f64 = 0.46;
    /// Share of instructions whose gesture was not detected.
    pub const GESTURE_NOT_DETECTED: f64 = 0.07;
    /// Share of instructions whose program had a bug.
    pub const PLANNER_CODE_BUG: f64 = 0.02;
    /// Share of instructions whose referent was detected wrong.
    pub const REFERENT_DETECTION: f64 = 0.20;
    /// Success gain of language and pointing over language only: "more than 70 %", p < .01.
    pub const GAIN_AT_LEAST: f64 = 0.70;
    /// The paper's significance level for the gain (hypothesis H2).
    pub const GAIN_P_BELOW: f64 = 0.01;
}

/// A share with its 95 % bootstrap interval over participants, beside the paper's figure.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Rate {
    /// What is counted, in words.
    pub measure: &'static str,
    /// How many counted.
    pub count: u32,
    /// Out of how many.
    pub of: u32,
    /// `count / of`; `None` when there is nothing to count in.
    pub rate: Option<f64>,
    /// 95 % percentile interval over participants resampled with replacement.
    pub interval: Option<(f64, f64)>,
    /// The paper's figure for it.
    pub paper: f64,
}

/// The pooled share `sum(count) / sum(of)` over participants' (count, of), with its bootstrap
/// interval (participants resampled; an interval only over two participants or more, and when
/// nearly every resample has trials: one person's trials resampled would give a zero-width
/// interval that says nothing).
fn rate_of(measure: &'static str, per: &[(u32, u32)], paper: f64, seed: u64) -> Rate {
    let pooled = |sample: &mut dyn Iterator<Item = &(u32, u32)>| {
        let (c, n) = sample.fold((0_u32, 0_u32), |(c, n), (a, b)| (c + a, n + b));
        (n > 0).then(|| f64::from(c) / f64::from(n))
    };
    let (count, of) = per.iter().fold((0, 0), |(c, n), (a, b)| (c + a, n + b));
    let rate = pooled(&mut per.iter());
    let mut interval = None;
    if rate.is_some() && per.len() >= 2 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED ^ seed);
        let boot: Vec<f64> = (0..RESAMPLES)
            .filter_map(|_| {
                let mut sample = (0..per.len()).map(|_| &per[rng.gen_range(0..per.len())]);
                pooled(&mut sample)
            })
            .collect();
        interval = percentile_interval(boot);
    }
    Rate {
        measure,
        count,
        of,
        rate,
        interval,
        paper,
    }
}

/// Per instruction (trial, retries included), the paper's failure rates, per participant,
/// pooled, with intervals: misrecognition as the paper counts it, of every instruction whose
/// recognised words differ from what the person said (whatever came of it; trials whose
/// recording does not say what was said are out of scope); the other causes, of the trials that
/// failed for them (the first fault along the chain, as recorded at the trial's end).
pub fn failure_rates(trials: &[Trial]) -> Vec<Rate> {
    use deixis_schemas::TrialFailure as F;
    type Test = fn(&Trial) -> bool;
    let misheard: Test = |t| t.misrecognised() == Some(true);
    let rows: [(&'static str, Test, Test, f64); 5] = [
        (
            "ASR misrecognition, native speakers",
            |t| t.native_speaker == Some(true) && t.misrecognised().is_some(),
            misheard,
            paper::ASR_NATIVE,
        ),
        (
            "ASR misrecognition, non-native speakers",
            |t| t.native_speaker == Some(false) && t.misrecognised().is_some(),
            misheard,
            paper::ASR_NON_NATIVE,
        ),
        (
            "gesture not detected (condition N)",
            |t| t.condition == "N",
            |t| t.cause == Some(F::GestureNotDetected),
            paper::GESTURE_NOT_DETECTED,
        ),
        (
            "planner code bug",
            |_| true,
            |t| t.cause == Some(F::PlannerCodeBug),
            paper::PLANNER_CODE_BUG,
        ),
        (
            "wrong referent (condition N)",
            |t| t.condition == "N",
            |t| t.cause == Some(F::WrongReferent),
            paper::REFERENT_DETECTION,
        ),
    ];
    rows.iter()
        .enumerate()
        .map(|(i, (measure, in_scope, counted, paper))| {
            let mut per: BTreeMap<&str, (u32, u32)> = BTreeMap::new();
            for t in trials.iter().filter(|t| in_scope(t)) {
                let e = per.entry(t.participant.as_str()).or_default();
                e.0 += u32::from(counted(t));
                e.1 += 1;
            }
            let per: Vec<(u32, u32)> = per.into_values().collect();
            rate_of(measure, &per, *paper, 0x100 + i as u64)
        })
        .collect()
}

/// Per condition, planning and execution success over targets (a target succeeds if any of its
/// trials does), pooled over participants, with intervals; the paper gives no per-condition
/// rates, so `paper` is NaN.
pub fn success_rates(trials: &[Trial]) -> Vec<(String, [Rate; 2])> {
    let per = counts(trials);
    let mut conditions: Vec<&String> = per.values().flat_map(|p| p.keys()).collect();
    conditions.sort();
    conditions.dedup();
    conditions
        .into_iter()
        .enumerate()
        .map(|(i, condition)| {
            let of = |execution: bool| -> Vec<(u32, u32)> {
                per.values()
                    .filter_map(|p| p.get(condition))
                    .map(|c| (if execution { c.2 } else { c.1 }, c.0))
                    .collect()
            };
            let seed = 0x200 + 2 * i as u64;
            (
                condition.clone(),
                [
                    rate_of("planning success", &of(false), f64::NAN, seed),
                    rate_of("execution success", &of(true), f64::NAN, seed + 1),
                ],
            )
        })
        .collect()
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

    fn trial(
        participant: &str,
        native: bool,
        condition: &str,
        cause: Option<deixis_schemas::TrialFailure>,
    ) -> Trial {
        Trial {
            participant: participant.into(),
            native_speaker: Some(native),
            task: "open_drawers".into(),
            condition: condition.into(),
            target_index: 0,
            attempt: 0,
            planning_ok: cause.is_none(),
            execution_ok: cause.is_none(),
            cause,
            session: String::new(),
            file: std::path::PathBuf::new(),
            trial: 0,
            target: String::new(),
            utterance: Some(
                if cause == Some(deixis_schemas::TrialFailure::AsrMisrecognition) {
                    "open the door".into()
                } else {
                    "open the drawer".into()
                },
            ),
            said: Some("open the drawer".into()),
            gesture: None,
            start_ns: 0,
            end_ns: 0,
            deictic_ns: None,
            timeline: Vec::new(),
        }
    }

    /// Failure rates are shares of the trials in their scope (native speakers' for the native
    /// ASR rate, condition N's for pointing), pooled over participants, with an interval
    /// that holds the pooled share.
    #[test]
    fn failure_rates_count_causes_in_their_scope() {
        use deixis_schemas::TrialFailure as F;
        let mut trials = Vec::new();
        // Two native speakers, 4 trials each: 1 and 2 misheard; one non-native: 3 of 4.
        for (p, native, misheard) in [("a", true, 1), ("b", true, 2), ("c", false, 3)] {
            for i in 0..4 {
                let cause = (i < misheard).then_some(F::AsrMisrecognition);
                trials.push(trial(p, native, "M", cause));
            }
        }
        // Condition N: 10 trials of "a", 2 with the wrong referent, 1 with no gesture seen.
        for i in 0..10 {
            let cause = match i {
                0 | 1 => Some(F::WrongReferent),
                2 => Some(F::GestureNotDetected),
                _ => None,
            };
            trials.push(trial("a", true, "N", cause));
        }
        // A misheard instruction the planner got right all the same counts as misheard (the
        // paper's per-instruction rate), and one whose recording does not say what was said is
        // out of the rate's scope.
        let mut right_anyway = trial("b", true, "M", None);
        right_anyway.utterance = Some("open the Door.".into());
        trials.push(right_anyway);
        let mut unknown = trial("b", true, "M", None);
        unknown.said = None;
        trials.push(unknown);
        let rates = failure_rates(&trials);
        let by = |m: &str| rates.iter().find(|r| r.measure.starts_with(m)).unwrap();
        let native = by("ASR misrecognition, native");
        assert_eq!((native.count, native.of), (4, 19));
        assert!((native.paper - paper::ASR_NATIVE).abs() < 1e-12);
        let (lo, hi) = native.interval.unwrap();
        assert!(lo <= 4.0 / 19.0 && 4.0 / 19.0 <= hi && lo < hi, "{lo} {hi}");
        let non_native = by("ASR misrecognition, non-native");
        assert_eq!((non_native.count, non_native.of), (3, 4));
        // One non-native speaker: a rate, but no interval over participants.
        assert_eq!(non_native.interval, None);
        assert!(non_native.rate.is_some_and(|r| (r - 0.75).abs() < 1e-12));
        let referent = by("wrong referent");
        assert_eq!((referent.count, referent.of), (2, 10));
        let gesture = by("gesture not detected");
        assert_eq!((gesture.count, gesture.of), (1, 10));
        assert_eq!(by("planner code bug").count, 0);
        // No trial in scope: no rate and no interval.
        let only_native: Vec<Trial> = trials
            .iter()
            .filter(|t| t.participant != "c")
            .cloned()
            .collect();
        let rates = failure_rates(&only_native);
        let r = rates
            .iter()
            .find(|r| r.measure.contains("non-native"))
            .unwrap();
        assert_eq!((r.of, r.rate, r.interval), (0, None, None));
    }
}
