//! Golden recordings: the committed study regenerates byte for byte, and its replay through
//! the language-only baseline matches the committed expected output byte for byte. Any
//! unintended change to the participant, the grounding agents, a planner or the simulated
//! Panda fails here; `just golden` regenerates both after an intended change.

mod common;

use std::path::Path;

use common::{run, scratch};

fn golden() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/golden"))
}

fn same_files(want: &Path, got: &Path) {
    let mut names: Vec<_> = std::fs::read_dir(want)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert!(!names.is_empty(), "no golden files in {}", want.display());
    for n in names {
        let (a, b) = (want.join(&n), got.join(&n));
        let (x, y) = (
            std::fs::read(&a).unwrap(),
            std::fs::read(&b).unwrap_or_default(),
        );
        assert!(
            x == y,
            "{} differs from {} ({} vs {} bytes): run `just golden` if the change is intended",
            b.display(),
            a.display(),
            y.len(),
            x.len()
        );
    }
}

#[test]
fn golden_study_regenerates_and_replays_byte_for_byte() {
    let dir = scratch();
    let input = dir.path().join("input");
    let out = run(&[
        "study",
        "generate",
        "--config",
        golden().join("study.toml").to_str().unwrap(),
        "--out",
        input.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    same_files(&golden().join("input"), &input);
    let replayed = dir.path().join("expected");
    let out = run(&[
        "replay",
        golden().join("input").to_str().unwrap(),
        "--swap",
        "planner=language-baseline",
        "--out",
        replayed.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    same_files(&golden().join("expected"), &replayed);
}
