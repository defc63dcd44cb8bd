//! Why a trial failed, decided where the trial ends (the participant, or the responder of a
//! re-run) from typed reports of the parts: the planner's `plan/program` failure, the gestures
//! the hand agent reported, the words the recogniser reported beside what the person said,
//! the person's answer and what the robot showed. Nothing here reads what the robot said, so
//! a planner that phrases its apologies differently is counted the same.

use deixis_runtime::Incoming;
use deixis_schemas::{EventKind, Gesture, PlanFailure, PlanProgram, SpeechWords, TrialFailure};

/// What one trial's reports said, gathered as they arrive.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrialWatch {
    /// The first final words of the trial: the instruction as recognised.
    heard: Option<String>,
    /// The last failure the planner reported in the trial.
    plan_failure: Option<PlanFailure>,
    /// Gesture labels the hand agent reported in the trial (not `unknown`), first seen first.
    gestures: Vec<String>,
}

impl TrialWatch {
    /// A watch for a trial that starts now.
    pub fn new() -> Self {
        Self::default()
    }

    /// Words the watcher's own agent reported as the recogniser (the simulated participant's).
    pub fn heard(&mut self, words: &SpeechWords) {
        if words.is_final && self.heard.is_none() {
            self.heard = Some(words.text.clone());
        }
    }

    /// Takes a report; other streams, and messages that do not decode, are ignored (each
    /// agent's own decoder counts those).
    pub fn observe(&mut self, input: &Incoming) {
        match input.kind() {
            Some(EventKind::SpeechWords) => {
                if let Ok(w) = input.decode::<SpeechWords>() {
                    self.heard(&w);
                }
            }
            Some(EventKind::PlanProgram) => {
                if let Ok(p) = input.decode::<PlanProgram>() {
                    if p.failure.is_some() {
                        self.plan_failure = p.failure;
                    }
                }
            }
            Some(EventKind::Gesture) => {
                if let Ok(g) = input.decode::<Gesture>() {
                    if g.label != "unknown" && !self.gestures.contains(&g.label) {
                        self.gestures.push(g.label);
                    }
                }
            }
            _ => {}
        }
    }

    /// Why the trial failed; `None` when it succeeded.
    ///
    /// - `planning_ok` and `execution_ok` are the trial's outcome; `said` is what the person
    ///   meant to say; `pointed` whether the person pointed; `answer_no` is `Some(true)` when
    ///   the person said no to a target the robot showed and `Some(false)` to nothing they
    ///   could tell.
    /// - The first fault along the chain counts, in the order the paper's figures take them: a
    ///   confirmed target the robot could not reach is an execution failure; otherwise misheard
    ///   words, then the planner's report, then the person's no.
    pub fn failure(
        &self,
        planning_ok: bool,
        execution_ok: bool,
        said: Option<&str>,
        pointed: bool,
        answer_no: Option<bool>,
    ) -> Option<TrialFailure> {
        if planning_ok {
            return (!execution_ok).then_some(TrialFailure::ExecutionFailure);
        }
        if let (Some(said), Some(heard)) = (said, &self.heard) {
            if !same_words(said, heard) {
                return Some(TrialFailure::AsrMisrecognition);
            }
        }
        match self.plan_failure {
            Some(PlanFailure::GestureNotDetected) => {
                let other = self.gestures.iter().any(|g| g != "pointing");
                return Some(if pointed && other {
                    TrialFailure::GestureMisclassified
                } else {
                    TrialFailure::GestureNotDetected
                });
            }
            Some(PlanFailure::ProgramError) => return Some(TrialFailure::PlannerCodeBug),
            Some(PlanFailure::NotUnderstood) => return Some(TrialFailure::NoPlan),
            None => {}
        }
        Some(match answer_no {
            Some(true) => TrialFailure::WrongReferent,
            Some(false) => TrialFailure::PersonSaidNo,
            None => TrialFailure::NoPlan,
        })
    }
}

/// Whether two utterances are the same words: case, punctuation and spacing aside, and a
/// number written as digits ("row 3", "3rd") the same as in words ("row three", "third"), as
/// recognisers write them either way.
pub fn same_words(a: &str, b: &str) -> bool {
    words(a) == words(b)
}

