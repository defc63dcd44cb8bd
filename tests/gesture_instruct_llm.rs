//! `deixis gesture-instruct` against an OpenAI-compatible endpoint (a local HTTP server with
//! scripted answers) at both of the paper's gesture fidelities: the prompt gives each
//! instruction as two numbered comment lines, the gesture as its label or as a description of
//! the hand; the exchanges written with `--record` recompute the same score offline with
//! `--answers`, and a file that lacks an answer is an error naming the scenario.

mod common;

#[allow(dead_code)] // the chat server; not its utterance helper
#[path = "../agents/planner/tests/common/mod.rs"]
mod llm_server;

use common::{path_in, run, scratch};

#[test]
fn both_fidelities_are_scored_recorded_and_rescored_offline() {
    let dir = scratch();
    // One answer per scenario and fidelity: a referred-object fetch, right for some.
    let program = "pos = detect_referred_obj_pos('cup')\npick_up_obj_at_pos(pos)\n";
    let (url, bodies) = llm_server::server(vec![(200, program.to_string()); 72]);
    let llm = path_in(&dir, "llm.toml");
    std::fs::write(
        &llm,
        format!("base_url = \"{url}\"\nmodel = \"scripted\"\n"),
    )
    .unwrap();
    let record = path_in(&dir, "answers.jsonl");
    let args = |extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = [
            "gesture-instruct",
            "--planner",
            "llm",
            "--llm",
            llm.to_str().unwrap(),
            "--fidelity",
            "both",
            "--json",
        ]
        .iter()
        .map(ToString::to_string)
        .collect();
        a.extend(extra.iter().map(ToString::to_string));
        a
    };
    let live_args = args(&["--record", record.to_str().unwrap()]);
    let refs: Vec<&str> = live_args.iter().map(String::as_str).collect();
    let live = run(&refs);
    assert!(
        live.status.success(),
        "{}",
        String::from_utf8_lossy(&live.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&live.stdout).unwrap();
    let passes = report.as_array().unwrap();
    assert_eq!(passes.len(), 2);
    assert_eq!(passes[0]["fidelity"], "label");
    assert_eq!(passes[1]["fidelity"], "description");
    for p in passes {
        assert_eq!(p["scenarios"].as_array().unwrap().len(), 36);
        assert!((p["paper_overall"].as_f64().unwrap() - 0.806).abs() < 1e-9);
    }
    // What the endpoint was asked: the paper's two comment lines per instruction, the
    // gesture as a label first, then as a description of the hand.
    let bodies = bodies.lock().unwrap().clone();
    assert_eq!(bodies.len(), 72);
    let prompt = |body: &str| -> String {
        let v: serde_json::Value = serde_json::from_str(body).unwrap();
        v["messages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["content"].as_str().unwrap_or("").to_string())
            .collect::<Vec<_>>()
            .join("\n")
    };
    let label = prompt(&bodies[0]);
    let description = prompt(&bodies[36]);
    let gesture_line = |p: &str| {
        p.lines()
            .rfind(|l| l.starts_with("# Gesture 6: "))
            .map(str::to_string)
    };
    let (l, d) = (
        gesture_line(&label).unwrap(),
        gesture_line(&description).unwrap(),
    );
    assert!(label.contains("\n# Instruction 6: "), "{label}");
    assert!(label.contains("# Instruction 3: hand it to me\n# Gesture 3: palm up"));
    assert!(
        d.len() > l.len() + 10,
        "a description is longer than a label: {l:?} {d:?}"
    );
    // Every exchange is on file; offline, with the endpoint gone, the same score.
    let lines = std::fs::read_to_string(&record).unwrap();
    assert_eq!(lines.lines().count(), 72);
    std::fs::write(
        &llm,
        "base_url = \"http://127.0.0.1:9/v1\"\nmodel = \"scripted\"\n",
    )
    .unwrap();
    let offline_args = args(&["--answers", record.to_str().unwrap()]);
    let refs: Vec<&str> = offline_args.iter().map(String::as_str).collect();
    let offline = run(&refs);
    assert!(
        offline.status.success(),
        "{}",
        String::from_utf8_lossy(&offline.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&offline.stdout),
        String::from_utf8_lossy(&live.stdout)
    );
    // A file without some answers: one line naming the scenario, a non-zero exit.
    let short = path_in(&dir, "short.jsonl");
    let kept: Vec<&str> = lines.lines().skip(1).collect();
    std::fs::write(&short, kept.join("\n")).unwrap();
    let short_args = args(&["--answers", short.to_str().unwrap()]);
    let refs: Vec<&str> = short_args.iter().map(String::as_str).collect();
    let o = run(&refs);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no answer for scenario") && err.contains("short.jsonl"),
        "{err}"
    );
    // A file that is not exchanges: the line that is not.
    std::fs::write(&short, "{\"not\": 1}\n").unwrap();
    let o = run(&refs);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("line 1: not an llm/exchange event"), "{err}");
    // Recording needs an LLM.
    let o = run(&[
        "gesture-instruct",
        "--planner",
        "rules",
        "--record",
        record.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
}
