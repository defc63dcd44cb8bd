//! Any bytes as an event on a stream, the way the recorder checks it and every agent decodes
//! it: the input is `STREAM\nPAYLOAD`. The fast check (a JSON frame's base64 apart from the
//! rest) and the copying check must agree with each other, copy the payload whole, and accept
//! only what also decodes as the stream's type from its JSON form (a protobuf frame's too).
#![no_main]

use deixis_schemas::{EventKind, Key};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some(split) = data.iter().position(|b| *b == b'\n') else {
        return;
    };
    let (stream, payload) = (&data[..split], &data[split + 1..]);
    let Ok(stream) = std::str::from_utf8(stream) else {
        return;
    };
    let _ = Key::parse(stream);
    let _ = deixis_schemas::decode_envelope(payload);
    // A stream the schemas do not know still gets a kind, so every decoder is reached.
    let kind = EventKind::of_stream(stream).unwrap_or_else(|| {
        let all = EventKind::ALL;
        all[stream.len() % all.len()]
    });
    let checked = kind.validate(payload);
    let mut copied = Vec::new();
    let checked_into = kind.validate_into(payload, &mut copied);
    assert_eq!(copied, payload, "validate_into copies the payload whole");
    assert_eq!(
        checked.as_ref().ok(),
        checked_into.as_ref().ok(),
        "validate and validate_into disagree on a {kind:?}"
    );
    if checked.is_ok() {
        // JSON, or a camera frame's protobuf: either reads as its JSON form.
        let value = kind.to_json(payload).expect("a valid event reads as JSON");
        if let Err(e) = kind.reencode(value) {
            panic!("a payload valid as {kind:?} does not decode from its JSON value: {e}");
        }
    }
});
