//! The live driver: components on Zenoh, on the real clock.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::sync::atomic::AtomicUsize;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::mpsc::{channel, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use deixis_schemas::Key;
use zenoh::qos::CongestionControl;
use zenoh::Wait as _;

use crate::component::{Finished, Offload, PublisherState};
use crate::{
    component_rng, BusConfig, Component, ComponentError, Context, Incoming, Outgoing, RuntimeError,
};

/// Test-only skew of this process's live clock, ns (see [`set_clock_skew_ns`]).
static CLOCK_SKEW_NS: AtomicI64 = AtomicI64::new(0);

/// Unix time in ns: the live clock (plus the test-only skew, if one was set).
pub fn wall_clock_ns() -> u64 {
    let real = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    real.saturating_add_signed(CLOCK_SKEW_NS.load(Ordering::Relaxed))
}

/// Makes this process's live clock run `ns` ahead (negative: behind). Test-only: network
/// namespaces share the machine's real-time clock, so the multi-host tests give a host a
/// skewed clock this way (`--clock-skew-ms`).
pub fn set_clock_skew_ns(ns: i64) {
    CLOCK_SKEW_NS.store(ns, Ordering::Relaxed);
}

/// The skew set by [`set_clock_skew_ns`].
pub fn clock_skew_ns() -> i64 {
    CLOCK_SKEW_NS.load(Ordering::Relaxed)
}

/// Opens a zenoh session for an agent.
pub fn open_session(config: &BusConfig) -> Result<zenoh::Session, RuntimeError> {
    let zenoh_config = config.to_zenoh()?;
    zenoh::open(zenoh_config)
        .wait()
        .map_err(|e| RuntimeError::Open {
            reason: e.to_string().lines().next().unwrap_or_default().to_string(),
            endpoints: config.describe(),
        })
}

/// Announces a named role (`recorder`) on the bus with a liveliness token; agents can wait
/// for it before they publish, so nothing is sent before anyone records.
pub fn announce(
    session: &zenoh::Session,
    role: &str,
) -> Result<zenoh::liveliness::LivelinessToken, RuntimeError> {
    let key = deixis_schemas::Key::role(role, &session.zid().to_string());
    session
        .liveliness()
        .declare_token(&key)
        .wait()
        .map_err(|e| RuntimeError::Declare {
            what: "liveliness token",
            reason: e.to_string(),
            key,
        })
}

