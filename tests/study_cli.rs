//! `deixis study generate` from a partial config with `--participants` and `--seed`, and what
//! `deixis info` shows of the config a session recorded.

mod common;

use common::{path_in, run, scratch};

#[test]
fn a_partial_config_and_quick_run_flags_make_a_study_that_records_its_effective_config() {
    let dir = scratch();
    let config = path_in(&dir, "quick.toml");
    // Only what differs from the default study.
    std::fs::write(
        &config,
        "tasks = [\"fetch_tools\"]\nconditions = [\"N\"]\ntargets_per_task = 1\nmax_trials_per_target = 1\n\n[cameras]\nwidth = 32\nheight = 24\nrate_hz = 2.0\n",
    )
    .unwrap();
    let out = path_in(&dir, "study");
    let o = run(&[
        "study",
        "generate",
        "--config",
        config.to_str().unwrap(),
        "--participants",
        "1",
        "--seed",
        "7",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let sessions = report["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 1, "1 participant x 1 task x 1 condition");
    let session = sessions[0]["path"].as_str().unwrap();
    assert!(session.ends_with("p01-fetch-tools-n.mcap"), "{session}");
    // info shows the recorded config as the text it is, one key per line.
    let o = run(&["info", session]);
    assert!(o.status.success());
    let info = String::from_utf8_lossy(&o.stdout);
    for line in [
        "    | participants = 1",
        "    | seed = 7",
        "    | width = 32",
        // From the defaults: the paper's recognition error rates.
        "    | asr_error_native = 0.27",
    ] {
        assert!(info.lines().any(|l| l == line), "no {line:?} in:\n{info}");
    }
    // The same flags again give the same bytes.
    let again = path_in(&dir, "again");
    let o = run(&[
        "study",
        "generate",
        "--config",
        config.to_str().unwrap(),
        "--participants",
        "1",
        "--seed",
        "7",
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert_eq!(
        std::fs::read(session).unwrap(),
        std::fs::read(again.join("p01-fetch-tools-n.mcap")).unwrap()
    );
}
