//! `deixis view --save`: a session becomes an .rrd file for the rerun viewer.

mod common;

use common::{path_in, run, scratch};

#[test]
fn view_saves_an_rrd_of_a_session() {
    let dir = scratch();
    let rrd = path_in(&dir, "s.rrd");
    let session = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/golden/input/p01-fetch-tools-m.mcap"
    );
    let out = run(&["view", session, "--save", rrd.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&rrd).unwrap();
    assert!(bytes.starts_with(b"RRF2"), "not an rrd file");
    let said = String::from_utf8_lossy(&out.stdout);
    let logged: u64 = said
        .split(" entities")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!(logged > 1000, "{said}");
    // Bad input: one line, exit 1; no sink: usage, exit 2.
    let junk = path_in(&dir, "junk.mcap");
    std::fs::write(&junk, "nope").unwrap();
    let out = run(&[
        "view",
        junk.to_str().unwrap(),
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&out.stderr)
            .trim_end()
            .lines()
            .count(),
        1
    );
    let out = run(&["view", session]);
    assert_eq!(out.status.code(), Some(2));
}
