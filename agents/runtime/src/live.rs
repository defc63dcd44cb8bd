//! The live driver: components on Zenoh, on the real clock.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use deixis_schemas::Key;
use zenoh::qos::CongestionControl;
use zenoh::Wait as _;

use crate::component::PublisherState;
use crate::{
    component_rng, BusConfig, Component, ComponentError, Context, Incoming, Outgoing, RuntimeError,
};

/// Unix time in ns: the live clock.
pub fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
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
    let key = format!("deixis/@{role}/{}", session.zid());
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
    let key = format!("deixis/@{role}/*");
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
    /// Errors components reported.
    pub errors: Vec<ComponentError>,
}

/// Runs components on a zenoh session in one event loop thread.
pub struct LiveDriver {
    session: zenoh::Session,
    study: String,
    session_name: String,
    components: Vec<Box<dyn Component>>,
    seed: u64,
}

struct LiveInput {
    component: usize,
    stream: String,
    payload: Vec<u8>,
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
        let (tx, rx) = sync_channel::<LiveInput>(1024);
        let mut subscribers = Vec::new();
        for (index, component) in self.components.iter().enumerate() {
            for pattern in component.subscriptions() {
                let key = format!("deixis/{}/{}/{pattern}", self.study, self.session_name);
                let tx = tx.clone();
                let subscriber = self
                    .session
                    .declare_subscriber(&key)
                    .callback(move |sample| {
                        let Ok(parsed) = Key::parse(sample.key_expr().as_str()) else {
                            return;
                        };
                        let payload = sample.payload().to_bytes().into_owned();
                        // The loop may have ended; then the input is not wanted.
                        let _ = tx.send(LiveInput {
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
        drop(tx);

        let mut states: Vec<PublisherState> = self
            .components
            .iter()
            .map(|c| PublisherState::new(c.as_ref(), component_rng(self.seed, c.id())))
            .collect();
        let mut publishers = BTreeMap::new();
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
            let mut ctx = Context {
                now_ns: wall_clock_ns(),
                state,
                out: &mut outputs,
                timers: &mut new_timers,
                cause: None,
            };
            if let Err(e) = component.start(&mut ctx) {
                report(&mut stats, e);
            }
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
                };
                if let Err(e) = self.components[index].on_timer(token, &mut ctx) {
                    report(&mut stats, e);
                }
            } else {
                match rx.recv_timeout(Duration::from_nanos(wait_ns)) {
                    Ok(input) => {
                        index = input.component;
                        let Ok(incoming) = Incoming::from_payload(&input.stream, input.payload)
                        else {
                            stats.malformed += 1;
                            continue;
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
                        };
                        if let Err(e) = self.components[index].handle(&incoming, &mut ctx) {
                            report(&mut stats, e);
                        }
                    }
                    Err(RecvTimeoutError::Timeout) => continue,
                    Err(RecvTimeoutError::Disconnected) => {
                        if timers.is_empty() {
                            break;
                        }
                        continue;
                    }
                }
            }
            for (at, token) in new_timers {
                timers.push(Reverse((at, index, timer_seq, token)));
                timer_seq += 1;
            }
            self.flush(&mut outputs, &mut publishers, &mut stats)?;
        }
        drop(subscribers);
        Ok(stats)
    }

    fn flush(
        &self,
        outputs: &mut Vec<Outgoing>,
        publishers: &mut BTreeMap<String, zenoh::pubsub::Publisher<'static>>,
        stats: &mut LiveStats,
    ) -> Result<(), RuntimeError> {
        for message in outputs.drain(..) {
            let key = format!(
                "deixis/{}/{}/{}",
                self.study, self.session_name, message.stream
            );
            if !publishers.contains_key(&key) {
                let publisher = self
                    .session
                    .declare_publisher(key.clone())
                    .congestion_control(CongestionControl::Block)
                    .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                    .wait()
                    .map_err(|e| RuntimeError::Declare {
                        what: "publisher",
                        reason: e.to_string(),
                        key: key.clone(),
                    })?;
                publishers.insert(key.clone(), publisher);
            }
            if let Some(publisher) = publishers.get(&key) {
                publisher
                    .put(message.payload)
                    .wait()
                    .map_err(|e| RuntimeError::Declare {
                        what: "publisher",
                        reason: e.to_string(),
                        key,
                    })?;
                stats.published += 1;
            }
        }
        Ok(())
    }
}

fn report(stats: &mut LiveStats, error: ComponentError) {
    eprintln!("warning: {error}");
    stats.errors.push(error);
}
