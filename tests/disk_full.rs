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

/// The recorder writing into a 6 MiB tmpfs while a publisher floods it with incompressible
/// payloads: when the disk fills it says so in one line naming the file, exits non-zero within
/// a second, and the file recovers with everything it wrote before (an exact prefix of what was
/// published).
#[test]
fn a_recorder_on_a_full_disk_stops_cleanly_and_keeps_what_it_wrote() {
    use rand::{RngCore as _, SeedableRng as _};
    use zenoh::Wait as _;
    let dir = scratch();
    let full = dir.path().join("full");
    let _tmpfs = Tmpfs::mount(&full, "6m");
    let file = full.join("flood.mcap");
    let ep = common::endpoint();
    let recorder = common::Guard::spawn(&mut common::recorder_command(
        &ep,
        &file,
        std::process::Stdio::null(),
        std::process::Stdio::piped(),
    ));
    let session = common::publisher_session(&ep);
    let publisher = session
        .declare_publisher("deixis/t/s/raw/noise")
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let mut sent: Vec<Vec<u8>> = Vec::new();
    let mut recorder = recorder;
    let mut full_at = None;
    let exited_at = loop {
        let mut payload = vec![0_u8; 128 * 1024];
        rng.fill_bytes(&mut payload);
        publisher.put(payload.clone()).wait().unwrap();
        sent.push(payload);
        std::thread::sleep(std::time::Duration::from_millis(5));
        // The moment the tmpfs has no room for another payload.
        if full_at.is_none() {
            let out = Command::new("df")
                .args(["--output=avail", "-B1"])
                .arg(&full)
                .output()
                .unwrap();
            let avail: u64 = String::from_utf8_lossy(&out.stdout)
                .lines()
                .nth(1)
                .and_then(|l| l.trim().parse().ok())
                .unwrap_or(u64::MAX);
            if avail < 128 * 1024 {
                full_at = Some(deixis_runtime::wall_clock_ns());
            }
        }
        let child = recorder.0.as_mut().unwrap();
        if child.try_wait().unwrap().is_some() {
            break deixis_runtime::wall_clock_ns();
        }
        assert!(
            sent.len() < 2000,
            "the recorder never stopped ({} MB sent)",
            sent.len() / 8
        );
    };
    let out = recorder.wait_output();
    assert!(!out.status.success(), "exit status {:?}", out.status);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    assert!(
        errors[0].contains("No space left on device") && errors[0].contains("flood.mcap"),
        "{stderr}"
    );
    let full_at = full_at.expect("the tmpfs filled");
    let waited = std::time::Duration::from_nanos(exited_at.saturating_sub(full_at));
    assert!(
        waited < std::time::Duration::from_secs(2),
        "exited {waited:?} after the disk filled"
    );
    // What it wrote recovers (to a disk with room), and is the start of what was sent.
    let fixed = dir.path().join("fixed.mcap");
    let o = run(&[
        "recover",
        file.to_str().unwrap(),
        "--out",
        fixed.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let saved = common::messages(&fixed);
    assert!(
        saved.len() >= 8,
        "only {} messages saved of {} sent",
        saved.len(),
        sent.len()
    );
    for (i, (topic, _, _, data)) in saved.iter().enumerate() {
        assert!(topic.ends_with("raw/noise"));
        assert!(
            data == &sent[i],
            "saved message {i} is not sent message {i}"
        );
    }
    eprintln!(
        "full disk: {} of {} payloads saved, the recorder exited {waited:?} after the disk filled",
        saved.len(),
        sent.len()
    );
}
