//! The confirmation protocol in a session: the simulated participant asks for a drawer in
//! words, the language-only planner repeats it, the simulated Panda points at it, asks, hears
//! "yes" and opens it.

use deixis_panda::{RobotAgent, Safety};
use deixis_participant::camera::Camera;
use deixis_participant::hand::DetectorModel;
use deixis_participant::{Participant, Person, Protocol, Scene};
use deixis_planner::PlannerAgent;
use deixis_runtime::SimDriver;
use deixis_schemas::{
    decode, Answer, Condition, ParticipantAnswer, PlanProgram, RobotCommand, RobotResult, RobotSay,
    StudyTrial, Target, TrialPhase,
};

#[test]
fn language_only_trial_opens_the_named_drawer() {
    let scene = Scene::built_in("open_drawers").unwrap();
    let world = scene.world();
    let person = Person {
        pseudonym: "P01".into(),
        native: true,
        pointing_std_rad: 0.03,
        vague: false,
        lacks_tool_names: false,
    };
    let protocol = Protocol {
        condition: Condition::M,
        targets: vec![
            Target::Drawer { row: 2, col: 4 },
            Target::Drawer { row: 5, col: 1 },
        ],
        max_trials: 3,
        asr_error_native: 0.0,
        asr_error_non_native: 0.0,
        rate_hz: 1.0,
        response_timeout_s: 30.0,
        detector: DetectorModel::default(),
        language: deixis_participant::LanguageModel::default(),
    };
    let mut sim = SimDriver::new(11, 0);
    sim.add(Box::new(Participant::new(
        scene,
        person,
        protocol,
        Camera::study_rig(16, 12),
    )))
    .unwrap();
    sim.add(Box::new(RobotAgent::new(world, Safety::default())))
        .unwrap();
    sim.add(Box::new(PlannerAgent::new())).unwrap();
    let mut out = Vec::new();
    // The robot publishes its state forever: run two minutes of virtual time.
    sim.run_until(120_000_000_000, &mut |m| {
        if m.stream != "robot/state" && !m.stream.starts_with("camera/") {
            out.push((m.stream.clone(), m.payload.clone()));
        }
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    let said: Vec<String> = out
        .iter()
        .filter(|(s, _)| s == "robot/say")
        .map(|(_, p)| decode::<RobotSay>(p).unwrap().text)
        .collect();
    assert_eq!(
        said[0],
        "You asked me to open the drawer in row 3, column 5."
    );
    assert_eq!(said[1], "Is this the drawer you mean?");
    assert!(
        said.contains(&"You asked me to open the drawer in row 6, column 2.".to_string()),
        "{said:?}"
    );
    let answers: Vec<Answer> = out
        .iter()
        .filter(|(s, _)| s == "participant/answer")
        .map(|(_, p)| decode::<ParticipantAnswer>(p).unwrap().answer)
        .collect();
    assert_eq!(answers, vec![Answer::Yes, Answer::Yes]);
    // The drawer commands all succeeded.
    let commands: Vec<RobotCommand> = out
        .iter()
        .filter(|(s, _)| s == "robot/command")
        .map(|(_, p)| decode(p).unwrap())
        .collect();
    let results: Vec<RobotResult> = out
        .iter()
        .filter(|(s, _)| s == "robot/result")
        .map(|(_, p)| decode(p).unwrap())
        .collect();
    let opens: Vec<u64> = commands
        .iter()
        .filter(|c| {
            matches!(
                c.primitive,
                deixis_schemas::Primitive::OpenDrawerAtPos { .. }
            )
        })
        .map(|c| c.command_id)
        .collect();
    assert_eq!(opens.len(), 2);
    for id in opens {
        let r = results
            .iter()
            .find(|r| r.command_id == id)
            .expect("a result");
        assert!(r.ok, "open drawer failed: {}", r.detail);
    }
    let ends: Vec<Option<bool>> = out
        .iter()
        .filter(|(s, _)| s == "study/trial")
        .map(|(_, p)| decode::<StudyTrial>(p).unwrap())
        .filter(|t| t.phase == TrialPhase::End)
        .map(|t| t.planning_ok)
        .collect();
    assert_eq!(ends, vec![Some(true), Some(true)]);
    let programs = out.iter().filter(|(s, _)| s == "plan/program").count();
    assert_eq!(programs, 2);
    let p: PlanProgram = decode(&out.iter().find(|(s, _)| s == "plan/program").unwrap().1).unwrap();
    assert_eq!(p.planner, "language-baseline");
}

/// Says one final utterance when the session starts, as a speech agent would.
struct Speaker(deixis_schemas::SpeechWords);

impl Speaker {
    /// `text` with its words (0.3 s each), or none (`timed` false).
    fn new(text: &str, timed: bool) -> Self {
        let words = text
            .split(' ')
            .filter(|_| timed)
            .enumerate()
            .map(|(i, w)| deixis_schemas::Word {
                text: w.into(),
                start_ns: 300_000_000 * i as u64,
                end_ns: 300_000_000 * (i as u64 + 1),
                confidence: 0.93,
            })
            .collect();
        Self(deixis_schemas::SpeechWords {
            envelope: deixis_schemas::Envelope::default(),
            utterance: 1,
            words,
            text: text.into(),
            is_final: true,
        })
    }
}

impl deixis_runtime::Component for Speaker {
    fn id(&self) -> &'static str {
        "speech"
    }
    fn build(&self) -> String {
        "t".into()
    }
    fn subscriptions(&self) -> Vec<String> {
        Vec::new()
    }
    fn start(
        &mut self,
        ctx: &mut deixis_runtime::Context<'_>,
    ) -> Result<(), deixis_runtime::ComponentError> {
        ctx.publish(deixis_schemas::streams::SPEECH_WORDS, self.0.clone());
        Ok(())
    }
    fn handle(
        &mut self,
        _: &deixis_runtime::Incoming,
        _: &mut deixis_runtime::Context<'_>,
    ) -> Result<(), deixis_runtime::ComponentError> {
        Ok(())
    }
}

#[test]
fn an_instruction_without_row_and_column_is_answered_aloud() {
    let mut sim = SimDriver::new(1, 0);
    sim.add(Box::new(Speaker::new("open that one please", false)))
        .unwrap();
    sim.add(Box::new(PlannerAgent::new())).unwrap();
    let mut said = Vec::new();
    sim.run_until(1_000_000_000, &mut |m| {
        if m.stream == "robot/command" {
            if let deixis_schemas::Primitive::Say { text } =
                decode::<RobotCommand>(&m.payload).unwrap().primitive
            {
                said.push(text);
            }
        }
    });
    assert_eq!(said.len(), 1);
    assert!(
        said[0].starts_with("Sorry, I did not understand."),
        "{said:?}"
    );
}

/// What the planner publishes on `plan/program` for one instruction (its words 0.3 s each)
/// with no pointing ever seen.
fn programs_for(instruction: &str, backend: deixis_planner::agent::Backend) -> Vec<PlanProgram> {
    let mut sim = SimDriver::new(1, 0);
    sim.add(Box::new(Speaker::new(instruction, true))).unwrap();
    sim.add(Box::new(PlannerAgent::with_backend(
        backend,
        deixis_grounding::referent::Method::Paper,
    )))
    .unwrap();
    let mut programs = Vec::new();
    sim.run_until(3_000_000_000, &mut |m| {
        if m.stream == "plan/program" {
            programs.push(decode::<PlanProgram>(&m.payload).unwrap());
        }
    });
    programs
}

/// A planner backend that always answers with the same program.
struct Fixed(&'static str);
impl deixis_planner::ProgramSource for Fixed {
    fn name(&self) -> String {
        "fixed".into()
    }
    fn program(
        &mut self,
        _: &deixis_schemas::PlanRequest,
        _: &mut deixis_runtime::Context<'_>,
    ) -> Result<String, String> {
        Ok(self.0.into())
    }
}

/// The planner says why it has no program in a typed field of `plan/program`, whatever it
/// says aloud: a deictic instruction with no pointing seen is a gesture not detected, words
/// it has no program for are not understood, and a program that fails for want of the
/// pointing it asks for is a gesture not detected too.
#[test]
fn the_planner_types_why_it_has_no_program() {
    use deixis_planner::agent::Backend;
    use deixis_schemas::PlanFailure;
    let p = programs_for("give me that tool", Backend::Rules);
    assert_eq!(p.len(), 1, "{p:?}");
    assert_eq!(p[0].failure, Some(PlanFailure::GestureNotDetected));
    assert!(p[0].program.is_empty() && !p[0].detail.is_empty(), "{p:?}");
    let p = programs_for("sing me a song", Backend::Rules);
    assert_eq!(p.len(), 1, "{p:?}");
    assert_eq!(p[0].failure, Some(PlanFailure::NotUnderstood));
    // A program that asks for the referred object: with no pointing the call fails while
    // running, so the program is published, then its failure.
    let pointing = "point_at_pos(detect_referred_obj_pos('tool'))\n";
    let p = programs_for(
        "give me that tool",
        Backend::Other(Box::new(Fixed(pointing))),
    );
    let failures: Vec<_> = p.iter().map(|p| p.failure).collect();
    assert_eq!(
        failures,
        [None, Some(PlanFailure::GestureNotDetected)],
        "{p:?}"
    );
    assert_eq!(p[0].program, pointing);
    assert!(p[1].program.is_empty());
    // A program that fails on its own: a code bug; one that does not parse: the same, on the
    // one message that carries it.
    let p = programs_for(
        "give me that tool",
        Backend::Other(Box::new(Fixed("x = [1][5]\n"))),
    );
    let failures: Vec<_> = p.iter().map(|p| p.failure).collect();
    assert_eq!(failures, [None, Some(PlanFailure::ProgramError)], "{p:?}");
    let p = programs_for(
        "give me that tool",
        Backend::Other(Box::new(Fixed("x = = 1\n"))),
    );
    assert_eq!(p.len(), 1, "{p:?}");
    assert_eq!(p[0].failure, Some(PlanFailure::ProgramError));
    assert_eq!(p[0].program, "x = = 1\n");
    // A request that needs no pointing, planned right: no failure.
    let p = programs_for(
        "open the drawer in row three column five",
        Backend::LanguageBaseline,
    );
    assert_eq!(p.len(), 1, "{p:?}");
    assert_eq!(p[0].failure, None);
    assert!(!p[0].program.is_empty());
}

/// The instruction "open the drawer in row 3, column 5", then, `answer_at_s` into the session,
/// `answer` in words (as a recogniser hears it): the robot commands the planner sent.
fn drawer_trial_answered_in_words(answer: &str, answer_at_s: u64) -> Vec<RobotCommand> {
    use deixis_schemas::{encode, Envelope, SpeechWords};
    let scene = Scene::built_in("open_drawers").unwrap();
    let mut sim = SimDriver::new(5, 0);
    sim.add(Box::new(RobotAgent::new(scene.world(), Safety::default())))
        .unwrap();
    sim.add(Box::new(PlannerAgent::new())).unwrap();
    let words = |utterance: u64, text: &str, seq: u64| {
        encode(&SpeechWords {
            envelope: Envelope {
                source: "speech".into(),
                build: "test".into(),
                stream: "speech/words".into(),
                seq,
                stamp_ns: 0,
                causes: Vec::new(),
            },
            utterance,
            words: Vec::new(),
            text: text.into(),
            is_final: true,
        })
    };
    sim.inject(
        "speech/words",
        words(1, "open the drawer in row 3 column 5", 0),
        1_000_000_000,
    )
    .unwrap();
    sim.inject(
        "speech/words",
        words(2, answer, 1),
        answer_at_s * 1_000_000_000,
    )
    .unwrap();
    let mut commands = Vec::new();
    sim.run_until(60_000_000_000, &mut |m| {
        if m.stream == "robot/command" {
            commands.push(decode::<RobotCommand>(&m.payload).unwrap());
        }
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    commands
}

fn opens(commands: &[RobotCommand]) -> usize {
    commands
        .iter()
        .filter(|c| {
            matches!(
                c.primitive,
                deixis_schemas::Primitive::OpenDrawerAtPos { .. }
            )
        })
        .count()
}

/// Issue 19: with no `participant/answer` (a live study where the person answers aloud), the
/// question is answered by what the recogniser heard: "Yes." opens the drawer, "No." does
/// not, and neither is planned as an instruction of its own.
#[test]
fn a_spoken_yes_or_no_answers_the_robots_question() {
    let yes = drawer_trial_answered_in_words("Yes.", 20);
    assert_eq!(opens(&yes), 1, "{yes:?}");
    let no = drawer_trial_answered_in_words("no, that's not it", 20);
    assert_eq!(opens(&no), 0, "{no:?}");
    // A yes before any question is dropped, not planned (it would be a second program).
    let early = drawer_trial_answered_in_words("yeah", 1);
    assert_eq!(opens(&early), 0, "{early:?}");
}
