//! The deterministic driver: one thread, a virtual clock, a total order of events.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use deixis_schemas::key;

use crate::component::PublisherState;
use crate::{component_rng, Component, ComponentError, Context, Incoming, Outgoing};

/// Something the simulation could not do.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimError {
    /// A recorded payload has no readable envelope.
    #[error("recorded message on `{stream}` at {at_ns} ns has no readable envelope: {reason}")]
    BadInput {
        /// Stream.
        stream: String,
        /// Time.
        at_ns: u64,
        /// Why.
        reason: String,
    },
    /// Two components share an id.
    #[error("two components are called `{0}`")]
    DuplicateId(String),
}

#[derive(Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Work {
    /// Deliver a message to subscribers (the index of its publisher, if a component).
    Message {
        publisher: Option<usize>,
        payload: Vec<u8>,
    },
    /// Fire a component's timer.
    Timer { component: usize, token: u64 },
}

/// The total order: time, then source, then stream, then sequence.
#[derive(Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Scheduled {
    at_ns: u64,
    source: String,
    stream: String,
    seq: u64,
    work: Work,
}

/// Errors a run keeps ([`SimDriver::errors`], `LiveStats::errors`); the rest are counted, so a
/// flood of bad inputs grows a count, not memory.
pub const KEPT_ERRORS: usize = 32;

/// Runs components on a virtual clock, in a total order, reproducibly.
pub struct SimDriver {
    components: Vec<Box<dyn Component>>,
    states: Vec<PublisherState>,
    timer_seq: Vec<u64>,
    queue: BinaryHeap<Reverse<Scheduled>>,
    now_ns: u64,
    seed: u64,
    started: bool,
    /// The first [`KEPT_ERRORS`] errors components reported.
    errors: Vec<ComponentError>,
    /// Errors components reported, in all.
    error_count: u64,
    /// Each component's subscriptions, read once when it is added.
    subscriptions: Vec<Vec<String>>,
}

impl SimDriver {
    /// A driver whose clock starts at `start_ns`, with RNGs derived from `seed`.
    pub fn new(seed: u64, start_ns: u64) -> Self {
        Self {
            components: Vec::new(),
            states: Vec::new(),
            timer_seq: Vec::new(),
            queue: BinaryHeap::new(),
            now_ns: start_ns,
            seed,
            started: false,
            errors: Vec::new(),
            error_count: 0,
            subscriptions: Vec::new(),
        }
    }

    /// Adds a component; ids must be unique.
    pub fn add(&mut self, component: Box<dyn Component>) -> Result<(), SimError> {
        if self.components.iter().any(|c| c.id() == component.id()) {
            return Err(SimError::DuplicateId(component.id().to_string()));
        }
        self.states.push(PublisherState::new(
            component.as_ref(),
            component_rng(self.seed, component.id()),
            true,
        ));
        self.timer_seq.push(0);
        self.subscriptions.push(component.subscriptions());
        self.components.push(component);
        Ok(())
    }

    /// Schedules a recorded message for delivery at `at_ns`.
    pub fn inject(&mut self, stream: &str, payload: Vec<u8>, at_ns: u64) -> Result<(), SimError> {
        if !self.wanted(stream) {
            // No component subscribes: delivering it would change nothing.
            return Ok(());
        }
        let envelope =
            deixis_schemas::decode_envelope(&payload).map_err(|e| SimError::BadInput {
                stream: stream.to_string(),
                at_ns,
                reason: e.to_string(),
            })?;
        self.queue.push(Reverse(Scheduled {
            at_ns,
            source: envelope.source,
            stream: stream.to_string(),
            seq: envelope.seq,
            work: Work::Message {
                publisher: None,
                payload,
            },
        }));
        Ok(())
    }

    /// Whether any component subscribes to `stream` (a caller can skip copying a message
    /// nobody reads).
    pub fn wanted(&self, stream: &str) -> bool {
        self.subscriptions
            .iter()
            .any(|subs| subs.iter().any(|pattern| key::matches(pattern, stream)))
    }

