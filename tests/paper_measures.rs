//! Issue 22's measures end to end: every failed trial of a generated study carries a typed
//! cause on its end marker, decided from the parts' reports (a misheard instruction is one
//! whose recognised words differ from what the person said); `deixis eval` prints the paper's
//! figures beside its own, with intervals; `deixis study sweep` generates and evaluates a
//! study per setting and seed.

mod common;

use std::collections::BTreeMap;

use common::{path_in, run, scratch, stream_of};
use deixis_schemas::{decode, SpeechWords, StudyTrial, TrialFailure, TrialPhase};

/// A small two-participant study (one native speaker), both tasks and conditions, with a
/// recogniser that mishears half the instructions.
const STUDY: &str = "name = \"causes\"\nseed = 11\nparticipants = 2\nnative_speakers = 1\n\
    tasks = [\"open_drawers\", \"fetch_tools\"]\nconditions = [\"M\", \"N\"]\ntargets_per_task = 2\n\
    max_trials_per_target = 2\nresponse_timeout_s = 2.0\n\n[cameras]\nwidth = 64\nheight = 48\n\
    rate_hz = 2.0\n\n[speech]\nasr_error_native = 0.5\nasr_error_non_native = 0.5\n";

#[test]
fn failed_trials_carry_typed_causes_and_eval_prints_them_beside_the_paper() {
    let dir = scratch();
    let study = common::generate_study(dir.path(), STUDY);
    let mut causes: BTreeMap<String, usize> = BTreeMap::new();
    let mut misheard_failures = 0;
    let mut misheard_all = 0;
    let mut sessions = Vec::new();
    for entry in std::fs::read_dir(&study).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "mcap") {
            sessions.push(path);
        }
    }
    sessions.sort();
    assert_eq!(sessions.len(), 8, "2 participants x 2 tasks x 2 conditions");
    for path in &sessions {
        let bytes = std::fs::read(path).unwrap();
        let mut said: Option<String> = None;
        let mut heard: Option<String> = None;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            match stream_of(&m.channel.topic) {
                "speech/words" => {
                    let w: SpeechWords = decode(&m.data).unwrap();
                    if w.is_final && heard.is_none() {
                        heard = Some(w.text);
                    }
                }
                "study/trial" => {
                    let t: StudyTrial = decode(&m.data).unwrap();
                    if t.phase == TrialPhase::Start {
                        assert!(
                            t.said.is_some(),
                            "{}: a start without what was said",
                            path.display()
                        );
                        said = t.said;
                        heard = None;
                        continue;
                    }
                    let ok = t.planning_ok == Some(true) && t.execution_ok == Some(true);
                    assert_eq!(
                        t.failure.is_none(),
                        ok,
                        "{} trial {}: outcome {:?}/{:?} with cause {:?}",
                        path.display(),
                        t.trial,
                        t.planning_ok,
                        t.execution_ok,
                        t.failure
                    );
                    let misheard = said != heard;
                    misheard_all += usize::from(misheard);
                    if let Some(f) = t.failure {
                        *causes.entry(f.name().to_string()).or_default() += 1;
                        // A failed trial whose words were misheard is counted as the
                        // recogniser's fault unless the person had said yes.
                        if misheard && t.planning_ok != Some(true) {
                            assert_eq!(f, TrialFailure::AsrMisrecognition, "{said:?} {heard:?}");
                            misheard_failures += 1;
                        }
                        if f == TrialFailure::AsrMisrecognition {
                            assert!(misheard, "asr cause with the words heard right: {said:?}");
                        }
                    }
                }
                _ => {}
            }
        }
    }
    assert!(
        misheard_failures > 0,
        "no misheard instruction failed: {causes:?}"
    );
    // eval counts the recorded causes and prints the paper's figures beside its own.
    let mut args = vec!["eval".to_string()];
    args.extend(sessions.iter().map(|p| p.display().to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = run(&refs);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    for (name, n) in &causes {
        assert!(
            table.contains(&format!("{name} ")),
            "{name} ({n}) missing from\n{table}"
        );
    }
    for line in [
        "ASR misrecognition, native speakers",
        "ASR misrecognition, non-native speakers",
        "gesture not detected (condition N)",
        "planner code bug",
        "wrong referent (condition N)",
    ] {
        let row = table
            .lines()
            .find(|l| l.trim_start().starts_with(line))
            .unwrap_or_else(|| panic!("no {line} in\n{table}"));
        assert!(row.contains("paper ") && row.contains(" of "), "{row}");
    }
    let native = table
        .lines()
        .find(|l| l.contains("ASR misrecognition, native"))
        .unwrap();
    // One native speaker: a rate without an interval over participants; the two participants'
    // success per condition has one.
    assert!(
        native.contains("no interval: one participant") && native.ends_with("paper 27 %"),
        "{native}"
    );
    let success = table
        .lines()
        .find(|l| l.contains("N planning success"))
        .unwrap();
    assert!(success.contains("95 % CI"), "{success}");
    assert!(
        table.contains("paper: more than 70 % higher success with pointing, p < 0.01"),
        "{table}"
    );
    assert!(table.contains("N planning success"), "{table}");
    // The JSON has the same rates.
    let mut json = refs.clone();
    json.push("--json");
    let o = run(&json);
    assert!(o.status.success());
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rates = e["failure_rates"].as_array().unwrap();
    assert_eq!(rates.len(), 5);
    // Misrecognition is the paper's per-instruction rate: every misheard instruction, whatever
    // came of it.
    let asr: u64 = rates[..2]
        .iter()
        .map(|r| r["count"].as_u64().unwrap())
        .sum();
    assert_eq!(asr as usize, misheard_all);
    let of: u64 = rates[..2].iter().map(|r| r["of"].as_u64().unwrap()).sum();
    let trials = e["trials"].as_array().unwrap().len() as u64;
    assert_eq!(of, trials, "every trial says what was said");
}

#[test]
fn a_sweep_generates_and_evaluates_a_study_per_value_and_seed() {
    let dir = scratch();
    let config = path_in(&dir, "sweep.toml");
    std::fs::write(
        &config,
        "tasks = [\"open_drawers\"]\ntargets_per_task = 1\nmax_trials_per_target = 1\n\n[cameras]\nwidth = 96\nheight = 72\nrate_hz = 3.0\n",
    )
    .unwrap();
    let out = path_in(&dir, "sweep");
    let args = [
        "study",
        "sweep",
        "--config",
        config.to_str().unwrap(),
        "--param",
        "speech.asr_error_native=0.0,1.0",
        "--seeds",
        "2",
        "--participants",
        "2",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = run(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout).into_owned();
    for value in ["0.0", "1.0"] {
        for measure in ["planning", "execution"] {
            let line = format!("speech.asr_error_native = {value}: {measure} gain median");
            assert!(table.contains(&line), "{line} missing from\n{table}");
        }
        // The default study's seed, then the next.
        for seed in ["seed-2023", "seed-2024"] {
            let dir = out
                .join(format!("speech.asr_error_native={value}"))
                .join(seed);
            let sessions = std::fs::read_dir(&dir)
                .unwrap()
                .filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .path()
                        .extension()
                        .is_some_and(|x| x == "mcap")
                })
                .count();
            assert_eq!(
                sessions,
                4,
                "{}: 2 participants x 2 conditions",
                dir.display()
            );
            // Each study recorded the setting it was made with.
            let session = dir.join("p01-open-drawers-m.mcap");
            let info = run(&["info", session.to_str().unwrap()]);
            let text = String::from_utf8_lossy(&info.stdout);
            let want = format!("asr_error_native = {value}");
            let have = value.trim_end_matches(".0");
            assert!(
                text.contains(&want) || text.contains(&format!("asr_error_native = {have}")),
                "{text}"
            );
        }
    }
    // Each run has its gains with their p-values (both conditions ran).
    let runs: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with("0.0 ") || l.starts_with("1.0 "))
        .collect();
    assert_eq!(runs.len(), 4, "{table}");
    assert!(
        runs.iter().all(|l| l.matches("(p = ").count() == 2),
        "{table}"
    );
    // The same sweep again is the same, byte for byte (seeded generation and statistics).
    let again = run(&args);
    assert_eq!(String::from_utf8_lossy(&again.stdout), table);
    // Bad sweeps: one line naming what is wrong, a non-zero exit.
    for (param, expect) in [
        ("speech.asr_error_native", "expected KEY=V1,V2"),
        ("speech..x=1", "dotted config key"),
        ("no_such_key=1,2", "no_such_key"),
    ] {
        let o = run(&[
            "study",
            "sweep",
            "--param",
            param,
            "--seeds",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{param}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(expect), "{param}: {err}");
    }
}
