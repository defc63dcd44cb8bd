//! `deixis eval --html`: one self-contained report (inline SVG and PNG, no scripts, opens
//! offline) of one run or several compared: where each run came from, success per task,
//! condition and run with n on every bar, N against M with its 95 % interval and paired test,
//! failure causes per condition, the trials whose outcome changed between runs, each
//! participant's targets, and every trial with its frame at the deictic word and its
//! timeline, linked to its session file and the commands that open it.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

use base64::Engine as _;

use crate::eval::{by_condition, Cell, Evaluation, Trial};
use crate::stats::{gains, Gain};

/// One evaluated run: a folder of sessions (recorded, or replayed through other components).
#[derive(Clone, Debug)]
pub struct Run {
    /// Its name in the report (`recorded`, `baseline`).
    pub name: String,
    /// What was evaluated (folders or files), as given.
    pub inputs: Vec<PathBuf>,
    /// The evaluation.
    pub evaluation: Evaluation,
}

/// Colours of runs, in order (matplotlib's "deep" palette).
const COLOURS: [&str; 6] = [
    "#4878d0", "#ee854a", "#6acc64", "#d65f5f", "#956cb4", "#8c613c",
];
/// Thumbnail width, pixels.
const THUMB: usize = 160;

pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A task in words.
pub fn task_words(task: &str) -> String {
    match task {
        "fetch_tools" => "fetch tools".into(),
        "open_drawers" => "open drawers".into(),
        other => other.replace('_', " "),
    }
}

/// A condition in words.
pub fn condition_words(condition: &str) -> &'static str {
    match condition {
        "M" => "language only (M)",
        "N" => "language and pointing (N)",
        _ => "other condition",
    }
}

/// A cell's key (`fetch_tools N`) in words.
pub fn cell_words(key: &str) -> String {
    let (task, condition) = key.rsplit_once(' ').unwrap_or((key, ""));
    format!("{}, {}", task_words(task), condition_words(condition))
}

/// A failure cause in words.
pub fn cause_words(cause: &str) -> String {
    match cause {
        "asr_misrecognition" => "speech misrecognised".into(),
        "planner_code_bug" => "planner code bug".into(),
        "person_said_no" => "the person said no".into(),
        crate::eval::UNRECORDED => "cause not recorded".into(),
        other => other.replace('_', " "),
    }
}

fn cause_name(t: &Trial) -> Option<String> {
    t.cause_name().map(str::to_string)
}

fn percent(rate: f64) -> String {
    if rate.is_finite() {
        format!("{:.0} %", 100.0 * rate)
    } else {
        "n/a".into()
    }
}

fn signed_percent(x: f64) -> String {
    format!("{:+.0} %", 100.0 * x)
}

/// The gain in words: `+52 % (95 % CI +20 % to +95 %; paired test over 11 participants,
/// p = 0.002)`.
pub fn gain_words(g: &Gain) -> String {
    let mut s = match g.gain {
        Some(x) => signed_percent(x),
        None => "n/a (M at 0 %)".into(),
    };
    match g.interval {
        Some((a, b)) => {
            let _ = write!(
                s,
                " (95 % CI {} to {}",
                signed_percent(a),
                signed_percent(b)
            );
        }
        None => s.push_str(" (no interval"),
    }
    match g.p_value {
        Some(p) => {
            let _ = write!(
                s,
                "; paired test over {} participants, p = {p:.3}{})",
                g.paired_participants,
                if g.exact { "" } else { ", sampled" }
            );
        }
        None => s.push_str("; no participant in both conditions)"),
    }
    s
}

/// A share in words: `17 % (95 % CI 6 % to 30 %; 3 of 18)`, or `n/a (none of 0)`.
pub fn rate_words(r: &crate::stats::Rate) -> String {
    let Some(rate) = r.rate else {
        return "n/a (no trials in scope)".into();
    };
    let mut s = percent(rate);
    match r.interval {
        Some((a, b)) => {
            let _ = write!(s, " (95 % CI {} to {}; ", percent(a), percent(b));
        }
        None => s.push_str(" (no interval: one participant; "),
    }
    let _ = write!(s, "{} of {})", r.count, r.of);
    s
}

