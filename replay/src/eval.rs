//! The paper's measures over sessions: per task and condition, planning and execution success
//! within the trials allowed, mean trials, and failure causes.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use deixis_recordings::MappedFile;
use deixis_schemas::{
    decode, EventKind, ParticipantAnswer, RobotSay, SpeechWords, StudyTrial, TrialFailure,
    TrialPhase,
};
use serde::Serialize;

use crate::clock::{ClockMode, Correction};
use crate::rerun::ReplayError;

/// Why a trial failed: as the trial's end marker says ([`TrialFailure`], decided from the
/// parts' typed reports). Recordings made before deixis typed the causes have none; their
/// failed trials count as `unrecorded`.
pub type Cause = TrialFailure;

/// The name failed trials without a recorded cause are counted under.
pub const UNRECORDED: &str = "unrecorded";

/// One trial as evaluated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Trial {
    /// Participant.
    pub participant: String,
    /// Whether the participant is a native English speaker, when the session says
    /// (`native_speaker` in its metadata).
    pub native_speaker: Option<bool>,
    /// Task.
    pub task: String,
    /// Condition (M language only, N language and gesture).
    pub condition: String,
    /// Target index.
    pub target_index: u32,
    /// Attempt.
    pub attempt: u32,
    /// Planning success.
    pub planning_ok: bool,
    /// Execution success.
    pub execution_ok: bool,
    /// Why it failed, when it failed and the recording says (see [`Trial::cause_name`]).
    pub cause: Option<Cause>,
    /// Session name.
    pub session: String,
    /// The session file.
    pub file: std::path::PathBuf,
    /// Trial number in the session.
    pub trial: u64,
    /// The intended target, in words.
    pub target: String,
    /// The instruction as recognised (the trial's first final utterance).
    pub utterance: Option<String>,
    /// The instruction as the person said it, when the trial's start marker records it.
    pub said: Option<String>,
    /// The first gesture recognised in the trial (not `unknown`).
    pub gesture: Option<String>,
    /// Start and end, ns on the evaluation's clock.
    pub start_ns: u64,
    /// End.
    pub end_ns: u64,
    /// When the deictic word of the instruction was said ("that"; else the utterance's
    /// middle), ns.
    pub deictic_ns: Option<u64>,
    /// What happened in the trial, in order.
    pub timeline: Vec<Mark>,
}

impl Trial {
    /// Whether the recogniser got the instruction wrong (its words differ from what the
    /// person said, case, punctuation and digits aside); `None` when the recording does not
    /// say what was said.
    pub fn misrecognised(&self) -> Option<bool> {
        let said = self.said.as_deref()?;
        let heard = self.utterance.as_deref().unwrap_or("");
        Some(!deixis_participant::failure::same_words(said, heard))
    }

    /// The name its failure is counted under: the cause's, [`UNRECORDED`] for a failure the
    /// recording gives no cause for, `None` for a success.
    pub fn cause_name(&self) -> Option<&'static str> {
        if self.planning_ok && self.execution_ok {
            return None;
        }
        Some(self.cause.map_or(UNRECORDED, TrialFailure::name))
    }
}

/// An event of a trial's timeline.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Mark {
    /// When, ns.
    pub at_ns: u64,
    /// Until when (an utterance's end), ns.
    pub until_ns: u64,
    /// `speech`, `gesture`, `plan`, `robot`, `result` or `answer`.
    pub kind: &'static str,
    /// What: the words, the gesture, the program's first line, the result.
    pub label: String,
}

/// Where a session came from: its study and config, and the replay that made it, if any.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Provenance {
    /// The session file.
    pub file: std::path::PathBuf,
    /// Session name.
    pub session: String,
    /// Participant.
    pub participant: String,
    /// Study name.
    pub study: String,
    /// The study config the session recorded.
    pub config: String,
    /// What generated or recorded it (`deixis-participant/0.1.0`, a recorder's host).
    pub generator: String,
    /// deixis's `deixis.replay` metadata when the session is a re-run (swap, builds, input
    /// hash), empty for a recording.
    pub replay: BTreeMap<String, String>,
    /// The planner that wrote its programs (`rules/1`), from the first `plan/program`.
    pub planner: String,
    /// The day the session was recorded (UTC, from its first message's log time).
    pub date: String,
}