/// Waits until some session announced `role`, up to `timeout`; returns whether one did.
pub fn wait_for_role(
    session: &zenoh::Session,
    role: &str,
    timeout: Duration,
) -> Result<bool, RuntimeError> {
    let key = deixis_schemas::Key::role(role, "*");
    let deadline = wall_clock_ns() + timeout.as_nanos() as u64;
    loop {
        let replies = session
            .liveliness()
            .get(&key)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(|e| RuntimeError::Declare {
                what: "liveliness query",
                reason: e.to_string(),
                key: key.clone(),
            })?;
        if replies.iter().any(|reply| reply.result().is_ok()) {
            return Ok(true);
        }
        if wall_clock_ns() >= deadline {
            return Ok(false);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Set to stop a live driver or recorder (from a signal handler, a timer, a test).
#[derive(Clone, Debug, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag that is not set.
    pub fn new() -> Self {
        Self::default()
    }
    /// Asks to stop.
    pub fn stop(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    /// Whether a stop was asked.
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
    /// The shared flag, for `signal_hook::flag::register`.
    pub fn inner(&self) -> Arc<AtomicBool> {
        self.0.clone()
    }
}

/// What a live run did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LiveStats {
    /// Messages delivered to components.
    pub received: u64,
    /// Messages published.
    pub published: u64,
    /// Inputs dropped because their envelope did not decode.
    pub malformed: u64,
    /// Camera frames dropped on arrival because the component was behind.
    pub dropped_frames: u64,
    /// Errors components reported (an input they refused, a failed publish), in all.
    pub error_count: u64,
    /// The first [`KEPT_ERRORS`](crate::KEPT_ERRORS) of those errors: a flood of bad inputs grows a count, not
    /// memory.
    pub errors: Vec<ComponentError>,
    warnings: Warnings,
}

/// Warning lines printed per second at most; the rest are counted and said in one line.
const WARNINGS_PER_SECOND: u32 = 5;

/// The rate limit on warnings (`tracing`, target `deixis`; the CLI's agents log them on
/// stderr): a flood of bad inputs must not become a flood of log lines, which would slow the
/// agent more than the inputs do.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
struct Warnings {
    window_start_ns: u64,
    printed: u32,
    suppressed: u64,
}

impl Warnings {
    fn warn(&mut self, line: impl FnOnce() -> String) {
        let now = wall_clock_ns();
        if now.saturating_sub(self.window_start_ns) >= 1_000_000_000 {
            self.flush();
            self.window_start_ns = now;
            self.printed = 0;
        }
        if self.printed < WARNINGS_PER_SECOND {
            tracing::warn!(target: "deixis", "{}", line());
            self.printed += 1;
        } else {
            self.suppressed += 1;
        }
    }

    fn flush(&mut self) {
        if self.suppressed > 0 {
            tracing::warn!(
                target: "deixis",
                "{} more warnings in the last second were not shown",
                self.suppressed
            );
            self.suppressed = 0;
        }
    }
}

impl LiveStats {
    /// A component error: counted, kept while there are fewer than [`KEPT_ERRORS`](crate::KEPT_ERRORS), said in
    /// a rate-limited warning.
    fn report(&mut self, error: ComponentError) {
        self.error_count += 1;
        self.warnings.warn(|| error.to_string());
        if self.errors.len() < crate::KEPT_ERRORS {
            self.errors.push(error);
        }
    }
}

/// Runs components on a zenoh session in one event loop thread.
pub struct LiveDriver {
    session: zenoh::Session,
    study: String,
    session_name: String,
    components: Vec<Box<dyn Component>>,
    seed: u64,
}

enum LiveInput {
    /// A message from the bus for a component.
    Message {
        component: usize,
        stream: String,
        payload: Vec<u8>,
    },
    /// A component's offloaded job finished: publish its result and hand it back.
    Answer {
        component: usize,
        cause: Option<deixis_schemas::EventId>,
        finished: Finished,
    },
}

/// Each component's worker thread for offloaded jobs, started when it first offloads one.
/// Jobs run in order; a job still running when the driver stops is abandoned (its thread ends
/// with it, its result unpublished).
struct Workers {
    queues: BTreeMap<usize, Sender<Offload>>,
    answers: Sender<LiveInput>,
    /// Jobs dispatched whose answers have not come back.
    pending: usize,
}

impl Workers {
    fn dispatch(&mut self, component: usize, offloads: &mut Vec<Offload>) {
        for offload in offloads.drain(..) {
            let answers = self.answers.clone();
            let queue = self.queues.entry(component).or_insert_with(|| {
                let (tx, rx) = channel::<Offload>();
                std::thread::spawn(move || {
                    for Offload { cause, job } in rx {
                        let finished = job();
                        if answers
                            .send(LiveInput::Answer {
                                component,
                                cause,
                                finished,
                            })
                            .is_err()
                        {
                            return;
                        }
                    }
                });
                tx
            });
            // A worker only ends when the driver has: nothing is lost that anyone would get.
            let _ = queue.send(offload);
            self.pending += 1;
        }
    }
}

impl LiveDriver {
    /// A driver publishing under `deixis/<study>/<session>/`.
    pub fn new(
        session: zenoh::Session,
        study: &str,
        session_name: &str,
        seed: u64,
    ) -> Result<Self, RuntimeError> {
        Key::session_wildcard(study, session_name)?;
        Ok(Self {
            session,
            study: study.into(),
            session_name: session_name.into(),
            components: Vec::new(),
            seed,
        })
    }

    /// Adds a component.
    pub fn add(&mut self, component: Box<dyn Component>) {
        self.components.push(component);
    }

    /// Runs until `stop` is set, `duration` passes, or every component is finished.
    pub fn run(
        mut self,
        stop: &StopFlag,
        duration: Option<Duration>,
    ) -> Result<LiveStats, RuntimeError> {
        // Zenoh's callbacks never wait for this loop: a component that is slow for a while (a
        // recogniser, a planner) must not hold up the bus behind it. Camera frames beyond
        // MAX_QUEUED_FRAMES are dropped (counted); every other input is queued.
        let (tx, rx) = channel::<LiveInput>();
        let queued_frames = Arc::new(AtomicUsize::new(0));
        let dropped_frames = Arc::new(AtomicUsize::new(0));
        let mut subscribers = Vec::new();
        for (index, component) in self.components.iter().enumerate() {
            for pattern in component.subscriptions() {
                let key = deixis_schemas::Key::topic(&self.study, &self.session_name, &pattern);
                let tx = tx.clone();
                let (queued, dropped) = (queued_frames.clone(), dropped_frames.clone());
                let subscriber = self
                    .session
                    .declare_subscriber(&key)
                    .callback(move |sample| {
                        let Ok(parsed) = Key::parse(sample.key_expr().as_str()) else {
                            return;
                        };
                        if is_frame(&parsed.stream) {
                            if queued.load(Ordering::Relaxed) >= MAX_QUEUED_FRAMES {
                                dropped.fetch_add(1, Ordering::Relaxed);
                                return;
                            }
                            queued.fetch_add(1, Ordering::Relaxed);
                        }
                        let payload = sample.payload().to_bytes().into_owned();
                        // The loop may have ended; then the input is not wanted.
                        let _ = tx.send(LiveInput::Message {
                            component: index,
                            stream: parsed.stream,
                            payload,
                        });
                    })
                    .wait()
                    .map_err(|e| RuntimeError::Declare {
                        what: "subscriber",
                        reason: e.to_string(),
                        key: key.clone(),
                    })?;
                subscribers.push(subscriber);
            }
        }
        // Late joiners: what was published once before this process started.
        for (index, component) in self.components.iter().enumerate() {
            for pattern in component.subscriptions() {
                if !is_latched(&pattern) {
                    continue;
                }
                let key = deixis_schemas::Key::topic(&self.study, &self.session_name, &pattern);
                let Ok(replies) = self
                    .session
                    .get(&key)
                    .timeout(Duration::from_millis(500))
                    .wait()
                else {
                    continue;
                };
                if let Ok(reply) = replies.recv() {
                    if let Ok(sample) = reply.result() {
                        let _ = tx.send(LiveInput::Message {
                            component: index,
                            stream: pattern.clone(),
                            payload: sample.payload().to_bytes().into_owned(),
                        });
                    }
                }
            }
        }
        let mut workers = Workers {
            queues: BTreeMap::new(),
            answers: tx,
            pending: 0,
        };

        let mut states: Vec<PublisherState> = self
            .components
            .iter()
            .map(|c| PublisherState::new(c.as_ref(), component_rng(self.seed, c.id()), false))
            .collect();
        let mut publishers = Publishers::default();
        let mut timers: BinaryHeap<Reverse<(u64, usize, u64, u64)>> = BinaryHeap::new();
        let mut timer_seq = 0_u64;
        let mut stats = LiveStats::default();
        let end_ns = duration.map(|d| wall_clock_ns() + d.as_nanos() as u64);

        let mut outputs = Vec::new();
        for (index, (component, state)) in self
            .components
            .iter_mut()
            .zip(states.iter_mut())
            .enumerate()
        {
            let mut new_timers = Vec::new();
            let mut offloads = Vec::new();
            let mut ctx = Context {
                now_ns: wall_clock_ns(),
                state,
                out: &mut outputs,
                timers: &mut new_timers,
                cause: None,
                offloads: &mut offloads,
            };
            if let Err(e) = component.start(&mut ctx) {
                stats.report(e);
            }
            workers.dispatch(index, &mut offloads);
            for (at, token) in new_timers {
                timers.push(Reverse((at, index, timer_seq, token)));
                timer_seq += 1;
            }
        }
        self.flush(&mut outputs, &mut publishers, &mut stats)?;

        loop {
            let now = wall_clock_ns();
            if stop.is_set()
                || end_ns.is_some_and(|end| now >= end)
                || self.components.iter().all(|c| c.finished())
            {
                break;
            }
            let next_timer = timers.peek().map(|Reverse((at, ..))| *at);
            let wait_ns = next_timer
                .map_or(50_000_000, |at| at.saturating_sub(now))
                .min(50_000_000);
            let mut new_timers = Vec::new();
            let mut offloads = Vec::new();
            let index;
            if wait_ns == 0 {
                let Some(Reverse((_, component, _, token))) = timers.pop() else {
                    continue;
                };
                index = component;
                let mut ctx = Context {
                    now_ns: now,
                    state: &mut states[index],
                    out: &mut outputs,
                    timers: &mut new_timers,
                    cause: None,
                    offloads: &mut offloads,
                };
                if let Err(e) = self.components[index].on_timer(token, &mut ctx) {
                    stats.report(e);
                }
            } else {
                match rx.recv_timeout(Duration::from_nanos(wait_ns)) {
                    Ok(LiveInput::Answer {
                        component,
                        cause,
                        finished,
                    }) => {
                        index = component;
                        workers.pending -= 1;
                        let first = outputs.len();
                        let published = finished(&mut Context {
                            now_ns: wall_clock_ns(),
                            state: &mut states[index],
                            out: &mut outputs,
                            timers: &mut new_timers,
                            cause,
                            offloads: &mut offloads,
                        });
                        if let Err(reason) = published {
                            let id = states[index].source.clone();
                            stats.report(ComponentError::new(&id, reason));
                        }
                        let answers: Vec<Outgoing> = outputs[first..].to_vec();
                        for answer in answers {
                            let Ok(input) = Incoming::from_payload(&answer.stream, answer.payload)
                            else {
                                continue;
                            };
                            let mut ctx = Context {
                                now_ns: wall_clock_ns(),
                                state: &mut states[index],
                                out: &mut outputs,
                                timers: &mut new_timers,
                                cause: Some(input.envelope.id()),
                                offloads: &mut offloads,
                            };
                            if let Err(e) = self.components[index].on_answer(&input, &mut ctx) {
                                stats.report(e);
                            }
                        }
                    }
                    Ok(LiveInput::Message {
                        component,
                        stream,
                        payload,
                    }) => {
                        index = component;
                        if is_frame(&stream) {
                            queued_frames.fetch_sub(1, Ordering::Relaxed);
                        }
                        let incoming = match Incoming::from_payload(&stream, payload) {
                            Ok(incoming) => incoming,
                            Err(e) => {
                                stats.malformed += 1;
                                let source = &states[index].source;
                                stats.warnings.warn(|| {
                                    format!("{source}: dropped an input on `{stream}` that is not an event: {e}")
                                });
                                continue;
                            }
                        };
                        if incoming.envelope.source == states[index].source {
                            continue;
                        }
                        stats.received += 1;
                        let mut ctx = Context {
                            now_ns: wall_clock_ns(),
                            state: &mut states[index],
                            out: &mut outputs,
                            timers: &mut new_timers,
                            cause: Some(incoming.envelope.id()),
                            offloads: &mut offloads,
                        };
                        if let Err(e) = self.components[index].handle(&incoming, &mut ctx) {
                            stats.report(e);
                        }
                    }
                    // Nothing can arrive any more: no subscriptions, timers or jobs.
                    Err(RecvTimeoutError::Timeout)
                        if subscribers.is_empty() && timers.is_empty() && workers.pending == 0 =>
                    {
                        break
                    }
                    Err(RecvTimeoutError::Timeout) => continue,
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            }
            for (at, token) in new_timers {
                timers.push(Reverse((at, index, timer_seq, token)));
                timer_seq += 1;
            }
            workers.dispatch(index, &mut offloads);
            self.flush(&mut outputs, &mut publishers, &mut stats)?;
        }
        drop(subscribers);
        drop(publishers);
        stats.dropped_frames = dropped_frames.load(Ordering::Relaxed) as u64;
        stats.warnings.flush();
        Ok(stats)
    }

    fn flush(
        &self,
        outputs: &mut Vec<Outgoing>,
        publishers: &mut Publishers,
        stats: &mut LiveStats,
    ) -> Result<(), RuntimeError> {
        for message in outputs.drain(..) {
            let key = deixis_schemas::Key::topic(&self.study, &self.session_name, &message.stream);
            publishers.put(&self.session, &key, &message.stream, message.payload)?;
            stats.published += 1;
        }
        Ok(())
    }
}

/// Publishers that put each stream the way the table of streams says: its congestion and
/// priority, and a latched stream's latest message served to late joiners. The live driver
/// and `deixis play` publish through it.
#[derive(Default)]
pub struct Publishers {
    declared: BTreeMap<String, zenoh::pubsub::Publisher<'static>>,
    latched: Latched,
}

impl Publishers {
    /// Puts `payload` on `key`, whose session-relative stream is `stream`, encoded as its kind
    /// is (JSON, or protobuf for a camera frame); a stream the table does not know (another
    /// writer's topic) goes with zenoh's default encoding, blocks, at data priority, unlatched.
    pub fn put(
        &mut self,
        session: &zenoh::Session,
        key: &str,
        stream: &str,
        payload: Vec<u8>,
    ) -> Result<(), RuntimeError> {
        if is_latched(stream) {
            self.latched.keep(session, key, &payload)?;
        }
        let failed = |e: zenoh::Error| RuntimeError::Declare {
            what: "publisher",
            reason: e.to_string(),
            key: key.to_string(),
        };
        if !self.declared.contains_key(key) {
            let publisher = session
                .declare_publisher(key.to_string())
                .congestion_control(congestion(stream))
                .priority(priority(stream))
                .encoding(encoding_of(stream))
                .wait()
                .map_err(failed)?;
            self.declared.insert(key.to_string(), publisher);
        }
        if let Some(publisher) = self.declared.get(key) {
            // A frame in its JSON form (played from a recording made before protobuf frames)
            // says so.
            let json = payload.first() == Some(&b'{');
            let put = publisher.put(payload);
            let put = if json {
                put.encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            } else {
                put
            };
            put.wait().map_err(failed)?;
        }
        Ok(())
    }
}

/// Camera frames an agent may have waiting before newer ones are dropped on arrival.
const MAX_QUEUED_FRAMES: usize = 64;

fn is_frame(stream: &str) -> bool {
    deixis_schemas::EventKind::of_stream(stream).is_some_and(deixis_schemas::EventKind::is_image)
}

/// Whether the table of streams latches a stream (its latest message served to late
/// joiners).
fn is_latched(stream: &str) -> bool {
    deixis_schemas::stream::spec_of(stream).is_some_and(|s| s.latched)
}

/// The table's congestion: camera frames are dropped when the network or a subscriber cannot
/// keep up (the recorder's sequence-gap count records each one); every other stream blocks,
/// so a command, a result or a plan is never lost and never waits behind a frame that is.
/// A stream the table does not know blocks.
pub(crate) fn congestion(stream: &str) -> CongestionControl {
    match deixis_schemas::stream::spec_of(stream).map(|s| s.congestion) {
        Some(deixis_schemas::Congestion::Drop) => CongestionControl::Drop,
        _ => CongestionControl::Block,
    }
}

/// The table's priority: zenoh keeps a queue per priority, so a robot command or result never
/// waits behind frames. Everything else shares one priority, so a camera's hands never
/// overtake its depth image (the hand agent lifts each frame's landmarks through that
/// frame's depth).
pub(crate) fn priority(stream: &str) -> zenoh::qos::Priority {
    use zenoh::qos::Priority;
    match deixis_schemas::stream::spec_of(stream).map(|s| s.priority) {
        Some(deixis_schemas::Priority::RealTime) => Priority::RealTime,
        _ => Priority::Data,
    }
}

/// The zenoh encoding of a stream's payloads: protobuf for camera frames, JSON for every other
/// event, zenoh's default for a stream the table does not know.
pub(crate) fn encoding_of(stream: &str) -> zenoh::bytes::Encoding {
    use zenoh::bytes::Encoding;
    match deixis_schemas::stream::spec_of(stream) {
        Some(spec) if spec.kind.is_protobuf() => Encoding::APPLICATION_PROTOBUF,
        Some(_) => Encoding::APPLICATION_JSON,
        None => Encoding::default(),
    }
}

/// One latched stream's latest payload, shared with its queryable's callback.
type LatestPayload = Arc<std::sync::Mutex<Vec<u8>>>;

/// The latest message of each latched stream this driver published, served to late joiners.
#[derive(Default)]
struct Latched {
    served: BTreeMap<String, (LatestPayload, zenoh::query::Queryable<()>)>,
}

impl Latched {
    fn keep(
        &mut self,
        session: &zenoh::Session,
        key: &str,
        payload: &[u8],
    ) -> Result<(), RuntimeError> {
        if let Some((latest, _)) = self.served.get(key) {
            if let Ok(mut latest) = latest.lock() {
                latest.clear();
                latest.extend_from_slice(payload);
            }
            return Ok(());
        }
        let latest = Arc::new(std::sync::Mutex::new(payload.to_vec()));
        let served = latest.clone();
        let reply_key = key.to_string();
        let queryable = session
            .declare_queryable(key)
            .callback(move |query| {
                let bytes = served.lock().map(|b| b.clone()).unwrap_or_default();
                let _ = query.reply(&reply_key, bytes).wait();
            })
            .wait()
            .map_err(|e| RuntimeError::Declare {
                what: "queryable",
                reason: e.to_string(),
                key: key.to_string(),
            })?;
        self.served.insert(key.to_string(), (latest, queryable));
        Ok(())
    }
}
