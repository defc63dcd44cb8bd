//! The component trait and the context it runs with.

use std::collections::BTreeMap;

use deixis_schemas::{decode, DecodeError, Envelope, Event, EventId, EventKind, OnStream, Topic};
use rand_chacha::ChaCha8Rng;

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

    /// The kind of event its stream carries, from the table of streams (`None` for a stream
    /// the table does not know).
    pub fn kind(&self) -> Option<EventKind> {
        EventKind::of_stream(&self.stream)
    }

    /// Decodes the payload as a typed event.
    pub fn decode<T: deixis_schemas::Event>(&self) -> Result<T, DecodeError> {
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
    /// Handles the event a job it offloaded ended with ([`Context::offload`]), once that
    /// event is published.
    fn on_answer(
        &mut self,
        _answer: &Incoming,
        _ctx: &mut Context<'_>,
    ) -> Result<(), ComponentError> {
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
    /// Whether the driver runs on a virtual clock (the simulated driver).
    pub(crate) virtual_clock: bool,
}

impl PublisherState {
    pub(crate) fn new(component: &dyn Component, rng: ChaCha8Rng, virtual_clock: bool) -> Self {
        Self {
            source: component.id().to_string(),
            build: component.build(),
            next_seq: BTreeMap::new(),
            rng,
            virtual_clock,
        }
    }
}

/// What an offloaded job ends with: the publication of its result, made on the event loop.
pub(crate) type Finished = Box<dyn FnOnce(&mut Context<'_>) -> Result<(), String> + Send>;

/// Work a component asked to run off its event loop ([`Context::offload`]).
pub(crate) struct Offload {
    /// The input being handled when it was asked for: the cause of its result.
    pub(crate) cause: Option<EventId>,
    /// The work; it returns the publication of its result.
    pub(crate) job: Box<dyn FnOnce() -> Finished + Send>,
}

/// What a component may use while it handles an input: time, randomness, timers, publish.
pub struct Context<'a> {
    pub(crate) now_ns: u64,
    pub(crate) state: &'a mut PublisherState,
    pub(crate) out: &'a mut Vec<Outgoing>,
    pub(crate) timers: &'a mut Vec<(u64, u64)>,
    pub(crate) cause: Option<EventId>,
    pub(crate) offloads: &'a mut Vec<Offload>,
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

    /// Runs `job` off the event loop (an LLM request, a transcription) and publishes the event
    /// it returns on `stream` (nothing when it returns `None`; an error is reported as the
    /// component's), caused by the input being handled now unless the event names its causes.
    /// The component then gets that event in [`Component::on_answer`]. Live, a component's
    /// jobs run in order on a worker thread of its own, so a slow one holds up nothing but the
    /// jobs after it, and the result is stamped when it is published. Under the
    /// [`crate::SimDriver`] the job runs at once, at the same virtual time: deterministic.
    // A topic made at the call site (`streams::CAMERA_RGB.of(id)`) is handed over whole.
    #[allow(clippy::needless_pass_by_value)]
    pub fn offload<T, F>(&mut self, stream: impl OnStream<T>, job: F)
    where
        T: Event + Send + 'static,
        F: FnOnce() -> Result<Option<T>, String> + Send + 'static,
    {
        let stream: Topic<T> = stream.topic();
        self.offloads.push(Offload {
            cause: self.cause.clone(),
            job: Box::new(move || {
                let result = job();
                Box::new(move |ctx: &mut Context<'_>| {
                    if let Some(event) = result? {
                        ctx.publish(&stream, event);
                    }
                    Ok(())
                })
            }),
        });
    }

    /// Whether this runs on a virtual clock (the simulated driver: studies and re-runs), where
    /// everything recorded must be the same on every run, so a wall-clock measurement (an LLM
    /// call's latency) must stay out of what is published.
    pub fn virtual_clock(&self) -> bool {
        self.state.virtual_clock
    }

    /// Publishes an event on one of its type's streams (a [`deixis_schemas::Stream`] or a
    /// member of a family). The envelope's source, build, stream, sequence and stamp are
    /// filled in; its causes default to the input being handled.
    // A topic made at the call site (`streams::CAMERA_RGB.of(id)`) is handed over whole.
    #[allow(clippy::needless_pass_by_value)]
    pub fn publish<T: Event>(&mut self, stream: impl OnStream<T>, mut event: T) -> EventId {
        let stream = stream.stream_name();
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