/// A time in ns since the epoch as its UTC date, `YYYY-MM-DD` (H. Hinnant's civil_from_days).
pub fn utc_date(ns: u64) -> String {
    let days = (ns / 86_400_000_000_000) as i64;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

/// The target in words.
fn target_words(t: &deixis_schemas::Target) -> String {
    match t {
        deixis_schemas::Target::Drawer { row, col } => {
            format!("drawer, row {} column {}", row + 1, col + 1)
        }
        deixis_schemas::Target::Object { id, label } => {
            format!("{} ({id})", label.replace('_', " "))
        }
    }
}

/// Per task and condition.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Cell {
    /// Targets.
    pub targets: u32,
    /// Targets planned right within the trials allowed.
    pub planning_success: u32,
    /// Targets carried out within the trials allowed.
    pub execution_success: u32,
    /// Trials used.
    pub trials: u32,
    /// Failed trials by cause.
    pub causes: BTreeMap<String, u32>,
}

impl Cell {
    /// Planning success rate.
    pub fn planning_rate(&self) -> f64 {
        f64::from(self.planning_success) / f64::from(self.targets.max(1))
    }
    /// Execution success rate.
    pub fn execution_rate(&self) -> f64 {
        f64::from(self.execution_success) / f64::from(self.targets.max(1))
    }
    /// Mean trials per target.
    pub fn mean_trials(&self) -> f64 {
        f64::from(self.trials) / f64::from(self.targets.max(1))
    }
}

/// The evaluation of a set of sessions.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Evaluation {
    /// (task, condition) -> measures.
    pub cells: BTreeMap<String, Cell>,
    /// Every trial.
    pub trials: Vec<Trial>,
    /// Every session, in the order read.
    pub sessions: Vec<Provenance>,
    /// The paper's failure rates per instruction, over every trial ([`crate::stats::failure_rates`]).
    pub failure_rates: Vec<crate::stats::Rate>,
}

/// (participant, task, condition, target index).
type TargetKey = (String, String, String, u32);

/// Reads one session's trials, in the recorder's receive order.
pub fn session_trials(path: &Path) -> Result<Vec<Trial>, ReplayError> {
    session_trials_by(path, ClockMode::Receive)
}

/// Reads one session's trials, its messages ordered by `clock` ([`crate::clock`]): what was
/// said and answered belongs to the trial it falls in on that time line.
pub fn session_trials_by(path: &Path, clock: ClockMode) -> Result<Vec<Trial>, ReplayError> {
    session_read(path, clock).map(|(trials, _)| trials)
}

/// A session's provenance, from its metadata.
fn provenance(path: &Path, info: &deixis_recordings::FileInfo) -> Provenance {
    let of = |name: &str| {
        info.metadata
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, m)| m.clone())
            .unwrap_or_default()
    };
    let session = info.session().unwrap_or_default();
    Provenance {
        file: path.to_path_buf(),
        session: session.session.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        }),
        participant: session.participant.clone().unwrap_or_default(),
        study: session.study.clone().unwrap_or_default(),
        config: session.config.clone().unwrap_or_default(),
        generator: session
            .generator
            .clone()
            .or_else(|| session.host.clone())
            .unwrap_or_default(),
        replay: of("deixis.replay"),
        planner: String::new(),
        date: info.start_ns.map(utc_date).unwrap_or_default(),
    }
}

fn plan_failure_name(f: deixis_schemas::PlanFailure) -> &'static str {
    match f {
        deixis_schemas::PlanFailure::GestureNotDetected => "gesture not detected",
        deixis_schemas::PlanFailure::NotUnderstood => "not understood",
        deixis_schemas::PlanFailure::ProgramError => "program error",
    }
}

fn first_line(text: &str) -> String {
    let line = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    let mut line: String = line.trim().chars().take(60).collect();
    if text.trim().lines().count() > 1 {
        line.push_str(" ...");
    }
    line
}

