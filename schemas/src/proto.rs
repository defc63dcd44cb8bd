//! Camera frames as binary messages: Foxglove's protobuf `RawImage` and `CompressedImage`,
//! field for field (numbers, types and names, so a reader holding Foxglove's own published
//! schemas reads every one of their fields), with deixis's envelope and the camera's
//! intrinsics as two more fields, 100 and 101, that such a reader skips.
//!
//! The frames' pixels go as protobuf `bytes`: no base64 anywhere, on the bus or in a file.
//! Every other event stays JSON. The schema a file carries for a camera channel is the
//! `FileDescriptorSet` of [`file_descriptor_set`] (MCAP's `protobuf` schema encoding), which
//! includes `google/protobuf/timestamp.proto`, as MCAP's protobuf readers expect.
//!
//! Encoding writes the fields in field-number order and every field, defaults included, so
//! an event has exactly one encoding (what is recorded and replayed is bit for bit).

use prost::encoding::{self, WireType};
use prost::Message as _;

use crate::{
    CameraImage, CompressedImage, CompressedVideo, Envelope, EventId, FoxgloveTime, Intrinsics,
};

/// The field of deixis's envelope in a camera message.
pub const ENVELOPE_FIELD: u32 = 100;
/// The field of the camera's intrinsics in a camera message.
pub const INTRINSICS_FIELD: u32 = 101;

/// `google.protobuf.Timestamp`.
#[derive(Clone, PartialEq, prost::Message)]
struct Timestamp {
    #[prost(int64, tag = "1")]
    seconds: i64,
    #[prost(int32, tag = "2")]
    nanos: i32,
}

/// `deixis.EventId`.
#[derive(Clone, PartialEq, prost::Message)]
struct EventIdPb {
    #[prost(string, tag = "1")]
    source: String,
    #[prost(string, tag = "2")]
    stream: String,
    #[prost(uint64, tag = "3")]
    seq: u64,
}

/// `deixis.Envelope`.
#[derive(Clone, PartialEq, prost::Message)]
struct EnvelopePb {
    #[prost(string, tag = "1")]
    source: String,
    #[prost(string, tag = "2")]
    build: String,
    #[prost(string, tag = "3")]
    stream: String,
    #[prost(uint64, tag = "4")]
    seq: u64,
    #[prost(uint64, tag = "5")]
    stamp_ns: u64,
    #[prost(message, repeated, tag = "6")]
    causes: Vec<EventIdPb>,
}

/// `deixis.Intrinsics`.
#[derive(Clone, PartialEq, prost::Message)]
struct IntrinsicsPb {
    #[prost(uint32, tag = "1")]
    width: u32,
    #[prost(uint32, tag = "2")]
    height: u32,
    #[prost(double, tag = "3")]
    fx: f64,
    #[prost(double, tag = "4")]
    fy: f64,
    #[prost(double, tag = "5")]
    cx: f64,
    #[prost(double, tag = "6")]
    cy: f64,
}

/// `foxglove.RawImage` with deixis's two fields.
#[derive(Clone, PartialEq, prost::Message)]
struct RawImagePb {
    #[prost(message, optional, tag = "1")]
    timestamp: Option<Timestamp>,
    #[prost(fixed32, tag = "2")]
    width: u32,
    #[prost(fixed32, tag = "3")]
    height: u32,
    #[prost(string, tag = "4")]
    encoding: String,
    #[prost(fixed32, tag = "5")]
    step: u32,
    #[prost(bytes = "vec", tag = "6")]
    data: Vec<u8>,
    #[prost(string, tag = "7")]
    frame_id: String,
    #[prost(message, optional, tag = "100")]
    envelope: Option<EnvelopePb>,
    #[prost(message, optional, tag = "101")]
    intrinsics: Option<IntrinsicsPb>,
}

/// `foxglove.CompressedImage` with deixis's two fields.
#[derive(Clone, PartialEq, prost::Message)]
struct CompressedImagePb {
    #[prost(message, optional, tag = "1")]
    timestamp: Option<Timestamp>,
    #[prost(bytes = "vec", tag = "2")]
    data: Vec<u8>,
    #[prost(string, tag = "3")]
    format: String,
    #[prost(string, tag = "4")]
    frame_id: String,
    #[prost(message, optional, tag = "100")]
    envelope: Option<EnvelopePb>,
    #[prost(message, optional, tag = "101")]
    intrinsics: Option<IntrinsicsPb>,
}

