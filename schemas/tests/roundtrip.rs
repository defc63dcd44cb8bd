//! Every event kind round-trips through encode/decode and matches its JSON Schema's shape.

use deixis_schemas::*;

fn envelope(stream: &str) -> Envelope {
    Envelope {
        source: "test".into(),
        build: "test/1".into(),
        stream: stream.into(),
        seq: 7,
        stamp_ns: 1_500_000_000,
        causes: vec![EventId {
            source: "other".into(),
            stream: "speech/words".into(),
            seq: 3,
        }],
    }
}

#[test]
fn image_roundtrips_and_uses_foxglove_fields() {
    let image = CameraImage {
        envelope: envelope("camera/0/rgb"),
        timestamp: FoxgloveTime::from_ns(1_500_000_000),
        frame_id: "camera_0".into(),
        width: 2,
        height: 1,
        encoding: RGB_ENCODING.into(),
        step: 6,
        data: vec![1, 2, 3, 4, 5, 255],
        intrinsics: Intrinsics {
            width: 2,
            height: 1,
            fx: 1.0,
            fy: 1.0,
            cx: 1.0,
            cy: 0.5,
        },
    };
    // On the wire: Foxglove's protobuf RawImage, the envelope read without copying the rest.
    let wire = encode(&image);
    assert_eq!(decode::<CameraImage>(&wire).unwrap(), image);
    assert_eq!(validate("camera/0/rgb", &wire).unwrap(), image.envelope);
    assert_eq!(decode_envelope(&wire).unwrap(), image.envelope);
    assert!(decode::<CameraImage>(&wire[..wire.len() - 10]).is_err());
    // Its JSON form (recordings made before protobuf frames) still reads.
    let bytes = serde_json::to_vec(&image).unwrap();
    let json: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(json["data"], "AQIDBAX/");
    assert_eq!(json["timestamp"]["sec"], 1);
    assert_eq!(json["timestamp"]["nsec"], 500_000_000);
    assert_eq!(decode::<CameraImage>(&bytes).unwrap(), image);
    assert_eq!(validate("camera/0/rgb", &bytes).unwrap(), image.envelope);
    assert_eq!(decode_envelope(&bytes).unwrap().seq, 7);
    // The envelope is read without the rest: a frame cut after it still gives it, and the
    // whole decode refuses the cut frame.
    let cut = &bytes[..bytes.len() - 10];
    assert_eq!(decode_envelope(cut).unwrap(), image.envelope);
    assert!(decode::<CameraImage>(cut).is_err());
    // An envelope that is not first is found by parsing the whole payload; a payload without
    // one, or not JSON, is an error.
    let mut json: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(&bytes).unwrap();
    let envelope = json.remove("envelope").unwrap();
    json.insert("envelope".into(), envelope);
    let moved = serde_json::to_vec(&json).unwrap();
    assert!(!moved.starts_with(b"{\"envelope\""));
    assert_eq!(decode_envelope(&moved).unwrap(), image.envelope);
    assert!(decode_envelope(br#"{"data": 1}"#).is_err());
    assert!(decode_envelope(b"not json").is_err());
    assert!(decode_envelope(br#"{"envelope": {"source": 3}}"#).is_err());
}

/// Validates as `validate` does, and checks that `validate_into` (the recorder's copying
/// check) agrees and copied the payload whole.
fn validates(stream: &str, payload: &[u8]) -> bool {
    let plain = validate(stream, payload);
    let kind = deixis_schemas::EventKind::of_stream(stream).unwrap();
    let mut out = vec![1, 2, 3];
    let copying = kind.validate_into(payload, &mut out);
    assert_eq!(&out[3..], payload);
    assert_eq!(plain.as_ref().ok(), copying.as_ref().ok());
    assert_eq!(plain.is_ok(), copying.is_ok());
    plain.is_ok()
}

/// A frame-sized image in its JSON form validates exactly: good data passes, a bad symbol or a cut fails, an escaped symbol still passes.
/// The copying check agrees in every case.
#[test]
fn big_frames_validate_exactly() {
    let (w, h) = (320_u32, 240_u32);
    let image = CameraImage {
        envelope: envelope("camera/0/rgb"),
        timestamp: FoxgloveTime::default(),
        frame_id: "camera_0".into(),
        width: w,
        height: h,
        encoding: "rgb8".into(),
        step: w * 3,
        data: (0..w * h * 3).map(|i| (i * 7) as u8).collect(),
        intrinsics: Intrinsics {
            width: w,
            height: h,
            fx: 288.0,
            fy: 288.0,
            cx: 160.0,
            cy: 120.0,
        },
    };
    // A protobuf frame validates whole; cut, it does not.
    let wire = encode(&image);
    assert!(validates("camera/0/rgb", &wire));
    assert!(!validates("camera/0/rgb", &wire[..wire.len() - 3]));
    // The JSON form of older recordings.
    let bytes = serde_json::to_vec(&image).unwrap();
    assert_eq!(validate("camera/0/rgb", &bytes).unwrap(), image.envelope);
    assert!(validates("camera/0/rgb", &bytes));
    let text = String::from_utf8(bytes.clone()).unwrap();
    let data_at = text.find("\"data\":\"").unwrap() + 8;
    // Near the start, across the copying check's 4 KiB spans, near the end.
    for at in [
        data_at + 100,
        data_at + 4095,
        data_at + 4096,
        text.len() - 200,
    ] {
        for (what, replacement, ok) in [("bad symbol", "*", false), ("escaped", "\\u0041", true)] {
            let mut t = text.clone();
            t.replace_range(at..=at, replacement);
            assert_eq!(
                validates("camera/0/rgb", t.as_bytes()),
                ok,
                "{what} at {at}"
            );
            assert_eq!(decode::<CameraImage>(t.as_bytes()).is_ok(), ok, "{what}");
        }
    }
    assert!(!validates("camera/0/rgb", &bytes[..bytes.len() - 3]));
    // The rest is still checked: a wrong type elsewhere fails.
    let wrong = text.replacen("\"width\":320", "\"width\":\"320\"", 1);
    assert_ne!(wrong, text);
    assert!(!validates("camera/0/rgb", wrong.as_bytes()));
    // Small events go the ordinary way.
    assert!(!validates("robot/state", b"{}"));
}

#[test]
fn wrong_payloads_do_not_validate() {
    assert!(validate("robot/state", b"{}").is_err());
    assert!(validate("robot/state", b"not json").is_err());
    let words = SpeechWords {
        envelope: envelope("speech/words"),
        utterance: 0,
        words: vec![],
        text: String::new(),
        is_final: true,
    };
    let bytes = encode(&words);
    assert!(validate("speech/words", &bytes).is_ok());
    assert!(
        validate("robot/state", &bytes).is_err(),
        "a speech event is not a robot state"
    );
    assert!(validate("no/such/stream", &bytes).is_err());
}

#[test]
fn primitives_are_tagged() {
    let command = RobotCommand {
        envelope: envelope("robot/command"),
        command_id: 1,
        primitive: Primitive::MoveInDirection {
            direction: [1.0, 0.0, 0.0],
            distance_m: 0.1,
        },
    };
    let json: serde_json::Value = serde_json::from_slice(&encode(&command)).unwrap();
    assert_eq!(json["primitive"]["primitive"], "move_in_direction");
    assert_eq!(decode::<RobotCommand>(&encode(&command)).unwrap(), command);
}

#[test]
fn schemas_name_foxglove_types_for_images() {
    let schemas = json_schemas();
    let names: Vec<&str> = schemas.iter().map(|(n, _)| n.as_str()).collect();
    assert!(names.contains(&"foxglove.RawImage"));
    assert!(names.contains(&"deixis.RobotState"));
    let raw = &schemas
        .iter()
        .find(|(n, _)| n == "foxglove.RawImage")
        .unwrap()
        .1;
    assert_eq!(raw["properties"]["data"]["contentEncoding"], "base64");
    assert!(raw["required"]
        .as_array()
        .unwrap()
        .iter()
        .any(|v| v == "envelope"));
}

#[test]
fn a_frames_pixels_must_be_what_its_sizes_say() {
    let image = |width: u32, height: u32, step: u32, len: usize, encoding: &str| CameraImage {
        envelope: envelope("camera/0/rgb"),
        timestamp: FoxgloveTime::default(),
        frame_id: "camera_0".into(),
        width,
        height,
        encoding: encoding.into(),
        step,
        data: vec![0; len],
        intrinsics: Intrinsics::default(),
    };
    assert!(image(2, 2, 6, 12, RGB_ENCODING).check_pixels().is_ok());
    assert!(image(2, 2, 4, 8, DEPTH_ENCODING).check_pixels().is_ok());
    for (bad, why) in [
        (image(2, 2, 6, 11, RGB_ENCODING), "bytes of pixels"),
        (image(2, 2, 5, 10, RGB_ENCODING), "a row of 5 bytes"),
        (image(0, 2, 6, 0, RGB_ENCODING), "a 0 x 2 image"),
        (
            image(u32::MAX, u32::MAX, u32::MAX, 12, RGB_ENCODING),
            "a row of",
        ),
        (
            image(1, u32::MAX, u32::MAX, 12, RGB_ENCODING),
            "bytes of pixels",
        ),
        (image(2, 2, 6, 12, "bgr8"), "not rgb8 or 16UC1"),
    ] {
        let e = bad.check_pixels().unwrap_err();
        assert!(e.contains(why), "{e}");
    }
}