/// A path from the folder `base` to `target` (both made absolute against the working
/// folder), for links that survive moving the report and its sessions together.
fn relative(base: &Path, target: &Path) -> String {
    let cwd = std::env::current_dir().unwrap_or_default();
    let abs = |p: &Path| {
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            cwd.join(p)
        };
        let mut out: Vec<Component<'_>> = Vec::new();
        for c in p.components() {
            match c {
                Component::CurDir => {}
                Component::ParentDir => {
                    out.pop();
                }
                c => out.push(c),
            }
        }
        out.iter()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect::<Vec<_>>()
    };
    let (b, t) = (abs(base), abs(target));
    let common = b.iter().zip(&t).take_while(|(x, y)| x == y).count();
    let mut parts: Vec<String> = vec!["..".into(); b.len() - common];
    parts.extend(t[common..].iter().cloned());
    parts.join("/")
}

fn png_uri(image: &deixis_panda::render::Image) -> Option<String> {
    let png = image.to_png().ok()?;
    Some(format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(png)
    ))
}

/// A trial's timeline as a small SVG: the utterance as a bar, the gesture, the plan, what the
/// robot said and did and the answer as marks, each with its text as a tooltip.
fn timeline_svg(t: &Trial) -> String {
    let (w, h) = (300.0, 44.0);
    let span = (t.end_ns.saturating_sub(t.start_ns)).max(1) as f64;
    let x = |at: u64| 6.0 + (w - 12.0) * (at.saturating_sub(t.start_ns) as f64 / span).min(1.0);
    let row = |kind: &str| match kind {
        "speech" => 8.0,
        "gesture" => 18.0,
        "plan" => 28.0,
        _ => 38.0,
    };
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"9\"><line x1=\"6\" x2=\"{}\" y1=\"{h}\" y2=\"{h}\" stroke=\"#999\"/>",
        w - 6.0
    );
    for m in &t.timeline {
        let (x0, y) = (x(m.at_ns), row(m.kind));
        let title = format!(
            "<title>{:.1} s {}: {}</title>",
            m.at_ns.saturating_sub(t.start_ns) as f64 / 1e9,
            m.kind,
            esc(&m.label)
        );
        match m.kind {
            "speech" => {
                let x1 = x(m.until_ns).max(x0 + 2.0);
                let _ = write!(s, "<rect x=\"{x0:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"6\" fill=\"#4878d0\">{title}</rect>", y - 3.0, x1 - x0);
            }
            "gesture" => {
                let _ = write!(
                    s,
                    "<circle cx=\"{x0:.1}\" cy=\"{y}\" r=\"4\" fill=\"#ee854a\">{title}</circle>"
                );
            }
            "plan" => {
                let _ = write!(
                    s,
                    "<path d=\"M{:.1} {} l4 -7 l4 7 z\" fill=\"#6acc64\">{title}</path>",
                    x0 - 4.0,
                    y + 3.0
                );
            }
            "result" => {
                let colour = if m.label == "done" {
                    "#2a9d2a"
                } else {
                    "#c0392b"
                };
                let _ = write!(s, "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"7\" height=\"7\" fill=\"{colour}\">{title}</rect>", x0 - 3.5, y - 3.5);
            }
            _ => {
                let _ = write!(s, "<line x1=\"{x0:.1}\" x2=\"{x0:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"#555\" stroke-width=\"2\">{title}</line>", y - 4.0, y + 4.0);
            }
        }
    }
    let _ = write!(
        s,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"end\" fill=\"#666\">{:.1} s</text></svg>",
        w - 6.0,
        h - 2.0,
        span / 1e9
    );
    s
}