/// `foxglove.CompressedVideo` with deixis's two fields.
#[derive(Clone, PartialEq, prost::Message)]
struct CompressedVideoPb {
    #[prost(message, optional, tag = "1")]
    timestamp: Option<Timestamp>,
    #[prost(string, tag = "2")]
    frame_id: String,
    #[prost(bytes = "vec", tag = "3")]
    data: Vec<u8>,
    #[prost(string, tag = "4")]
    format: String,
    #[prost(message, optional, tag = "100")]
    envelope: Option<EnvelopePb>,
    #[prost(message, optional, tag = "101")]
    intrinsics: Option<IntrinsicsPb>,
}

/// A payload that is not a camera message.
#[derive(Debug, thiserror::Error)]
#[error("not a valid {type_name} protobuf message: {reason}")]
pub struct ProtoError {
    /// The type that was expected.
    pub type_name: &'static str,
    /// What went wrong.
    pub reason: String,
}

fn error(type_name: &'static str, reason: impl std::fmt::Display) -> ProtoError {
    ProtoError {
        type_name,
        reason: reason.to_string(),
    }
}

impl From<FoxgloveTime> for Timestamp {
    fn from(t: FoxgloveTime) -> Self {
        Self {
            seconds: i64::from(t.sec),
            nanos: t.nsec as i32,
        }
    }
}

fn time_of(t: Option<Timestamp>, type_name: &'static str) -> Result<FoxgloveTime, ProtoError> {
    let t = t.unwrap_or_default();
    let (Ok(sec), Ok(nsec)) = (u32::try_from(t.seconds), u32::try_from(t.nanos)) else {
        return Err(error(type_name, "timestamp out of range"));
    };
    if nsec >= 1_000_000_000 {
        return Err(error(type_name, "timestamp nanos of 1 s or more"));
    }
    Ok(FoxgloveTime { sec, nsec })
}

impl From<&Envelope> for EnvelopePb {
    fn from(e: &Envelope) -> Self {
        Self {
            source: e.source.clone(),
            build: e.build.clone(),
            stream: e.stream.clone(),
            seq: e.seq,
            stamp_ns: e.stamp_ns,
            causes: e
                .causes
                .iter()
                .map(|c| EventIdPb {
                    source: c.source.clone(),
                    stream: c.stream.clone(),
                    seq: c.seq,
                })
                .collect(),
        }
    }
}

impl From<EnvelopePb> for Envelope {
    fn from(e: EnvelopePb) -> Self {
        Self {
            source: e.source,
            build: e.build,
            stream: e.stream,
            seq: e.seq,
            stamp_ns: e.stamp_ns,
            causes: e
                .causes
                .into_iter()
                .map(|c| EventId {
                    source: c.source,
                    stream: c.stream,
                    seq: c.seq,
                })
                .collect(),
        }
    }
}

impl From<&Intrinsics> for IntrinsicsPb {
    fn from(i: &Intrinsics) -> Self {
        Self {
            width: i.width,
            height: i.height,
            fx: i.fx,
            fy: i.fy,
            cx: i.cx,
            cy: i.cy,
        }
    }
}

impl From<IntrinsicsPb> for Intrinsics {
    fn from(i: IntrinsicsPb) -> Self {
        Self {
            width: i.width,
            height: i.height,
            fx: i.fx,
            fy: i.fy,
            cx: i.cx,
            cy: i.cy,
        }
    }
}

/// A message field written whole, defaults included (prost's own `message::encode` with
/// the nested message's fields as prost writes them).
fn put_message(tag: u32, message: &impl prost::Message, out: &mut Vec<u8>) {
    encoding::encode_key(tag, WireType::LengthDelimited, out);
    encoding::encode_varint(message.encoded_len() as u64, out);
    // A Vec grows as needed: encoding into it cannot fail.
    let _ = message.encode(out);
}

