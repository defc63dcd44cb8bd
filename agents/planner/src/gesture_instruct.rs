//! The GestureInstruct benchmark: its 36 scenarios (`data/gesture_instruct.json`, from the
//! paper), each planned by a backend and scored by the paper's rule: the program calls the
//! right primitive with the right arguments. The expected calls and each scenario's scene are
//! in `data/gesture_instruct_expected.toml`. Programs run in the sandboxed interpreter against
//! a host that answers perception from the scenario and records every motion call (`ask`
//! answers yes).
//!
//! The result is also checked against the simulated Panda's goal state: the scenario's world
//! (its objects on the table, containers with their liquid, a cupboard door) and robot (the
//! context's "gripper open and above the cup", "robot is holding a water jug", "robot just drew
//! a square", "robot moving towards the person") are built, the program's motion calls run on
//! the arm in order until one fails, and the scenario's goals (the cup held, the jug at the
//! pointed place, the cup filled as high as the fingers showed, the door open, the traced shape
//! drawn on the paper) must hold at the end. Every scenario has a reference program
//! ([`reference_programs`]) that passes both.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use deixis_panda::world::{Door, Fixture, Object as WorldObject};
use deixis_panda::{Goal, Panda, Safety, World};
use deixis_schemas::Primitive;

use crate::lang::{check, parse, Host, Interpreter, Limits, Signature, Value};
use crate::perception::describe_score;

const SCENARIOS: &str = include_str!("../data/gesture_instruct.json");
/// Depth of the cupboard behind a scenario's door, metres.
const CUPBOARD_DEPTH: f64 = 0.2;
const EXPECTED: &str = include_str!("../data/gesture_instruct_expected.toml");
const REFERENCE: &str = include_str!("../data/gesture_instruct_reference.toml");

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

/// An object of a scenario's scene (its label is its id in the simulated world).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Object {
    /// Label.
    pub label: String,
    /// Centre, metres.
    pub pos: [f64; 3],
    /// Full size along x, y, z, metres.
    pub size: [f64; 3],
    /// An open-topped container (a cup, a jug, a bin).
    #[serde(default)]
    pub container: bool,
    /// Liquid in it, metres above its floor.
    #[serde(default)]
    pub fill: f64,
}

/// How the robot starts (the scenario's context).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotStart {
    /// The open gripper straddles this object (a close takes it).
    #[serde(default)]
    pub gripper_on: Option<String>,
    /// The gripper holds this object (picked up before the scenario starts).
    #[serde(default)]
    pub holding: Option<String>,
    /// The robot has just drawn this path with what it holds (centred on the point `at`).
    #[serde(default)]
    pub drew: Option<Drawing>,
    /// The arm is under way to this point (0.3 s into the motion) as the scenario starts.
    #[serde(default)]
    pub moving_to: Option<[f64; 3]>,
}

/// A path drawn before the scenario starts.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drawing {
    /// The path's points, metres.
    pub path: Vec<[f64; 3]>,
}

/// A hinged door in the scene (a cupboard's, facing the robot).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DoorSpec {
    /// Name.
    pub name: String,
    /// The hinge's (x, y), metres.
    pub hinge: [f64; 2],
    /// From the hinge to the free edge along +y, metres (negative: along -y).
    pub width: f64,
    /// Bottom and top, metres.
    pub z: [f64; 2],
}

impl DoorSpec {
    /// The door, closed.
    fn door(&self) -> Door {
        Door {
            name: self.name.clone(),
            hinge: self.hinge,
            width: self.width,
            z: self.z,
            angle: 0.0,
        }
    }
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
    /// The path the pointing fingertip traced in the air, metres.
    #[serde(default)]
    pub traced: Vec<[f64; 3]>,
    /// A door.
    #[serde(default)]
    pub door: Option<DoorSpec>,
    /// Calls that satisfy it.
    pub expected: Vec<Expected>,
    /// How the robot starts.
    #[serde(default)]
    pub robot: RobotStart,
    /// What must hold on the simulated Panda after the program's motions (all of them).
    #[serde(default)]
    pub goals: Vec<Goal>,
}

