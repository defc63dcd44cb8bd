//! Publishing outside a component: the envelope a component's would have, filled in one
//! place for the supervisor's lifecycle events, the recorder's clock samples, the console's
//! pedal and an imported recording's events.

use std::collections::BTreeMap;

/// Publishes events outside a component (a supervisor's lifecycle events, the recorder's
/// clock samples, the console's pedal), with the envelope a component's would have: its
/// source and build, the stream, the stream's next sequence number and the wall-clock stamp.
#[derive(Debug)]
pub struct OneShot {
    source: String,
    build: String,
    next_seq: BTreeMap<String, u64>,
}

impl OneShot {
    /// A publisher named `source` (the envelope's source) of build `build`
    /// (`<crate>/<version>`, as components name theirs).
    pub fn new(source: impl Into<String>, build: impl Into<String>) -> Self {
        Self {
            source: source.into(),
            build: build.into(),
            next_seq: BTreeMap::new(),
        }
    }

    /// Fills `event`'s envelope for `stream` as of `stamp_ns` (no causes), returning its
    /// sequence number on the stream and its encoded bytes.
    pub fn encode<T: deixis_schemas::Event>(
        &mut self,
        stream: &impl deixis_schemas::OnStream<T>,
        mut event: T,
        stamp_ns: u64,
    ) -> (u64, Vec<u8>) {
        let name = stream.stream_name();
        let seq = self.next_seq.entry(name.to_string()).or_insert(0);
        *event.envelope_mut() = deixis_schemas::Envelope {
            source: self.source.clone(),
            build: self.build.clone(),
            stream: name.to_string(),
            seq: *seq,
            stamp_ns,
            causes: Vec::new(),
        };
        *seq += 1;
        (event.envelope().seq, deixis_schemas::encode(&event))
    }
}

#[cfg(feature = "live")]
impl OneShot {
    /// Publishes `event` on `stream` of session `session_name` of `study`, stamped now, with
    /// the table's congestion and priority.
    // A topic made at the call site (`streams::CAMERA_RGB.of(id)`) is handed over whole.
    #[allow(clippy::needless_pass_by_value)]
    pub fn put<T: deixis_schemas::Event>(
        &mut self,
        session: &zenoh::Session,
        study: &str,
        session_name: &str,
        stream: impl deixis_schemas::OnStream<T>,
        event: T,
    ) -> Result<(), crate::RuntimeError> {
        use zenoh::Wait as _;
        let (_, payload) = self.encode(&stream, event, crate::wall_clock_ns());
        let name = stream.stream_name();
        let key = deixis_schemas::Key::topic(study, session_name, name);
        session
            .put(&key, payload)
            .congestion_control(crate::live::congestion(name))
            .priority(crate::live::priority(name))
            .encoding(crate::live::encoding_of(name))
            .wait()
            .map_err(|e| crate::RuntimeError::Declare {
                what: "put",
                reason: e.to_string(),
                key,
            })
    }
}
