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
