//! The participant in a replay: its sensor streams and speech come from the recording; what
//! it does in answer to the robot is decided anew.
//!
//! It republishes the recorded trial markers (fed to it as `recorded/study/trial`), answers
//! the robot's questions from the trial's ground truth (the target the gripper points at, as
//! the live participant does), and closes each trial with the new outcome. An answer that the
//! recording does not hold for that trial (the robot asked where it had not, or the answer
//! differs) is marked counterfactual, and so is everything the trial concludes from it.

use std::collections::BTreeMap;

use deixis_panda::kinematics::forward;
use deixis_panda::world::World;
use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::{
    Answer, Envelope, ParticipantAnswer, RobotSay, RobotState, SayKind, StudyTrial, TrialPhase,
};
use nalgebra::Vector3;

use crate::participant::{pointed_at, Outcome};

/// Version of the responder's behaviour, part of its build id.
pub const COMPONENT_VERSION: u32 = 1;

/// The stream recorded trial markers are fed on.
pub const RECORDED_TRIALS: &str = "recorded/study/trial";

/// The replay-mode participant.
pub struct Responder {
    world: World,
    recorded: BTreeMap<u64, Answer>,
    trial: Option<StudyTrial>,
    answered: Option<Answer>,
    outcome: Outcome,
    tcp: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl Responder {
    /// A responder in a scene's world; `recorded` holds the answer the recording has for each
    /// trial (by trial number).
    pub fn new(world: World, recorded: BTreeMap<u64, Answer>) -> Self {
        Self {
            world,
            recorded,
            trial: None,
            answered: None,
            outcome: Outcome::default(),
            tcp: None,
        }
    }
}

impl Component for Responder {
    fn id(&self) -> &'static str {
        "participant"
    }

    fn build(&self) -> String {
        format!(
            "deixis-participant/{}+responder+c{COMPONENT_VERSION}",
            env!("CARGO_PKG_VERSION")
        )
    }

    fn subscriptions(&self) -> Vec<String> {
        vec![
            RECORDED_TRIALS.into(),
            "robot/state".into(),
            "robot/say".into(),
            "robot/command".into(),
            "robot/result".into(),
        ]
    }

    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let bad = |e: deixis_schemas::DecodeError| {
            ComponentError::new(
                "participant",
                format!("{} message {}: {e}", input.stream, input.envelope.seq),
            )
        };
        match input.stream.as_str() {
            RECORDED_TRIALS => {
                let mut marker: StudyTrial = input.decode().map_err(bad)?;
                marker.envelope = Envelope::default();
                match marker.phase {
                    TrialPhase::Start => {
                        self.answered = None;
                        self.outcome = Outcome::default();
                        self.trial = Some(marker.clone());
                    }
                    TrialPhase::End => {
                        marker.planning_ok = self.answered.map(|a| a == Answer::Yes);
                        marker.execution_ok = self.outcome.execution_ok();
                        self.trial = None;
                    }
                }
                ctx.publish("study/trial", marker);
            }
            "robot/state" => {
                let s: RobotState = input.decode().map_err(bad)?;
                if s.joint_pos_rad.iter().all(|v| v.is_finite()) {
                    let f = forward(&s.joint_pos_rad).tcp;
                    self.tcp = Some((f.translation.vector, f.rotation * Vector3::z()));
                }
            }
            "robot/command" | "robot/result" => self.outcome.observe(input),
            "robot/say" => {
                let say: RobotSay = input.decode().map_err(bad)?;
                let Some(trial) = &self.trial else {
                    return Ok(());
                };
                if say.kind != SayKind::Question || self.answered.is_some() {
                    return Ok(());
                }
                let pointed = self.tcp.and_then(|(p, z)| pointed_at(&self.world, &p, &z));
                let answer = if pointed.as_ref() == Some(&trial.target) {
                    Answer::Yes
                } else {
                    Answer::No
                };
                let counterfactual = self.recorded.get(&trial.trial) != Some(&answer);
                self.answered = Some(answer);
                self.outcome.answer(answer);
                ctx.publish(
                    "participant/answer",
                    ParticipantAnswer {
                        envelope: Envelope::default(),
                        answer,
                        counterfactual,
                    },
                );
            }
            _ => {}
        }
        Ok(())
    }
}
