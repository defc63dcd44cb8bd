//! The writer's layout: camera images in chunks of their own, every record valid for the
//! mcap crate's reader (CRCs checked), and image chunks copied whole from one file into
//! another.

use std::collections::BTreeMap;

use deixis_recordings::{ChannelClass, RawChunk, SessionWriter, WriteOptions};
use deixis_schemas::EventKind;

const RGB: &str = "deixis/t/s/camera/0/rgb";
const STATE: &str = "deixis/t/s/robot/state";

/// A session of 3 s: an image every 100 ms and a robot state every 10 ms (payloads are not
/// checked by the writer; their bytes just have to come back).
fn write_session(path: &std::path::Path) -> Vec<(String, u64, Vec<u8>)> {
    let mut w = SessionWriter::create(path, WriteOptions::default()).unwrap();
    w.metadata(
        "deixis.session",
        &BTreeMap::from([("study".into(), "t".into())]),
    )
    .unwrap();
    let mut sent = Vec::new();
    for k in 0..300_u64 {
        let t = 1_000_000_000 + k * 10_000_000;
        if k % 10 == 0 {
            let data = vec![(k % 251) as u8; 20_000];
            w.write(
                RGB,
                ChannelClass::Known(EventKind::CameraImage),
                &data,
                t,
                t,
                k / 10,
            )
            .unwrap();
            sent.push((RGB.to_string(), t, data));
        }
        let data = format!("{{\"k\":{k}}}").into_bytes();
        w.write(
            STATE,
            ChannelClass::Known(EventKind::RobotState),
            &data,
            t,
            t,
            k,
        )
        .unwrap();
        sent.push((STATE.to_string(), t, data));
        w.tick(t).unwrap();
    }
    w.attach("calibration.json", "application/json", b"{}", 1_000_000_000)
        .unwrap();
    w.finish().unwrap();
    sent
}

fn channel_id(summary: &mcap::Summary, topic: &str) -> u16 {
    summary
        .channels
        .values()
        .find(|c| c.topic == topic)
        .unwrap()
        .id
}

fn read_all(bytes: &[u8]) -> Vec<(String, u64, Vec<u8>)> {
    let mut out: Vec<_> = mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.to_vec())
        })
        .collect();
    out.sort_by(|a, b| (a.1, &a.0).cmp(&(b.1, &b.0)));
    out
}

#[test]
fn images_are_chunked_apart_and_the_file_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.mcap");
    let mut sent = write_session(&path);
    sent.sort_by(|a, b| (a.1, &a.0).cmp(&(b.1, &b.0)));
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(read_all(&bytes), sent);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count, sent.len() as u64);
    assert_eq!(stats.attachment_count, 1);
    assert_eq!(stats.metadata_count, 1);
    let rgb = channel_id(&summary, RGB);
    let mut image_chunks = 0;
    for c in &summary.chunk_indexes {
        let channels: Vec<u16> = c.message_index_offsets.keys().copied().collect();
        // A chunk holds images only or no images; 1 s bounds each.
        assert!(
            channels == [rgb] || !channels.contains(&rgb),
            "{channels:?}"
        );
        image_chunks += usize::from(channels == [rgb]);
        assert!(c.message_end_time - c.message_start_time <= 1_000_000_000);
        // The indexed read of each chunk finds its messages.
        assert!(summary.stream_chunk(&bytes, c).unwrap().count() > 0);
    }
    assert!(image_chunks >= 3, "{image_chunks} image chunks");
    // The info reader agrees and reads only the summary.
    let info = deixis_recordings::info(&path).unwrap();
    assert!(info.from_summary);
    assert_eq!(info.library, deixis_recordings::LIBRARY);
    assert_eq!(info.messages, sent.len() as u64);
}

