//! `deixis gesture-instruct`: the GestureInstruct benchmark (36 scenarios) for a planner, at
//! either of the paper's gesture fidelities or both; an LLM's exchanges can be written out
//! (`--record`) and the score recomputed from them offline (`--answers`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

use clap::{Args, ValueEnum};
use deixis_planner::gesture_instruct::{gesture_label, load, score, summary, PAPER_SUCCESS};
use deixis_planner::llm::{Fidelity, Llm, LlmConfig, Prompt, Recorded, GIRAF_PROMPT};
use deixis_planner::ProgramSource;
use deixis_runtime::{Component, ComponentError, Context, Incoming, SimDriver};
use deixis_schemas::{decode, Envelope, LlmExchange, PlanRequest};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Planner {
    /// The fixed gesture library.
    Rules,
    /// Language only.
    LanguageBaseline,
    /// An OpenAI-compatible endpoint (`--llm FILE`).
    Llm,
    /// Each scenario's reference program (data/gesture_instruct_reference.toml): written for
    /// its scenario, it shows the API can express the benchmark; not a planner.
    Reference,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FidelityArg {
    /// The gesture's label.
    Label,
    /// A description of the hand's shape and motion.
    Description,
    /// Each in turn (the paper's comparison of the two).
    Both,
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
    /// Write every LLM exchange (one `llm/exchange` event per line, JSON) to FILE, so the
    /// score can be recomputed offline with `--answers FILE`.
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Offline: answer every request from the exchanges in FILE (written by `--record`) instead
    /// of asking the endpoint; `--llm` still names the model and parameters they were made
    /// with. A request FILE has no answer for is an error naming it.
    #[arg(long, value_name = "FILE")]
    answers: Option<PathBuf>,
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

/// Reads exchanges written by `--record`: one JSON event per line.
fn read_exchanges(path: &std::path::Path) -> anyhow::Result<Vec<LlmExchange>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("--answers {}: {e}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            decode::<LlmExchange>(l.as_bytes()).map_err(|e| {
                anyhow::anyhow!(
                    "--answers {} line {}: not an llm/exchange event: {e}",
                    path.display(),
                    i + 1
                )
            })
        })
        .collect()
}

/// Asks `source` for the program of `request` under the simulated driver, keeping the
/// exchanges it publishes.
fn ask(
    source: Box<dyn ProgramSource>,
    request: PlanRequest,
    exchanges: &mut Vec<Vec<u8>>,
) -> anyhow::Result<Result<String, String>> {
    let answer = Arc::new(Mutex::new(None));
    let mut sim = SimDriver::new(0, 0);
    sim.add(Box::new(Ask {
        source,
        request,
        answer: answer.clone(),
    }))
    .map_err(|e| anyhow::anyhow!(e.to_string()))?;
    sim.run_until(1, &mut |o| {
        if deixis_schemas::streams::LLM_EXCHANGE.is(&o.stream) {
            exchanges.push(o.payload.clone());
        }
    });
    let a = answer
        .lock()
        .map_err(|_| anyhow::anyhow!("planner failed"))?
        .take();
    Ok(a.unwrap_or_else(|| Err("no answer".into())))
}

/// One fidelity's run over the 36 scenarios.
struct Pass {
    fidelity: &'static str,
    outcomes: Vec<deixis_planner::gesture_instruct::Outcome>,
}

