//! The participant waits for the robot: while the robot moves or speaks it keeps waiting for
//! the question (past its response timeout), and once it said yes the trial ends shortly after
//! the robot reports the goal's result; a silent robot gets the response timeout only.

mod common;

use deixis_runtime::{Component, ComponentError, Context, Incoming, SimDriver};
use deixis_schemas::{
    decode, Answer, Envelope, ParticipantAnswer, Primitive, RobotCommand, RobotResult, RobotSay,
    SayKind, StudyTrial, TrialPhase,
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
                deixis_schemas::streams::ROBOT_COMMAND,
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
                ctx.publish(deixis_schemas::streams::ROBOT_STATE, common::robot_state(q));
                ctx.set_timer(now + S / 10, TICK);
            }
            ASK => {
                ctx.publish(
                    deixis_schemas::streams::ROBOT_STATE,
                    common::robot_state(self.q),
                );
                ctx.publish(
                    deixis_schemas::streams::ROBOT_SAY,
                    RobotSay {
                        envelope: Envelope::default(),
                        text: "Is it this one?".into(),
                        kind: SayKind::Question,
                    },
                );
            }
            DONE => {
                ctx.publish(
                    deixis_schemas::streams::ROBOT_RESULT,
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
    let (participant, q) = common::participant_and_pointing_arm("obj-2", 1);
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(participant)).unwrap();
    sim.add(Box::new(SlowRobot {
        q,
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