    /// The virtual time now.
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }

    /// The first [`KEPT_ERRORS`] errors components reported, in order.
    pub fn errors(&self) -> &[ComponentError] {
        &self.errors
    }

    /// How many errors components reported, in all.
    pub fn error_count(&self) -> u64 {
        self.error_count
    }

    fn report(&mut self, error: ComponentError) {
        self.error_count += 1;
        if self.errors.len() < KEPT_ERRORS {
            self.errors.push(error);
        }
    }

    /// Whether the component with this id says it is finished (false when there is none).
    pub fn finished(&self, id: &str) -> bool {
        self.components.iter().any(|c| c.id() == id && c.finished())
    }

    /// Whether nothing is queued.
    pub fn idle(&self) -> bool {
        self.queue.is_empty()
    }

    /// Runs until the queue is empty or the next event is after `end_ns`; hands every
    /// published message to `sink` in the order it was published.
    pub fn run_until(&mut self, end_ns: u64, sink: &mut dyn FnMut(&Outgoing)) {
        if !self.started {
            self.started = true;
            for index in 0..self.components.len() {
                self.call(index, None, sink, |c, ctx| c.start(ctx));
            }
        }
        while let Some(Reverse(next)) = self.queue.peek() {
            if next.at_ns > end_ns {
                break;
            }
            let Some(Reverse(item)) = self.queue.pop() else {
                break;
            };
            self.now_ns = self.now_ns.max(item.at_ns);
            match item.work {
                Work::Timer { component, token } => {
                    self.call(component, None, sink, |c, ctx| c.on_timer(token, ctx));
                }
                Work::Message { publisher, payload } => {
                    let Ok(input) = Incoming::from_payload(&item.stream, payload) else {
                        continue;
                    };
                    for index in 0..self.components.len() {
                        let wants = Some(index) != publisher
                            && self.subscriptions[index]
                                .iter()
                                .any(|pattern| key::matches(pattern, &input.stream));
                        if wants {
                            let cause = Some(input.envelope.id());
                            self.call(index, cause, sink, |c, ctx| c.handle(&input, ctx));
                        }
                    }
                }
            }
        }
    }

    fn call(
        &mut self,
        index: usize,
        cause: Option<deixis_schemas::EventId>,
        sink: &mut dyn FnMut(&Outgoing),
        f: impl FnOnce(&mut dyn Component, &mut Context<'_>) -> Result<(), ComponentError>,
    ) {
        let mut out = Vec::new();
        let mut timers = Vec::new();
        let mut offloads = Vec::new();
        let mut ctx = Context {
            now_ns: self.now_ns,
            state: &mut self.states[index],
            out: &mut out,
            timers: &mut timers,
            cause,
            offloads: &mut offloads,
        };
        if let Err(error) = f(self.components[index].as_mut(), &mut ctx) {
            self.report(error);
        }
        // Offloaded jobs run now, in the order they were asked for, at the same virtual time;
        // each result is published, then handed to its component (which may offload more).
        while !offloads.is_empty() {
            let offload = offloads.remove(0);
            let finished = (offload.job)();
            let first = out.len();
            let published = finished(&mut Context {
                now_ns: self.now_ns,
                state: &mut self.states[index],
                out: &mut out,
                timers: &mut timers,
                cause: offload.cause,
                offloads: &mut offloads,
            });
            if let Err(reason) = published {
                let id = self.states[index].source.clone();
                self.report(ComponentError::new(&id, reason));
            }
            let answers: Vec<Outgoing> = out[first..].to_vec();
            for answer in answers {
                let Ok(input) = Incoming::from_payload(&answer.stream, answer.payload) else {
                    continue;
                };
                let mut ctx = Context {
                    now_ns: self.now_ns,
                    state: &mut self.states[index],
                    out: &mut out,
                    timers: &mut timers,
                    cause: Some(input.envelope.id()),
                    offloads: &mut offloads,
                };
                if let Err(error) = self.components[index].on_answer(&input, &mut ctx) {
                    self.report(error);
                }
            }
        }
        let source = self.states[index].source.clone();
        for (at_ns, token) in timers {
            let seq = self.timer_seq[index];
            self.timer_seq[index] += 1;
            self.queue.push(Reverse(Scheduled {
                at_ns,
                source: source.clone(),
                stream: String::new(),
                seq,
                work: Work::Timer {
                    component: index,
                    token,
                },
            }));
        }
        for message in out {
            sink(&message);
            // A message no other component subscribes to changes nothing: it is not queued
            // (nor decoded again), which keeps big camera frames cheap.
            let wanted = self.subscriptions.iter().enumerate().any(|(i, subs)| {
                i != index
                    && subs
                        .iter()
                        .any(|pattern| key::matches(pattern, &message.stream))
            });
            if !wanted {
                continue;
            }
            self.queue.push(Reverse(Scheduled {
                at_ns: message.stamp_ns,
                source: source.clone(),
                stream: message.stream,
                seq: message.id.seq,
                work: Work::Message {
                    publisher: Some(index),
                    payload: message.payload,
                },
            }));
        }
    }
}