/// Grouped bars: for each task and condition, one bar per run; n (targets) under each bar,
/// the rate above it, 0 % drawn as a line and labelled.
fn bars_svg(runs: &[Run], keys: &[String], execution: bool) -> String {
    let (bar, gap, h, top) = (30.0, 24.0, 180.0, 24.0);
    // Wide enough for its two lines of label ("language and pointing (N)").
    let group = (bar * runs.len() as f64).max(150.0);
    let inset = (group - bar * runs.len() as f64) / 2.0;
    let width = 60.0 + keys.len() as f64 * (group + gap) + 10.0;
    let height = top + h + 64.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" font-family=\"sans-serif\" font-size=\"11\"><rect width=\"100%\" height=\"100%\" fill=\"white\"/>"
    );
    for k in 0..=4 {
        let y = top + h - h * f64::from(k) / 4.0;
        let _ = write!(
            s,
            "<line x1=\"50\" x2=\"{:.0}\" y1=\"{y:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/><text x=\"44\" y=\"{:.1}\" text-anchor=\"end\">{} %</text>",
            width - 10.0,
            y + 4.0,
            k * 25
        );
    }
    for (i, key) in keys.iter().enumerate() {
        let gx = 60.0 + i as f64 * (group + gap);
        for (j, run) in runs.iter().enumerate() {
            let Some(c) = run.evaluation.cells.get(key) else {
                continue;
            };
            let rate = if execution {
                c.execution_rate()
            } else {
                c.planning_rate()
            };
            let ok = if execution {
                c.execution_success
            } else {
                c.planning_success
            };
            let bh = (h * rate).max(1.5);
            let x = gx + inset + j as f64 * bar;
            let _ = write!(
                s,
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{bh:.1}\" fill=\"{}\"><title>{}: {}, {ok} of {} targets</title></rect><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{:.0}%</text><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" fill=\"#555\">n={}</text>",
                x + 2.0,
                top + h - bh,
                bar - 4.0,
                COLOURS[j % COLOURS.len()],
                esc(&run.name),
                esc(&cell_words(key)),
                c.targets,
                x + bar / 2.0,
                top + h - bh - 4.0,
                100.0 * rate,
                x + bar / 2.0,
                top + h + 13.0,
                c.targets
            );
        }
        let (task, condition) = key.rsplit_once(' ').unwrap_or((key, ""));
        let _ = write!(
            s,
            "<text x=\"{:.1}\" y=\"{:.0}\" text-anchor=\"middle\">{}</text><text x=\"{:.1}\" y=\"{:.0}\" text-anchor=\"middle\">{}</text>",
            gx + group / 2.0,
            top + h + 30.0,
            esc(&task_words(task)),
            gx + group / 2.0,
            top + h + 44.0,
            esc(condition_words(condition))
        );
    }
    s.push_str("</svg>\n");
    s
}

fn legend(runs: &[Run]) -> String {
    let mut s = String::from("<p>");
    for (j, run) in runs.iter().enumerate() {
        let _ = write!(
            s,
            "<span style=\"display:inline-block;width:12px;height:12px;background:{}\"></span> {} &nbsp; ",
            COLOURS[j % COLOURS.len()],
            esc(&run.name)
        );
    }
    s.push_str("</p>\n");
    s
}

