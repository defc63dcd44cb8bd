//! `deixis eval --html --compare`: one report of a recorded study and its replay through the
//! language-only baseline, checked section by section; and eval refusing runs that would be
//! pooled by mistake.

mod common;

use common::{path_in, run, scratch};

const STUDY: &str = "name = \"report\"\nseed = 3\nparticipants = 2\nnative_speakers = 1\ntasks = [\"fetch_tools\"]\nconditions = [\"M\", \"N\"]\ntargets_per_task = 2\nmax_trials_per_target = 2\n\n[cameras]\nwidth = 48\nheight = 36\nrate_hz = 4.0\n";

fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn the_comparison_report_has_provenance_per_trial_detail_and_the_changes() {
    let dir = scratch();
    let config = path_in(&dir, "study.toml");
    std::fs::write(&config, STUDY).unwrap();
    let study = path_in(&dir, "study");
    let baseline = path_in(&dir, "baseline");
    let (s, b) = (study.to_str().unwrap(), baseline.to_str().unwrap());
    ok(&run(&[
        "study",
        "generate",
        "--config",
        config.to_str().unwrap(),
        "--out",
        s,
    ]));
    ok(&run(&[
        "replay",
        s,
        "--swap",
        "planner=language-baseline",
        "--out",
        b,
    ]));
    let report = path_in(&dir, "report.html");
    let recorded_arg = format!("recorded={s}");
    let baseline_arg = format!("baseline={b}");
    let said = ok(&run(&[
        "eval",
        "--compare",
        &recorded_arg,
        &baseline_arg,
        "--html",
        report.to_str().unwrap(),
    ]));
    assert!(
        said.contains("== recorded ==") && said.contains("== baseline =="),
        "{said}"
    );
    assert!(said.contains("success gain"), "{said}");
    let html = std::fs::read_to_string(&report).unwrap();
    assert!(!html.contains("<script"), "the report runs no scripts");
    for id in [
        "provenance",
        "success",
        "gain",
        "measures",
        "causes",
        "changes",
        "participants",
        "trials",
    ] {
        assert!(
            html.contains(&format!("<h2 id=\"{id}\">")),
            "no {id} section"
        );
    }
    // Provenance: what each run is.
    for text in [
        "<td>seed</td><td class=\"l\">3</td>",
        "<td>trials allowed per target</td><td class=\"l\">2</td>",
        "planner=language-baseline",
        "none: as recorded",
        "language only (M)",
    ] {
        assert!(html.contains(text), "no {text:?} in the report");
    }
    // The measures in words, X of Y targets.
    assert!(html.contains("fetch tools, language and pointing (N)"));
    assert!(
        html.contains(" of 4 targets ("),
        "two participants x two targets per cell"
    );
    // The gain with its interval and the paired test.
    assert!(html.contains("95 % CI") && html.contains("paired test over 2 participants"));
    // n on every bar: 2 cells x 2 runs, twice (planning and execution).
    assert_eq!(html.matches(">n=4</text>").count(), 8);
    // Every trial of the recording has a row, a frame and a timeline.
    let json = ok(&run(&["eval", s, "--json"]));
    let e: serde_json::Value = serde_json::from_str(&json).unwrap();
    let trials = e["trials"].as_array().unwrap();
    assert!(!trials.is_empty());
    assert_eq!(html.matches("<tr id=\"t-").count(), trials.len());
    assert!(html.matches("<img src=\"data:image/png;base64,").count() >= trials.len());
    assert_eq!(
        html.matches("<td><svg").count(),
        trials.len(),
        "a timeline per trial"
    );
    // Each row links its session file, relative to the report, and the file is there.
    let first = &trials[0];
    let session = first["session"].as_str().unwrap();
    let link = format!("<a href=\"study/{session}.mcap\">{session}</a>");
    assert!(html.contains(&link), "no {link}");
    assert!(dir.path().join(format!("study/{session}.mcap")).exists());
    // A failed trial: one click from the list of failures to its row, whose frame opens
    // whole; and the command the row gives writes that frame.
    let failed = trials
        .iter()
        .find(|t| t["planning_ok"] == false || t["execution_ok"] == false)
        .expect("a failed trial in this study");
    let anchor = format!(
        "href=\"#t-{}-{}\"",
        failed["session"].as_str().unwrap(),
        failed["trial"]
    );
    assert!(html.contains(&anchor), "no link {anchor}");
    let file = failed["file"].as_str().unwrap();
    let number = failed["trial"].to_string();
    let command = format!("deixis frame {file} --trial {number} --out");
    assert!(html.contains(&command), "no {command}");
    let png = path_in(&dir, "t.png");
    ok(&run(&[
        "frame",
        file,
        "--trial",
        &number,
        "--out",
        png.to_str().unwrap(),
    ]));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // The changes between the runs: each listed trial links to its row.
    let changes = &html
        [html.find("<h2 id=\"changes\">").unwrap()..html.find("<h2 id=\"participants\">").unwrap()];
    assert!(changes.contains("baseline against recorded: "));
    for row in changes.split("<tr class=").skip(1) {
        assert!(row.contains("href=\"#t-"), "{row}");
    }
}

#[test]
fn eval_refuses_to_pool_two_runs_of_one_session_or_different_replays() {
    let dir = scratch();
    let golden = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/golden");
    // The same session twice (a copy in another folder).
    let copy = path_in(&dir, "copy");
    std::fs::create_dir_all(&copy).unwrap();
    std::fs::copy(
        format!("{golden}/input/p01-fetch-tools-m.mcap"),
        copy.join("p01-fetch-tools-m.mcap"),
    )
    .unwrap();
    let o = run(&["eval", &format!("{golden}/input"), copy.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let said = String::from_utf8_lossy(&o.stderr);
    assert_eq!(said.trim_end().lines().count(), 1, "{said}");
    assert!(
        said.contains("are both session \"p01-fetch-tools-m\""),
        "{said}"
    );
    assert!(said.contains("--compare"), "{said}");
    // A recording and a replay of it in one run.
    let o = run(&[
        "eval",
        &format!("{golden}/input/p01-open-drawers-m.mcap"),
        &format!("{golden}/expected/p01-fetch-tools-m.mcap"),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(said.contains("come from different runs"), "{said}");
    // Compared, they are fine; a malformed --compare is a usage error with its value.
    let o = run(&[
        "eval",
        "--compare",
        &format!("a={golden}/input"),
        &format!("b={golden}/expected"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&["eval", "--compare", "nodir"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--compare \"nodir\": expected NAME=DIR"));
}
