//! Regression test for issue 16: a component that is slow for a while holds up no publisher.
//! Zenoh delivers to a local subscriber from inside the publisher's `put`, so a callback that
//! waited for the driver's event loop (a bounded channel, as before) blocked the publisher.

// A test of live behaviour: wall-clock sleeps and deadlines, nothing recorded from them.
#![allow(clippy::disallowed_methods)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use deixis_runtime::{
    BusConfig, Component, ComponentError, Context, Incoming, LiveDriver, StopFlag,
};
use deixis_schemas::{Envelope, RobotState};
use zenoh::Wait as _;

/// Sleeps through its first input, as a planner waiting on an LLM does.
struct Slow {
    slept: Arc<AtomicBool>,
    seen: u64,
}

impl Component for Slow {
    fn id(&self) -> &'static str {
        "slow"
    }
    fn build(&self) -> String {
        "slow/0".into()
    }
    fn subscriptions(&self) -> Vec<String> {
        vec!["robot/state".into()]
    }
    fn handle(&mut self, _input: &Incoming, _ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        if self.seen == 0 {
            std::thread::sleep(Duration::from_secs(3));
            self.slept.store(true, Ordering::SeqCst);
        }
        self.seen += 1;
        Ok(())
    }
}

#[test]
fn a_component_asleep_in_its_handler_does_not_block_the_publishers() {
    let session = deixis_runtime::open_session(&BusConfig::default()).unwrap();
    let slept = Arc::new(AtomicBool::new(false));
    let mut driver = LiveDriver::new(session.clone(), "t", "s", 0).unwrap();
    driver.add(Box::new(Slow {
        slept: slept.clone(),
        seen: 0,
    }));
    let stop = StopFlag::new();
    let runner = {
        let stop = stop.clone();
        std::thread::spawn(move || driver.run(&stop, Some(Duration::from_secs(20))))
    };
    std::thread::sleep(Duration::from_millis(500));
    let publisher = session
        .declare_publisher("deixis/t/s/robot/state")
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .unwrap();
    let state = RobotState {
        envelope: Envelope {
            source: "panda".into(),
            stream: "robot/state".into(),
            ..Envelope::default()
        },
        joint_pos_rad: [0.0; 7],
        tcp_pos_base_m: [0.3, 0.0, 0.5],
        tcp_rot_base_xyzw: [0.0, 0.0, 0.0, 1.0],
        gripper_width_m: 0.08,
        held_object: None,
        active_command: None,
    };
    let payload = deixis_schemas::encode(&state);
    let started = Instant::now();
    // 3,000 states: 30 s of a 100 Hz robot, three times what a bounded queue of 1,024 held.
    for _ in 0..3000 {
        publisher.put(payload.clone()).wait().unwrap();
    }
    let took = started.elapsed();
    assert!(
        !slept.load(Ordering::SeqCst),
        "the publisher waited for the sleeping component ({took:?})"
    );
    while !slept.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(2));
    stop.stop();
    let stats = runner.join().unwrap().unwrap();
    assert_eq!(
        stats.received, 3000,
        "every queued input was handled after the sleep"
    );
}

/// Asks for slow work (3 s, as an LLM request) on its first input and counts what it handles
/// meanwhile; the work's answer comes back as an event.
struct Asker {
    seen: Arc<std::sync::atomic::AtomicU64>,
    seen_at_answer: Arc<std::sync::atomic::AtomicU64>,
}

impl Component for Asker {
    fn id(&self) -> &'static str {
        "asker"
    }
    fn build(&self) -> String {
        "asker/0".into()
    }
    fn subscriptions(&self) -> Vec<String> {
        vec!["robot/state".into()]
    }
    fn handle(&mut self, _input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        if self.seen.fetch_add(1, Ordering::SeqCst) == 0 {
            ctx.offload(deixis_schemas::streams::ROBOT_SAY, || {
                std::thread::sleep(Duration::from_secs(3));
                Ok(Some(deixis_schemas::RobotSay {
                    envelope: Envelope::default(),
                    text: "done".into(),
                    kind: deixis_schemas::SayKind::Statement,
                }))
            });
        }
        Ok(())
    }
    fn on_answer(
        &mut self,
        answer: &Incoming,
        _ctx: &mut Context<'_>,
    ) -> Result<(), ComponentError> {
        assert_eq!(answer.stream, "robot/say");
        self.seen_at_answer
            .store(self.seen.load(Ordering::SeqCst), Ordering::SeqCst);
        Ok(())
    }
}

#[test]
fn offloaded_work_runs_beside_the_event_loop_and_answers_as_an_event() {
    let session = deixis_runtime::open_session(&BusConfig::default()).unwrap();
    let seen = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let seen_at_answer = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let said = session
        .declare_subscriber("deixis/t/o/robot/say")
        .wait()
        .unwrap();
    let mut driver = LiveDriver::new(session.clone(), "t", "o", 0).unwrap();
    driver.add(Box::new(Asker {
        seen: seen.clone(),
        seen_at_answer: seen_at_answer.clone(),
    }));
    let stop = StopFlag::new();
    let runner = {
        let stop = stop.clone();
        std::thread::spawn(move || driver.run(&stop, Some(Duration::from_secs(20))))
    };
    std::thread::sleep(Duration::from_millis(500));
    let publisher = session
        .declare_publisher("deixis/t/o/robot/state")
        .wait()
        .unwrap();
    let mut first = None;
    // 100 Hz for 4 s: the work is asked for on the first and answers about 300 later.
    for seq in 0..400_u64 {
        let state = RobotState {
            envelope: Envelope {
                source: "panda".into(),
                stream: "robot/state".into(),
                seq,
                ..Envelope::default()
            },
            joint_pos_rad: [0.0; 7],
            tcp_pos_base_m: [0.3, 0.0, 0.5],
            tcp_rot_base_xyzw: [0.0, 0.0, 0.0, 1.0],
            gripper_width_m: 0.08,
            held_object: None,
            active_command: None,
        };
        first.get_or_insert_with(|| state.envelope.id());
        publisher
            .put(deixis_schemas::encode(&state))
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let sample = said
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .expect("the answer was published");
    let say: deixis_schemas::RobotSay =
        deixis_schemas::decode(&sample.payload().to_bytes()).unwrap();
    assert_eq!(say.text, "done");
    assert_eq!(say.envelope.source, "asker");
    assert_eq!(
        say.envelope.causes,
        vec![first.unwrap()],
        "caused by the input that asked"
    );
    stop.stop();
    let stats = runner.join().unwrap().unwrap();
    assert!(stats.errors.is_empty(), "{:?}", stats.errors);
    let at_answer = seen_at_answer.load(Ordering::SeqCst);
    assert!(
        at_answer > 100,
        "only {at_answer} inputs were handled while the work ran: the loop waited for it"
    );
    assert_eq!(seen.load(Ordering::SeqCst), 400);
}
