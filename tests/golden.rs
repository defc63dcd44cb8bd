//! Golden recordings: the committed study regenerates byte for byte, and its replay through
//! the language-only baseline matches the committed expected output byte for byte. Any
//! unintended change to the participant, the grounding agents, a planner or the simulated
//! Panda fails here; `just golden` regenerates both after an intended change.

mod common;

use std::path::Path;

use common::{run, scratch};

/// The golden studies: condition M (`golden`), and a pointing session in condition N
/// (`golden-n`: hand rays, gestures and referent detection).
const GOLDEN: [&str; 2] = ["golden", "golden-n"];

fn golden(name: &str) -> std::path::PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/recordings")).join(name)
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

/// Replays `golden`'s input through the language-only baseline into `dir` and compares it with
/// its expected output, byte for byte.
fn replays_as_expected(golden: &Path, dir: &tempfile::TempDir) {
    let replayed = dir.path().join("expected");
    let out = run(&[
        "replay",
        golden.join("input").to_str().unwrap(),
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
    same_files(&golden.join("expected"), &replayed);
}

#[test]
fn golden_study_regenerates_and_replays_byte_for_byte() {
    for name in GOLDEN {
        let golden = golden(name);
        let dir = scratch();
        let input = dir.path().join("input");
        let out = run(&[
            "study",
            "generate",
            "--config",
            golden.join("study.toml").to_str().unwrap(),
            "--out",
            input.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        same_files(&golden.join("input"), &input);
        replays_as_expected(&golden, &dir);
    }
}

/// The golden recordings as they were before camera frames went protobuf (their frames are
/// JSON with base64 pixels): kept as fixtures, never regenerated. They still read and replay
/// byte for byte, their JSON frames on JSON channels.
#[test]
fn legacy_golden_recordings_with_json_frames_still_replay_byte_for_byte() {
    for name in GOLDEN {
        let legacy = golden("legacy").join(name);
        let dir = scratch();
        replays_as_expected(&legacy, &dir);
    }
}

/// The pointing golden session holds what it is there to check: the hand agent's rays and
/// gestures, and a program planned from the pointing.
#[test]
fn the_pointing_golden_session_holds_rays_gestures_and_a_pointing_program() {
    let path = golden("golden-n").join("input/p01-fetch-tools-n.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let mut count = std::collections::BTreeMap::<String, usize>::new();
    let mut programs = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let stream = m
            .channel
            .topic
            .splitn(4, '/')
            .nth(3)
            .unwrap_or("")
            .to_string();
        if stream == "plan/program" {
            programs.push(String::from_utf8_lossy(&m.data).into_owned());
        }
        *count.entry(stream).or_default() += 1;
    }
    for s in [
        "hand/ray",
        "hand/gesture",
        "camera/0/hands",
        "scene/objects",
    ] {
        assert!(count.get(s).copied().unwrap_or(0) > 0, "no {s}: {count:?}");
    }
    assert!(
        programs
            .iter()
            .any(|p| p.contains("Gesture: pointing") && p.contains("detect_referred_obj_pos")),
        "{programs:?}"
    );
}
