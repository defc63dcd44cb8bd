//! The GestureInstruct benchmark: its 36 scenarios (`data/gesture_instruct.json`, from the
//! paper), each planned by a backend and scored by the paper's rule: the program calls the
//! right primitive with the right arguments. The expected calls and each scenario's scene are
//! in `data/gesture_instruct_expected.toml`. Programs run in the sandboxed interpreter against
//! a host that answers perception from the scenario and records every motion call (`ask`
//! answers yes).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::lang::{check, parse, Host, Interpreter, Limits, Signature, Value};
use crate::perception::describe_score;

const SCENARIOS: &str = include_str!("../data/gesture_instruct.json");
const EXPECTED: &str = include_str!("../data/gesture_instruct_expected.toml");

/// The paper's overall success rate (GPT-3.5, gesture labels).
pub const PAPER_SUCCESS: f64 = 0.806;

/// One scenario of the dataset.
#[derive(Clone, Debug, Deserialize)]
pub struct Scenario {
    /// Id (`sym-01`).
    pub id: String,
    /// Gesture type: symbolic, semantic, iconic, deictic.
    #[serde(rename = "type")]
    pub kind: String,
    /// Gesture label.
    pub label: String,
    /// The hand shape and motion in words.
    pub description: String,
    /// What the person says, if anything.
    pub instruction: Option<String>,
    /// The situation.
    pub context: Option<String>,
    /// What should happen.
    pub goal: String,
}

#[derive(Deserialize)]
struct Dataset {
    scenarios: Vec<Scenario>,
}

/// An object of a scenario's scene.
#[derive(Clone, Debug, Deserialize)]
pub struct Object {
    /// Label.
    pub label: String,
    /// Position, metres.
    pub pos: [f64; 3],
}

/// A call that satisfies a scenario.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expected {
    /// Function name.
    pub call: String,
    /// Its position argument is this object's position.
    #[serde(default)]
    pub pos_of: Option<String>,
    /// Its position argument is this location.
    #[serde(default)]
    pub at: Option<[f64; 3]>,
    /// Its direction argument.
    #[serde(default)]
    pub direction: Option<[f64; 3]>,
}

/// A scenario's scene and expected calls.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setup {
    /// Scenario id.
    pub id: String,
    /// Objects.
    pub objects: Vec<Object>,
    /// What the gesture refers to.
    #[serde(default)]
    pub referred: Option<String>,
    /// Several referred objects.
    #[serde(default)]
    pub referred_many: Vec<String>,
    /// A pointed location.
    #[serde(default)]
    pub location: Option<[f64; 3]>,
    /// A pointed direction.
    #[serde(default)]
    pub direction: Option<[f64; 3]>,
    /// The person's hand centre.
    #[serde(default)]
    pub hand: Option<[f64; 3]>,
    /// The size a gesture shows, metres.
    #[serde(default)]
    pub size: Option<f64>,
    /// Calls that satisfy it.
    pub expected: Vec<Expected>,
}

#[derive(Deserialize)]
struct Setups {
    scenario: Vec<Setup>,
}

/// The scenarios with their setups, in dataset order.
pub fn load() -> Result<Vec<(Scenario, Setup)>, String> {
    let data: Dataset =
        serde_json::from_str(SCENARIOS).map_err(|e| format!("gesture_instruct.json: {e}"))?;
    let setups: Setups = toml::from_str(EXPECTED)
        .map_err(|e| format!("gesture_instruct_expected.toml: {}", e.message()))?;
    let mut by_id: BTreeMap<String, Setup> = setups
        .scenario
        .into_iter()
        .map(|s| (s.id.clone(), s))
        .collect();
    data.scenarios
        .into_iter()
        .map(|s| {
            let setup = by_id.remove(&s.id).ok_or_else(|| {
                format!("gesture_instruct_expected.toml has no scenario {}", s.id)
            })?;
            Ok((s, setup))
        })
        .collect()
}

/// The gesture as the planner receives it: the label in the classifier's vocabulary
/// (`thumbs up` -> `thumbs_up`, `pointing (object)` -> `pointing`, `handover` -> `palm_up`, the
/// shape a hand-over shows), or the description.
pub fn gesture_label(label: &str) -> String {
    let base = label
        .split(" (")
        .next()
        .unwrap_or(label)
        .trim()
        .to_lowercase();
    match base.as_str() {
        "handover" => "palm_up".into(),
        other => other.replace(' ', "_"),
    }
}

/// A recorded call.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Call {
    /// Function.
    pub name: String,
    /// Positional arguments as numbers where they are positions.
    pub args: Vec<String>,
}

struct ScenarioHost<'a> {
    setup: &'a Setup,
    calls: Vec<(String, Vec<Value>)>,
}

impl ScenarioHost<'_> {
    fn find(&self, name: &str) -> Option<[f64; 3]> {
        let best = self
            .setup
            .objects
            .iter()
            .map(|o| (describe_score(name, &o.label, None), o))
            .filter(|(s, _)| *s > 0)
            .max_by_key(|(s, _)| *s)?;
        Some(best.1.pos)
    }
    fn pos_of(&self, label: &str) -> Option<[f64; 3]> {
        self.setup
            .objects
            .iter()
            .find(|o| o.label == label)
            .map(|o| o.pos)
    }
}