fn put_bytes(tag: u32, bytes: &[u8], out: &mut Vec<u8>) {
    encoding::encode_key(tag, WireType::LengthDelimited, out);
    encoding::encode_varint(bytes.len() as u64, out);
    out.extend_from_slice(bytes);
}

fn put_fixed32(tag: u32, value: u32, out: &mut Vec<u8>) {
    encoding::encode_key(tag, WireType::ThirtyTwoBit, out);
    out.extend_from_slice(&value.to_le_bytes());
}

/// deixis's two fields, after Foxglove's.
fn put_deixis_fields(envelope: &Envelope, intrinsics: &Intrinsics, out: &mut Vec<u8>) {
    put_message(ENVELOPE_FIELD, &EnvelopePb::from(envelope), out);
    put_message(INTRINSICS_FIELD, &IntrinsicsPb::from(intrinsics), out);
}

/// deixis's two fields of a decoded message: both must be there.
fn deixis_fields(
    envelope: Option<EnvelopePb>,
    intrinsics: Option<IntrinsicsPb>,
    type_name: &'static str,
) -> Result<(Envelope, Intrinsics), ProtoError> {
    Ok((
        envelope
            .ok_or_else(|| error(type_name, "no deixis envelope (field 100)"))?
            .into(),
        intrinsics
            .ok_or_else(|| error(type_name, "no intrinsics (field 101)"))?
            .into(),
    ))
}

/// Refuses a message with a field its type does not have, or with a field twice: what cannot
/// be classified is not passed on (a release would carry an unknown field's bytes unread), and
/// a repeated field would let two readers see two different messages (prost merges repeats,
/// a field walker keeps the last). Only `repeated` fields may repeat; these types have none at
/// the top level.
fn only_known_fields(
    bytes: &[u8],
    fields: &[(u32, WireType)],
    type_name: &'static str,
) -> Result<(), ProtoError> {
    let mut buf = bytes;
    let mut seen = 0_u128;
    while !buf.is_empty() {
        let (tag, wire) = encoding::decode_key(&mut buf).map_err(|e| error(type_name, e))?;
        let Some(index) = fields.iter().position(|f| f.0 == tag) else {
            return Err(error(
                type_name,
                format!("field {tag} is not one of its fields"),
            ));
        };
        if fields[index].1 != wire {
            return Err(error(
                type_name,
                format!("field {tag} has the wrong wire type"),
            ));
        }
        if seen & (1 << index) != 0 {
            return Err(error(type_name, format!("field {tag} is there twice")));
        }
        seen |= 1 << index;
        encoding::skip_field(wire, tag, &mut buf, encoding::DecodeContext::default())
            .map_err(|e| error(type_name, e))?;
    }
    Ok(())
}

const RAW_IMAGE_FIELDS: [(u32, WireType); 9] = [
    (1, WireType::LengthDelimited),
    (2, WireType::ThirtyTwoBit),
    (3, WireType::ThirtyTwoBit),
    (4, WireType::LengthDelimited),
    (5, WireType::ThirtyTwoBit),
    (6, WireType::LengthDelimited),
    (7, WireType::LengthDelimited),
    (ENVELOPE_FIELD, WireType::LengthDelimited),
    (INTRINSICS_FIELD, WireType::LengthDelimited),
];

const COMPRESSED_IMAGE_FIELDS: [(u32, WireType); 6] = [
    (1, WireType::LengthDelimited),
    (2, WireType::LengthDelimited),
    (3, WireType::LengthDelimited),
    (4, WireType::LengthDelimited),
    (ENVELOPE_FIELD, WireType::LengthDelimited),
    (INTRINSICS_FIELD, WireType::LengthDelimited),
];

/// `foxglove.RawImage` bytes of a camera image (the pixels copied once, straight in).
pub fn encode_raw(image: &CameraImage) -> Vec<u8> {
    let mut out = Vec::with_capacity(image.data.len() + 256);
    put_message(1, &Timestamp::from(image.timestamp), &mut out);
    put_fixed32(2, image.width, &mut out);
    put_fixed32(3, image.height, &mut out);
    put_bytes(4, image.encoding.as_bytes(), &mut out);
    put_fixed32(5, image.step, &mut out);
    put_bytes(6, &image.data, &mut out);
    put_bytes(7, image.frame_id.as_bytes(), &mut out);
    put_deixis_fields(&image.envelope, &image.intrinsics, &mut out);
    out
}

