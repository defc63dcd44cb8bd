//! The comparison of a re-run with its recording, as the events arrive: per trial (program,
//! referent, outcome) and the first event that differs.

use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;

use deixis_schemas::{
    decode, AgentKind, EventKind, ParticipantAnswer, PlanProgram, Primitive, RobotCommand,
    StudyTrial, TrialPhase,
};
use serde::Serialize;

use super::anew::producer;

/// What one trial did in the recording or the re-run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TrialSummary {
    /// The program planned.
    pub program: Option<String>,
    /// Where the robot pointed to confirm (the referent).
    pub pointed_m: Option<[f64; 3]>,
    /// The person confirmed the referent.
    pub planning_ok: Option<bool>,
    /// The goal was carried out.
    pub execution_ok: Option<bool>,
    /// An answer in the trial is counterfactual.
    pub counterfactual: bool,
    /// Why the trial failed, as its end marker says.
    pub failure: Option<deixis_schemas::TrialFailure>,
}

/// One trial compared.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrialDiff {
    /// Trial number in the session.
    pub trial: u64,
    /// Target index and attempt.
    pub target_index: u32,
    /// Attempt at this target (0-based).
    pub attempt: u32,
    /// In the recording.
    pub recorded: TrialSummary,
    /// In the re-run.
    pub replayed: TrialSummary,
    /// The program changed.
    pub program_changed: bool,
    /// The referent changed (the robot pointed elsewhere, by more than 1 cm).
    pub referent_changed: bool,
    /// The outcome changed.
    pub outcome_changed: bool,
}

impl TrialDiff {
    /// Succeeded in the recording, fails now.
    pub fn regressed(&self) -> bool {
        self.recorded.planning_ok == Some(true) && self.replayed.planning_ok != Some(true)
            || self.recorded.execution_ok == Some(true) && self.replayed.execution_ok != Some(true)
    }

    /// Failed in the recording, succeeds now.
    pub fn improved(&self) -> bool {
        !self.regressed()
            && (self.recorded.planning_ok != Some(true) && self.replayed.planning_ok == Some(true)
                || self.recorded.execution_ok != Some(true)
                    && self.replayed.execution_ok == Some(true))
    }
}

/// The first event of the re-run that differs from the recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Divergence {
    /// Stream.
    pub stream: String,
    /// Time, ns.
    pub stamp_ns: u64,
    /// The ids of the events that caused it (`stream#seq`).
    pub causes: Vec<String>,
    /// The recorded event's content at that position (no envelope), if any.
    pub recorded: Option<String>,
    /// The re-run's.
    pub replayed: String,
}

/// A session's re-run compared with its recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SessionDiff {
    /// Session name.
    pub session: String,
    /// The input file.
    pub input: PathBuf,
    /// The output file.
    pub output: PathBuf,
    /// Components that ran anew, with their implementations.
    pub anew: Vec<String>,
    /// Per trial.
    pub trials: Vec<TrialDiff>,
    /// The first diverging event, if any.
    pub first_divergence: Option<Divergence>,
    /// Recorded inputs that were not fed to the components because they did not decode
    /// (copied into the output all the same).
    pub rejected_inputs: u64,
}

/// Streams compared for the first divergence (robot state is implied by commands; per-frame
/// landmarks by the gestures they make).
fn compared(stream: &str) -> bool {
    use EventKind::{HandState, ObjectScene, RayScene, RobotScene, RobotState, RobotTransforms};
    !matches!(
        EventKind::of_stream(stream),
        Some(RobotState | HandState | RobotTransforms | RobotScene | ObjectScene | RayScene)
    ) && !matches!(producer(stream), None | Some(AgentKind::Landmarks))
}

fn content(payload: &[u8]) -> String {
    let mut v: serde_json::Value = serde_json::from_slice(payload).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("envelope");
    }
    v.to_string()
}

/// A compared event: (stream, stamp, causes, content without the envelope).
pub(super) type Compared = (String, u64, Vec<String>, String);

#[derive(Default)]
pub(super) struct Collector {
    trials: BTreeMap<u64, (StudyTrial, TrialSummary)>,
    current: Option<u64>,
    /// Compared events not yet matched against the other side's (see [`align`]).
    events: VecDeque<Compared>,
    /// The first divergence is found: compared events are no longer kept.
    done: bool,
}

pub(super) fn divergence(recorded: Option<&Compared>, replayed: &Compared) -> Divergence {
    Divergence {
        stream: replayed.0.clone(),
        stamp_ns: replayed.1,
        causes: replayed.2.clone(),
        recorded: recorded.map(|r| format!("{}: {}", r.0, r.3)),
        replayed: replayed.3.clone(),
    }
}

