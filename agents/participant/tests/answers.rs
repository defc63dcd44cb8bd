//! The participant answers the robot's confirmation question from the ground truth: yes when
//! the gripper points at the intended target, no otherwise.

use deixis_panda::{Panda, Safety};
use deixis_participant::camera::Camera;
use deixis_participant::hand::DetectorModel;
use deixis_participant::participant::target_position;
use deixis_participant::{Participant, Person, Protocol, Scene};
use deixis_runtime::{Component, ComponentError, Context, Incoming, SimDriver};
use deixis_schemas::{
    decode, Answer, Condition, Envelope, ParticipantAnswer, RobotSay, RobotState, SayKind,
    StudyTrial, Target, TrialPhase,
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
        let state = RobotState {
            envelope: Envelope::default(),
            joint_pos_rad: self.q,
            tcp_pos_base_m: [0.0; 3],
            tcp_rot_base_xyzw: [0.0, 0.0, 0.0, 1.0],
            gripper_width_m: 0.0,
            held_object: None,
            active_command: None,
        };
        ctx.publish("robot/state", state);
        Ok(())
    }
    fn handle(&mut self, _input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        ctx.publish(
            "robot/say",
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
    let scene = Scene::built_in("fetch_tools").unwrap();
    let world = scene.world();
    let target_obj = world.object("obj-2").unwrap();
    let target = Target::Object {
        id: target_obj.id.clone(),
        label: target_obj.label.clone(),
    };
    // Where the robot points: the simulated arm's own point_at_pos.
    let mut panda = Panda::new(world.clone(), Safety::default());
    let at = target_position(
        &world,
        &Target::Object {
            id: pointed.into(),
            label: String::new(),
        },
    )
    .unwrap();
    panda
        .start(&deixis_schemas::Primitive::PointAtPos { pos_m: at.into() })
        .unwrap();
    panda.run_to_end();
    let person = Person {
        pseudonym: "P01".into(),
        native: true,
        pointing_std_rad: 0.03,
        vague: false,
    };
    let protocol = Protocol {
        condition: Condition::N,
        targets: vec![target],
        max_trials: 2,
        asr_error_native: 0.0,
        asr_error_non_native: 0.0,
        rate_hz: 2.0,
        response_timeout_s: 2.0,
        detector: DetectorModel::default(),
    };
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(Participant::new(
        scene,
        person,
        protocol,
        Camera::study_rig(16, 12),
    )))
    .unwrap();
    sim.add(Box::new(PointingRobot { q: panda.state.q }))
        .unwrap();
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
