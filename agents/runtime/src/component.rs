//! The component trait and the context it runs with.

use std::collections::BTreeMap;

use deixis_schemas::{decode, DecodeError, Envelope, Event, EventId};
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;

/// A component failed on one input. Drivers report it and keep the component running.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{component}: {reason}")]
pub struct ComponentError {
    /// Component id.
    pub component: String,
    /// What went wrong, naming the input.
    pub reason: String,
}

impl ComponentError {
    /// Builds an error for a component.
    pub fn new(component: &str, reason: impl Into<String>) -> Self {
        Self {
            component: component.to_string(),
            reason: reason.into(),
        }
    }
}

/// A message delivered to a component.
#[derive(Clone, Debug, PartialEq)]
pub struct Incoming {
    /// Session-relative stream (`camera/0/rgb`).
    pub stream: String,
    /// The envelope, already decoded.
    pub envelope: Envelope,
    /// The bytes as they came.
    pub payload: Vec<u8>,
}

impl Incoming {
    /// Builds an incoming message from raw bytes, decoding the envelope.
    pub fn from_payload(stream: &str, payload: Vec<u8>) -> Result<Self, DecodeError> {
        let envelope = deixis_schemas::decode_envelope(&payload)?;
        Ok(Self {
            stream: stream.to_string(),
            envelope,
            payload,
        })
    }

    /// Decodes the payload as a typed event.
    pub fn decode<T: DeserializeOwned>(&self) -> Result<T, DecodeError> {
        decode(&self.payload)
    }
}

/// A message a component published.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Outgoing {
    /// Session-relative stream.
    pub stream: String,
    /// Id of the message.
    pub id: EventId,
    /// Source timestamp, ns.
    pub stamp_ns: u64,
    /// Encoded bytes.
    pub payload: Vec<u8>,
}

/// A deterministic state machine on the bus.
pub trait Component: Send {
    /// Agent id: the envelope's `source`. Unique within a session.
    fn id(&self) -> &str;
    /// Build id: crate version and component version, recorded in every envelope.
    fn build(&self) -> String;
    /// Streams it consumes, relative to the session; zenoh wildcards allowed.
    fn subscriptions(&self) -> Vec<String>;
    /// Called once before any input.
    fn start(&mut self, _ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        Ok(())
    }
    /// Handles one input message.
    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError>;
    /// Handles a timer it set.
    fn on_timer(&mut self, _token: u64, _ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        Ok(())
    }
    /// Whether it has nothing more to do (a generator that sent all it had).
    fn finished(&self) -> bool {
        false
    }
}

/// Per-component publishing state kept by a driver between calls.
#[derive(Debug)]
pub(crate) struct PublisherState {
    pub(crate) source: String,
    pub(crate) build: String,
    pub(crate) next_seq: BTreeMap<String, u64>,
    pub(crate) rng: ChaCha8Rng,
}

impl PublisherState {
    pub(crate) fn new(component: &dyn Component, rng: ChaCha8Rng) -> Self {
        Self {
            source: component.id().to_string(),
            build: component.build(),
            next_seq: BTreeMap::new(),
            rng,
        }
    }
}

/// What a component may use while it handles an input: time, randomness, timers, publish.
pub struct Context<'a> {
    pub(crate) now_ns: u64,
    pub(crate) state: &'a mut PublisherState,
    pub(crate) out: &'a mut Vec<Outgoing>,
    pub(crate) timers: &'a mut Vec<(u64, u64)>,
    pub(crate) cause: Option<EventId>,
}

impl Context<'_> {
    /// The current time in ns (virtual in replay, Unix time when live).
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }

    /// The component's seeded RNG.
    pub fn rng(&mut self) -> &mut ChaCha8Rng {
        &mut self.state.rng
    }

    /// Asks for `on_timer(token)` at `at_ns` (now, if it is in the past).
    pub fn set_timer(&mut self, at_ns: u64, token: u64) {
        self.timers.push((at_ns.max(self.now_ns), token));
    }

    /// The id of the input being handled, if any.
    pub fn cause(&self) -> Option<&EventId> {
        self.cause.as_ref()
    }

    /// Publishes an event on a session-relative stream. The envelope's source, build, stream,
    /// sequence and stamp are filled in; its causes default to the input being handled.
    pub fn publish<T: Event>(&mut self, stream: &str, mut event: T) -> EventId {
        let seq = self.state.next_seq.entry(stream.to_string()).or_insert(0);
        let envelope = event.envelope_mut();
        envelope.source.clone_from(&self.state.source);
        envelope.build.clone_from(&self.state.build);
        envelope.stream = stream.to_string();
        envelope.seq = *seq;
        envelope.stamp_ns = self.now_ns;
        if envelope.causes.is_empty() {
            envelope.causes.extend(self.cause.clone());
        }
        *seq += 1;
        let id = envelope.id();
        self.out.push(Outgoing {
            stream: stream.to_string(),
            id: id.clone(),
            stamp_ns: self.now_ns,
            payload: deixis_schemas::encode(&event),
        });
        id
    }
}
