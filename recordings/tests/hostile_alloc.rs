//! Issue 20, found by `just fuzz`: files whose length fields claim gigabytes must not make a
//! reader ask for gigabytes. Every input here is read through the readers deixis uses while a
//! counting allocator watches; any single request over 64 MiB fails the test.
//!
//! - `mcap_file` found a 78-byte MCAP file whose Schema name's length prefix reads 0xFFFF0000:
//!   the mcap crate reserved 4 GiB before reading it (fixed in vendor/mcap, PATCH.md).
//! - `ros_import` found a 252-byte ROS 2 MCAP file doing the same through a channel's metadata.
//! - A ROS 1 bag whose LZ4 chunk claims 4 GiB uncompressed: the bag reader reserved what the
//!   header said.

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

const SCHEMA_NAME_4GIB: [u8; 78] = [
    0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a, 0x03, 0x0b, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0xff, 0xff, 0x0f, 0x04, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x1e, 0x6e, 0xfb, 0x08, 0x02, 0x14, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0xb0, 0xc9, 0xc4, 0x6f, 0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a,
];

const CHANNEL_METADATA_4GIB: [u8; 252] = [
    0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a, 0x01, 0x08, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x03, 0x19, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x01, 0x00, 0x07, 0x00, 0x00, 0x00, 0x45, 0x78, 0x61, 0x6d, 0x70, 0x6c, 0x65, 0x01,
    0x00, 0x00, 0x00, 0x63, 0x03, 0x00, 0x00, 0x00, 0x04, 0x05, 0x06, 0x04, 0x26, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x01, 0x00, 0x07, 0x00, 0x00, 0x00, 0x65, 0x78, 0x61, 0x6d,
    0x70, 0x6c, 0x65, 0x01, 0x00, 0x00, 0x00, 0x61, 0x0e, 0x00, 0x00, 0x00, 0x81, 0x81, 0x81, 0x81,
    0x81, 0x81, 0x81, 0x81, 0x81, 0x81, 0x81, 0x81, 0x81, 0x81, 0x81, 0x03, 0x00, 0x00, 0x00, 0x66,
    0x6f, 0x6f, 0x03, 0x00, 0x00, 0x00, 0x62, 0x61, 0x72, 0x05, 0x19, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x01, 0x00, 0x0a, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x02, 0x03, 0x0f, 0x04, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x1f, 0xa1, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x01, 0x00,
    0x07, 0x00, 0x00, 0x01, 0x00, 0x07, 0x00, 0x00, 0x00, 0x65, 0x78, 0x61, 0x6d, 0x70, 0x6c, 0x65,
    0x01, 0x00, 0x00, 0x00, 0x61, 0x0e, 0x00, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x66, 0x6f, 0x6f,
    0x03, 0x00, 0x00, 0x00, 0x62, 0x61, 0x72, 0x02, 0x14, 0x00, 0x00, 0x00, 0xf7, 0x00, 0x00, 0x00,
    0x99, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x7f, 0xe7, 0x6a, 0x66, 0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a,
];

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

#[test]
fn a_string_length_of_4_gib_allocates_nothing_like_it() {
    for (name, bytes) in [
        ("schema name", &SCHEMA_NAME_4GIB[..]),
        ("channel metadata", &CHANNEL_METADATA_4GIB[..]),
    ] {
        let largest = largest_request(|| read_every_way(bytes));
        assert!(
            largest < LIMIT,
            "{name}: a {}-byte file asked for {largest} bytes at once",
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
