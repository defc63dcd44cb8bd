//! A recording made by deixis passes the official Python `mcap` reader with CRC checks on.

mod common;

use std::process::Command;

use common::{path_in, scratch};
use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions};
use deixis_runtime::SimDriver;
use deixis_sensors::{FakeSensors, FakeSensorsConfig};

#[test]
fn official_python_reader_accepts_our_files() {
    let dir = scratch();
    let file = path_in(&dir, "session.mcap");
    let mut sim = SimDriver::new(9, 1_000_000_000);
    let config = FakeSensorsConfig {
        width: 64,
        height: 48,
        frames: Some(150),
        ..FakeSensorsConfig::default()
    };
    sim.add(Box::new(FakeSensors::new(config))).unwrap();
    let mut writer = SessionWriter::create(
        &file,
        WriteOptions {
            chunk_bytes: 256 << 10,
            ..WriteOptions::default()
        },
    )
    .unwrap();
    let mut expected = 0;
    sim.run_until(u64::MAX, &mut |m| {
        let kind = deixis_schemas::EventKind::of_stream(&m.stream).unwrap();
        writer
            .write(
                &format!("deixis/py/s1/{}", m.stream),
                ChannelClass::Known(kind),
                &m.payload,
                m.stamp_ns,
                m.stamp_ns,
                m.id.seq,
            )
            .unwrap();
        expected += 1;
    });
    writer
        .write(
            "deixis/py/s1/robot/state",
            ChannelClass::Unknown,
            b"garbage",
            9_000_000_000,
            9_000_000_000,
            0,
        )
        .unwrap();
    writer
        .attach("calibration.json", "application/json", b"{}", 1)
        .unwrap();
    writer
        .metadata(
            "deixis.session",
            &[("study".to_string(), "py".to_string())].into(),
        )
        .unwrap();
    writer.finish().unwrap();

    let python = common::venv_python();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/read_mcap.py");
    let out = Command::new(&python)
        .arg(script)
        .arg(&file)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {} (run `just setup`): {e}", python.display()));
    assert!(
        out.status.success(),
        "python mcap reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["messages"], expected + 1);
    assert_eq!(report["streamed_messages"], expected + 1);
    assert_eq!(report["has_summary"], true);
    assert_eq!(report["library"], deixis_recordings::LIBRARY);
    assert_eq!(report["topics"]["deixis/py/s1/camera/2/depth"], 150);
    assert!(report["schemas"]
        .as_array()
        .unwrap()
        .iter()
        .any(|s| s == "foxglove.RawImage"));
    assert_eq!(report["attachments"][0], "calibration.json");
    assert_eq!(report["metadata"][0], "deixis.session");
}