#[test]
fn image_chunks_copy_whole_into_another_file() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let sent = write_session(&a);
    let bytes = std::fs::read(&a).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let rgb = channel_id(&summary, RGB);
    let b = dir.path().join("b.mcap");
    let mut w = SessionWriter::create(&b, WriteOptions::default()).unwrap();
    // A chunk naming a channel not declared with its id is refused.
    let mut chunks: Vec<_> = summary
        .chunk_indexes
        .iter()
        .filter(|c| c.message_index_offsets.keys().all(|id| *id == rgb))
        .collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    let raw = |c: &mcap::records::ChunkIndex| {
        let start = c.chunk_start_offset as usize;
        let end = start + c.chunk_length as usize;
        RawChunk {
            record: &bytes[start..end],
            message_indexes: &bytes[end..end + c.message_index_length as usize],
        }
    };
    let e = w.copy_chunk(&raw(chunks[0])).unwrap_err().to_string();
    assert!(e.contains("not declared") && e.contains("b.mcap"), "{e}");
    w.channel_with_id(rgb, RGB, ChannelClass::Known(EventKind::CameraImage))
        .unwrap();
    // Taken ids are refused.
    assert!(w
        .channel_with_id(rgb, RGB, ChannelClass::Known(EventKind::CameraImage))
        .is_err());
    // A cut record is refused with nothing written.
    let cut = raw(chunks[0]);
    let cut = RawChunk {
        record: &cut.record[..cut.record.len() - 1],
        message_indexes: cut.message_indexes,
    };
    assert!(w.copy_chunk(&cut).unwrap_err().to_string().contains("cut"));
    // A chunk with a byte flipped in its compressed records is refused: not copied as good.
    let whole = raw(chunks[0]);
    let mut bad = whole.record.to_vec();
    let at = bad.len() - 10;
    bad[at] ^= 0x55;
    let corrupt = RawChunk {
        record: &bad,
        message_indexes: whole.message_indexes,
    };
    let e = w.copy_chunk(&corrupt).unwrap_err().to_string();
    assert!(
        e.contains("corrupt") || e.contains("does not decompress"),
        "{e}"
    );
    for c in &chunks {
        w.copy_chunk(&raw(c)).unwrap();
    }
    // New messages on other channels get ids of their own.
    w.write(
        STATE,
        ChannelClass::Known(EventKind::RobotState),
        b"{}",
        5,
        5,
        0,
    )
    .unwrap();
    w.finish().unwrap();
    let copied = std::fs::read(&b).unwrap();
    let got = read_all(&copied);
    let images: Vec<_> = sent.iter().filter(|m| m.0 == RGB).cloned().collect();
    assert_eq!(
        got.iter()
            .filter(|m| m.0 == RGB)
            .cloned()
            .collect::<Vec<_>>(),
        images
    );
    assert_eq!(got.iter().filter(|m| m.0 == STATE).count(), 1);
    let s = mcap::Summary::read(&copied).unwrap().unwrap();
    assert_eq!(
        s.stats.as_ref().unwrap().message_count,
        images.len() as u64 + 1
    );
    // The copied chunk records are byte for byte the input's.
    let first = raw(chunks[0]).record;
    assert!(copied.windows(first.len()).any(|w| w == first));
}

/// `write_checked`: a valid message goes to its kind's channel with the sequence and publish
/// time its check found; an invalid one goes whole to the topic's unknown channel; a topic
/// whose first message is invalid gets no channel of its kind.
#[test]
fn checked_writes_fill_in_valid_and_divert_invalid() {
    #[derive(Debug, PartialEq)]
    struct Bad;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.mcap");
    let mut w = SessionWriter::create(&path, WriteOptions::default()).unwrap();
    let kind = EventKind::CameraImage;
    let frame = |n: u8| vec![n; 50_000];
    let check = |payload: Vec<u8>, valid: Option<(u64, u64)>| {
        move |out: &mut Vec<u8>| {
            out.extend_from_slice(&payload);
            valid.ok_or(Bad)
        }
    };
    let other = "deixis/t/s/camera/1/rgb";
    // The first (undeclared channel) and later messages, valid and not.
    assert_eq!(
        w.write_checked(RGB, kind, 10, check(frame(1), Some((7, 1))))
            .unwrap(),
        Ok(())
    );
    assert_eq!(
        w.write_checked(RGB, kind, 20, check(frame(2), Some((17, 2))))
            .unwrap(),
        Ok(())
    );
    assert_eq!(
        w.write_checked(RGB, kind, 30, check(frame(3), None))
            .unwrap(),
        Err(Bad)
    );
    assert_eq!(
        w.write_checked(RGB, kind, 40, check(frame(4), Some((37, 4))))
            .unwrap(),
        Ok(())
    );
    assert_eq!(
        w.write_checked(other, kind, 50, check(frame(5), None))
            .unwrap(),
        Err(Bad)
    );
    let stats = w.finish().unwrap();
    assert_eq!((stats.messages, stats.unknown), (5, 2));
    assert_eq!(stats.payload_bytes, 5 * 50_000);

    let bytes = std::fs::read(&path).unwrap();
    let mut got: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let unknown = m
                .channel
                .metadata
                .contains_key(deixis_recordings::UNKNOWN_KEY);
            (
                m.log_time,
                m.channel.topic.clone(),
                unknown,
                m.sequence,
                m.publish_time,
                m.data[0],
                m.data.len(),
            )
        })
        .collect();
    got.sort();
    assert_eq!(
        got,
        [
            (10, RGB.to_string(), false, 1, 7, 1, 50_000),
            (20, RGB.to_string(), false, 2, 17, 2, 50_000),
            (30, RGB.to_string(), true, 0, 30, 3, 50_000),
            (40, RGB.to_string(), false, 4, 37, 4, 50_000),
            (50, other.to_string(), true, 0, 50, 5, 50_000),
        ]
    );
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let channels: Vec<_> = summary
        .channels
        .values()
        .map(|c| (c.topic.clone(), c.schema.is_some()))
        .collect();
    assert_eq!(channels.len(), 3, "{channels:?}");
    assert!(
        !channels.contains(&(other.to_string(), true)),
        "{channels:?}"
    );
}

