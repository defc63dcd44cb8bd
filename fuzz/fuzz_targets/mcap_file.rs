//! Any bytes as a session file, through every path that reads one: `play`'s stream read,
//! `replay`'s summary and time-ordered source (with image chunks read and handed over whole),
//! and, from a file on disk, `info`, `recover` and `eval`. What `recover` writes must read
//! back with `info`.
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;

/// A folder for the on-disk half, made once per process.
fn dir() -> &'static tempfile::TempDir {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("a temporary folder"))
}

fuzz_target!(|data: &[u8]| {
    if let Ok(stream) = mcap::MessageStream::new(data) {
        for message in stream {
            if message.is_err() {
                break;
            }
        }
    }
    if let Ok(Some(summary)) = mcap::Summary::read(data) {
        for copy_images in [false, true] {
            if let Some((mut source, _)) =
                deixis_replay::source::Source::new(data, &summary, copy_images)
            {
                while let Some(item) = source.next() {
                    if item.is_err() {
                        break;
                    }
                }
            }
        }
    }
    let input: PathBuf = dir().path().join("input.mcap");
    let output: PathBuf = dir().path().join("recovered.mcap");
    std::fs::write(&input, data).expect("write the input");
    let _ = deixis_recordings::info(&input);
    let _ = deixis_replay::eval::session_trials(&input);
    if deixis_recordings::recover(&input, &output).is_ok() {
        if let Err(e) = deixis_recordings::info(&output) {
            panic!("recover wrote a file info cannot read: {e}");
        }
        let _ = deixis_replay::eval::session_trials(&output);
    }
});
