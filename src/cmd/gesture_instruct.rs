//! `deixis gesture-instruct`: the GestureInstruct benchmark (36 scenarios) for a planner.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

use clap::{Args, ValueEnum};
use deixis_planner::gesture_instruct::{gesture_label, load, score, summary, PAPER_SUCCESS};
use deixis_planner::llm::{Fidelity, Llm, LlmConfig, Prompt, GIRAF_PROMPT};
use deixis_planner::ProgramSource;
use deixis_runtime::{Component, ComponentError, Context, Incoming, SimDriver};
use deixis_schemas::{Envelope, PlanRequest};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Planner {
    /// The fixed gesture library.
    Rules,
    /// Language only.
    LanguageBaseline,
    /// An OpenAI-compatible endpoint (`--llm FILE`).
    Llm,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FidelityArg {
    /// The gesture's label.
    Label,
    /// A description of the hand's shape and motion.
    Description,
}

#[derive(Args, Debug)]
pub struct GestureInstructArgs {
    /// The planner to score.
    #[arg(long, value_enum, default_value = "rules")]
    planner: Planner,
    /// How the gesture is given to the planner.
    #[arg(long, value_enum, default_value = "label")]
    fidelity: FidelityArg,
    /// The LLM endpoint (TOML) for `--planner llm`.
    #[arg(long, value_name = "FILE")]
    llm: Option<PathBuf>,
    /// Print every scenario's outcome as JSON.
    #[arg(long)]
    json: bool,
}

/// Asks a program source once, on start (sources publish their exchanges on a context).
struct Ask {
    source: Box<dyn ProgramSource>,
    request: PlanRequest,
    answer: Arc<Mutex<Option<Result<String, String>>>>,
}

impl Component for Ask {
    fn id(&self) -> &'static str {
        "planner"
    }
    fn build(&self) -> String {
        self.source.name()
    }
    fn subscriptions(&self) -> Vec<String> {
        Vec::new()
    }
    fn start(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let r = self.source.program(&self.request, ctx);
        if let Ok(mut a) = self.answer.lock() {
            *a = Some(r);
        }
        Ok(())
    }
    fn handle(&mut self, _: &Incoming, _: &mut Context<'_>) -> Result<(), ComponentError> {
        Ok(())
    }
}

pub fn run(args: &GestureInstructArgs) -> anyhow::Result<ExitCode> {
    let scenarios = load().map_err(|e| anyhow::anyhow!(e))?;
    let fidelity = match args.fidelity {
        FidelityArg::Label => Fidelity::Label,
        FidelityArg::Description => Fidelity::Description,
    };
    let llm_config: Option<LlmConfig> = match (&args.llm, args.planner) {
        (Some(path), _) => Some(LlmConfig::load(path).map_err(anyhow::Error::msg)?),
        (None, Planner::Llm) => {
            eprintln!("error: --planner llm needs --llm FILE (the endpoint)");
            return Ok(ExitCode::from(2));
        }
        (None, _) => None,
    };
    let mut outcomes = Vec::new();
    for (scenario, setup) in &scenarios {
        let instruction = scenario.instruction.clone().unwrap_or_default();
        let gesture = match fidelity {
            Fidelity::Label => gesture_label(&scenario.label),
            Fidelity::Description => scenario.description.clone(),
        };
        let program = match args.planner {
            Planner::Rules => deixis_planner::rules::program(&instruction, Some(&gesture)),
            Planner::LanguageBaseline => deixis_planner::baseline::program(&instruction),
            Planner::Llm => {
                let config = llm_config
                    .clone()
                    .ok_or_else(|| anyhow::anyhow!("no --llm"))?;
                // The description goes into the prompt verbatim: give it as the label with
                // label fidelity (the template fills the gesture line).
                let prompt = Prompt {
                    template: GIRAF_PROMPT.to_string(),
                    fidelity: Fidelity::Label,
                };
                let llm = Llm::new(config, prompt).map_err(|e| anyhow::anyhow!(e))?;
                let answer = Arc::new(Mutex::new(None));
                let mut sim = SimDriver::new(0, 0);
                sim.add(Box::new(Ask {
                    source: Box::new(llm),
                    request: PlanRequest {
                        envelope: Envelope::default(),
                        trial: 0,
                        instruction: instruction.clone(),
                        gesture: Some(gesture.clone()),
                        scene_labels: setup.objects.iter().map(|o| o.label.clone()).collect(),
                    },
                    answer: answer.clone(),
                }))
                .map_err(|e| anyhow::anyhow!(e.to_string()))?;
                sim.run_until(1, &mut |_| {});
                let a = answer
                    .lock()
                    .map_err(|_| anyhow::anyhow!("planner failed"))?
                    .take();
                a.unwrap_or_else(|| Err("no answer".into()))
            }
        };
        let o = score(scenario, setup, program);
        if !args.json {
            let mark = |b: bool| if b { "ok" } else { "fail" };
            println!(
                "{:<7} {:<5} rule {:<5} goal {:<5} {:<28} {}{}",
                o.id,
                mark(o.success),
                mark(o.rule),
                o.goal.map_or("-", mark),
                scenario.label,
                o.calls.join("; "),
                o.robot
                    .as_ref()
                    .map(|r| format!("  [robot: {r}]"))
                    .unwrap_or_default()
            );
        }
        outcomes.push(o);
    }
    let (by_kind, overall) = summary(&outcomes);
    let rule_only =
        outcomes.iter().filter(|o| o.rule).count() as f64 / outcomes.len().max(1) as f64;
    let with_goal = outcomes.iter().filter(|o| o.goal.is_some()).count();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "planner": format!("{:?}", args.planner),
                "fidelity": format!("{:?}", args.fidelity),
                "by_type": by_kind.iter().map(|(k, (ok, n))| (k.clone(), serde_json::json!({"success": ok, "scenarios": n}))).collect::<serde_json::Map<_, _>>(),
                "overall": overall,
                "overall_rule_only": rule_only,
                "scenarios_with_goal_state": with_goal,
                "paper_overall": PAPER_SUCCESS,
                "scenarios": outcomes,
            }))?
        );
    } else {
        for (k, (ok, n)) in &by_kind {
            println!("{k:<10} {ok}/{n}");
        }
        println!(
            "overall    {:.1}% (the call rule alone: {:.1}%; {with_goal} of {} scenarios also checked on the simulated Panda; paper, GPT-3.5 with gesture labels: {:.1}%)",
            overall * 100.0,
            rule_only * 100.0,
            outcomes.len(),
            PAPER_SUCCESS * 100.0
        );
    }
    Ok(ExitCode::SUCCESS)
}