/// A camera image from `foxglove.RawImage` bytes; its envelope and intrinsics must be there.
pub fn decode_raw(bytes: &[u8]) -> Result<CameraImage, ProtoError> {
    const NAME: &str = "foxglove.RawImage";
    only_known_fields(bytes, &RAW_IMAGE_FIELDS, NAME)?;
    let m = RawImagePb::decode(bytes).map_err(|e| error(NAME, e))?;
    let (envelope, intrinsics) = deixis_fields(m.envelope, m.intrinsics, NAME)?;
    Ok(CameraImage {
        envelope,
        timestamp: time_of(m.timestamp, NAME)?,
        frame_id: m.frame_id,
        width: m.width,
        height: m.height,
        encoding: m.encoding,
        step: m.step,
        data: m.data,
        intrinsics,
    })
}

/// `foxglove.CompressedImage` bytes of a compressed image.
pub fn encode_compressed(image: &CompressedImage) -> Vec<u8> {
    let mut out = Vec::with_capacity(image.data.len() + 256);
    put_message(1, &Timestamp::from(image.timestamp), &mut out);
    put_bytes(2, &image.data, &mut out);
    put_bytes(3, image.format.as_bytes(), &mut out);
    put_bytes(4, image.frame_id.as_bytes(), &mut out);
    put_deixis_fields(&image.envelope, &image.intrinsics, &mut out);
    out
}

/// A compressed image from `foxglove.CompressedImage` bytes.
pub fn decode_compressed(bytes: &[u8]) -> Result<CompressedImage, ProtoError> {
    const NAME: &str = "foxglove.CompressedImage";
    only_known_fields(bytes, &COMPRESSED_IMAGE_FIELDS, NAME)?;
    let m = CompressedImagePb::decode(bytes).map_err(|e| error(NAME, e))?;
    let (envelope, intrinsics) = deixis_fields(m.envelope, m.intrinsics, NAME)?;
    Ok(CompressedImage {
        envelope,
        timestamp: time_of(m.timestamp, NAME)?,
        frame_id: m.frame_id,
        format: m.format,
        data: m.data,
        intrinsics,
    })
}

/// `foxglove.CompressedVideo` bytes of a video frame.
pub fn encode_video(frame: &CompressedVideo) -> Vec<u8> {
    let mut out = Vec::with_capacity(frame.data.len() + 256);
    put_message(1, &Timestamp::from(frame.timestamp), &mut out);
    put_bytes(2, frame.frame_id.as_bytes(), &mut out);
    put_bytes(3, &frame.data, &mut out);
    put_bytes(4, frame.format.as_bytes(), &mut out);
    put_deixis_fields(&frame.envelope, &frame.intrinsics, &mut out);
    out
}

/// A video frame from `foxglove.CompressedVideo` bytes.
pub fn decode_video(bytes: &[u8]) -> Result<CompressedVideo, ProtoError> {
    const NAME: &str = "foxglove.CompressedVideo";
    // Same numbers and wire types as CompressedImage's, other names.
    only_known_fields(bytes, &COMPRESSED_IMAGE_FIELDS, NAME)?;
    let m = CompressedVideoPb::decode(bytes).map_err(|e| error(NAME, e))?;
    let (envelope, intrinsics) = deixis_fields(m.envelope, m.intrinsics, NAME)?;
    Ok(CompressedVideo {
        envelope,
        timestamp: time_of(m.timestamp, NAME)?,
        frame_id: m.frame_id,
        data: m.data,
        format: m.format,
        intrinsics,
    })
}