impl Setup {
    /// Checks that every object a goal or the robot's start names is in the scene.
    fn validate(&self) -> Result<(), String> {
        let known = |label: &str, key: &str| {
            if self.objects.iter().any(|o| o.label == label) {
                Ok(())
            } else {
                Err(format!(
                    "gesture_instruct_expected.toml: scenario {} {key} names {label}, which is not among its objects",
                    self.id
                ))
            }
        };
        for (i, o) in self.objects.iter().enumerate() {
            if self.objects[..i].iter().any(|p| p.label == o.label) {
                return Err(format!(
                    "gesture_instruct_expected.toml: scenario {} has two objects labelled {}",
                    self.id, o.label
                ));
            }
            if o.size.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(format!(
                    "gesture_instruct_expected.toml: scenario {} object {} has size {:?}",
                    self.id, o.label, o.size
                ));
            }
        }
        if let Some(l) = &self.robot.gripper_on {
            known(l, "robot.gripper_on")?;
        }
        if let Some(l) = &self.robot.holding {
            known(l, "robot.holding")?;
        }
        for g in &self.goals {
            match g {
                Goal::ObjectHeld { object }
                | Goal::ObjectNear { object, .. }
                | Goal::HandedOver { object, .. }
                | Goal::Released { object }
                | Goal::ObjectTaken { object }
                | Goal::ObjectMoved { object, .. }
                | Goal::Filled { object, .. }
                | Goal::Turned { object, .. } => known(object, "goals")?,
                Goal::ObjectInside { object, container }
                | Goal::SqueezedOver { object, container } => {
                    known(object, "goals")?;
                    known(container, "goals")?;
                }
                Goal::Drew { on, .. } => known(on, "goals")?,
                Goal::DoorOpen { door, .. } => {
                    if self.door.as_ref().is_none_or(|d| &d.name != door) {
                        return Err(format!(
                            "gesture_instruct_expected.toml: scenario {} goals name door {door}, which it does not have",
                            self.id
                        ));
                    }
                }
                Goal::DrawerOpen { .. }
                | Goal::GripperNear { .. }
                | Goal::GripperMoved { .. }
                | Goal::GripperStill { .. }
                | Goal::StoppedShort { .. }
                | Goal::BaseTurned { .. } => {}
            }
        }
        Ok(())
    }

    /// The scenario's world: the table, its objects, and its door with the cupboard behind.
    pub fn world(&self) -> World {
        let mut world = World::empty();
        for o in &self.objects {
            let mut object = WorldObject::resting(
                &o.label,
                &o.label,
                o.pos,
                0.0,
                [o.size[0] / 2.0, o.size[1] / 2.0, o.size[2] / 2.0],
            );
            object.container = o.container;
            object.fill_m = o.fill;
            world.objects.push(object);
        }
        world.objects.sort_by(|a, b| a.id.cmp(&b.id));
        if let Some(d) = &self.door {
            let (y0, y1) = (d.hinge[1], d.hinge[1] + d.width);
            world.fixtures.push(Fixture {
                name: format!("{}_cupboard", d.name),
                center: [
                    d.hinge[0] + 0.005 + CUPBOARD_DEPTH / 2.0,
                    f64::midpoint(y0, y1),
                    f64::midpoint(d.z[0], d.z[1]),
                ],
                half_extents: [
                    CUPBOARD_DEPTH / 2.0,
                    d.width.abs() / 2.0,
                    (d.z[1] - d.z[0]) / 2.0,
                ],
            });
            world.doors.push(d.door());
        }
        world
    }

    /// The simulated Panda as the scenario starts.
    pub fn robot(&self) -> Result<Panda, String> {
        let mut panda = Panda::new(self.world(), Safety::default());
        let center = |label: &str| {
            self.objects
                .iter()
                .find(|o| o.label == label)
                .map(|o| o.pos)
                .ok_or_else(|| format!("no {label}"))
        };
        if let Some(label) = &self.robot.gripper_on {
            // Plan the approach without the object, then put it between the open fingers.
            let world = panda.state.world.clone();
            panda.state.world.objects.retain(|o| &o.id != label);
            run(
                &mut panda,
                &Primitive::MoveGripperToPos {
                    pos_m: center(label)?,
                },
            )
            .map_err(|e| format!("scenario {}: the start pose: {e}", self.id))?;
            panda.state.world = world;
        }
        if let Some(label) = &self.robot.holding {
            run(
                &mut panda,
                &Primitive::PickUpObjAtPos {
                    pos_m: center(label)?,
                },
            )
            .map_err(|e| format!("scenario {}: the start grasp: {e}", self.id))?;
        }
        if let Some(d) = &self.robot.drew {
            run(
                &mut panda,
                &Primitive::DrawPath {
                    points_m: d.path.clone(),
                },
            )
            .map_err(|e| format!("scenario {}: the start drawing: {e}", self.id))?;
        }
        if let Some(to) = self.robot.moving_to {
            panda
                .start(&Primitive::MoveGripperToPos { pos_m: to })
                .map_err(|f| format!("scenario {}: the start motion: {}", self.id, f.detail))?;
            for _ in 0..MOVING_FOR_STEPS {
                panda.step();
            }
        }
        Ok(panda)
    }
}