fn session_read(path: &Path, clock: ClockMode) -> Result<(Vec<Trial>, Provenance), ReplayError> {
    use deixis_schemas::{Gesture, PlanProgram, RobotResult};
    let info = deixis_recordings::info(path)?;
    let mut provenance = provenance(path, &info);
    let meta = info.session().unwrap_or_default();
    let file = MappedFile::open(path)?;
    let mut out = Vec::new();
    let mut start = 0_u64;
    let mut said: Option<String> = None;
    let mut utterance: Option<(String, Option<u64>)> = None;
    let mut gesture: Option<String> = None;
    let mut timeline: Vec<Mark> = Vec::new();
    let bad = |e: mcap::McapError| ReplayError::Input {
        path: path.into(),
        reason: format!("{e} (a cut file can be recovered with `deixis recover`)"),
    };
    let mut correction = Correction::new(clock, &meta.entries);
    let mut read = Vec::new();
    // Only the sparse streams are read: with the chunk index, the image chunks are skipped.
    let wanted = |stream: &str| {
        matches!(
            EventKind::of_stream(stream),
            Some(
                EventKind::RobotSay
                    | EventKind::ParticipantAnswer
                    | EventKind::SpeechWords
                    | EventKind::StudyTrial
                    | EventKind::Gesture
                    | EventKind::PlanProgram
                    | EventKind::RobotResult
            )
        ) || Correction::reads(stream)
    };
    let summary = mcap::Summary::read(file.bytes()).ok().flatten();
    crate::source::sparse(file.bytes(), summary.as_ref(), &wanted, &mut |stream, m| {
        correction.see(stream, &m.data);
        if !Correction::reads(stream) {
            read.push((m.log_time, stream.to_string(), m.data.to_vec()));
        }
    })
    .map_err(|e| match e {
        crate::source::SparseError::Index(e) => ReplayError::Input {
            path: path.into(),
            reason: format!(
                "{e}: its chunk index does not match the file; rebuild it with `deixis recover {} --out FIXED.mcap`",
                path.display()
            ),
        },
        crate::source::SparseError::Open(e) | crate::source::SparseError::Read(e) => bad(e),
    })?;
    let mut ordered: Vec<(u64, String, Vec<u8>)> = read
        .into_iter()
        .map(|(log, stream, data)| (correction.time(&data, log), stream, data))
        .collect();
    // Stable: messages at the same time keep the file's order.
    ordered.sort_by_key(|(at, ..)| *at);
    let mark = |at: u64, until: u64, kind: &'static str, label: String| Mark {
        at_ns: at,
        until_ns: until.max(at),
        kind,
        label,
    };
    for (at, stream, data) in ordered {
        match EventKind::of_stream(&stream) {
            Some(EventKind::RobotSay) => {
                if let Ok(s) = decode::<RobotSay>(&data) {
                    timeline.push(mark(at, at, "robot", format!("says: {}", s.text)));
                }
            }
            Some(EventKind::ParticipantAnswer) => {
                if let Ok(a) = decode::<ParticipantAnswer>(&data) {
                    timeline.push(mark(
                        at,
                        at,
                        "answer",
                        format!("{:?}", a.answer).to_lowercase(),
                    ));
                }
            }
            Some(EventKind::SpeechWords) => {
                if let Ok(w) = decode::<SpeechWords>(&data) {
                    if w.is_final {
                        let (from, to) = match (w.words.first(), w.words.last()) {
                            (Some(a), Some(b)) => (a.start_ns, b.end_ns),
                            _ => (at, at),
                        };
                        timeline.push(mark(
                            from,
                            to,
                            "speech",
                            format!("\u{201c}{}\u{201d}", w.text),
                        ));
                        if utterance.is_none() {
                            let deictic = deixis_grounding::referent::deictic_time(&w.words);
                            utterance = Some((w.text, deictic));
                        }
                    }
                }
            }
            Some(EventKind::Gesture) => {
                if let Ok(g) = decode::<Gesture>(&data) {
                    if g.label != "unknown" {
                        if gesture.is_none() {
                            timeline.push(mark(g.start_ns.min(at), at, "gesture", g.label.clone()));
                        }
                        gesture.get_or_insert(g.label);
                    }
                }
            }
            Some(EventKind::PlanProgram) => {
                if let Ok(p) = decode::<PlanProgram>(&data) {
                    if provenance.planner.is_empty() {
                        provenance.planner.clone_from(&p.planner);
                    }
                    let label = match p.failure {
                        Some(f) if p.program.is_empty() => {
                            format!(
                                "failed ({}): {}",
                                plan_failure_name(f),
                                first_line(&p.detail)
                            )
                        }
                        _ => first_line(&p.program),
                    };
                    timeline.push(mark(at, at, "plan", label));
                }
            }
            Some(EventKind::RobotResult) => {
                if let Ok(r) = decode::<RobotResult>(&data) {
                    let label = if r.ok {
                        "done".to_string()
                    } else {
                        format!("failed: {}", r.detail)
                    };
                    timeline.push(mark(at, at, "result", label));
                }
            }
            Some(EventKind::StudyTrial) => {
                let Ok(t) = decode::<StudyTrial>(&data) else {
                    continue;
                };
                if t.phase == TrialPhase::Start {
                    start = at;
                    said = t.said;
                    utterance = None;
                    gesture = None;
                    timeline.clear();
                    continue;
                }
                let planning_ok = t.planning_ok == Some(true);
                let execution_ok = t.execution_ok == Some(true);
                let cause = if planning_ok && execution_ok {
                    None
                } else {
                    t.failure
                };
                let (utterance, deictic_ns) = match utterance.take() {
                    Some((text, deictic)) => (Some(text), deictic),
                    None => (None, None),
                };
                out.push(Trial {
                    participant: meta.participant.clone().unwrap_or_default(),
                    native_speaker: meta.native_speaker,
                    task: t.task.clone(),
                    condition: format!("{:?}", t.condition),
                    target_index: t.target_index,
                    attempt: t.attempt,
                    planning_ok,
                    execution_ok,
                    cause,
                    session: provenance.session.clone(),
                    file: path.to_path_buf(),
                    trial: t.trial,
                    target: target_words(&t.target),
                    utterance,
                    said: said.take(),
                    gesture: gesture.take(),
                    start_ns: start,
                    end_ns: at,
                    deictic_ns,
                    timeline: std::mem::take(&mut timeline),
                });
            }
            _ => {}
        }
    }
    Ok((out, provenance))
}