/// Matches the i-th compared event of the recording (of the streams that ran anew) against
/// the i-th of the re-run's, as they arrive; the first pair that differs is the first
/// divergence. Memory holds only what one side is ahead of the other, not the session.
pub(super) fn align(
    recorded: &mut Collector,
    replayed: &mut Collector,
    first: &mut Option<Divergence>,
    runs: &dyn Fn(&str) -> bool,
) {
    while first.is_none() {
        for side in [&mut *recorded, &mut *replayed] {
            while side.events.front().is_some_and(|e| !runs(&e.0)) {
                side.events.pop_front();
            }
        }
        let (Some(r), Some(p)) = (recorded.events.front(), replayed.events.front()) else {
            return;
        };
        if r.0 != p.0 || r.3 != p.3 {
            *first = Some(divergence(Some(r), p));
        }
        recorded.events.pop_front();
        replayed.events.pop_front();
    }
    for side in [recorded, replayed] {
        side.events.clear();
        side.done = true;
    }
}

impl Collector {
    pub(super) fn see(&mut self, stream: &str, payload: &[u8], stamp_ns: u64) {
        if !self.done && compared(stream) {
            let causes = deixis_schemas::decode_envelope(payload)
                .map(|e| {
                    e.causes
                        .iter()
                        .map(|c| format!("{}#{}", c.stream, c.seq))
                        .collect()
                })
                .unwrap_or_default();
            self.events
                .push_back((stream.to_string(), stamp_ns, causes, content(payload)));
        }
        match EventKind::of_stream(stream) {
            Some(EventKind::StudyTrial) => {
                if let Ok(m) = decode::<StudyTrial>(payload) {
                    let key = m.trial;
                    match m.phase {
                        TrialPhase::Start => {
                            self.current = Some(key);
                            self.trials.insert(key, (m, TrialSummary::default()));
                        }
                        TrialPhase::End => {
                            if let Some((_, s)) = self.trials.get_mut(&key) {
                                s.planning_ok = m.planning_ok;
                                s.execution_ok = m.execution_ok;
                                s.failure = m.failure;
                            }
                            self.current = None;
                        }
                    }
                }
            }
            Some(EventKind::PlanProgram) => {
                if let (Some(k), Ok(p)) = (self.current, decode::<PlanProgram>(payload)) {
                    // A planner's report of no program (or of its program's failure) is no
                    // program; the cause is on the trial's end marker.
                    if let (Some((_, s)), false) = (self.trials.get_mut(&k), p.program.is_empty()) {
                        s.program.get_or_insert(p.program);
                    }
                }
            }
            Some(EventKind::RobotCommand) => {
                if let (Some(k), Ok(c)) = (self.current, decode::<RobotCommand>(payload)) {
                    if let (Some((_, s)), Primitive::PointAtPos { pos_m }) =
                        (self.trials.get_mut(&k), c.primitive)
                    {
                        s.pointed_m.get_or_insert(pos_m);
                    }
                }
            }
            Some(EventKind::ParticipantAnswer) => {
                if let (Some(k), Ok(a)) = (self.current, decode::<ParticipantAnswer>(payload)) {
                    if let Some((_, s)) = self.trials.get_mut(&k) {
                        s.counterfactual |= a.counterfactual;
                    }
                }
            }
            _ => {}
        }
    }
}

impl Collector {
    /// The re-run said more than the recording: its first extra event of a stream that ran
    /// anew diverges. What is left of the compared events is let go.
    pub(super) fn first_extra(&mut self, runs: &dyn Fn(&str) -> bool) -> Option<Divergence> {
        let first = self
            .events
            .iter()
            .find(|e| runs(&e.0))
            .map(|p| divergence(None, p));
        self.events.clear();
        first
    }
}

/// Each recorded trial beside the re-run's (a trial the re-run lacks is an empty summary).
pub(super) fn trial_diffs(recorded: &Collector, replayed: &Collector) -> Vec<TrialDiff> {
    recorded
        .trials
        .iter()
        .map(|(k, (marker, rec))| {
            let rep = replayed
                .trials
                .get(k)
                .map(|x| x.1.clone())
                .unwrap_or_default();
            let moved = match (rec.pointed_m, rep.pointed_m) {
                (Some(a), Some(b)) => {
                    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt() > 0.01
                }
                (a, b) => a.is_some() != b.is_some(),
            };
            TrialDiff {
                trial: *k,
                target_index: marker.target_index,
                attempt: marker.attempt,
                program_changed: rec.program != rep.program,
                referent_changed: moved,
                outcome_changed: rec.planning_ok != rep.planning_ok
                    || rec.execution_ok != rep.execution_ok,
                recorded: rec.clone(),
                replayed: rep,
            }
        })
        .collect()
}