/// How long the arm has been under way when a `moving_to` scenario starts, control periods.
const MOVING_FOR_STEPS: usize = 30;

/// Plans and runs one primitive to its end.
fn run(panda: &mut Panda, primitive: &Primitive) -> Result<(), String> {
    panda
        .start(primitive)
        .map_err(|f| format!("{:?}: {}", f.reason, f.detail))?;
    panda.run_to_end();
    Ok(())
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
            setup.validate()?;
            Ok((s, setup))
        })
        .collect()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ReferenceProgram {
    id: String,
    text: String,
}

#[derive(Deserialize)]
struct References {
    program: Vec<ReferenceProgram>,
}

/// The reference programs (`data/gesture_instruct_reference.toml`), by scenario id: one per
/// scenario, written for it (not a planner), the proof that the API can express each.
pub fn reference_programs() -> Result<BTreeMap<String, String>, String> {
    let refs: References = toml::from_str(REFERENCE)
        .map_err(|e| format!("gesture_instruct_reference.toml: {}", e.message()))?;
    let mut out = BTreeMap::new();
    for p in refs.program {
        let text = p.text.trim_start_matches('\n').to_string();
        if out.insert(p.id.clone(), text).is_some() {
            return Err(format!(
                "gesture_instruct_reference.toml: two programs for scenario {}",
                p.id
            ));
        }
    }
    Ok(out)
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
    fn door(&self, name: &str) -> Option<[f64; 3]> {
        let d = self.setup.door.as_ref()?;
        (describe_score(name, &d.name, None) > 0 || name.to_lowercase().contains("door"))
            .then(|| d.door().handle().into())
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
                Value::Vec3(
                    self.find(&n)
                        .or_else(|| self.door(&n))
                        .ok_or_else(|| format!("I see no {n}"))?,
                )
            }
            "get_obj_names" => Value::List(
                self.setup
                    .objects
                    .iter()
                    .map(|o| Value::Str(o.label.clone()))
                    .chain(self.setup.door.iter().map(|d| Value::Str(d.name.clone())))
                    .collect(),
            ),
            "detect_traced_path" => {
                if self.setup.traced.len() < 2 {
                    return Err("I did not see your finger trace a shape".into());
                }
                Value::List(self.setup.traced.iter().copied().map(Value::Vec3).collect())
            }
            "get_drawn_path" => {
                let d = self
                    .setup
                    .robot
                    .drew
                    .as_ref()
                    .ok_or("I have not drawn anything")?;
                Value::List(d.path.iter().copied().map(Value::Vec3).collect())
            }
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
    /// Success: the paper's rule, and the goal state where the scenario has one.
    pub success: bool,
    /// The paper's rule: the right primitive with the right arguments.
    pub rule: bool,
    /// Whether the scenario's goals held on the simulated Panda after the program's motions
    /// (`None` for a scenario without goals; the shipped data gives every scenario some).
    pub goal: Option<bool>,
    /// What the simulated Panda reported when a motion failed.
    pub robot: Option<String>,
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
    let rule = satisfied(&host.calls, setup);
    let (goal, robot) = if setup.goals.is_empty() {
        (None, None)
    } else {
        let (held, robot) = execute(&host.calls, setup);
        (Some(held), robot)
    };
    Outcome {
        id: scenario.id.clone(),
        kind: scenario.kind.clone(),
        success: rule && goal != Some(false),
        rule,
        goal,
        robot,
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

/// Runs the program's motion calls on the scenario's simulated Panda, in order, until one
/// fails; returns whether every goal holds at the end, and the failure.
fn execute(calls: &[(String, Vec<Value>)], setup: &Setup) -> (bool, Option<String>) {
    let mut panda = match setup.robot() {
        Ok(p) => p,
        Err(e) => return (false, Some(e)),
    };
    let start = panda.state.clone();
    let mut failure = None;
    for (name, args) in calls {
        let step = match crate::agent::primitive(name, args) {
            Ok(Some(Primitive::Stop)) => {
                panda.stop();
                panda.run_to_end();
                continue;
            }
            Ok(None | Some(Primitive::Say { .. })) => continue,
            Ok(Some(p)) => {
                // A motion under way (the scenario's start) runs to its end first.
                panda.run_to_end();
                run(&mut panda, &p)
            }
            Err(e) => Err(e),
        };
        if let Err(e) = step {
            failure = Some(format!("{name}: {e}"));
            break;
        }
    }
    panda.run_to_end();
    let held = setup.goals.iter().all(|g| g.achieved(&start, &panda.state));
    (held, failure)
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
