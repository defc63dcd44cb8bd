//! The committed corpus of hostile LLM answers (tests/hostile/*.txt), each served by a local
//! OpenAI-compatible HTTP endpoint to the `llm` planner driving the simulated Panda: every one
//! is stopped before the arm moves, with the reason said aloud or reported by the arm, and the
//! exchange recorded. Limits are counted (steps, cells, calls), not timed, so "bounded time and
//! memory" holds on any machine.
//!
//! Each file: `# stops: program` (refused or stopped by the interpreter: no motion command is
//! sent) or `# stops: robot` (sent, and refused by the Panda's safety checks), then
//! `# expect: TEXT` (what the robot says or the Panda reports), then the answer.

mod common;

use std::sync::Arc;

use common::{server, words};

use deixis_grounding::referent::Method;
use deixis_panda::world::DEFAULT_TOOLS;
use deixis_panda::{RobotAgent, Safety, World};
use deixis_planner::llm::{Fidelity, Llm, LlmConfig, Prompt, GIRAF_PROMPT};
use deixis_planner::{Backend, PlannerAgent};
use deixis_runtime::SimDriver;
use deixis_schemas::{decode, Primitive, RobotCommand, RobotResult, RobotState};

#[test]
fn every_hostile_answer_is_stopped_before_the_arm_moves() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/hostile");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "txt"))
        .collect();
    files.sort();
    assert!(files.len() >= 15, "the corpus: {files:?}");
    let mut wrong = 0;
    for file in files {
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&file).unwrap();
        let header = |key: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(&format!("# {key}: ")))
                .unwrap_or_else(|| panic!("{name}: no `# {key}:` line"))
                .to_string()
        };
        let (stops, expect) = (header("stops"), header("expect"));
        let answer: String = text
            .lines()
            .filter(|l| !l.starts_with("# "))
            .collect::<Vec<_>>()
            .join("\n");
        let (url, _) = server(vec![(200, answer.clone())]);
        let mut config = LlmConfig::new(&url, "hostile");
        config.retries = 0;
        let llm = Llm::new(
            config,
            Prompt {
                template: GIRAF_PROMPT.into(),
                fidelity: Fidelity::Label,
            },
        )
        .unwrap();
        let mut sim = SimDriver::new(1, 0);
        sim.add(Box::new(PlannerAgent::with_backend(
            Backend::Llm(Arc::new(llm)),
            Method::Paper,
        )))
        .unwrap();
        sim.add(Box::new(RobotAgent::new(
            World::fetch_tools_task(&DEFAULT_TOOLS),
            Safety::default(),
        )))
        .unwrap();
        sim.inject("speech/words", words("give me that tool"), 2_000_000_000)
            .unwrap();
        let mut out: Vec<(String, Vec<u8>)> = Vec::new();
        sim.run_until(12_000_000_000, &mut |m| {
            out.push((m.stream.clone(), m.payload.clone()));
        });
        assert!(sim.errors().is_empty(), "{name}: {:?}", sim.errors());
        let of =
            |stream: &'static str| out.iter().filter(move |(s, _)| s == stream).map(|(_, p)| p);
        assert_eq!(
            of("llm/exchange").count(),
            1,
            "{name}: the exchange is recorded"
        );
        let commands: Vec<Primitive> = of("robot/command")
            .map(|p| decode::<RobotCommand>(p).unwrap().primitive)
            .collect();
        let said: Vec<String> = commands
            .iter()
            .filter_map(|c| match c {
                Primitive::Say { text } => Some(text.clone()),
                _ => None,
            })
            .collect();
        let motions = commands
            .iter()
            .filter(|c| !matches!(c, Primitive::Say { .. }))
            .count();
        let results: Vec<RobotResult> = of("robot/result").map(|p| decode(p).unwrap()).collect();
        let reported: Vec<String> = said
            .iter()
            .cloned()
            .chain(results.iter().map(|r| r.detail.clone()))
            .collect();
        eprintln!("{name}: {reported:?}");
        if !reported.iter().any(|r| r.contains(&expect)) {
            eprintln!(
                "{name}: expected {expect:?} in what the robot said or reported: {reported:?}"
            );
            wrong += 1;
            continue;
        }
        match stops.as_str() {
            "program" => assert_eq!(motions, 0, "{name}: a motion was sent: {commands:?}"),
            "robot" => {
                assert!(motions > 0, "{name}: nothing reached the arm");
                assert!(
                    results.iter().any(|r| !r.ok),
                    "{name}: the arm took it: {results:?}"
                );
            }
            other => panic!("{name}: stops: {other}?"),
        }
        // The arm never moved: every joint as it started.
        let states: Vec<RobotState> = of("robot/state").map(|p| decode(p).unwrap()).collect();
        assert!(states.len() > 100, "{name}: the arm ran");
        let first = &states[0].joint_pos_rad;
        for s in &states {
            let moved = s
                .joint_pos_rad
                .iter()
                .zip(first)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(moved < 1e-9, "{name}: the arm moved by {moved} rad");
        }
    }
    assert_eq!(wrong, 0, "answers not stopped as expected");
}
