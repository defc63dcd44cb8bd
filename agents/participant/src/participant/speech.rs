//! What the person says: the instruction in the trial's condition (with the language-only
//! difficulty and a recogniser's mishearings) and, with a voice, the answers aloud.

use deixis_runtime::{ComponentError, Context};
use deixis_schemas::{Answer, Condition, Envelope, SpeechWords, Target, Word};

use super::{Participant, ANSWER_REACTION_NS, ENDPOINT_DELAY_NS, TIMER_SPEECH_END};
use crate::scene::Task;

pub(super) fn ordinal(n: u32) -> &'static str {
    [
        "one", "two", "three", "four", "five", "six", "seven", "eight",
    ]
    .get(n as usize)
    .copied()
    .unwrap_or("many")
}

/// Words a recogniser mishears, as Whisper did on espeak's voice and on real speech.
pub(super) const CONFUSIONS: [(&str, &str); 10] = [
    ("drawer", "door"),
    ("screwdriver", "crew driver"),
    ("row", "rose"),
    ("column", "calm"),
    ("three", "tree"),
    ("tool", "two"),
    ("that", "the"),
    ("pliers", "players"),
    ("hammer", "hammock"),
    ("open", "hope"),
];

impl Participant {
    pub(super) fn instruction(&self) -> Vec<String> {
        let words: &str = match (self.protocol.condition, self.target(), self.scene.task) {
            (Condition::N, Target::Drawer { .. }, _) => "open that drawer",
            (Condition::N, Target::Object { .. }, Task::FetchTools) => "give me that tool",
            (Condition::N, Target::Object { .. }, _) => "give me that one",
            (Condition::M, Target::Drawer { row, col }, _) => {
                let (row, col) = self.counted.unwrap_or((*row, *col));
                return format!(
                    "open the drawer in row {} column {}",
                    ordinal(row),
                    ordinal(col)
                )
                .split(' ')
                .map(str::to_string)
                .collect();
            }
            (Condition::M, Target::Object { id, .. }, _) => {
                let d =
                    self.scene.objects.iter().find(|o| &o.id == id).map_or(
                        "the thing",
                        |o| match &o.vague_description {
                            Some(vague) if self.person.lacks_tool_names => vague.as_str(),
                            _ => o.description.as_str(),
                        },
                    );
                return format!("give me {d}")
                    .split(' ')
                    .map(str::to_string)
                    .collect();
            }
        };
        words.split(' ').map(str::to_string).collect()
    }

    /// With a voice, the answer is said aloud as well, after the person's reaction time, and
    /// the simulated recogniser reports it like an instruction (at the end of speech plus the
    /// endpointer's delay). A planner hears it after `participant/answer` and drops it: a
    /// bare yes or no is no instruction.
    pub(super) fn say_answer(
        &mut self,
        answer: Answer,
        ctx: &mut Context<'_>,
    ) -> Result<(), ComponentError> {
        let Some(mic) = &mut self.mic else {
            return Ok(());
        };
        let text = if answer == Answer::Yes { "yes" } else { "no" };
        let start = ctx.now_ns() + ANSWER_REACTION_NS;
        let until = mic
            .say(text, start)
            .map_err(|e| ComponentError::new(&self.id, format!("trial {}: {e}", self.trial)))?;
        self.utterance += 1;
        let words = SpeechWords {
            envelope: Envelope::default(),
            utterance: self.utterance,
            words: vec![Word {
                text: text.into(),
                start_ns: start,
                end_ns: until,
                confidence: 0.93,
            }],
            text: text.into(),
            is_final: true,
        };
        // A newer utterance (the next trial's instruction) replaces it unsaid.
        self.pending_words = Some((words, until + ENDPOINT_DELAY_NS));
        ctx.set_timer(until + ENDPOINT_DELAY_NS, TIMER_SPEECH_END);
        Ok(())
    }
}
