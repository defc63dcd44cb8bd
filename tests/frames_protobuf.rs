//! Issue 42: camera frames are binary, Foxglove's protobuf `RawImage` and `CompressedImage`,
//! checked from outside: MCAP's own protobuf reader (mcap-protobuf-support) decodes a session
//! file's frames through the schema the file carries, Foxglove's published protobuf schemas
//! (foxglove-schemas-protobuf) read the same bytes, and every field Foxglove defines is in
//! deixis's schema with its number, name and type.

mod common;

use std::process::Command;

use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions};
use deixis_runtime::SimDriver;
use deixis_schemas::{CameraImage, CompressedImage, EventKind};
use deixis_sensors::{FakeSensors, FakeSensorsConfig};

const SCRIPT: &str = r#"
import json, sys
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from google.protobuf import descriptor_pb2, descriptor_pool
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo

official = {
    "foxglove.RawImage": RawImage,
    "foxglove.CompressedImage": CompressedImage,
    "foxglove.CompressedVideo": CompressedVideo,
}
out = {"frames": [], "schemas": {}}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    factory = DecoderFactory()
    for schema, channel, message in reader.iter_messages():
        if schema.name not in official:
            continue
        decoded = factory.decoder_for(channel.message_encoding, schema)(message.data)
        # Every field of Foxglove's schema, in the file's schema with its number and type.
        if schema.name not in out["schemas"]:
            ours = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
            # Its timestamp.proto is Google's: the default pool, which holds Google's (the
            # Foxglove classes imported it), takes it again; and deixis's own file loads.
            for file in ours.file:
                if file.name in ("google/protobuf/timestamp.proto", "deixis/Camera.proto"):
                    descriptor_pool.Default().Add(file)
            fields = {}
            for file in ours.file:
                for m in file.message_type:
                    if file.package + "." + m.name == schema.name:
                        fields = {f.name: (f.number, f.type) for f in m.field}
            theirs = {f.name: (f.number, f.type) for f in official[schema.name].DESCRIPTOR.fields}
            missing = [n for n, v in theirs.items() if fields.get(n) != v]
            out["schemas"][schema.name] = {
                "encoding": schema.encoding,
                "missing": missing,
                "extra": sorted(set(fields) - set(theirs)),
            }
        fox = official[schema.name].FromString(message.data)
        frame = {
            "topic": channel.topic,
            "message_encoding": channel.message_encoding,
            "frame_id": fox.frame_id,
            "sec": fox.timestamp.seconds,
            "nsec": fox.timestamp.nanos,
            "data": fox.data.hex(),
            # deixis's fields, through the schema the file carries.
            "seq": decoded.envelope.seq,
            "stream": decoded.envelope.stream,
            "fx": decoded.intrinsics.fx,
        }
        if schema.name == "foxglove.RawImage":
            frame.update(width=fox.width, height=fox.height, step=fox.step, encoding=fox.encoding)
        else:
            frame.update(format=fox.format)
        out["frames"].append(frame)
print(json.dumps(out))
"#;

#[test]
fn frames_in_a_session_file_read_with_mcaps_protobuf_reader_and_foxgloves_schemas() {
    let dir = common::scratch();
    let path = dir.path().join("frames.mcap");
    let mut sim = SimDriver::new(1, 1_700_000_000_000_000_000);
    sim.add(Box::new(FakeSensors::new(FakeSensorsConfig {
        width: 32,
        height: 24,
        frames: Some(3),
        ..FakeSensorsConfig::default()
    })))
    .unwrap();
    let mut frames = Vec::new();
    let mut writer = SessionWriter::create(&path, WriteOptions::default()).unwrap();
    sim.run_until(u64::MAX, &mut |m| {
        let kind = EventKind::of_stream(&m.stream).unwrap();
        let topic = format!("deixis/t/s/{}", m.stream);
        writer
            .write(
                &topic,
                ChannelClass::Known(kind),
                &m.payload,
                m.stamp_ns,
                m.stamp_ns,
                m.id.seq,
            )
            .unwrap();
        if kind.is_image() {
            frames.push(deixis_schemas::decode::<CameraImage>(&m.payload).unwrap());
        }
    });
    // A compressed image too (imported sessions carry them).
    let compressed = CompressedImage {
        envelope: frames[0].envelope.clone(),
        timestamp: frames[0].timestamp,
        frame_id: frames[0].frame_id.clone(),
        format: "jpeg".into(),
        data: vec![0xff, 0xd8, 0xff, 0xd9],
        intrinsics: frames[0].intrinsics,
    };
    // After every frame: the reader gives messages in log time order.
    let at = frames.iter().map(|f| f.envelope.stamp_ns).max().unwrap() + 1;
    writer
        .write(
            "deixis/t/s/camera/0/compressed",
            ChannelClass::Known(EventKind::CompressedImage),
            &deixis_schemas::encode(&compressed),
            at,
            at,
            0,
        )
        .unwrap();
    writer.finish().unwrap();
    assert!(
        frames.iter().any(|f| f.encoding == "rgb8") && frames.iter().any(|f| f.encoding == "16UC1"),
        "the fake sensors make RGB and depth frames"
    );

    let read = read_with_python(&path);
    for name in ["foxglove.RawImage", "foxglove.CompressedImage"] {
        let schema = &read["schemas"][name];
        assert_eq!(schema["encoding"], "protobuf", "{name}");
        assert_eq!(schema["missing"], serde_json::json!([]), "{name}");
        assert_eq!(
            schema["extra"],
            serde_json::json!(["envelope", "intrinsics"]),
            "{name}"
        );
    }
    let got = read["frames"].as_array().unwrap();
    assert_eq!(got.len(), frames.len() + 1, "every frame read");
    for (want, got) in frames.iter().zip(got) {
        assert_eq!(got["message_encoding"], "protobuf");
        assert_eq!(got["topic"], format!("deixis/t/s/{}", want.envelope.stream));
        assert_eq!(got["width"], want.width);
        assert_eq!(got["height"], want.height);
        assert_eq!(got["step"], want.step);
        assert_eq!(got["encoding"], want.encoding.as_str());
        assert_eq!(got["frame_id"], want.frame_id.as_str());
        assert_eq!(got["sec"], want.timestamp.sec);
        assert_eq!(got["nsec"], want.timestamp.nsec);
        assert_eq!(
            got["data"],
            hex(&want.data),
            "{}: pixels",
            want.envelope.stream
        );
        assert_eq!(got["seq"], want.envelope.seq);
        assert_eq!(got["stream"], want.envelope.stream.as_str());
        assert_eq!(got["fx"], want.intrinsics.fx);
    }
    let last = got.last().unwrap();
    assert_eq!(last["format"], "jpeg");
    assert_eq!(last["data"], hex(&compressed.data));
}