/// The envelope of any camera message alone (field 100), without copying its pixels: what a
/// driver reads of every payload before it hands the payload on.
pub fn envelope_of(bytes: &[u8]) -> Result<Envelope, ProtoError> {
    const NAME: &str = "camera message";
    let mut buf = bytes;
    let mut envelope = None;
    while !buf.is_empty() {
        let (tag, wire) = encoding::decode_key(&mut buf).map_err(|e| error(NAME, e))?;
        if tag == ENVELOPE_FIELD && wire == WireType::LengthDelimited {
            let len = encoding::decode_varint(&mut buf).map_err(|e| error(NAME, e))?;
            let len = usize::try_from(len)
                .ok()
                .filter(|l| *l <= buf.len())
                .ok_or_else(|| error(NAME, "the envelope runs past the end"))?;
            let (field, rest) = buf.split_at(len);
            envelope = Some(EnvelopePb::decode(field).map_err(|e| error(NAME, e))?);
            buf = rest;
        } else {
            encoding::skip_field(wire, tag, &mut buf, encoding::DecodeContext::default())
                .map_err(|e| error(NAME, e))?;
        }
    }
    envelope
        .map(Envelope::from)
        .ok_or_else(|| error(NAME, "no deixis envelope (field 100)"))
}

/// The `FileDescriptorSet` of a camera message (`foxglove.RawImage`,
/// `foxglove.CompressedImage` or `foxglove.CompressedVideo`): its file, `deixis/Camera.proto` (the envelope and intrinsics)
/// and `google/protobuf/timestamp.proto`, dependencies first. `None` for another name.
pub fn file_descriptor_set(schema_name: &str) -> Option<Vec<u8>> {
    use prost_types::field_descriptor_proto::{Label, Type};
    use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto};
    let field =
        |name: &str, number: i32, kind: Type, type_name: Option<&str>| FieldDescriptorProto {
            name: Some(name.into()),
            number: Some(number),
            label: Some(Label::Optional as i32),
            r#type: Some(kind as i32),
            type_name: type_name.map(Into::into),
            json_name: Some(json_name(name)),
            ..FieldDescriptorProto::default()
        };
    let message = |name: &str, fields: Vec<FieldDescriptorProto>| DescriptorProto {
        name: Some(name.into()),
        field: fields,
        ..DescriptorProto::default()
    };
    let file = |name: &str, package: &str, deps: &[&str], messages: Vec<DescriptorProto>| {
        FileDescriptorProto {
            name: Some(name.into()),
            package: Some(package.into()),
            dependency: deps.iter().map(|d| (*d).to_string()).collect(),
            message_type: messages,
            syntax: Some("proto3".into()),
            ..FileDescriptorProto::default()
        }
    };
    // Google's own file, options and all: a protobuf pool that already holds it (any program
    // that imported the well-known types) accepts the same file again, not a different one.
    let mut timestamp = file(
        "google/protobuf/timestamp.proto",
        "google.protobuf",
        &[],
        vec![message(
            "Timestamp",
            vec![
                field("seconds", 1, Type::Int64, None),
                field("nanos", 2, Type::Int32, None),
            ],
        )],
    );
    timestamp.options = Some(prost_types::FileOptions {
        java_package: Some("com.google.protobuf".into()),
        java_outer_classname: Some("TimestampProto".into()),
        java_multiple_files: Some(true),
        go_package: Some("google.golang.org/protobuf/types/known/timestamppb".into()),
        cc_enable_arenas: Some(true),
        objc_class_prefix: Some("GPB".into()),
        csharp_namespace: Some("Google.Protobuf.WellKnownTypes".into()),
        ..prost_types::FileOptions::default()
    });
    let mut causes = field("causes", 6, Type::Message, Some(".deixis.EventId"));
    causes.label = Some(Label::Repeated as i32);
    let camera = file(
        "deixis/Camera.proto",
        "deixis",
        &[],
        vec![
            message(
                "EventId",
                vec![
                    field("source", 1, Type::String, None),
                    field("stream", 2, Type::String, None),
                    field("seq", 3, Type::Uint64, None),
                ],
            ),
            message(
                "Envelope",
                vec![
                    field("source", 1, Type::String, None),
                    field("build", 2, Type::String, None),
                    field("stream", 3, Type::String, None),
                    field("seq", 4, Type::Uint64, None),
                    field("stamp_ns", 5, Type::Uint64, None),
                    causes,
                ],
            ),
            message(
                "Intrinsics",
                vec![
                    field("width", 1, Type::Uint32, None),
                    field("height", 2, Type::Uint32, None),
                    field("fx", 3, Type::Double, None),
                    field("fy", 4, Type::Double, None),
                    field("cx", 5, Type::Double, None),
                    field("cy", 6, Type::Double, None),
                ],
            ),
        ],
    );
    let time = Some(".google.protobuf.Timestamp");
    let ours = |mut fields: Vec<FieldDescriptorProto>| {
        fields.push(field(
            "envelope",
            ENVELOPE_FIELD as i32,
            Type::Message,
            Some(".deixis.Envelope"),
        ));
        fields.push(field(
            "intrinsics",
            INTRINSICS_FIELD as i32,
            Type::Message,
            Some(".deixis.Intrinsics"),
        ));
        fields
    };
    let deps = ["google/protobuf/timestamp.proto", "deixis/Camera.proto"];
    let image = match schema_name {
        "foxglove.RawImage" => file(
            "foxglove/RawImage.proto",
            "foxglove",
            &deps,
            vec![message(
                "RawImage",
                ours(vec![
                    field("timestamp", 1, Type::Message, time),
                    field("frame_id", 7, Type::String, None),
                    field("width", 2, Type::Fixed32, None),
                    field("height", 3, Type::Fixed32, None),
                    field("encoding", 4, Type::String, None),
                    field("step", 5, Type::Fixed32, None),
                    field("data", 6, Type::Bytes, None),
                ]),
            )],
        ),
        "foxglove.CompressedImage" => file(
            "foxglove/CompressedImage.proto",
            "foxglove",
            &deps,
            vec![message(
                "CompressedImage",
                ours(vec![
                    field("timestamp", 1, Type::Message, time),
                    field("frame_id", 4, Type::String, None),
                    field("data", 2, Type::Bytes, None),
                    field("format", 3, Type::String, None),
                ]),
            )],
        ),
        "foxglove.CompressedVideo" => file(
            "foxglove/CompressedVideo.proto",
            "foxglove",
            &deps,
            vec![message(
                "CompressedVideo",
                ours(vec![
                    field("timestamp", 1, Type::Message, time),
                    field("frame_id", 2, Type::String, None),
                    field("data", 3, Type::Bytes, None),
                    field("format", 4, Type::String, None),
                ]),
            )],
        ),
        _ => return None,
    };
    let set = prost_types::FileDescriptorSet {
        file: vec![timestamp, camera, image],
    };
    Some(set.encode_to_vec())
}

