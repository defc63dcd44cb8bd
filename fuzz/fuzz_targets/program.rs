//! Any text as an LLM's answer for a GestureInstruct scenario (picked by the first byte): the
//! program is extracted, parsed, checked, run in the sandbox and its motion calls executed on
//! the simulated Panda. Nothing may panic, and libFuzzer's time and memory limits (`just fuzz`
//! sets them) hold the sandbox's bounds on time and memory.
#![no_main]

use std::sync::OnceLock;

use deixis_planner::gesture_instruct::{load, score, Scenario, Setup};
use deixis_planner::llm::extract_program;
use libfuzzer_sys::fuzz_target;

fn scenarios() -> &'static [(Scenario, Setup)] {
    static ALL: OnceLock<Vec<(Scenario, Setup)>> = OnceLock::new();
    ALL.get_or_init(|| load().expect("the GestureInstruct scenarios load"))
}

fuzz_target!(|data: &[u8]| {
    let Some((&pick, answer)) = data.split_first() else {
        return;
    };
    let Ok(answer) = std::str::from_utf8(answer) else {
        return;
    };
    let all = scenarios();
    let (scenario, setup) = &all[pick as usize % all.len()];
    let _ = score(
        scenario,
        setup,
        extract_program(answer).map_err(|e| e.to_string()),
    );
});
