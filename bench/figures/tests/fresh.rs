//! Every figure the documents quote is what bench/results holds: a re-measured result, or a
//! figure edited by hand, fails here until `just figures` has made the documents again.

use std::path::Path;

#[test]
fn every_documents_figures_are_their_results() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("bench/figures sits two folders inside the repository");
    if let Err(e) = deixis_figures::run(root, true) {
        panic!("{e}");
    }
}

/// A figure edited by hand is caught by the check, which changes nothing; `just figures` then
/// makes it again from its file.
#[test]
fn a_stale_figure_fails_the_check_and_the_script_makes_it_again() {
    let root = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(root.path().join("bench/results")).unwrap();
    std::fs::write(root.path().join("Justfile"), "bench-x:\n    true\n").unwrap();
    std::fs::write(
        root.path().join("bench/results/x.json"),
        r#"{"command": "just bench-x", "rate": 700000}"#,
    )
    .unwrap();
    let stale = "deixis records <!--f x.json:rate | ,0-->900,000<!--/f--> events/s.\n";
    std::fs::write(root.path().join("README.md"), stale).unwrap();
    let e = deixis_figures::run(root.path(), true).unwrap_err();
    assert!(e.contains("README.md") && e.contains("just figures"), "{e}");
    let read = || std::fs::read_to_string(root.path().join("README.md")).unwrap();
    assert_eq!(read(), stale, "the check changed the document");
    assert_eq!(
        deixis_figures::run(root.path(), false).unwrap(),
        ["README.md"]
    );
    assert!(read().contains("-->700,000<!--/f-->"), "{}", read());
    assert!(deixis_figures::run(root.path(), true).is_ok());
}

/// bench/README.md's checklist of each peer's settings: every ticked line names a file and a
/// line of the harness that applies the setting, and that line is in that file.
#[test]
fn every_ticked_setting_is_in_the_harness_it_names() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("bench/figures sits two folders inside the repository");
    let readme = std::fs::read_to_string(root.join("bench/README.md")).unwrap();
    let mut ticked = 0;
    for line in readme.lines().map(str::trim_start) {
        let Some(item) = line.strip_prefix("- [x] ") else {
            continue;
        };
        let (_, cited) = item
            .rsplit_once(" — `")
            .unwrap_or_else(|| panic!("a ticked setting names no harness line: {line}"));
        let (path, snippet) = cited
            .split_once("`: `")
            .unwrap_or_else(|| panic!("not `PATH`: `LINE`: {line}"));
        let snippet = snippet
            .strip_suffix('`')
            .unwrap_or_else(|| panic!("the harness line is not closed: {line}"));
        let source = std::fs::read_to_string(root.join(path))
            .unwrap_or_else(|e| panic!("{path} (named by a ticked setting): {e}"));
        assert!(
            source.contains(snippet),
            "{path} no longer holds `{snippet}`, which bench/README.md ticks"
        );
        ticked += 1;
    }
    assert!(
        ticked >= 15,
        "only {ticked} ticked settings found in bench/README.md"
    );
}
