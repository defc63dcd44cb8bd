//! The planner's benchmark (`just bench-planner`): interpreter overhead for a typical
//! 10-line robot program (parse, check and run against a host whose calls cost nothing).
//! Timing uses the monotonic clock; nothing timed here reaches a recording.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use deixis_planner::lang::{run as run_program, Host, Limits, Signature, Value};

/// The flags of this benchmark.
#[derive(Args, Debug)]
pub struct PlannerBenchArgs {
    /// Where to write the JSON results.
    #[arg(long, default_value = "bench/results/planner.json")]
    out: PathBuf,
    /// Runs.
    #[arg(long, default_value_t = 20_000)]
    runs: usize,
}

/// A typical program: the paper's "give me that tool" with a confirmation, ten lines.
pub const PROGRAM: &str = "# Instruction: give me that tool
# Gesture: pointing
say('You asked me to give you that tool.')
tool_pos = detect_referred_obj_pos('tool')
point_at_pos(tool_pos)
if ask('Is this the one?'):
    pick_up_obj_at_pos(tool_pos)
    hand_pos = detect_hand_center_pos()
    move_gripper_to_pos(hand_pos + [0, 0, 0.05])
    open_gripper()
";

/// A host whose every call is free and answers at once: what is left is the interpreter.
pub struct Free;

impl Host for Free {
    fn signature(&self, name: &str) -> Option<Signature> {
        let (min, max) = match name {
            "say"
            | "ask"
            | "detect_referred_obj_pos"
            | "point_at_pos"
            | "pick_up_obj_at_pos"
            | "move_gripper_to_pos" => (1, 1),
            "detect_hand_center_pos" | "open_gripper" => (0, 0),
            _ => return None,
        };
        Some(Signature {
            min_args: min,
            max_args: max,
            keywords: Vec::new(),
        })
    }
    fn call(
        &mut self,
        name: &str,
        _args: &[Value],
        _kwargs: &[(String, Value)],
    ) -> Result<Value, String> {
        Ok(match name {
            "ask" => Value::Bool(true),
            "detect_referred_obj_pos" => Value::Vec3([0.4, 0.1, 0.0125]),
            "detect_hand_center_pos" => Value::Vec3([0.9, -0.1, 0.35]),
            _ => Value::None,
        })
    }
}

/// Runs the interpreter benchmark and writes `args.out`.
pub fn run(args: &PlannerBenchArgs) -> anyhow::Result<()> {
    let mut times = Vec::with_capacity(args.runs);
    let mut steps = 0;
    for _ in 0..args.runs {
        let start = Instant::now();
        steps = run_program(PROGRAM, &mut Free, Limits::default())
            .map_err(|e| anyhow::anyhow!("benchmark program: {e}"))?;
        times.push(start.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    let result = serde_json::json!({
        "command": "just bench-planner",
        "profile": if cfg!(debug_assertions) { "debug" } else { "release" },
        "interpreter": {
            "program_lines": PROGRAM.lines().count(),
            "steps": steps,
            "runs": args.runs,
            "median_us": times[times.len() / 2],
            "p99_us": times[times.len() * 99 / 100],
            "what": "lex + parse + check + run, host calls free",
        },
    });
    crate::util::write_result(&args.out, &result)
}