fn provenance_rows(run: &Run) -> Vec<(&'static str, String)> {
    let sessions = &run.evaluation.sessions;
    let distinct = |f: &dyn Fn(&crate::eval::Provenance) -> String| {
        let mut v: Vec<String> = sessions.iter().map(f).filter(|s| !s.is_empty()).collect();
        v.sort();
        v.dedup();
        if v.is_empty() {
            "not recorded".to_string()
        } else {
            v.join(", ")
        }
    };
    let config = sessions
        .iter()
        .find(|p| !p.config.is_empty())
        .map(|p| p.config.clone());
    let parsed = config
        .as_deref()
        .and_then(|c| deixis_participant::StudyConfig::parse(c, "recorded config").ok());
    let replay = |k: &str| distinct(&|p| p.replay.get(k).cloned().unwrap_or_default());
    let is_replay = sessions.iter().any(|p| !p.replay.is_empty());
    let mut rows = vec![
        (
            "inputs",
            run.inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        ),
        ("sessions", sessions.len().to_string()),
        ("study", distinct(&|p| p.study.clone())),
        (
            "seed",
            parsed
                .as_ref()
                .map_or("not recorded".into(), |c| c.seed.to_string()),
        ),
        (
            "trials allowed per target",
            parsed.as_ref().map_or("not recorded".into(), |c| {
                c.max_trials_per_target.to_string()
            }),
        ),
        ("planner", distinct(&|p| p.planner.clone())),
        ("made by", distinct(&|p| p.generator.clone())),
        ("recorded", distinct(&|p| p.date.clone())),
    ];
    if is_replay {
        rows.push(("replay: swapped", replay("swapped")));
        rows.push(("replay: ran anew", replay("anew")));
        rows.push(("replay: replayer", replay("replayer")));
        let builds = distinct(&|p| {
            p.replay
                .iter()
                .filter(|(k, _)| k.starts_with("build."))
                .map(|(k, v)| format!("{}={v}", &k[6..]))
                .collect::<Vec<_>>()
                .join(" ")
        });
        rows.push(("replay: builds", builds));
        rows.push((
            "replay: inputs (SHA-256)",
            format!(
                "{} distinct",
                sessions
                    .iter()
                    .filter_map(|p| p.replay.get("input_sha256"))
                    .collect::<std::collections::BTreeSet<_>>()
                    .len()
            ),
        ));
    } else {
        rows.push(("replay: swapped", "none: as recorded".into()));
    }
    rows
}

/// Trials whose outcome differs between two runs, matched by session and trial number.
pub fn changed_trials<'a>(
    a: &'a Evaluation,
    b: &'a Evaluation,
) -> Vec<(&'a Trial, &'a Trial, bool)> {
    let index: BTreeMap<(&str, u64), &Trial> = b
        .trials
        .iter()
        .map(|t| ((t.session.as_str(), t.trial), t))
        .collect();
    let mut out = Vec::new();
    for t in &a.trials {
        let Some(u) = index.get(&(t.session.as_str(), t.trial)) else {
            continue;
        };
        let regressed = t.planning_ok && !u.planning_ok || t.execution_ok && !u.execution_ok;
        let improved = !t.planning_ok && u.planning_ok || !t.execution_ok && u.execution_ok;
        if regressed || improved {
            out.push((t, *u, regressed));
        }
    }
    out
}

fn outcome(t: &Trial) -> String {
    match (t.planning_ok, t.execution_ok) {
        (true, true) => "done".into(),
        (true, false) => "planned, not carried out".into(),
        _ => format!(
            "failed: {}",
            cause_name(t).map_or("unknown".into(), |c| cause_words(&c))
        ),
    }
}