impl Host for ScenarioHost<'_> {
    fn signature(&self, name: &str) -> Option<Signature> {
        crate::agent::api_signature(name)
    }

    fn call(
        &mut self,
        name: &str,
        args: &[Value],
        _kw: &[(String, Value)],
    ) -> Result<Value, String> {
        let text = |a: &[Value]| match a.first() {
            Some(Value::Str(s)) => s.clone(),
            _ => String::new(),
        };
        let out = match name {
            "detect_referred_obj_pos" => {
                let r = self
                    .setup
                    .referred
                    .as_ref()
                    .ok_or("no pointing in this scenario")?;
                Value::Vec3(
                    self.pos_of(r)
                        .ok_or("the referred object is not in the scene")?,
                )
            }
            "detect_referred_objs_pos" => {
                if self.setup.referred_many.is_empty() {
                    return Err("no pointing in this scenario".into());
                }
                Value::List(
                    self.setup
                        .referred_many
                        .iter()
                        .filter_map(|l| self.pos_of(l).map(Value::Vec3))
                        .collect(),
                )
            }
            "detect_referred_pos" => Value::Vec3(self.setup.location.ok_or("no pointed location")?),
            "detect_referred_direction" => {
                Value::Vec3(self.setup.direction.ok_or("no pointed direction")?)
            }
            "detect_hand_center_pos" => Value::Vec3(self.setup.hand.ok_or("no hand seen")?),
            "detect_obj_pos" => {
                let n = text(args);
                Value::Vec3(self.find(&n).ok_or_else(|| format!("I see no {n}"))?)
            }
            "get_obj_names" => Value::List(
                self.setup
                    .objects
                    .iter()
                    .map(|o| Value::Str(o.label.clone()))
                    .collect(),
            ),
            "get_gesture_size" => Value::Float(self.setup.size.ok_or("no size shown")?),
            "get_drawer_pos" => Value::Vec3([0.65, 0.0, 0.4]),
            "ask" => {
                self.calls.push((name.into(), args.to_vec()));
                Value::Bool(true)
            }
            _ => {
                self.calls.push((name.into(), args.to_vec()));
                Value::None
            }
        };
        Ok(out)
    }
}

fn close(a: &[f64; 3], b: &[f64; 3], tol: f64) -> bool {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt() <= tol
}

fn satisfied(calls: &[(String, Vec<Value>)], setup: &Setup) -> bool {
    setup.expected.iter().any(|e| {
        calls.iter().any(|(name, args)| {
            if name != &e.call {
                return false;
            }
            let pos = args.first().and_then(Value::as_vec3);
            if let Some(label) = &e.pos_of {
                let want = setup
                    .objects
                    .iter()
                    .find(|o| &o.label == label)
                    .map(|o| o.pos);
                return matches!((pos, want), (Some(p), Some(w)) if close(&p, &w, 0.03));
            }
            if let Some(at) = &e.at {
                return pos.is_some_and(|p| close(&p, at, 0.03));
            }
            if let Some(d) = &e.direction {
                return pos.is_some_and(|p| {
                    let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                    n > 0.0
                        && (p[0] * d[0] + p[1] * d[1] + p[2] * d[2]) / n
                            >= 30_f64.to_radians().cos()
                });
            }
            true
        })
    })
}

/// One scenario's result.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    /// Scenario id.
    pub id: String,
    /// Gesture type.
    pub kind: String,
    /// Success by the paper's rule.
    pub success: bool,
    /// The program, or why there is none.
    pub program: Result<String, String>,
    /// Where it stopped, if it failed to run.
    pub error: Option<String>,
    /// Motion calls made.
    pub calls: Vec<String>,
}

/// Runs a program for a scenario and scores it.
pub fn score(scenario: &Scenario, setup: &Setup, program: Result<String, String>) -> Outcome {
    let mut host = ScenarioHost {
        setup,
        calls: Vec::new(),
    };
    let error = match &program {
        Err(e) => Some(e.clone()),
        Ok(text) => match parse(text).and_then(|p| check(&p, &host).map(|()| p)) {
            Err(e) => Some(e.to_string()),
            Ok(p) => Interpreter::new(&mut host, Limits::default())
                .run(&p)
                .err()
                .map(|e| e.to_string()),
        },
    };
    let success = satisfied(&host.calls, setup);
    Outcome {
        id: scenario.id.clone(),
        kind: scenario.kind.clone(),
        success,
        program,
        error,
        calls: host
            .calls
            .iter()
            .map(|(n, a)| {
                let args: Vec<String> = a
                    .iter()
                    .map(|v| match v {
                        Value::Vec3(p) => format!("[{:.2}, {:.2}, {:.2}]", p[0], p[1], p[2]),
                        Value::Str(s) => format!("{s:?}"),
                        other => other.type_name().to_string(),
                    })
                    .collect();
                format!("{n}({})", args.join(", "))
            })
            .collect(),
    }
}

/// Success per gesture type and overall.
pub fn summary(outcomes: &[Outcome]) -> (BTreeMap<String, (usize, usize)>, f64) {
    let mut by: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for o in outcomes {
        let e = by.entry(o.kind.clone()).or_default();
        e.0 += usize::from(o.success);
        e.1 += 1;
    }
    let ok = outcomes.iter().filter(|o| o.success).count();
    (by, ok as f64 / outcomes.len().max(1) as f64)
}
