//! What a re-run needs to know before it starts, read ahead of the ordered pass.

use std::collections::BTreeMap;
use std::path::Path;

use deixis_schemas::{
    decode, Answer, EventKind, ParticipantAnswer, PlanProgram, StudyTrial, TrialPhase,
};

use super::ReplayError;
use crate::clock::Correction;

/// What a re-run needs to know before it starts: the recorded planner, the participant's
/// recorded answers per trial and the recorded LLM exchanges.
#[derive(Default)]
pub(super) struct Prescan {
    pub(super) recorded_planner: Option<String>,
    pub(super) answers: BTreeMap<u64, Answer>,
    pub(super) exchanges: Vec<deixis_schemas::LlmExchange>,
    /// The recorded recognition endpoint's answers.
    pub(super) asr: Vec<deixis_schemas::AsrExchange>,
    /// The hosts' clock measurements (`lab/<host>/clock`).
    pub(super) correction: Correction,
}

impl Prescan {
    fn see(&mut self, trial: &mut Option<u64>, stream: &str, data: &[u8]) {
        self.correction.see(stream, data);
        match EventKind::of_stream(stream) {
            Some(EventKind::StudyTrial) => {
                if let Ok(t) = decode::<StudyTrial>(data) {
                    *trial = (t.phase == TrialPhase::Start).then_some(t.trial);
                }
            }
            Some(EventKind::ParticipantAnswer) => {
                if let (Some(t), Ok(a)) = (*trial, decode::<ParticipantAnswer>(data)) {
                    self.answers.entry(t).or_insert(a.answer);
                }
            }
            Some(EventKind::LlmExchange) => {
                if let Ok(e) = decode::<deixis_schemas::LlmExchange>(data) {
                    self.exchanges.push(e);
                }
            }
            Some(EventKind::AsrExchange) => {
                if let Ok(e) = decode::<deixis_schemas::AsrExchange>(data) {
                    self.asr.push(e);
                }
            }
            Some(EventKind::PlanProgram) if self.recorded_planner.is_none() => {
                self.recorded_planner = decode::<PlanProgram>(data).ok().map(|p| p.planner);
            }
            _ => {}
        }
    }
}

/// The streams [`Prescan`] reads.
fn prescanned(stream: &str) -> bool {
    matches!(
        EventKind::of_stream(stream),
        Some(
            EventKind::StudyTrial
                | EventKind::ParticipantAnswer
                | EventKind::LlmExchange
                | EventKind::AsrExchange
                | EventKind::PlanProgram
        )
    ) || Correction::reads(stream)
}

/// Reads what the re-run needs up front. With a chunk index (every file deixis writes), only
/// the chunks that hold those sparse streams are decompressed; the camera frames in the rest
/// are read once, by the re-run itself. Without one (a recovered or foreign file), the whole
/// file is scanned.
pub(super) fn prescan(
    bytes: &[u8],
    summary: Option<&mcap::Summary>,
    input: &Path,
    correction: Correction,
) -> Result<Prescan, ReplayError> {
    let mut found = Prescan {
        correction,
        ..Prescan::default()
    };
    let mut trial = None;
    let read = crate::source::sparse(bytes, summary, &prescanned, &mut |stream, m| {
        found.see(&mut trial, stream, &m.data);
    });
    match read {
        // A file read without an index that is damaged part way: what came before is read
        // (the re-run itself says where the file is damaged).
        Ok(()) | Err(crate::source::SparseError::Read(_)) => {}
        // A chunk index that does not match the file: the file needs rebuilding.
        Err(crate::source::SparseError::Index(e)) => {
            return Err(ReplayError::Input {
                path: input.into(),
                reason: format!(
                    "{e}: its chunk index does not match the file; rebuild it with `deixis recover {} --out FIXED.mcap`",
                    input.display()
                ),
            })
        }
        Err(crate::source::SparseError::Open(e)) => {
            return Err(ReplayError::Input {
                path: input.into(),
                reason: e.to_string(),
            })
        }
    }
    Ok(found)
}
