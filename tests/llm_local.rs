//! Opt-in: the whole path against a real local LLM (`just llm-local` starts the server and
//! runs this with `--ignored`). A 135M-parameter model plans badly; the point is that the
//! real model is asked, answers, and the benchmark reports its honest score.

mod common;

use common::run;

#[test]
#[ignore = "needs the local LLM server that `just llm-local` starts"]
fn gesture_instruct_against_a_real_local_llm() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/config/llm-local.toml");
    let out = run(&[
        "gesture-instruct",
        "--planner",
        "llm",
        "--llm",
        config,
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let scenarios = v["scenarios"].as_array().unwrap();
    assert_eq!(scenarios.len(), 36);
    // Every scenario reached the model: a program or the model's own failure, never an
    // unreachable endpoint.
    for s in scenarios {
        let err = s["program"]["Err"].as_str().unwrap_or("");
        assert!(
            !err.contains("error sending request") && !err.contains("Connection refused"),
            "{s}"
        );
    }
    let overall = v["overall"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&overall));
    eprintln!("SmolLM2-135M on GestureInstruct: {:.1}%", overall * 100.0);
}
