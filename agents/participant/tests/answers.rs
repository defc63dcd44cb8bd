//! The participant answers the robot's confirmation question from the ground truth: yes when
//! the gripper points at the intended target, no otherwise.

mod common;

use deixis_runtime::{Component, ComponentError, Context, Incoming, SimDriver};
use deixis_schemas::{
    decode, Answer, Envelope, ParticipantAnswer, RobotSay, SayKind, StudyTrial, TrialPhase,
};

/// A robot that, once it hears the instruction, points at a fixed object and asks.
struct PointingRobot {
    q: [f64; 7],
}

impl Component for PointingRobot {
    fn id(&self) -> &'static str {
        "panda"
    }
    fn build(&self) -> String {
        "test".into()
    }
    fn subscriptions(&self) -> Vec<String> {
        vec!["speech/words".into()]
    }
    fn start(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        // A real arm publishes its state at 100 Hz; one state ahead of the question is enough
        // here (same-time messages are ordered by stream name, and `robot/say` sorts first).
        let state = common::robot_state(self.q);
        ctx.publish(deixis_schemas::streams::ROBOT_STATE, state);
        Ok(())
    }
    fn handle(&mut self, _input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        ctx.publish(
            deixis_schemas::streams::ROBOT_SAY,
            RobotSay {
                envelope: Envelope::default(),
                text: "Is it this one?".into(),
                kind: SayKind::Question,
            },
        );
        Ok(())
    }
}

fn run(pointed: &str) -> (Vec<Answer>, Vec<StudyTrial>) {
    let (participant, q) = common::participant_and_pointing_arm(pointed, 2);
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(participant)).unwrap();
    sim.add(Box::new(PointingRobot { q })).unwrap();
    let (mut answers, mut trials) = (Vec::new(), Vec::new());
    sim.run_until(u64::MAX, &mut |m| {
        if m.stream == "participant/answer" {
            answers.push(decode::<ParticipantAnswer>(&m.payload).unwrap().answer);
        } else if m.stream == "study/trial" {
            trials.push(decode::<StudyTrial>(&m.payload).unwrap());
        }
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    (answers, trials)
}

#[test]
fn yes_for_the_intended_target_then_the_next_target() {
    let (answers, trials) = run("obj-2");
    assert_eq!(answers, vec![Answer::Yes]);
    let ends: Vec<Option<bool>> = trials
        .iter()
        .filter(|t| t.phase == TrialPhase::End)
        .map(|t| t.planning_ok)
        .collect();
    assert_eq!(
        ends,
        vec![Some(true)],
        "planning succeeded on the first trial"
    );
}

#[test]
fn no_for_another_object_and_the_trial_is_repeated() {
    let (answers, trials) = run("obj-5");
    assert_eq!(answers, vec![Answer::No, Answer::No]);
    let attempts: Vec<(u32, Option<bool>)> = trials
        .iter()
        .filter(|t| t.phase == TrialPhase::End)
        .map(|t| (t.attempt, t.planning_ok))
        .collect();
    assert_eq!(attempts, vec![(0, Some(false)), (1, Some(false))]);
}
