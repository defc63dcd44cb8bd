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
use deixis_schemas::{streams, EventKind};
use deixis_schemas::{
    Answer, Condition, Envelope, ParticipantAnswer, RobotSay, RobotState, SayKind, SpeechWords,
    StudyTrial, TrialPhase,
};
use nalgebra::Vector3;

use crate::failure::TrialWatch;
use crate::participant::{pointed_at, Outcome};

/// Version of the responder's behaviour, part of its build id. 2: the trial's end marker
/// carries why it failed.
pub const COMPONENT_VERSION: u32 = 2;

/// The replay-mode participant.
pub struct Responder {
    world: World,
    recorded: BTreeMap<u64, Answer>,
    trial: Option<StudyTrial>,
    answered: Option<Answer>,
    /// The participant has given this trial's instruction (its final words): as the live
    /// participant, it answers only questions asked after that (a late question from the
    /// previous trial's program goes unanswered).
    spoken: bool,
    outcome: Outcome,
    tcp: Option<(Vector3<f64>, Vector3<f64>)>,
    /// What the parts reported in this trial, for its failure cause.
    watch: TrialWatch,
    /// The answer was no, to a target the robot showed (`true`) or to nothing (`false`).
    answer_no: Option<bool>,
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
            spoken: false,
            outcome: Outcome::default(),
            tcp: None,
            watch: TrialWatch::new(),
            answer_no: None,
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
            streams::RECORDED_TRIALS.subscription(),
            streams::ROBOT_STATE.subscription(),
            streams::ROBOT_SAY.subscription(),
            streams::SPEECH_WORDS.subscription(),
            streams::ROBOT_COMMAND.subscription(),
            streams::ROBOT_RESULT.subscription(),
            streams::PLAN_PROGRAM.subscription(),
            streams::HAND_GESTURE.subscription(),
        ]
    }

    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let bad = |e: deixis_schemas::DecodeError| {
            ComponentError::new(
                "participant",
                format!("{} message {}: {e}", input.stream, input.envelope.seq),
            )
        };
        self.watch.observe(input);
        match input.kind() {
            Some(EventKind::RecordedTrial) => {
                let mut marker: StudyTrial = input.decode().map_err(bad)?;
                marker.envelope = Envelope::default();
                match marker.phase {
                    TrialPhase::Start => {
                        self.answered = None;
                        self.spoken = false;
                        self.outcome = Outcome::default();
                        self.watch = TrialWatch::new();
                        self.answer_no = None;
                        self.trial = Some(marker.clone());
                    }
                    TrialPhase::End => {
                        marker.planning_ok = self.answered.map(|a| a == Answer::Yes);
                        marker.execution_ok = self.outcome.execution_ok();
                        // What the person said is the recording's, from the trial's start.
                        let said = self.trial.as_ref().and_then(|t| t.said.clone());
                        marker.failure = self.watch.failure(
                            marker.planning_ok == Some(true),
                            marker.execution_ok == Some(true),
                            said.as_deref(),
                            marker.condition == Condition::N,
                            self.answer_no,
                        );
                        self.trial = None;
                    }
                }
                ctx.publish(streams::STUDY_TRIAL, marker);
            }
            Some(EventKind::RobotState) => {
                let s: RobotState = input.decode().map_err(bad)?;
                if s.joint_pos_rad.iter().all(|v| v.is_finite()) {
                    let f = forward(&s.joint_pos_rad).tcp;
                    self.tcp = Some((f.translation.vector, f.rotation * Vector3::z()));
                }
            }
            Some(EventKind::RobotCommand | EventKind::RobotResult) => self.outcome.observe(input),
            Some(EventKind::SpeechWords) => {
                let words: SpeechWords = input.decode().map_err(bad)?;
                self.spoken |= self.trial.is_some() && words.is_final;
            }
            Some(EventKind::RobotSay) => {
                let say: RobotSay = input.decode().map_err(bad)?;
                let Some(trial) = &self.trial else {
                    return Ok(());
                };
                if say.kind != SayKind::Question || self.answered.is_some() || !self.spoken {
                    return Ok(());
                }
                let pointed = self.tcp.and_then(|(p, z)| pointed_at(&self.world, &p, &z));
                let answer = if pointed.as_ref() == Some(&trial.target) {
                    Answer::Yes
                } else {
                    Answer::No
                };
                let counterfactual = self.recorded.get(&trial.trial) != Some(&answer);
                self.answer_no = (answer == Answer::No).then_some(pointed.is_some());
                self.answered = Some(answer);
                self.outcome.answer(answer);
                ctx.publish(
                    streams::PARTICIPANT_ANSWER,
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

#[cfg(test)]
mod tests {
    use super::*;
    use deixis_runtime::SimDriver;
    use deixis_schemas::{encode, Condition, Target};

    fn envelope(source: &str, stream: &str, seq: u64) -> Envelope {
        Envelope {
            source: source.into(),
            stream: stream.into(),
            seq,
            ..Envelope::default()
        }
    }

    /// Like the live participant, the responder answers only questions asked after it gave
    /// the trial's instruction: a late question from the previous trial's program, asked
    /// before the person spoke, goes unanswered.
    #[test]
    fn answers_only_after_the_instruction() {
        let world = crate::Scene::built_in("open_drawers").unwrap().world();
        let mut sim = SimDriver::new(1, 0);
        sim.add(Box::new(Responder::new(world, BTreeMap::new())))
            .unwrap();
        let s = 1_000_000_000_u64;
        let marker = StudyTrial {
            envelope: envelope("participant", "study/trial", 0),
            trial: 4,
            task: "open_drawers".into(),
            condition: Condition::M,
            target_index: 2,
            attempt: 1,
            target: Target::Drawer { row: 2, col: 5 },
            phase: TrialPhase::Start,
            planning_ok: None,
            execution_ok: None,
            said: None,
            failure: None,
        };
        let question = |seq| RobotSay {
            envelope: envelope("panda", "robot/say", seq),
            text: "Is this the drawer you mean?".into(),
            kind: SayKind::Question,
        };
        let words = SpeechWords {
            envelope: envelope("participant", "speech/words", 0),
            utterance: 5,
            words: Vec::new(),
            text: "open the drawer in row 3, column 6".into(),
            is_final: true,
        };
        sim.inject(streams::RECORDED_TRIALS.name(), encode(&marker), s)
            .unwrap();
        sim.inject("robot/say", encode(&question(0)), 2 * s)
            .unwrap();
        sim.inject("speech/words", encode(&words), 3 * s).unwrap();
        sim.inject("robot/say", encode(&question(1)), 4 * s)
            .unwrap();
        let mut answers = Vec::new();
        sim.run_until(5 * s, &mut |o| {
            if o.stream == "participant/answer" {
                answers.push(o.stamp_ns);
            }
        });
        assert!(sim.errors().is_empty(), "{:?}", sim.errors());
        assert_eq!(answers, vec![4 * s]);
    }
}
