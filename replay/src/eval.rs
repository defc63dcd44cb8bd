//! The paper's measures over sessions: per task and condition, planning and execution success
//! within the trials allowed, mean trials, and failure causes.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use deixis_recordings::{MappedFile, SESSION_METADATA};
use deixis_schemas::{
    decode, Answer, ParticipantAnswer, RobotSay, SpeechWords, StudyTrial, TrialPhase,
};
use serde::Serialize;

use crate::clock::{ClockMode, Correction};
use crate::rerun::ReplayError;

/// Why a trial failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// The recogniser misheard and the planner could not use the words.
    Asr,
    /// The speech needed a gesture that was not detected.
    GestureNotDetected,
    /// The robot pointed at the wrong thing.
    WrongReferent,
    /// The program failed or did not parse.
    ProgramError,
    /// Confirmed, but the robot could not carry it out.
    ExecutionFailure,
    /// The robot never asked (no plan).
    NoPlan,
}

/// One trial as evaluated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Trial {
    /// Participant.
    pub participant: String,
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
    /// Why it failed.
    pub cause: Option<Cause>,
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
    let info = deixis_recordings::info(path)?;
    let meta = info
        .metadata
        .iter()
        .find(|(n, _)| n == SESSION_METADATA)
        .map(|(_, m)| m.clone())
        .unwrap_or_default();
    let file = MappedFile::open(path)?;
    let mut out = Vec::new();
    let mut said: Vec<String> = Vec::new();
    let mut answer: Option<Answer> = None;
    let mut low_confidence = false;
    let bad = |e: mcap::McapError| ReplayError::Input {
        path: path.into(),
        reason: format!("{e} (a cut file can be recovered with `deixis recover`)"),
    };
    let mut correction = Correction::new(clock, &meta);
    let mut read = Vec::new();
    for m in mcap::MessageStream::new(file.bytes()).map_err(bad)? {
        let m = m.map_err(bad)?;
        let stream = m.channel.topic.splitn(4, '/').nth(3).unwrap_or("");
        correction.see(stream, &m.data);
        if matches!(
            stream,
            "robot/say" | "participant/answer" | "speech/words" | "study/trial"
        ) {
            read.push((m.log_time, stream.to_string(), m.data.into_owned()));
        }
    }
    let mut ordered: Vec<(u64, String, Vec<u8>)> = read
        .into_iter()
        .map(|(log, stream, data)| (correction.time(&data, log), stream, data))
        .collect();
    // Stable: messages at the same time keep the file's order.
    ordered.sort_by_key(|(at, ..)| *at);
    for (_, stream, data) in ordered {
        match stream.as_str() {
            "robot/say" => {
                if let Ok(s) = decode::<RobotSay>(&data) {
                    said.push(s.text);
                }
            }
            "participant/answer" => {
                if let Ok(a) = decode::<ParticipantAnswer>(&data) {
                    answer.get_or_insert(a.answer);
                }
            }
            "speech/words" => {
                if let Ok(w) = decode::<SpeechWords>(&data) {
                    low_confidence = w.words.iter().any(|x| x.confidence < 0.6);
                }
            }
            "study/trial" => {
                let Ok(t) = decode::<StudyTrial>(&data) else {
                    continue;
                };
                if t.phase == TrialPhase::Start {
                    said.clear();
                    answer = None;
                    low_confidence = false;
                    continue;
                }
                let planning_ok = t.planning_ok == Some(true);
                let execution_ok = t.execution_ok == Some(true);
                let text = said.join(" ");
                let cause = if planning_ok && execution_ok {
                    None
                } else if planning_ok {
                    Some(Cause::ExecutionFailure)
                } else if answer == Some(Answer::No) {
                    Some(Cause::WrongReferent)
                } else if text.contains("did not see where you pointed") {
                    Some(Cause::GestureNotDetected)
                } else if text.contains("program failed") || text.contains("program is wrong") {
                    Some(Cause::ProgramError)
                } else if low_confidence {
                    Some(Cause::Asr)
                } else {
                    Some(Cause::NoPlan)
                };
                out.push(Trial {
                    participant: meta.get("participant").cloned().unwrap_or_default(),
                    task: t.task.clone(),
                    condition: format!("{:?}", t.condition),
                    target_index: t.target_index,
                    attempt: t.attempt,
                    planning_ok,
                    execution_ok,
                    cause,
                });
            }
            _ => {}
        }
    }
    Ok(out)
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
        let trials = session_trials_by(p, clock)?;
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
                if let Some(c) = t.cause {
                    let cell = e
                        .cells
                        .entry(format!("{} {}", t.task, t.condition))
                        .or_default();
                    let name = serde_json::to_value(c)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_string))
                        .unwrap_or_default();
                    *cell.causes.entry(name).or_default() += 1;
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

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A bar chart (SVG) of planning and execution success per task and condition, like the
/// paper's figure.
pub fn success_svg(e: &Evaluation) -> String {
    let (bar, gap, h) = (28.0, 36.0, 200.0);
    let width = 60.0 + e.cells.len() as f64 * (2.0 * bar + gap) + 160.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"270\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    for k in 0..=4 {
        let y = 20.0 + h - h * f64::from(k) / 4.0;
        let _ = writeln!(
            s,
            "<line x1=\"50\" x2=\"{:.0}\" y1=\"{y:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/><text x=\"44\" y=\"{:.1}\" text-anchor=\"end\">{}%</text>",
            width - 150.0,
            y + 4.0,
            k * 25
        );
    }
    for (i, (name, c)) in e.cells.iter().enumerate() {
        let x = 60.0 + i as f64 * (2.0 * bar + gap);
        for (j, (rate, colour)) in [
            (c.planning_rate(), "#4878d0"),
            (c.execution_rate(), "#ee854a"),
        ]
        .iter()
        .enumerate()
        {
            let bh = h * rate;
            let _ = writeln!(
                s,
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{bar}\" height=\"{bh:.1}\" fill=\"{colour}\"><title>{} {:.0}%</title></rect>",
                x + j as f64 * bar,
                20.0 + h - bh,
                esc(name),
                rate * 100.0
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{:.0}\" text-anchor=\"middle\">{}</text>",
            x + bar,
            20.0 + h + 18.0,
            esc(name)
        );
    }
    let lx = width - 140.0;
    let _ = writeln!(
        s,
        "<rect x=\"{lx}\" y=\"30\" width=\"12\" height=\"12\" fill=\"#4878d0\"/><text x=\"{}\" y=\"40\">planning success</text><rect x=\"{lx}\" y=\"50\" width=\"12\" height=\"12\" fill=\"#ee854a\"/><text x=\"{}\" y=\"60\">execution success</text>",
        lx + 18.0,
        lx + 18.0
    );
    s.push_str("</svg>\n");
    s
}