/// protoc's JSON name of a field: `frame_id` is `frameId`.
fn json_name(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    let mut upper = false;
    for c in name.chars() {
        if c == '_' {
            upper = true;
        } else if upper {
            out.extend(c.to_uppercase());
            upper = false;
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image() -> CameraImage {
        CameraImage {
            envelope: Envelope {
                source: "camera-sim".into(),
                build: "deixis-sensors/0.1.0".into(),
                stream: "camera/0/rgb".into(),
                seq: 7,
                stamp_ns: 1_700_000_000_123_456_789,
                causes: vec![EventId {
                    source: "participant".into(),
                    stream: "study/trial".into(),
                    seq: 2,
                }],
            },
            timestamp: FoxgloveTime::from_ns(1_700_000_000_123_456_789),
            frame_id: "camera_0".into(),
            width: 4,
            height: 2,
            encoding: crate::RGB_ENCODING.into(),
            step: 12,
            data: (0..24).collect(),
            intrinsics: Intrinsics {
                width: 4,
                height: 2,
                fx: 3.5,
                fy: 3.25,
                cx: 2.0,
                cy: 1.0,
            },
        }
    }

    #[test]
    fn a_raw_image_round_trips_and_carries_its_pixels_without_base64() {
        let image = image();
        let bytes = encode_raw(&image);
        assert_eq!(decode_raw(&bytes).unwrap(), image);
        assert_eq!(envelope_of(&bytes).unwrap(), image.envelope);
        // The pixels are in the message as they are.
        assert!(bytes.windows(24).any(|w| w == image.data.as_slice()));
        // Exactly one encoding, and prost's own reading of it agrees.
        assert_eq!(encode_raw(&decode_raw(&bytes).unwrap()), bytes);
        let m = RawImagePb::decode(bytes.as_slice()).unwrap();
        assert_eq!((m.width, m.height, m.step), (4, 2, 12));
    }

    #[test]
    fn a_video_frame_round_trips_and_refuses_a_field_it_lacks() {
        let frame = CompressedVideo {
            envelope: image().envelope,
            timestamp: FoxgloveTime::from_ns(5),
            frame_id: "camera_0".into(),
            data: vec![0, 0, 0, 1, 0x67, 1, 2],
            format: crate::H264_FORMAT.into(),
            intrinsics: image().intrinsics,
        };
        let bytes = encode_video(&frame);
        assert_eq!(decode_video(&bytes).unwrap(), frame);
        assert_eq!(envelope_of(&bytes).unwrap(), frame.envelope);
        let mut extra = bytes.clone();
        put_bytes(50, b"a participant's name", &mut extra);
        let e = decode_video(&extra).unwrap_err().to_string();
        assert!(
            e.contains("foxglove.CompressedVideo") && e.contains("field 50"),
            "{e}"
        );
    }

    #[test]
    fn a_compressed_image_round_trips() {
        let raw = image();
        let image = CompressedImage {
            envelope: raw.envelope,
            timestamp: raw.timestamp,
            frame_id: raw.frame_id,
            format: "jpeg".into(),
            data: vec![0xff, 0xd8, 0xff, 0xd9],
            intrinsics: raw.intrinsics,
        };
        let bytes = encode_compressed(&image);
        assert_eq!(decode_compressed(&bytes).unwrap(), image);
    }

    #[test]
    fn a_message_without_deixis_fields_or_cut_short_is_an_error() {
        let bytes = encode_raw(&image());
        for n in [1, 10, bytes.len() / 2, bytes.len() - 1] {
            assert!(decode_raw(&bytes[..n]).is_err(), "cut at {n}");
        }
        // Foxglove's fields alone (a message another writer made): no envelope.
        let foreign = RawImagePb {
            width: 1,
            ..RawImagePb::default()
        }
        .encode_to_vec();
        let e = decode_raw(&foreign).unwrap_err().to_string();
        assert!(e.contains("envelope"), "{e}");
    }

    /// An outside review's find: a frame with a field its type does not have (a participant's
    /// name in field 50) decoded, and a release passed it on unread.
    #[test]
    fn a_message_with_an_unknown_or_repeated_field_is_refused() {
        let bytes = encode_raw(&image());
        let mut extra = bytes.clone();
        put_bytes(50, b"participant Alice Smith", &mut extra);
        let e = decode_raw(&extra).unwrap_err().to_string();
        assert!(e.contains("field 50"), "{e}");
        let mut twice = bytes.clone();
        put_message(ENVELOPE_FIELD, &EnvelopePb::default(), &mut twice);
        let e = decode_raw(&twice).unwrap_err().to_string();
        assert!(e.contains("twice"), "{e}");
        let mut wrong = bytes.clone();
        // Field 2 (width, fixed32) as a varint.
        encoding::encode_key(2, WireType::Varint, &mut wrong);
        encoding::encode_varint(5, &mut wrong);
        assert!(decode_raw(&wrong).is_err());
        let compressed = CompressedImage {
            envelope: Envelope::default(),
            timestamp: FoxgloveTime::default(),
            frame_id: String::new(),
            format: "png".into(),
            data: vec![1],
            intrinsics: Intrinsics::default(),
        };
        let mut extra = encode_compressed(&compressed);
        put_fixed32(9, 1, &mut extra);
        assert!(decode_compressed(&extra).is_err());
    }

    #[test]
    fn the_descriptor_set_names_its_files_dependencies_first() {
        for name in [
            "foxglove.RawImage",
            "foxglove.CompressedImage",
            "foxglove.CompressedVideo",
        ] {
            let set = prost_types::FileDescriptorSet::decode(
                file_descriptor_set(name).unwrap().as_slice(),
            )
            .unwrap();
            let files: Vec<&str> = set
                .file
                .iter()
                .map(prost_types::FileDescriptorProto::name)
                .collect();
            assert_eq!(
                files[..2],
                ["google/protobuf/timestamp.proto", "deixis/Camera.proto"]
            );
            let message = &set.file[2].message_type[0];
            assert_eq!(format!("foxglove.{}", message.name()), name);
        }
        assert!(file_descriptor_set("foxglove.SceneUpdate").is_none());
        assert_eq!(json_name("frame_id"), "frameId");
    }
}
