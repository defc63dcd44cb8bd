//! Any bytes as a run of messages on the session's streams, delivered to the agents a re-run
//! drives (hand, scene, planner, the simulated Panda, and the participant's responder) under
//! the simulated driver. The input is records split by 0xFF bytes, each `STREAM\nPAYLOAD`, one
//! every 20 ms, then half a second more. An input an agent cannot use is its error, counted by the driver; nothing may
//! panic.
#![no_main]

use std::collections::BTreeMap;
use std::sync::OnceLock;

use deixis_grounding::referent::Method;
use deixis_participant::responder::Responder;
use deixis_participant::Scene;
use deixis_replay::pipeline::{components, PlannerImpl};
use deixis_runtime::SimDriver;
use libfuzzer_sys::fuzz_target;

fn scene() -> &'static Scene {
    static SCENE: OnceLock<Scene> = OnceLock::new();
    SCENE.get_or_init(|| {
        Scene::parse(
            include_str!("../../agents/participant/scenes/fetch_tools.toml"),
            "fetch_tools.toml",
        )
        .expect("the fetch_tools scene parses")
    })
}

fuzz_target!(|data: &[u8]| {
    let scene = scene();
    let mut sim = SimDriver::new(7, 1_000_000_000);
    for component in components(scene, PlannerImpl::Rules, Method::Paper) {
        sim.add(component).expect("the agents start");
    }
    sim.add(Box::new(Responder::new(scene.world(), BTreeMap::new())))
        .expect("the responder starts");
    let mut at = 1_000_000_000_u64;
    for record in data.split(|b| *b == 0xFF).take(64) {
        let Some(split) = record.iter().position(|b| *b == b'\n') else {
            continue;
        };
        let Ok(stream) = std::str::from_utf8(&record[..split]) else {
            continue;
        };
        at += 20_000_000;
        // A stream no agent reads, or a payload whose envelope does not decode, is refused here.
        let _ = sim.inject(stream, record[split + 1..].to_vec(), at);
    }
    sim.run_until(at + 500_000_000, &mut |_| {});
});