/// The evaluation as one self-contained HTML file (inline SVG, no scripts, opens offline):
/// success bars per task and condition, failure causes, per-participant spread.
pub fn html(e: &Evaluation, title: &str) -> String {
    let mut s = format!(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>{t}</title><style>body{{font-family:sans-serif;max-width:960px;margin:2em auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}th:first-child,td:first-child{{text-align:left}}</style></head><body>\n<h1>{t}</h1>\n<h2>Success within the trials allowed</h2>\n",
        t = esc(title)
    );
    s.push_str(&success_svg(e));
    s.push_str("<h2>Measures</h2>\n<table><tr><th>task, condition</th><th>targets</th><th>planning</th><th>execution</th><th>mean trials</th></tr>\n");
    for (k, c) in &e.cells {
        let _ = writeln!(
            s,
            "<tr><td>{}</td><td>{}</td><td>{:.0}%</td><td>{:.0}%</td><td>{:.2}</td></tr>",
            esc(k),
            c.targets,
            100.0 * c.planning_rate(),
            100.0 * c.execution_rate(),
            c.mean_trials()
        );
    }
    s.push_str("</table>\n<h2>Failure causes (failed trials)</h2>\n");
    let mut causes: BTreeMap<String, u32> = BTreeMap::new();
    for c in e.cells.values() {
        for (n, v) in &c.causes {
            *causes.entry(n.clone()).or_default() += v;
        }
    }
    let most = causes.values().copied().max().unwrap_or(1).max(1);
    let _ = writeln!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"600\" height=\"{}\" font-family=\"sans-serif\" font-size=\"12\">",
        20 + causes.len() * 24
    );
    for (i, (n, v)) in causes.iter().enumerate() {
        let y = 10 + i * 24;
        let w = 380.0 * f64::from(*v) / f64::from(most);
        let _ = writeln!(
            s,
            "<text x=\"150\" y=\"{}\" text-anchor=\"end\">{}</text><rect x=\"160\" y=\"{y}\" width=\"{w:.1}\" height=\"16\" fill=\"#d65f5f\"/><text x=\"{:.1}\" y=\"{}\">{v}</text>",
            y + 12,
            esc(n),
            165.0 + w,
            y + 12
        );
    }
    s.push_str("</svg>\n<h2>Per participant</h2>\n<table><tr><th>participant</th><th>trials</th><th>planning success</th><th>execution success</th></tr>\n");
    let mut per: BTreeMap<&str, (u32, u32, u32)> = BTreeMap::new();
    for t in &e.trials {
        let p = per.entry(t.participant.as_str()).or_default();
        p.0 += 1;
        p.1 += u32::from(t.planning_ok);
        p.2 += u32::from(t.execution_ok);
    }
    for (p, (n, ok, ex)) in per {
        let _ = writeln!(
            s,
            "<tr><td>{}</td><td>{n}</td><td>{ok}</td><td>{ex}</td></tr>",
            esc(p)
        );
    }
    s.push_str("</table>\n</body></html>\n");
    s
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

    /// Over more than one task the table sums each condition, and with both conditions it
    /// gives N's relative gain over M, the paper's headline measure.
    #[test]
    fn the_table_sums_conditions_and_gives_the_gain() {
        let mut e = Evaluation::default();
        e.cells
            .insert("fetch_tools M".into(), cell(10, 5, 4, 15, ("asr", 1)));
        e.cells
            .insert("fetch_tools N".into(), cell(10, 9, 9, 11, ("asr", 2)));
        e.cells
            .insert("open_drawers M".into(), cell(10, 7, 6, 13, ("asr", 3)));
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
            m.contains("60%") && m.contains("50%") && m.contains("1.40") && m.contains("asr 4"),
            "{m}"
        );
        let n = line("all N");
        assert!(
            n.contains("90%") && n.contains("75%") && n.contains("asr 2, no_plan 1"),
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
