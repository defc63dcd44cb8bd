//! Issue 20: a full disk. Study generation and replay into a small tmpfs fail with one error
//! line and a non-zero exit, and leave nothing behind that looks like output (no `.partial`,
//! no half-written session under its final name). Mounting a tmpfs needs root, as the
//! namespace tests do.

mod common;

use std::path::Path;
use std::process::Command;

use common::{run, scratch};

/// A tmpfs of `size` mounted on `dir` for as long as it lives.
struct Tmpfs<'a>(&'a Path);

impl<'a> Tmpfs<'a> {
    fn mount(dir: &'a Path, size: &str) -> Self {
        std::fs::create_dir_all(dir).unwrap();
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .status()
            .expect("mount runs");
        assert!(status.success(), "mounting a tmpfs needs root");
        Self(dir)
    }
}

impl Drop for Tmpfs<'_> {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.0).status();
    }
}

fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn a_full_disk_fails_study_generation_and_replay_cleanly() {
    let dir = scratch();
    let full = dir.path().join("full");
    let _tmpfs = Tmpfs::mount(&full, "96k");
    let out = run(&[
        "study",
        "generate",
        "--config",
        concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/golden/study.toml"),
        "--out",
        full.join("study").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("No space left on device"), "{stderr}");
    let left = leftovers(&full.join("study"));
    assert!(
        left.iter().all(|f| !f.ends_with(".partial")),
        "study generate left {left:?}"
    );

    let replayed = full.join("replayed");
    let out = run(&[
        "replay",
        concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/golden/input"),
        "--swap",
        "planner=rules",
        "--out",
        replayed.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("No space left on device"), "{stderr}");
    let left = leftovers(&replayed);
    assert!(
        left.iter().all(|f| !f.ends_with(".partial")),
        "replay left {left:?}"
    );
}