/// A session recorded on the video lane (the golden study: the default `rgb = "h264"`) reads
/// the same way: every `foxglove.CompressedVideo` frame through the file's schema and
/// Foxglove's own, H.264 bytes as recorded, each camera's frame id.
#[test]
fn video_frames_read_with_mcaps_protobuf_reader_and_foxgloves_schemas() {
    let session = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/golden/input/p01-fetch-tools-m.mcap"
    );
    let read = read_with_python(std::path::Path::new(session));
    let schema = &read["schemas"]["foxglove.CompressedVideo"];
    assert_eq!(schema["encoding"], "protobuf");
    assert_eq!(schema["missing"], serde_json::json!([]));
    assert_eq!(
        schema["extra"],
        serde_json::json!(["envelope", "intrinsics"])
    );
    let recorded: Vec<(String, deixis_schemas::CompressedVideo)> =
        common::messages(std::path::Path::new(session))
            .into_iter()
            .filter(|(topic, ..)| topic.ends_with("/video"))
            .map(|(topic, .., data)| (topic, deixis_schemas::decode(&data).unwrap()))
            .collect();
    let got: Vec<&serde_json::Value> = read["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["format"] == "h264")
        .collect();
    assert!(recorded.len() >= 3 * 10, "{} video frames", recorded.len());
    assert_eq!(got.len(), recorded.len(), "every video frame read");
    for ((topic, want), got) in recorded.iter().zip(got) {
        assert_eq!(got["topic"], topic.as_str());
        assert_eq!(got["frame_id"], want.frame_id.as_str());
        assert_eq!(got["sec"], want.timestamp.sec);
        assert_eq!(got["nsec"], want.timestamp.nsec);
        assert_eq!(got["data"], hex(&want.data), "{topic}: H.264 bytes");
        assert_eq!(got["seq"], want.envelope.seq);
    }
    // The depth lane (the default `depth = "rvl"`): `foxglove.CompressedImage` in RVL's format,
    // every frame's bytes as recorded, read through Foxglove's schema.
    let schema = &read["schemas"]["foxglove.CompressedImage"];
    assert_eq!(schema["missing"], serde_json::json!([]));
    let recorded: Vec<(String, deixis_schemas::CompressedImage)> =
        common::messages(std::path::Path::new(session))
            .into_iter()
            .filter(|(topic, ..)| topic.ends_with("/compressed_depth"))
            .map(|(topic, .., data)| (topic, deixis_schemas::decode(&data).unwrap()))
            .collect();
    let got: Vec<&serde_json::Value> = read["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["format"] == deixis_schemas::RVL_FORMAT)
        .collect();
    assert!(recorded.len() >= 3 * 10, "{} depth frames", recorded.len());
    assert_eq!(got.len(), recorded.len(), "every depth frame read");
    for ((topic, want), got) in recorded.iter().zip(got) {
        assert_eq!(got["topic"], topic.as_str());
        assert_eq!(got["frame_id"], want.frame_id.as_str());
        assert_eq!(got["data"], hex(&want.data), "{topic}: RVL bytes");
        assert_eq!(got["seq"], want.envelope.seq);
    }
}

/// A camera frame on the wire is its pixels and a few hundred bytes, not a third more.
#[test]
fn a_frame_is_its_pixels_and_a_small_header() {
    let mut sim = SimDriver::new(1, 1_700_000_000_000_000_000);
    sim.add(Box::new(FakeSensors::new(FakeSensorsConfig {
        width: 640,
        height: 480,
        frames: Some(1),
        ..FakeSensorsConfig::default()
    })))
    .unwrap();
    let mut checked = 0;
    sim.run_until(u64::MAX, &mut |m| {
        if EventKind::of_stream(&m.stream).is_some_and(EventKind::is_image) {
            let frame = deixis_schemas::decode::<CameraImage>(&m.payload).unwrap();
            assert!(m.payload.len() > frame.data.len());
            assert!(
                m.payload.len() - frame.data.len() < 512,
                "{}: {} bytes for {} of pixels",
                m.stream,
                m.payload.len(),
                frame.data.len()
            );
            checked += 1;
        }
    });
    assert!(checked >= 2, "RGB and depth checked");
}

/// The frames and schemas of a file as MCAP's protobuf reader and Foxglove's schemas read it.
fn read_with_python(path: &std::path::Path) -> serde_json::Value {
    let out = Command::new(common::venv_python())
        .args(["-c", SCRIPT])
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    bytes.iter().fold(String::new(), |mut out, b| {
        let _ = write!(out, "{b:02x}");
        out
    })
}