/// Evaluates sessions: a target succeeds if any of its trials does.
pub fn evaluate(paths: &[std::path::PathBuf]) -> Result<Evaluation, ReplayError> {
    evaluate_by(paths, ClockMode::Receive)
}

/// Evaluates sessions with their messages ordered by `clock`.
pub fn evaluate_by(
    paths: &[std::path::PathBuf],
    clock: ClockMode,
) -> Result<Evaluation, ReplayError> {
    let mut e = Evaluation::default();
    for p in paths {
        let (trials, provenance) = session_read(p, clock)?;
        e.sessions.push(provenance);
        let mut targets: BTreeMap<TargetKey, (bool, bool, u32)> = BTreeMap::new();
        for t in &trials {
            let key = (
                t.participant.clone(),
                t.task.clone(),
                t.condition.clone(),
                t.target_index,
            );
            let entry = targets.entry(key).or_default();
            // Trials after the first success do not count (the protocol moves on).
            if !entry.0 {
                entry.2 += 1;
                if let Some(name) = t.cause_name() {
                    let cell = e
                        .cells
                        .entry(format!("{} {}", t.task, t.condition))
                        .or_default();
                    *cell.causes.entry(name.to_string()).or_default() += 1;
                }
            }
            entry.0 |= t.planning_ok;
            entry.1 |= t.execution_ok;
        }
        for ((_, task, condition, _), (planned, executed, n)) in targets {
            let cell = e.cells.entry(format!("{task} {condition}")).or_default();
            cell.targets += 1;
            cell.planning_success += u32::from(planned);
            cell.execution_success += u32::from(executed);
            cell.trials += n;
        }
        e.trials.extend(trials);
    }
    e.failure_rates = crate::stats::failure_rates(&e.trials);
    Ok(e)
}

/// The evaluation as a text table.
pub fn table(e: &Evaluation) -> String {
    let mut s = format!(
        "{:<22} {:>7} {:>9} {:>9} {:>7}  failure causes\n",
        "task condition", "targets", "planning", "execution", "trials"
    );
    let row = |s: &mut String, k: &str, c: &Cell| {
        let causes: Vec<String> = c.causes.iter().map(|(n, v)| format!("{n} {v}")).collect();
        let _ = writeln!(
            s,
            "{:<22} {:>7} {:>8.0}% {:>8.0}% {:>7.2}  {}",
            k,
            c.targets,
            100.0 * c.planning_rate(),
            100.0 * c.execution_rate(),
            c.mean_trials(),
            causes.join(", ")
        );
    };
    for (k, c) in &e.cells {
        row(&mut s, k, c);
    }
    let totals = by_condition(e);
    if e.cells.len() > totals.len() {
        for (condition, c) in &totals {
            row(&mut s, &format!("all {condition}"), c);
        }
    }
    if let (Some(m), Some(n)) = (totals.get("M"), totals.get("N")) {
        let gain = |n: f64, m: f64| {
            if m > 0.0 {
                format!("{:+.0}%", 100.0 * (n - m) / m)
            } else {
                "n/a".to_string()
            }
        };
        let _ = writeln!(
            s,
            "condition N (language and pointing) against M (language only): planning success {}, execution success {}",
            gain(n.planning_rate(), m.planning_rate()),
            gain(n.execution_rate(), m.execution_rate())
        );
        if let Some(gains) = crate::stats::gains(&e.trials) {
            for g in gains {
                let _ = writeln!(
                    s,
                    "  {} success gain {}",
                    g.measure,
                    crate::report::gain_words(&g)
                );
            }
            let _ = writeln!(
                s,
                "  paper: more than {:.0} % higher success with pointing, p < {} (hypothesis H2)",
                100.0 * crate::stats::paper::GAIN_AT_LEAST,
                crate::stats::paper::GAIN_P_BELOW
            );
        }
    }
    if !e.trials.is_empty() {
        let _ = writeln!(s, "success over targets, per condition:");
        for (condition, rates) in crate::stats::success_rates(&e.trials) {
            for r in &rates {
                let _ = writeln!(
                    s,
                    "  {condition} {:<18} {}",
                    r.measure,
                    crate::report::rate_words(r)
                );
            }
        }
        let _ = writeln!(
            s,
            "failures per instruction (trial), beside the paper's (Lin et al., CoRL 2023):"
        );
        for r in crate::stats::failure_rates(&e.trials) {
            let _ = writeln!(
                s,
                "  {:<40} {:<46} paper {:.0} %",
                r.measure,
                crate::report::rate_words(&r),
                100.0 * r.paper
            );
        }
        let unrecorded = e
            .trials
            .iter()
            .filter(|t| t.cause_name() == Some(UNRECORDED))
            .count();
        if unrecorded > 0 {
            let _ = writeln!(
                s,
                "  {unrecorded} failed trials have no recorded cause (recorded before deixis typed the causes; `deixis replay` re-runs them with causes)"
            );
        }
    }
    s
}