fn words(text: &str) -> Vec<String> {
    const NUMBERS: [(&str, &str, &str); 10] = [
        ("0", "zero", "zeroth"),
        ("1", "one", "first"),
        ("2", "two", "second"),
        ("3", "three", "third"),
        ("4", "four", "fourth"),
        ("5", "five", "fifth"),
        ("6", "six", "sixth"),
        ("7", "seven", "seventh"),
        ("8", "eight", "eighth"),
        ("9", "nine", "ninth"),
    ];
    text.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| {
            let w = w.to_lowercase();
            for (digit, cardinal, ordinal) in NUMBERS {
                if w == digit {
                    return cardinal.to_string();
                }
                let suffixed = ["st", "nd", "rd", "th"]
                    .iter()
                    .any(|s| w.strip_prefix(digit) == Some(s));
                if suffixed {
                    return ordinal.to_string();
                }
            }
            w
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use deixis_schemas::{encode, Envelope};

    fn incoming(stream: &str, payload: Vec<u8>) -> Incoming {
        Incoming::from_payload(stream, payload).unwrap()
    }

    fn words(text: &str) -> Incoming {
        incoming(
            "speech/words",
            encode(&SpeechWords {
                envelope: Envelope::default(),
                utterance: 1,
                words: Vec::new(),
                text: text.into(),
                is_final: true,
            }),
        )
    }

    fn plan(failure: Option<PlanFailure>) -> Incoming {
        incoming(
            "plan/program",
            encode(&PlanProgram {
                envelope: Envelope::default(),
                trial: 1,
                planner: "rules".into(),
                program: String::new(),
                failure,
                detail: String::new(),
            }),
        )
    }

    fn gesture(label: &str) -> Incoming {
        incoming(
            "hand/gesture",
            encode(&Gesture {
                envelope: Envelope::default(),
                handedness: deixis_schemas::Handedness::Right,
                label: label.into(),
                confidence: 0.9,
                start_ns: 0,
                end_ns: 0,
                size_m: None,
            }),
        )
    }

    #[test]
    fn recognisers_writing_numbers_as_digits_are_not_mishearing() {
        assert!(same_words(
            "open the drawer in row three column five",
            " Open the drawer in row 3, column 5."
        ));
        assert!(same_words("the third one", "The 3rd one"));
        assert!(!same_words("open that drawer", "open that door"));
        assert!(!same_words("give me that tool", "give me that"));
    }

    /// Each cause comes from the report of the part that failed, first fault first.
    #[test]
    fn the_first_fault_along_the_chain_is_the_cause() {
        let said = Some("open that drawer");
        let mut w = TrialWatch::new();
        assert_eq!(w.failure(true, true, said, true, None), None);
        assert_eq!(
            w.failure(true, false, said, true, None),
            Some(TrialFailure::ExecutionFailure)
        );
        // Nothing reported: the planner never answered.
        assert_eq!(
            w.failure(false, false, said, true, None),
            Some(TrialFailure::NoPlan)
        );
        w.observe(&words("open that drawer"));
        w.observe(&plan(Some(PlanFailure::GestureNotDetected)));
        assert_eq!(
            w.failure(false, false, said, true, None),
            Some(TrialFailure::GestureNotDetected)
        );
        // The hand agent saw the pointing hand as another gesture.
        w.observe(&gesture("open_palm"));
        assert_eq!(
            w.failure(false, false, said, true, None),
            Some(TrialFailure::GestureMisclassified)
        );
        // ... which is no misclassification when the person did not point.
        assert_eq!(
            w.failure(false, false, said, false, None),
            Some(TrialFailure::GestureNotDetected)
        );
        w.observe(&plan(Some(PlanFailure::ProgramError)));
        assert_eq!(
            w.failure(false, false, said, true, None),
            Some(TrialFailure::PlannerCodeBug)
        );
        // Misheard words come before what the planner made of them; a later utterance (the
        // spoken answer) is not the instruction.
        let mut w = TrialWatch::new();
        w.observe(&words("open that door"));
        w.observe(&words("open that drawer"));
        w.observe(&plan(Some(PlanFailure::NotUnderstood)));
        assert_eq!(
            w.failure(false, false, said, true, Some(true)),
            Some(TrialFailure::AsrMisrecognition)
        );
        let mut w = TrialWatch::new();
        w.observe(&words("open that drawer"));
        assert_eq!(
            w.failure(false, false, said, true, Some(true)),
            Some(TrialFailure::WrongReferent)
        );
        assert_eq!(
            w.failure(false, false, said, true, Some(false)),
            Some(TrialFailure::PersonSaidNo)
        );
        w.observe(&plan(Some(PlanFailure::NotUnderstood)));
        assert_eq!(
            w.failure(false, false, said, true, None),
            Some(TrialFailure::NoPlan)
        );
    }
}