#[cfg(test)]
mod tests {
    use deixis_schemas::{streams, Envelope, RobotSay, SayKind};
    use rand::Rng;

    use super::*;

    /// Says a random number every 10 ms, three times.
    struct Talker {
        left: u32,
    }

    impl Component for Talker {
        fn id(&self) -> &'static str {
            "talker"
        }
        fn build(&self) -> String {
            "talker/1".into()
        }
        fn subscriptions(&self) -> Vec<String> {
            Vec::new()
        }
        fn start(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
            ctx.set_timer(ctx.now_ns() + 10_000_000, 0);
            Ok(())
        }
        fn handle(&mut self, _: &Incoming, _: &mut Context<'_>) -> Result<(), ComponentError> {
            Ok(())
        }
        fn on_timer(&mut self, _: u64, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
            let n: u32 = ctx.rng().gen_range(0..1000);
            ctx.publish(
                streams::ROBOT_SAY,
                RobotSay {
                    envelope: Envelope::default(),
                    text: n.to_string(),
                    kind: SayKind::Statement,
                },
            );
            self.left -= 1;
            if self.left > 0 {
                ctx.set_timer(ctx.now_ns() + 10_000_000, 0);
            }
            Ok(())
        }
        fn finished(&self) -> bool {
            self.left == 0
        }
    }

    /// Echoes every robot/say as a question, one ms later.
    struct Echo;

    impl Component for Echo {
        fn id(&self) -> &'static str {
            "echo"
        }
        fn build(&self) -> String {
            "echo/1".into()
        }
        fn subscriptions(&self) -> Vec<String> {
            vec!["robot/*".into()]
        }
        fn handle(
            &mut self,
            input: &Incoming,
            ctx: &mut Context<'_>,
        ) -> Result<(), ComponentError> {
            let say: RobotSay = input
                .decode()
                .map_err(|e| ComponentError::new("echo", e.to_string()))?;
            if say.kind == SayKind::Statement {
                ctx.publish(
                    streams::ROBOT_SAY,
                    RobotSay {
                        envelope: Envelope::default(),
                        text: say.text,
                        kind: SayKind::Question,
                    },
                );
            }
            Ok(())
        }
    }

    fn run(seed: u64) -> Vec<Outgoing> {
        let mut sim = SimDriver::new(seed, 1_000);
        sim.add(Box::new(Talker { left: 3 })).unwrap();
        sim.add(Box::new(Echo)).unwrap();
        let mut log = Vec::new();
        sim.run_until(u64::MAX, &mut |m| log.push(m.clone()));
        assert!(sim.errors().is_empty());
        log
    }

    #[test]
    fn same_seed_same_bytes() {
        let a = run(7);
        assert_eq!(a.len(), 6);
        assert_eq!(a, run(7));
        assert_ne!(a, run(8));
    }

    #[test]
    fn causes_and_sequences() {
        let log = run(1);
        let say: RobotSay = deixis_schemas::decode(&log[1].payload).unwrap();
        assert_eq!(say.kind, SayKind::Question);
        assert_eq!(say.envelope.causes, vec![log[0].id.clone()]);
        assert_eq!(say.envelope.stamp_ns, 10_001_000);
        let talker_seqs: Vec<u64> = log
            .iter()
            .filter(|m| m.id.source == "talker")
            .map(|m| m.id.seq)
            .collect();
        assert_eq!(talker_seqs, vec![0, 1, 2]);
    }

    /// Offloads a say for each robot/say statement it hears and counts the answers.
    struct Offloader {
        answers: u32,
    }

    impl Component for Offloader {
        fn id(&self) -> &'static str {
            "offloader"
        }
        fn build(&self) -> String {
            "offloader/1".into()
        }
        fn subscriptions(&self) -> Vec<String> {
            vec![streams::ROBOT_SAY.subscription()]
        }
        fn handle(
            &mut self,
            input: &Incoming,
            ctx: &mut Context<'_>,
        ) -> Result<(), ComponentError> {
            let text = input
                .decode::<RobotSay>()
                .map(|s| s.text)
                .unwrap_or_default();
            ctx.offload(
                deixis_schemas::Topic::<RobotSay>::unlisted("plan/say"),
                move || {
                    if text == "fail" {
                        return Err("the job failed".into());
                    }
                    Ok(Some(RobotSay {
                        envelope: Envelope::default(),
                        text: format!("heard {text}"),
                        kind: SayKind::Statement,
                    }))
                },
            );
            Ok(())
        }
        fn on_answer(
            &mut self,
            answer: &Incoming,
            _ctx: &mut Context<'_>,
        ) -> Result<(), ComponentError> {
            assert_eq!(answer.stream, "plan/say");
            self.answers += 1;
            Ok(())
        }
    }

    #[test]
    fn offloaded_jobs_answer_at_the_same_virtual_time_caused_by_their_input() {
        let mut sim = SimDriver::new(3, 1_000);
        sim.add(Box::new(Talker { left: 3 })).unwrap();
        sim.add(Box::new(Offloader { answers: 0 })).unwrap();
        let mut log = Vec::new();
        sim.run_until(u64::MAX, &mut |m| log.push(m.clone()));
        assert!(sim.errors().is_empty(), "{:?}", sim.errors());
        let answers: Vec<&Outgoing> = log.iter().filter(|m| m.stream == "plan/say").collect();
        assert_eq!(answers.len(), 3);
        for (said, answer) in log.iter().filter(|m| m.stream == "robot/say").zip(&answers) {
            let event: RobotSay = deixis_schemas::decode(&answer.payload).unwrap();
            assert_eq!(event.envelope.causes, vec![said.id.clone()]);
            assert_eq!(answer.stamp_ns, said.stamp_ns);
        }
    }

    #[test]
    fn a_failed_offloaded_job_is_the_components_error() {
        let mut sim = SimDriver::new(0, 0);
        sim.add(Box::new(Offloader { answers: 0 })).unwrap();
        let say = RobotSay {
            envelope: Envelope {
                source: "x".into(),
                stream: streams::ROBOT_SAY.subscription(),
                ..Envelope::default()
            },
            text: "fail".into(),
            kind: SayKind::Statement,
        };
        sim.inject("robot/say", deixis_schemas::encode(&say), 5)
            .unwrap();
        let mut log = Vec::new();
        sim.run_until(u64::MAX, &mut |m| log.push(m.clone()));
        assert!(log.is_empty());
        assert_eq!(
            sim.errors(),
            &[ComponentError::new("offloader", "the job failed")]
        );
    }

    #[test]
    fn duplicate_ids_are_refused() {
        let mut sim = SimDriver::new(0, 0);
        sim.add(Box::new(Echo)).unwrap();
        assert_eq!(
            sim.add(Box::new(Echo)),
            Err(SimError::DuplicateId("echo".into()))
        );
    }
}