/// The data-section CRC: it holds for a file as written, breaks with any byte changed before
/// the summary, and is unstated for a file cut short, one written without it, or junk.
#[test]
fn data_section_crc_holds_breaks_or_is_unstated() {
    use deixis_recordings::{check_data_section, DataSection};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.mcap");
    write_session(&path);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(check_data_section(&bytes), DataSection::Holds);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let last = summary
        .chunk_indexes
        .iter()
        .map(|c| c.chunk_start_offset + c.chunk_length)
        .max()
        .unwrap() as usize;
    for at in [9, last / 2, last - 1] {
        let mut changed = bytes.clone();
        changed[at] ^= 1;
        assert_eq!(
            check_data_section(&changed),
            DataSection::Broken,
            "byte {at}"
        );
    }
    assert_eq!(
        check_data_section(&bytes[..bytes.len() - 1]),
        DataSection::Unstated
    );
    assert_eq!(check_data_section(b"not mcap"), DataSection::Unstated);
    let mut other = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .calculate_data_section_crc(false)
        .create(&mut other)
        .unwrap();
    let channel = w.add_channel(0, "x", "json", &BTreeMap::new()).unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        },
        b"{}",
    )
    .unwrap();
    w.finish().unwrap();
    drop(w);
    let other = other.into_inner();
    assert!(mcap::Summary::read(&other).unwrap().is_some());
    assert_eq!(check_data_section(&other), DataSection::Unstated);
}

/// The recorder stores image chunks uncompressed while it is behind and compressed again once
/// it has caught up: a file whose image chunks change compression midway reads back whole,
/// each chunk names its own compression, the events' chunks stay zstd, and the counts agree.
#[test]
fn image_chunks_change_compression_midway_and_read_back() {
    use deixis_recordings::ImageCompression;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mixed.mcap");
    let mut w = SessionWriter::create(&path, WriteOptions::default()).unwrap();
    let mut sent = Vec::new();
    for k in 0..30_u64 {
        let t = 1_000_000_000 + k * 100_000_000;
        // Seconds 1 and 3 as they are; 0 and 2 zstd.
        w.set_image_compression(if (k / 10) % 2 == 1 {
            ImageCompression::None
        } else {
            ImageCompression::Zstd
        });
        let data = vec![(k % 7) as u8; 50_000];
        w.write(
            RGB,
            ChannelClass::Known(EventKind::CameraImage),
            &data,
            t,
            t,
            k,
        )
        .unwrap();
        sent.push((RGB.to_string(), t, data));
        let state = format!("{{\"k\":{k}}}").into_bytes();
        w.write(
            STATE,
            ChannelClass::Known(EventKind::RobotState),
            &state,
            t,
            t,
            k,
        )
        .unwrap();
        sent.push((STATE.to_string(), t, state));
        if k % 10 == 9 {
            w.close_chunk().unwrap();
        }
    }
    let stats = w.stats().clone();
    w.finish().unwrap();
    assert_eq!(
        (stats.image_chunks, stats.image_chunks_uncompressed),
        (3, 1)
    );
    let bytes = std::fs::read(&path).unwrap();
    sent.sort_by(|a, b| (a.1, &a.0).cmp(&(b.1, &b.0)));
    assert_eq!(read_all(&bytes), sent);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let rgb = channel_id(&summary, RGB);
    let mut image: Vec<(u64, String)> = Vec::new();
    for c in &summary.chunk_indexes {
        if c.message_index_offsets.contains_key(&rgb) {
            image.push((c.message_start_time, c.compression.clone()));
        } else {
            assert_eq!(c.compression, "zstd");
        }
    }
    image.sort();
    let names: Vec<&str> = image.iter().map(|(_, c)| c.as_str()).collect();
    assert_eq!(names, ["zstd", "", "zstd"]);
    // The uncompressed chunk's records (500 KB, two writes) enter the data section's CRC
    // through the chunk's own CRC.
    assert_eq!(
        deixis_recordings::check_data_section(&bytes),
        deixis_recordings::DataSection::Holds
    );
}