/// The report. `at` is where it will be written (links to session files are relative to
/// its folder).
pub fn html(runs: &[Run], title: &str, at: &Path) -> String {
    let base = at
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut s = format!(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>{t}</title><style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}}table{{border-collapse:collapse;margin:0.5em 0}}td,th{{border:1px solid #ccc;padding:3px 7px;text-align:right;vertical-align:top}}th{{text-align:left;background:#f4f4f4}}th:first-child,td:first-child,td.l{{text-align:left}}tr.fail td{{background:#fff3f0}}code{{font-size:85%}}td.cmd{{border-top:none;color:#444}}details{{margin:0.5em 0}}</style></head><body>\n<h1>{t}</h1>\n",
        t = esc(title)
    );
    // Provenance.
    s.push_str("<h2 id=\"provenance\">Provenance</h2>\n<p>Condition <b>M</b>: the participant instructs the robot in language only. Condition <b>N</b>: in language and by pointing. A target counts as planned (the robot chose the right one) or carried out if any of its trials, up to the trials allowed, was.</p>\n<table><tr><th></th>");
    for run in runs {
        let _ = write!(s, "<th>{}</th>", esc(&run.name));
    }
    s.push_str("</tr>\n");
    let rows: Vec<Vec<(&str, String)>> = runs.iter().map(provenance_rows).collect();
    // Every run's labels, in the order they first appear (a recording has no replay rows).
    let mut labels: Vec<&str> = Vec::new();
    for (label, _) in rows.iter().flatten() {
        if !labels.contains(label) {
            labels.push(label);
        }
    }
    for label in labels {
        let _ = write!(s, "<tr><td>{label}</td>");
        for r in &rows {
            let value = r
                .iter()
                .find(|(l, _)| *l == label)
                .map_or("", |(_, v)| v.as_str());
            let _ = write!(s, "<td class=\"l\">{}</td>", esc(value));
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</table>\n");
    for run in runs {
        if let Some(c) = run
            .evaluation
            .sessions
            .iter()
            .find(|p| !p.config.is_empty())
        {
            let _ = writeln!(
                s,
                "<details><summary>{}: study config</summary><pre>{}</pre></details>",
                esc(&run.name),
                esc(&c.config)
            );
        }
    }
    // Success bars.
    let mut keys: Vec<String> = runs
        .iter()
        .flat_map(|r| r.evaluation.cells.keys().cloned())
        .collect();
    keys.sort();
    keys.dedup();
    s.push_str("<h2 id=\"success\">Success within the trials allowed</h2>\n");
    s.push_str(&legend(runs));
    s.push_str("<h3>Planning success (the robot chose the intended target)</h3>\n");
    s.push_str(&bars_svg(runs, &keys, false));
    s.push_str("<h3>Execution success (the task was carried out)</h3>\n");
    s.push_str(&bars_svg(runs, &keys, true));
    // Gains.
    s.push_str("<h2 id=\"gain\">Pointing against language only (N against M)</h2>\n<p>The relative gain in success, (N &minus; M) / M, with a 95 % bootstrap interval over participants (2000 resamples) and a paired sign-flip test across participants of their N &minus; M success rates. The paper reports a gain of more than 70 % (p &lt; .01).</p>\n<table><tr><th>run</th><th>measure</th><th>M</th><th>N</th><th>gain (95 % CI; paired test)</th></tr>\n");
    for run in runs {
        match gains(&run.evaluation.trials) {
            Some(gs) => {
                for g in gs {
                    let _ = writeln!(
                        s,
                        "<tr><td>{}</td><td class=\"l\">{} success</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
                        esc(&run.name),
                        g.measure,
                        percent(g.m_rate),
                        percent(g.n_rate),
                        esc(&gain_words(&g))
                    );
                }
            }
            None => {
                let _ = writeln!(
                    s,
                    "<tr><td>{}</td><td class=\"l\" colspan=\"4\">needs both conditions</td></tr>",
                    esc(&run.name)
                );
            }
        }
    }
    s.push_str("</table>\n");
    // Failure rates beside the paper's.
    s.push_str("<h2 id=\"failures\">Failures per instruction, beside the paper's</h2>\n<p>The share of trials (instructions, retries included) in each scope that failed for the cause, as each trial's end marker records it (the first fault along the chain, decided from the parts' typed reports), with a 95 % bootstrap interval over participants. The paper's figures are from Lin et al. (CoRL 2023), section 4.1 and the appendix.</p>\n<table><tr><th>run</th><th>cause (scope)</th><th>deixis</th><th>paper</th></tr>\n");
    for run in runs {
        for r in crate::stats::failure_rates(&run.evaluation.trials) {
            let _ = writeln!(
                s,
                "<tr><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td></tr>",
                esc(&run.name),
                esc(r.measure),
                esc(&rate_words(&r)),
                percent(r.paper)
            );
        }
    }
    s.push_str("</table>\n");
    // Measures.
    s.push_str("<h2 id=\"measures\">Measures</h2>\n<table><tr><th>run</th><th>task, condition</th><th>planned</th><th>carried out</th><th>trials used</th><th>trials per target</th></tr>\n");
    for run in runs {
        let totals = by_condition(&run.evaluation);
        let mut rows: Vec<(String, &Cell)> = run
            .evaluation
            .cells
            .iter()
            .map(|(k, c)| (cell_words(k), c))
            .collect();
        if run.evaluation.cells.len() > totals.len() {
            rows.extend(
                totals
                    .iter()
                    .map(|(k, c)| (format!("all tasks, {}", condition_words(k)), c)),
            );
        }
        for (k, c) in rows {
            let _ = writeln!(
                s,
                "<tr><td>{}</td><td class=\"l\">{}</td><td>{} of {} targets ({})</td><td>{} of {} targets ({})</td><td>{}</td><td>{:.2}</td></tr>",
                esc(&run.name),
                esc(&k),
                c.planning_success,
                c.targets,
                percent(c.planning_rate()),
                c.execution_success,
                c.targets,
                percent(c.execution_rate()),
                c.trials,
                c.mean_trials()
            );
        }
    }
    s.push_str("</table>\n");
    // Causes per condition.
    s.push_str("<h2 id=\"causes\">Failure causes (failed trials), per condition</h2>\n<table><tr><th>run</th><th>cause</th><th>language only (M)</th><th>language and pointing (N)</th></tr>\n");
    for run in runs {
        let totals = by_condition(&run.evaluation);
        let mut causes: Vec<&String> = totals.values().flat_map(|c| c.causes.keys()).collect();
        causes.sort();
        causes.dedup();
        if causes.is_empty() {
            let _ = writeln!(
                s,
                "<tr><td>{}</td><td class=\"l\" colspan=\"3\">no failed trials</td></tr>",
                esc(&run.name)
            );
        }
        for cause in causes {
            let n = |c: &str| {
                totals
                    .get(c)
                    .and_then(|x| x.causes.get(cause))
                    .copied()
                    .unwrap_or(0)
            };
            let _ = writeln!(
                s,
                "<tr><td>{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td></tr>",
                esc(&run.name),
                esc(&cause_words(cause)),
                n("M"),
                n("N")
            );
        }
    }
    s.push_str("</table>\n");
    // Changes between runs.
    if runs.len() > 1 {
        s.push_str("<h2 id=\"changes\">Trials whose outcome changed</h2>\n");
        for other in &runs[1..] {
            let changed = changed_trials(&runs[0].evaluation, &other.evaluation);
            let regressions = changed.iter().filter(|c| c.2).count();
            let _ = writeln!(
                s,
                "<h3>{} against {}: {} regressions, {} improvements</h3>",
                esc(&other.name),
                esc(&runs[0].name),
                regressions,
                changed.len() - regressions
            );
            if changed.is_empty() {
                continue;
            }
            let _ = writeln!(s, "<table><tr><th>session, trial</th><th>target</th><th>{}</th><th>{}</th><th>change</th></tr>", esc(&runs[0].name), esc(&other.name));
            for (a, b, regressed) in changed {
                let _ = writeln!(
                    s,
                    "<tr class=\"{}\"><td><a href=\"#{}\">{} #{}</a></td><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td></tr>",
                    if regressed { "fail" } else { "" },
                    anchor(a),
                    esc(&a.session),
                    a.trial,
                    esc(&a.target),
                    esc(&outcome(a)),
                    esc(&outcome(b)),
                    if regressed { "regression" } else { "improvement" }
                );
            }
            s.push_str("</table>\n");
        }
    }
    // Per participant.
    s.push_str("<h2 id=\"participants\">Per participant</h2>\n<table><tr><th>run</th><th>participant</th><th>condition</th><th>planned</th><th>carried out</th><th>trials used</th></tr>\n");
    for run in runs {
        // (participant, condition) -> (task, target) -> (planned, carried out, trials).
        type Targets<'a> = BTreeMap<(&'a str, u32), (bool, bool, u32)>;
        let mut per: BTreeMap<(&str, &str), Targets<'_>> = BTreeMap::new();
        for t in &run.evaluation.trials {
            let e = per
                .entry((t.participant.as_str(), t.condition.as_str()))
                .or_default()
                .entry((t.task.as_str(), t.target_index))
                .or_default();
            if !e.0 {
                e.2 += 1;
            }
            e.0 |= t.planning_ok;
            e.1 |= t.execution_ok;
        }
        for ((p, condition), targets) in per {
            let n = targets.len();
            let planned = targets.values().filter(|v| v.0).count();
            let done = targets.values().filter(|v| v.1).count();
            let trials: u32 = targets.values().map(|v| v.2).sum();
            let _ = writeln!(
                s,
                "<tr><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{planned} of {n} targets</td><td>{done} of {n} targets</td><td>{trials} trials</td></tr>",
                esc(&run.name),
                esc(p),
                condition_words(condition)
            );
        }
    }
    s.push_str("</table>\n");
    // Trials.
    s.push_str(&trials_section(runs, base));
    s.push_str("</body></html>\n");
    s
}

fn anchor(t: &Trial) -> String {
    format!(
        "t-{}-{}",
        t.session
            .replace(|c: char| !c.is_ascii_alphanumeric() && c != '-', "_"),
        t.trial
    )
}

/// Every trial of the first run, with each other run's outcome beside it: the frame at the
/// deictic word (camera 0; a failed trial's links to the whole frame), the timeline, and the
/// commands that open the session.
fn trials_section(runs: &[Run], base: &Path) -> String {
    let mut s = String::new();
    let first = &runs[0];
    let failing: Vec<&Trial> = first
        .evaluation
        .trials
        .iter()
        .filter(|t| !(t.planning_ok && t.execution_ok))
        .collect();
    let _ = writeln!(
        s,
        "<h2 id=\"trials\">Trials of {}</h2>\n<p>{} trials, {} not carried out{}</p>",
        esc(&first.name),
        first.evaluation.trials.len(),
        failing.len(),
        if failing.is_empty() { "." } else { ":" }
    );
    if !failing.is_empty() {
        s.push_str("<p>");
        for t in &failing {
            let _ = write!(
                s,
                "<a href=\"#{}\">{} #{}</a> ",
                anchor(t),
                esc(&t.session),
                t.trial
            );
        }
        s.push_str("</p>\n");
    }
    // Frames, one pass per session file.
    let mut by_file: BTreeMap<&Path, Vec<usize>> = BTreeMap::new();
    for (i, t) in first.evaluation.trials.iter().enumerate() {
        by_file.entry(t.file.as_path()).or_default().push(i);
    }
    let mut frames: Vec<Option<crate::frames::Frame>> = vec![None; first.evaluation.trials.len()];
    for (file, idx) in &by_file {
        let Ok(cameras) = crate::frames::cameras(file) else {
            continue;
        };
        let Some(camera) = cameras.first() else {
            continue;
        };
        let times: Vec<u64> = idx
            .iter()
            .map(|i| {
                let t = &first.evaluation.trials[*i];
                t.deictic_ns.unwrap_or(t.start_ns)
            })
            .collect();
        if let Ok(found) = crate::frames::frames_at(file, camera, &times) {
            for (i, f) in idx.iter().zip(found) {
                frames[*i] = f;
            }
        }
    }
    let others: Vec<BTreeMap<(&str, u64), &Trial>> = runs[1..]
        .iter()
        .map(|r| {
            r.evaluation
                .trials
                .iter()
                .map(|t| ((t.session.as_str(), t.trial), t))
                .collect()
        })
        .collect();
    s.push_str("<table><tr><th>session, trial</th><th>target, attempt</th><th>said (as recognised), gesture</th><th>outcome</th>");
    for r in &runs[1..] {
        let _ = write!(s, "<th>{}</th>", esc(&r.name));
    }
    s.push_str("<th>frame at the deictic word</th><th>timeline: speech &#9644;, gesture &#9679;, plan &#9650;, robot&rsquo;s result &#9632;, what it said and the answer |</th></tr>\n");
    for (t, frame) in first.evaluation.trials.iter().zip(&frames) {
        let ok = t.planning_ok && t.execution_ok;
        let link = relative(base, &t.file);
        let file = t.file.display().to_string();
        let _ = write!(
            s,
            "<tr id=\"{}\" class=\"{}\"><td><a href=\"{}\">{}</a> #{}</td><td class=\"l\">{}, attempt {}</td><td class=\"l\">{}<br>{}</td><td class=\"l\">{}</td>",
            anchor(t),
            if ok { "" } else { "fail" },
            esc(&link),
            esc(&t.session),
            t.trial,
            esc(&t.target),
            t.attempt + 1,
            t.utterance.as_deref().map_or("<i>nothing recognised</i>".into(), |u| format!("&ldquo;{}&rdquo;", esc(u))),
            t.gesture.as_deref().map_or("no gesture".into(), |g| format!("gesture: {}", esc(&g.replace('_', " ")))),
            esc(&outcome(t))
        );
        for other in &others {
            let cell = other.get(&(t.session.as_str(), t.trial)).map_or(
                "not in this run".to_string(),
                |u| {
                    let mut c = outcome(u);
                    if u.utterance != t.utterance {
                        let _ = write!(
                            c,
                            "; heard \u{201c}{}\u{201d}",
                            u.utterance.as_deref().unwrap_or("")
                        );
                    }
                    c
                },
            );
            let _ = write!(s, "<td class=\"l\">{}</td>", esc(&cell));
        }
        match frame {
            Some(f) => {
                let thumb = crate::frames::thumbnail(&f.image, THUMB);
                let img = png_uri(&thumb).map_or(String::new(), |uri| {
                    format!(
                        "<img src=\"{uri}\" width=\"{}\" height=\"{}\" alt=\"{}\">",
                        thumb.width,
                        thumb.height,
                        esc(&f.topic)
                    )
                });
                // A failed trial's frame opens whole (kept small otherwise: a study has
                // hundreds of trials).
                let whole = if ok { None } else { png_uri(&f.image) };
                let _ = match whole {
                    Some(uri) => write!(
                        s,
                        "<td><a href=\"{uri}\" title=\"the whole frame\">{img}</a></td>"
                    ),
                    None => write!(s, "<td>{img}</td>"),
                };
            }
            None => s.push_str("<td>no camera</td>"),
        }
        let _ = writeln!(
            s,
            "<td>{}</td></tr>\n<tr class=\"{}\"><td class=\"l cmd\" colspan=\"{}\"><code>deixis view {file} --save {}.rrd</code> &nbsp; <code>deixis frame {file} --trial {} --out {}-{}.png</code></td></tr>",
            timeline_svg(t),
            if ok { "" } else { "fail" },
            6 + others.len(),
            esc(&t.session),
            t.trial,
            esc(&t.session),
            t.trial,
            file = esc(&file),
        );
    }
    s.push_str("</table>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_are_relative_to_the_reports_folder() {
        assert_eq!(
            relative(Path::new("/a/b"), Path::new("/a/c/s.mcap")),
            "../c/s.mcap"
        );
        assert_eq!(relative(Path::new("/a"), Path::new("/a/s.mcap")), "s.mcap");
        assert_eq!(
            relative(Path::new("/a/./b/../b"), Path::new("/a/b/x/s.mcap")),
            "x/s.mcap"
        );
    }

    #[test]
    fn a_zero_bar_is_drawn_and_labelled_with_its_n() {
        let mut e = Evaluation::default();
        e.cells.insert(
            "open_drawers N".into(),
            Cell {
                targets: 6,
                ..Cell::default()
            },
        );
        let run = Run {
            name: "r".into(),
            inputs: Vec::new(),
            evaluation: e,
        };
        let svg = bars_svg(&[run], &["open_drawers N".to_string()], false);
        assert!(
            svg.contains("height=\"1.5\""),
            "a visible line for 0 %: {svg}"
        );
        assert!(
            svg.contains(">0%</text>") && svg.contains(">n=6</text>"),
            "{svg}"
        );
        assert!(
            svg.contains(">open drawers</text>")
                && svg.contains(">language and pointing (N)</text>")
        );
    }

    #[test]
    fn labels_are_words() {
        assert_eq!(
            cell_words("fetch_tools N"),
            "fetch tools, language and pointing (N)"
        );
        assert_eq!(cause_words("wrong_referent"), "wrong referent");
        assert_eq!(cause_words("asr_misrecognition"), "speech misrecognised");
    }
}
