//! Issue 20: every input `just fuzz` found a fault with, kept under
//! `tests/data/fuzz-regressions/` and read through every reader deixis uses while a counting
//! allocator watches: each read ends in a result or an error, never a panic, and no single
//! request is over 64 MiB. Add a file there for each new finding (its name says what it was).
//!
//! - `oom-schema-name-4gib.mcap` (`mcap_file`, 78 bytes): a Schema name's length prefix reads
//!   0xFFFF0000 and the mcap crate reserved 4 GiB before reading it.
//! - `oom-channel-metadata-4gib.mcap` (`ros_import`, 252 bytes): the same through a channel's
//!   metadata map.
//! - `overflow-chunk-remaining.mcap` (`mcap_file`): a record inside an uncompressed chunk
//!   longer than the rest of the chunk; the chunk's remaining count was subtracted past zero (a
//!   panic in debug builds).
//! - `overflow-record-length.mcap` (`ros_import`): a record length near 2^64; adding the
//!   opcode and length prefix to it overflowed (a panic in debug builds).
//! - `spin-chunk-ends-early.mcap` (`ros_import`, a 14 s timeout): a compressed chunk whose
//!   data ends before its stated uncompressed size; the reader looped forever on a
//!   decompressor that could make no progress. Each read here has 20 s.
//! - `slice-attachment-too-short.mcap` (`mcap_file`, 159 bytes): an Attachment record too
//!   short for its header and CRC was sliced out of range (a panic in release builds too).
//! - `oom-chunk-record-2e57.mcap` (`ros_import`, 1,439 bytes): a zstd chunk and a record in it
//!   that claim about 2^57 bytes; the reader reserved that before decompressing (an abort).
//!
//! The mcap crate's fixes are in vendor/mcap (PATCH.md). Also here: a ROS 1 bag whose LZ4
//! chunk claims 4 GiB uncompressed, which the bag reader reserved.

// A global allocator is unsafe to implement; it only forwards to the system allocator.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The largest single request since [`reset`].
static LARGEST: AtomicUsize = AtomicUsize::new(0);

struct Counting;

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

const LIMIT: usize = 64 << 20;

/// Runs `read` and returns the largest single allocation it made. The tests of this file run
/// one at a time (each in its own call, `--test-threads` aside) because the count is global.
fn largest_request(read: impl FnOnce()) -> usize {
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    LARGEST.store(0, Ordering::Relaxed);
    read();
    LARGEST.load(Ordering::Relaxed)
}

/// Every way deixis reads an MCAP file: the stream (play, eval, import), the summary
/// (replay), and from disk `info` and `recover`. Each must end in an error or a result.
fn read_every_way(bytes: &[u8]) {
    if let Ok(stream) = mcap::MessageStream::new(bytes) {
        for message in stream {
            if message.is_err() {
                break;
            }
        }
    }
    let _ = mcap::Summary::read(bytes);
    let _ = deixis_recordings::ros::read_ros2_mcap(bytes);
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("hostile.mcap");
    std::fs::write(&input, bytes).unwrap();
    let _ = deixis_recordings::info(&input);
    let _ = deixis_recordings::recover(&input, &dir.path().join("recovered.mcap"));
}

/// [`read_every_way`] on a thread of its own, failing the test if it takes over 20 s (a read
/// that never ends would otherwise hang the suite).
fn within_20_s(path: &std::path::Path, bytes: Vec<u8>) {
    let (done, finished) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        read_every_way(&bytes);
        let _ = done.send(());
    });
    match finished.recv_timeout(std::time::Duration::from_secs(20)) {
        Ok(()) => {}
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
            panic!("{}: still reading after 20 s", path.display())
        }
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
            panic!("{}: the read panicked", path.display())
        }
    }
}

#[test]
fn every_input_the_fuzzer_found_reads_without_a_panic_or_a_huge_allocation() {
    let folder =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz-regressions");
    let mut inputs: Vec<_> = std::fs::read_dir(&folder)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    inputs.sort();
    assert!(inputs.len() >= 4, "{inputs:?}");
    for path in inputs {
        let bytes = std::fs::read(&path).unwrap();
        let largest = largest_request(|| within_20_s(&path, bytes.clone()));
        assert!(
            largest < LIMIT,
            "{}: a {}-byte file asked for {largest} bytes at once",
            path.display(),
            bytes.len()
        );
    }
}

/// One ROS 1 bag record: its header fields, then its data.
fn bag_record(fields: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
    let mut header = Vec::new();
    for (name, value) in fields {
        let field = [name.as_bytes(), b"=", value].concat();
        header.extend_from_slice(&(field.len() as u32).to_le_bytes());
        header.extend_from_slice(&field);
    }
    let mut out = (header.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(&header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out
}

#[test]
fn a_bag_chunk_claiming_4_gib_is_refused_without_reserving_it() {
    let mut lz4 = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
    lz4.write_all(&[7_u8; 1000]).unwrap();
    let (compressed, result) = lz4.finish();
    result.unwrap();
    let mut bag = b"#ROSBAG V2.0\n".to_vec();
    bag.extend(bag_record(
        &[
            ("op", &[0x05]),
            ("compression", b"lz4"),
            ("size", &u32::MAX.to_le_bytes()),
        ],
        &compressed,
    ));
    let mut outcome = None;
    let largest = largest_request(|| {
        outcome = Some(deixis_recordings::ros::read_bag(&bag).map(|m| m.len()));
    });
    assert!(largest < LIMIT, "the bag asked for {largest} bytes at once");
    let error = outcome.unwrap().unwrap_err().to_string();
    assert!(error.contains("header says"), "{error}");
}
