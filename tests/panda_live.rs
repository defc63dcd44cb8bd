//! The robot agent as its own process on Zenoh (real clock): commands in, results and 100 Hz
//! state out.

mod common;

use std::time::Duration;

use common::{deixis, endpoint, Guard};
use deixis_schemas::{decode, encode, Envelope, Primitive, RobotCommand, RobotResult, RobotState};
use zenoh::Wait as _;

#[test]
fn panda_agent_executes_commands_over_zenoh() {
    let ep = endpoint();
    let _agent = Guard::spawn(deixis().args([
        "agent",
        "panda",
        "--task",
        "fetch-tools",
        "--listen",
        &ep,
        "--study",
        "t",
        "--session",
        "s",
        "--duration",
        "60",
    ]));
    let config = deixis_runtime::BusConfig {
        connect: vec![ep.clone()],
        ..Default::default()
    };
    let session = deixis_runtime::open_session(&config).expect("session");
    let subscriber = session
        .declare_subscriber("deixis/t/s/robot/**")
        .wait()
        .unwrap();
    // The first state proves the link is up.
    let first = loop {
        let sample = subscriber
            .recv_timeout(Duration::from_secs(30))
            .unwrap()
            .expect("a state within 30 s");
        if sample.key_expr().as_str().ends_with("robot/state") {
            break decode::<RobotState>(&sample.payload().to_bytes()).unwrap();
        }
    };
    assert_eq!(first.held_object, None);
    let send = |seq: u64, id: u64, primitive: Primitive| {
        let envelope = Envelope {
            source: "test".into(),
            build: "t".into(),
            stream: "robot/command".into(),
            seq,
            stamp_ns: 0,
            causes: vec![],
        };
        session
            .put(
                "deixis/t/s/robot/command",
                encode(&RobotCommand {
                    envelope,
                    command_id: id,
                    primitive,
                }),
            )
            .wait()
            .unwrap();
    };
    // obj-2 of the default tools lies at (0.40, 0.10) on the table.
    send(
        0,
        1,
        Primitive::PickUpObjAtPos {
            pos_m: [0.40, 0.10, 0.0125],
        },
    );
    let mut results = Vec::new();
    let mut held_seen = false;
    let mut states = 0;
    let mut last_stamp = 0;
    while results.len() < 2 {
        let sample = subscriber
            .recv_timeout(Duration::from_mins(1))
            .unwrap()
            .expect("results within 60 s");
        let key = sample.key_expr().as_str().to_string();
        let bytes = sample.payload().to_bytes();
        if key.ends_with("robot/state") {
            let s: RobotState = decode(&bytes).unwrap();
            held_seen |= s.held_object.as_deref() == Some("obj-2");
            assert!(s.envelope.stamp_ns > last_stamp, "stamps increase");
            last_stamp = s.envelope.stamp_ns;
            states += 1;
        } else if key.ends_with("robot/result") {
            let r: RobotResult = decode(&bytes).unwrap();
            if r.command_id == 1 {
                assert!(r.ok, "pick failed: {}", r.detail);
                // Then an impossible one: the result names why.
                send(
                    1,
                    2,
                    Primitive::PlaceObjAtPos {
                        pos_m: [5.0, 0.0, 0.0],
                    },
                );
            }
            results.push(r);
        }
    }
    assert!(held_seen, "the state reported the held tool");
    assert!(states > 50, "states at 100 Hz while moving: {states}");
    assert_eq!(results[1].command_id, 2);
    assert_eq!(
        results[1].failure,
        Some(deixis_schemas::CommandFailure::OutOfWorkspace)
    );
}