/// The cells summed over tasks, per condition (a cell's key is "task condition").
pub fn by_condition(e: &Evaluation) -> BTreeMap<String, Cell> {
    let mut out: BTreeMap<String, Cell> = BTreeMap::new();
    for (k, c) in &e.cells {
        let condition = k.rsplit(' ').next().unwrap_or_default().to_string();
        let t = out.entry(condition).or_default();
        t.targets += c.targets;
        t.planning_success += c.planning_success;
        t.execution_success += c.execution_success;
        t.trials += c.trials;
        for (cause, n) in &c.causes {
            *t.causes.entry(cause.clone()).or_default() += n;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(targets: u32, planned: u32, executed: u32, trials: u32, cause: (&str, u32)) -> Cell {
        Cell {
            targets,
            planning_success: planned,
            execution_success: executed,
            trials,
            causes: BTreeMap::from([(cause.0.to_string(), cause.1)]),
        }
    }

    #[test]
    fn dates_are_utc_days() {
        assert_eq!(utc_date(0), "1970-01-01");
        // The golden sessions' first message: 2023-11-06.
        assert_eq!(utc_date(1_699_228_800_000_000_000), "2023-11-06");
        assert_eq!(utc_date(951_782_400_000_000_000), "2000-02-29");
    }

    /// Over more than one task the table sums each condition, and with both conditions it
    /// gives N's relative gain over M, the paper's headline measure.
    #[test]
    fn the_table_sums_conditions_and_gives_the_gain() {
        let mut e = Evaluation::default();
        e.cells.insert(
            "fetch_tools M".into(),
            cell(10, 5, 4, 15, ("asr_misrecognition", 1)),
        );
        e.cells.insert(
            "fetch_tools N".into(),
            cell(10, 9, 9, 11, ("asr_misrecognition", 2)),
        );
        e.cells.insert(
            "open_drawers M".into(),
            cell(10, 7, 6, 13, ("asr_misrecognition", 3)),
        );
        e.cells
            .insert("open_drawers N".into(), cell(10, 9, 6, 12, ("no_plan", 1)));
        let t = table(&e);
        let line = |start: &str| {
            t.lines()
                .find(|l| l.starts_with(start))
                .unwrap()
                .to_string()
        };
        // M: 12 of 20 planned (60 %), 10 executed (50 %), 28 trials; N: 18, 15, 23.
        let m = line("all M");
        assert!(
            m.contains("60%")
                && m.contains("50%")
                && m.contains("1.40")
                && m.contains("asr_misrecognition 4"),
            "{m}"
        );
        let n = line("all N");
        assert!(
            n.contains("90%") && n.contains("75%") && n.contains("asr_misrecognition 2, no_plan 1"),
            "{n}"
        );
        // 90 / 60 and 75 / 50: both 50 % higher.
        assert_eq!(
            line("condition N"),
            "condition N (language and pointing) against M (language only): planning success +50%, execution success +50%"
        );
        // One task, one condition: no sums, no gain.
        e.cells.retain(|k, _| k == "fetch_tools M");
        let t = table(&e);
        assert_eq!(t.lines().count(), 2, "{t}");
    }
}
