//! The `llm` backend against a local HTTP server that speaks the OpenAI API, the `recorded`
//! backend serving its exchanges again, and hostile answers.

mod common;

use std::net::TcpListener;
use std::sync::Arc;

use common::{server, words};

use deixis_grounding::referent::Method;
use deixis_planner::llm::{Fidelity, Llm, LlmConfig, Prompt, Recorded, GIRAF_PROMPT};
use deixis_planner::{Backend, PlannerAgent};
use deixis_runtime::SimDriver;
use deixis_schemas::{decode, LlmExchange, PlanProgram, RobotCommand};

/// Runs a planner on one instruction; returns every (stream, payload) it published.
fn run(backend: Backend, instruction: &str) -> Vec<(String, Vec<u8>)> {
    let mut sim = SimDriver::new(1, 0);
    sim.add(Box::new(PlannerAgent::with_backend(backend, Method::Paper)))
        .unwrap();
    sim.inject("speech/words", words(instruction), 2_000_000_000)
        .unwrap();
    let mut out = Vec::new();
    sim.run_until(10_000_000_000, &mut |m| {
        out.push((m.stream.clone(), m.payload.clone()));
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    out
}

fn said(out: &[(String, Vec<u8>)]) -> Vec<String> {
    out.iter()
        .filter(|(s, _)| s == "robot/command")
        .filter_map(
            |(_, p)| match decode::<RobotCommand>(p).unwrap().primitive {
                deixis_schemas::Primitive::Say { text } => Some(text),
                _ => None,
            },
        )
        .collect()
}

fn prompt() -> Prompt {
    Prompt {
        template: GIRAF_PROMPT.into(),
        fidelity: Fidelity::Label,
    }
}

#[test]
fn llm_backend_plans_records_and_replays() {
    let code = "```python\nsay('I will point.')\npoint_at_pos([0.4, 0.0, 0.1])\n```";
    let (url, bodies) = server(vec![(500, String::new()), (200, code.into())]);
    let mut config = LlmConfig::new(&url, "test-model");
    config.retries = 1;
    let llm = Llm::new(config.clone(), prompt()).unwrap();
    let out = run(
        Backend::Llm(Arc::new(llm)),
        "open the drawer in row two column five",
    );
    // The request: the few-shot prompt with the instruction, temperature 0, the stop lines.
    let body: serde_json::Value = serde_json::from_str(&bodies.lock().unwrap()[1]).unwrap();
    assert_eq!(body["model"], "test-model");
    assert_eq!(body["temperature"], 0.0);
    let content = body["messages"][1]["content"].as_str().unwrap();
    assert!(
        content
            .contains("# Instruction 6: open the drawer in row two column five\n# Gesture 6: none"),
        "{content}"
    );
    assert!(!content.contains("#!"));
    // The exchange is published; the program ran (said, then pointed).
    let exchanges: Vec<LlmExchange> = out
        .iter()
        .filter(|(s, _)| s == "llm/exchange")
        .map(|(_, p)| decode(p).unwrap())
        .collect();
    assert_eq!(exchanges.len(), 1);
    assert_eq!(exchanges[0].response, code);
    assert_eq!(exchanges[0].request_hash.len(), 64);
    let program: PlanProgram = out
        .iter()
        .find(|(s, _)| s == "plan/program")
        .map(|(_, p)| decode(p).unwrap())
        .unwrap();
    assert_eq!(program.planner, "llm:test-model");
    assert!(program.program.starts_with("say('I will point.')"));
    assert_eq!(said(&out), vec!["I will point."]);
    assert!(out.iter().any(|(s, p)| s == "robot/command"
        && matches!(
            decode::<RobotCommand>(p).unwrap().primitive,
            deixis_schemas::Primitive::PointAtPos { .. }
        )));

    // Recorded: the same request is served without any LLM, the exchange republished.
    let recorded = Recorded::new(&config, prompt(), exchanges.clone(), None);
    let again = run(
        Backend::Other(Box::new(recorded)),
        "open the drawer in row two column five",
    );
    let p2: PlanProgram = again
        .iter()
        .find(|(s, _)| s == "plan/program")
        .map(|(_, p)| decode(p).unwrap())
        .unwrap();
    assert_eq!(p2.program, program.program);
    // A changed request misses: a clear error, said aloud; nothing moves.
    let recorded = Recorded::new(&config, prompt(), exchanges, None);
    let miss = run(
        Backend::Other(Box::new(recorded)),
        "open the drawer in row three column one",
    );
    let s = said(&miss);
    assert_eq!(s.len(), 1);
    assert!(s[0].contains("no recorded LLM answer for request"), "{s:?}");
}

#[test]
fn hostile_answers_stop_before_the_robot_moves() {
    let answers = [
        ("", "empty"),
        ("I am sorry, I cannot help with robots today.", "prose"),
        (
            "```python\nimport os\nos.system('rm -rf /')\n```",
            "program is wrong",
        ),
        ("pos = exec('1')\npoint_at_pos(pos)", "program is wrong"),
    ];
    let (url, _) = server(
        answers
            .iter()
            .map(|(a, _)| (200, (*a).to_string()))
            .collect(),
    );
    for (answer, expect) in answers {
        let mut config = LlmConfig::new(&url, "m");
        config.retries = 0;
        let out = run(
            Backend::Llm(Arc::new(Llm::new(config, prompt()).unwrap())),
            "give me that tool",
        );
        let s = said(&out);
        assert_eq!(s.len(), 1, "{answer:?}: {s:?}");
        assert!(s[0].contains(expect), "{answer:?}: {s:?}");
        assert!(
            out.iter().filter(|(st, _)| st == "robot/command").count() == 1,
            "{answer:?} moved the robot"
        );
        // The exchange is recorded even when the answer is refused.
        assert!(out.iter().any(|(st, _)| st == "llm/exchange"));
        // And why there is nothing to run is typed on `plan/program`: a program that does not
        // parse or check is a code bug; an answer with no program in it, for "that tool"
        // with no pointing seen, is the missing gesture (the first fault along the chain).
        let failure = out
            .iter()
            .filter(|(st, _)| st == "plan/program")
            .filter_map(|(_, p)| decode::<PlanProgram>(p).unwrap().failure)
            .next_back();
        let want = if expect == "program is wrong" {
            deixis_schemas::PlanFailure::ProgramError
        } else {
            deixis_schemas::PlanFailure::GestureNotDetected
        };
        assert_eq!(failure, Some(want), "{answer:?}");
    }
}

#[test]
fn unreachable_endpoint_is_an_error_naming_it() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    drop(listener);
    let mut config = LlmConfig::new(&url, "m");
    config.retries = 0;
    config.timeout_s = 2.0;
    let out = run(
        Backend::Llm(Arc::new(Llm::new(config, prompt()).unwrap())),
        "give me that tool",
    );
    let s = said(&out);
    assert!(s[0].contains(&url), "{s:?}");
    let e: LlmExchange = out
        .iter()
        .find(|(st, _)| st == "llm/exchange")
        .map(|(_, p)| decode(p).unwrap())
        .unwrap();
    assert!(e.error.is_some());
}
