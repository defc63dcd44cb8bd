//! The participant waits for the robot: while the robot moves or speaks it keeps waiting for
//! the question (past its response timeout), and once it said yes the trial ends shortly after
//! the robot reports the goal's result; a silent robot gets the response timeout only.

use deixis_panda::{Panda, Safety};
use deixis_participant::camera::Camera;
use deixis_participant::hand::DetectorModel;
use deixis_participant::participant::target_position;
use deixis_participant::{Participant, Person, Protocol, Scene};
use deixis_runtime::{Component, ComponentError, Context, Incoming, SimDriver};
use deixis_schemas::{
    decode, Answer, Condition, Envelope, ParticipantAnswer, Primitive, RobotCommand, RobotResult,
    RobotSay, RobotState, SayKind, StudyTrial, Target, TrialPhase,
};

const S: u64 = 1_000_000_000;
const TICK: u64 = 1;
const ASK: u64 = 2;
const DONE: u64 = 3;

/// A robot that, on the instruction, moves for `busy_s` (or stands still, `moving: false`),
/// then points at obj-2 and asks; on "yes" it hands over, reporting after `execute_s`.
struct SlowRobot {
    q: [f64; 7],
    busy_s: u64,
    moving: bool,
    execute_s: u64,
    /// The arm moves until then.
    until_ns: u64,
}

impl SlowRobot {
    fn state(q: [f64; 7]) -> RobotState {
        RobotState {
            envelope: Envelope::default(),
            joint_pos_rad: q,
            tcp_pos_base_m: [0.0; 3],
            tcp_rot_base_xyzw: [0.0, 0.0, 0.0, 1.0],
            gripper_width_m: 0.0,
            held_object: None,
            active_command: None,
        }
    }
}

impl Component for SlowRobot {
    fn id(&self) -> &'static str {
        "panda"
    }
    fn build(&self) -> String {
        "test".into()
    }
    fn subscriptions(&self) -> Vec<String> {
        vec!["speech/words".into(), "participant/answer".into()]
    }
    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let now = ctx.now_ns();
        if input.stream == "speech/words" {
            if self.moving {
                self.until_ns = now + self.busy_s * S;
                ctx.set_timer(now + S / 10, TICK);
            }
            ctx.set_timer(now + self.busy_s * S, ASK);
        } else if decode::<ParticipantAnswer>(&input.payload).is_ok_and(|a| a.answer == Answer::Yes)
        {
            ctx.publish(
                "robot/command",
                RobotCommand {
                    envelope: Envelope::default(),
                    command_id: 7,
                    primitive: Primitive::HandOverAtPos {
                        pos_m: [0.8, 0.0, 0.3],
                    },
                },
            );
            // The arm moves all through the hand-over.
            self.until_ns = now + self.execute_s * S;
            ctx.set_timer(now + S / 10, TICK);
            ctx.set_timer(now + self.execute_s * S, DONE);
        }
        Ok(())
    }
    fn on_timer(&mut self, token: u64, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let now = ctx.now_ns();
        match token {
            TICK if now < self.until_ns => {
                // On the way: joints that change every tick.
                let mut q = self.q;
                q[0] += (self.until_ns - now) as f64 / S as f64 * 0.05;
                ctx.publish("robot/state", Self::state(q));
                ctx.set_timer(now + S / 10, TICK);
            }
            ASK => {
                ctx.publish("robot/state", Self::state(self.q));
                ctx.publish(
                    "robot/say",
                    RobotSay {
                        envelope: Envelope::default(),
                        text: "Is it this one?".into(),
                        kind: SayKind::Question,
                    },
                );
            }
            DONE => {
                ctx.publish(
                    "robot/result",
                    RobotResult {
                        envelope: Envelope::default(),
                        command_id: 7,
                        ok: true,
                        failure: None,
                        detail: "done".into(),
                    },
                );
            }
            _ => {}
        }
        Ok(())
    }
}

/// Answers, end markers and the end times relative to the last robot result.
fn run(busy_s: u64, moving: bool) -> (Vec<Answer>, Vec<(StudyTrial, u64)>, Vec<u64>) {
    let scene = Scene::built_in("fetch_tools").unwrap();
    let world = scene.world();
    let obj = world.object("obj-2").unwrap();
    let target = Target::Object {
        id: obj.id.clone(),
        label: obj.label.clone(),
    };
    let mut panda = Panda::new(world.clone(), Safety::default());
    let at = target_position(&world, &target).unwrap();
    panda
        .start(&Primitive::PointAtPos { pos_m: at.into() })
        .unwrap();
    panda.run_to_end();
    let protocol = Protocol {
        condition: Condition::N,
        targets: vec![target],
        max_trials: 1,
        asr_error_native: 0.0,
        asr_error_non_native: 0.0,
        rate_hz: 2.0,
        response_timeout_s: 2.0,
        detector: DetectorModel::default(),
    };
    let person = Person {
        pseudonym: "P01".into(),
        native: true,
        pointing_std_rad: 0.03,
        vague: false,
    };
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(Participant::new(
        scene,
        person,
        protocol,
        Camera::study_rig(16, 12),
    )))
    .unwrap();
    sim.add(Box::new(SlowRobot {
        q: panda.state.q,
        busy_s,
        moving,
        execute_s: 6,
        until_ns: 0,
    }))
    .unwrap();
    let (mut answers, mut ends, mut results) = (Vec::new(), Vec::new(), Vec::new());
    sim.run_until(120 * S, &mut |m| match m.stream.as_str() {
        "participant/answer" => {
            answers.push(decode::<ParticipantAnswer>(&m.payload).unwrap().answer);
        }
        "robot/result" => results.push(m.stamp_ns),
        "study/trial" => {
            let t = decode::<StudyTrial>(&m.payload).unwrap();
            if t.phase == TrialPhase::End {
                ends.push((t, m.stamp_ns));
            }
        }
        _ => {}
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    (answers, ends, results)
}

#[test]
fn waits_while_the_robot_works_then_ends_after_its_result() {
    // The question comes 5 s after the instruction, well past the 2 s timeout, but the robot
    // was moving all along: the person answers, and the trial ends 0.5 s after the hand-over
    // is reported (6 s after the answer), with execution success.
    let (answers, ends, results) = run(5, true);
    assert_eq!(answers, vec![Answer::Yes]);
    assert_eq!(ends.len(), 1);
    let (marker, at) = &ends[0];
    assert_eq!(marker.planning_ok, Some(true));
    assert_eq!(marker.execution_ok, Some(true));
    assert_eq!(*at, results[0] + S / 2);
}

#[test]
fn a_silent_robot_gets_only_the_response_timeout() {
    // The same late question from a robot that neither moved nor spoke: the trial has
    // already ended, unanswered.
    let (answers, ends, _) = run(5, false);
    assert!(answers.is_empty());
    assert_eq!(ends.len(), 1);
    assert_eq!(ends[0].0.planning_ok, None);
}