pub fn run(args: &GestureInstructArgs) -> anyhow::Result<ExitCode> {
    let scenarios = load().map_err(|e| anyhow::anyhow!(e))?;
    let fidelities: &[(Fidelity, &'static str)] = match args.fidelity {
        FidelityArg::Label => &[(Fidelity::Label, "label")],
        FidelityArg::Description => &[(Fidelity::Description, "description")],
        FidelityArg::Both => &[
            (Fidelity::Label, "label"),
            (Fidelity::Description, "description"),
        ],
    };
    let llm_config: Option<LlmConfig> = match (&args.llm, args.planner) {
        (Some(path), _) => Some(LlmConfig::load(path).map_err(anyhow::Error::msg)?),
        (None, Planner::Llm) => {
            eprintln!("error: --planner llm needs --llm FILE (the endpoint)");
            return Ok(ExitCode::from(2));
        }
        (None, _) => None,
    };
    if (args.record.is_some() || args.answers.is_some()) && !matches!(args.planner, Planner::Llm) {
        eprintln!("error: --record and --answers are for --planner llm");
        return Ok(ExitCode::from(2));
    }
    let recorded = match &args.answers {
        Some(path) => Some(read_exchanges(path)?),
        None => None,
    };
    let references = match args.planner {
        Planner::Reference => deixis_planner::gesture_instruct::reference_programs()
            .map_err(|e| anyhow::anyhow!(e))?,
        _ => std::collections::BTreeMap::default(),
    };
    let mut written: Vec<Vec<u8>> = Vec::new();
    let mut passes = Vec::new();
    for &(fidelity, fidelity_name) in fidelities {
        let mut outcomes = Vec::new();
        if fidelities.len() > 1 && !args.json {
            println!("== {fidelity_name} ==");
        }
        for (scenario, setup) in &scenarios {
            let instruction = scenario.instruction.clone().unwrap_or_default();
            let gesture = match fidelity {
                Fidelity::Label => gesture_label(&scenario.label),
                Fidelity::Description => scenario.description.clone(),
            };
            let program = match args.planner {
                Planner::Rules => deixis_planner::rules::program(&instruction, Some(&gesture)),
                Planner::LanguageBaseline => deixis_planner::baseline::program(&instruction),
                Planner::Reference => references
                    .get(&scenario.id)
                    .cloned()
                    .ok_or_else(|| format!("no reference program for {}", scenario.id)),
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
                    let source: Box<dyn ProgramSource> = match &recorded {
                        Some(exchanges) => {
                            Box::new(Recorded::new(&config, prompt, exchanges.clone(), None))
                        }
                        None => Box::new(Llm::new(config, prompt).map_err(|e| anyhow::anyhow!(e))?),
                    };
                    let request = PlanRequest {
                        envelope: Envelope::default(),
                        trial: 0,
                        instruction: instruction.clone(),
                        gesture: Some(gesture.clone()),
                        scene_labels: setup
                            .objects
                            .iter()
                            .map(|o| o.label.clone())
                            .chain(setup.door.iter().map(|d| d.name.clone()))
                            .collect(),
                    };
                    let before = written.len();
                    let program = ask(source, request, &mut written)?;
                    // Offline, every request must be one the file answers: a score made of
                    // misses would not be the recorded one.
                    if let (Some(path), true) = (&args.answers, written.len() == before) {
                        anyhow::bail!(
                            "--answers {}: no answer for scenario {} at {fidelity_name} fidelity (instruction {instruction:?}); the file was recorded with another prompt, model or parameters",
                            path.display(),
                            scenario.id
                        );
                    }
                    program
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
        if !args.json {
            print_summary(&outcomes);
        }
        passes.push(Pass {
            fidelity: fidelity_name,
            outcomes,
        });
    }
    if let Some(path) = &args.record {
        let mut text = Vec::new();
        for e in &written {
            text.extend_from_slice(e);
            text.push(b'\n');
        }
        std::fs::write(path, text)
            .map_err(|e| anyhow::anyhow!("--record {}: {e}", path.display()))?;
        if !args.json {
            println!(
                "wrote {} exchanges to {} (recompute offline: --answers {})",
                written.len(),
                path.display(),
                path.display()
            );
        }
    }
    if args.json {
        let one = |p: &Pass| {
            let (by_kind, overall) = summary(&p.outcomes);
            let n = p.outcomes.len().max(1) as f64;
            serde_json::json!({
                "planner": format!("{:?}", args.planner),
                "fidelity": p.fidelity,
                "by_type": by_kind.iter().map(|(k, (ok, n))| (k.clone(), serde_json::json!({"success": ok, "scenarios": n}))).collect::<serde_json::Map<_, _>>(),
                "overall": overall,
                "overall_rule_only": p.outcomes.iter().filter(|o| o.rule).count() as f64 / n,
                "scenarios_with_goal_state": p.outcomes.iter().filter(|o| o.goal.is_some()).count(),
                "paper_overall": PAPER_SUCCESS,
                "scenarios": p.outcomes,
            })
        };
        let value = match passes.as_slice() {
            [p] => one(p),
            all => serde_json::Value::Array(all.iter().map(one).collect()),
        };
        println!("{}", serde_json::to_string_pretty(&value)?);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_summary(outcomes: &[deixis_planner::gesture_instruct::Outcome]) {
    let (by_kind, overall) = summary(outcomes);
    let rule_only =
        outcomes.iter().filter(|o| o.rule).count() as f64 / outcomes.len().max(1) as f64;
    let with_goal = outcomes.iter().filter(|o| o.goal.is_some()).count();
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
