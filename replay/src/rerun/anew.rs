//! What runs anew in a re-run, and the components that do.
//!
//! A component runs anew when it is swapped, when anything upstream of it runs anew (as the
//! table of streams says who feeds whom: hand, scene and speech feed the planner, the
//! landmarks the hand), or when the recording lacks its outputs (a raw session). The simulated Panda and the responder always run.

use std::collections::BTreeMap;
use std::path::Path;

use deixis_grounding::referent::Method;
use deixis_participant::responder::Responder;
use deixis_participant::Scene;
use deixis_runtime::Component;
use deixis_schemas::{AgentKind, Answer, AsrExchange, EventKind, LlmExchange};

use super::ReplayError;
use crate::pipeline::{self, PlannerImpl, Swaps};

/// The agent kinds a re-run can run anew (the Panda as the simulated one, the responder in
/// the participant's place).
const RERUNNABLE: [AgentKind; 7] = [
    AgentKind::Hand,
    AgentKind::Scene,
    AgentKind::Planner,
    AgentKind::Panda,
    AgentKind::Responder,
    AgentKind::Speech,
    AgentKind::Landmarks,
];

/// The component that makes a stream in a re-run: the first of the stream's producers in the
/// table of streams that a re-run can run anew; `None` for what only the sensors, the
/// participant or the lab make (kept as recorded), or a stream the table does not know.
pub(super) fn producer(stream: &str) -> Option<AgentKind> {
    deixis_schemas::stream::spec_of(stream)?
        .producers
        .iter()
        .copied()
        .find(|kind| RERUNNABLE.contains(kind))
}

/// The kinds whose re-run makes the kinds they feed run anew. The simulated Panda and the
/// responder always run, and what they make follows from the planner's commands.
const UPSTREAM: [AgentKind; 5] = [
    AgentKind::Hand,
    AgentKind::Scene,
    AgentKind::Planner,
    AgentKind::Landmarks,
    AgentKind::Speech,
];

/// Whether `from`, run anew, makes a stream that `to` consumes (the table of streams says).
fn feeds(from: AgentKind, to: AgentKind) -> bool {
    deixis_schemas::SPECS.iter().any(|spec| {
        spec.consumers.contains(&to)
            && spec
                .producers
                .iter()
                .copied()
                .find(|k| RERUNNABLE.contains(k))
                == Some(from)
    })
}

/// Adds to `anew` every kind downstream of one in it, by the table of streams: the landmarks
/// feed the hand; hand, scene and speech feed the planner.
fn downstream(anew: &mut Vec<AgentKind>) {
    while let Some(next) = UPSTREAM
        .into_iter()
        .find(|to| !anew.contains(to) && anew.iter().any(|from| feeds(*from, *to)))
    {
        anew.push(next);
    }
}

/// The components that run, with their names as the provenance gives them.
pub(super) type Running = (Vec<String>, Vec<Box<dyn Component>>);

/// Which components run anew.
#[derive(Clone, Copy, Debug)]
pub(super) struct Anew {
    hand: bool,
    scene: bool,
    planner: bool,
    landmarks: bool,
    speech: bool,
}

/// What the recording says the components need: the recorded planner, the participant's
/// recorded answers per trial, and the recorded LLM and recognition exchanges.
pub(super) struct Recorded {
    pub(super) planner: Option<String>,
    pub(super) answers: BTreeMap<u64, Answer>,
    pub(super) exchanges: Vec<LlmExchange>,
    pub(super) asr: Vec<AsrExchange>,
}

impl Anew {
    /// Decides from the swaps and the streams the recording holds (a swap whose input the
    /// recording lacks is an error).
    pub(super) fn decide(
        input: &Path,
        swaps: &Swaps,
        streams: &[String],
    ) -> Result<Self, ReplayError> {
        let has = |p: AgentKind| streams.iter().any(|s| producer(s) == Some(p));
        let needs = |swap: &str, what: &str, kinds: &[EventKind]| {
            if streams
                .iter()
                .any(|s| EventKind::of_stream(s).is_some_and(|k| kinds.contains(&k)))
            {
                Ok(())
            } else {
                Err(ReplayError::Input {
                    path: input.into(),
                    reason: format!("--swap {swap}: the recording holds no {what}"),
                })
            }
        };
        let landmarks = swaps.landmarks.is_some();
        let speech = swaps.speech.is_some();
        if landmarks {
            needs(
                "landmarks=mediapipe",
                "camera RGB (camera/*/rgb frames or camera/*/video)",
                &[EventKind::CameraImage, EventKind::CompressedVideo],
            )?;
        }
        if let Some(s) = &swaps.speech {
            needs(
                &format!("speech={}", s.name()),
                "microphone audio (audio/*; a study records it with `[speech] audio = true`)",
                &[EventKind::AudioChunk],
            )?;
        }
        // Swapped, or missing from the recording; then everything downstream of those.
        let mut anew: Vec<AgentKind> = [
            (
                AgentKind::Hand,
                swaps.hand.is_some() || !has(AgentKind::Hand),
            ),
            (AgentKind::Scene, swaps.scene || !has(AgentKind::Scene)),
            (
                AgentKind::Planner,
                swaps.planner.is_some()
                    || swaps.llm.is_some()
                    || swaps.recorded.is_some()
                    || swaps.referent.is_some()
                    || !has(AgentKind::Planner),
            ),
            (AgentKind::Landmarks, landmarks),
            (AgentKind::Speech, speech),
        ]
        .into_iter()
        .filter_map(|(kind, runs)| runs.then_some(kind))
        .collect();
        downstream(&mut anew);
        Ok(Self {
            hand: anew.contains(&AgentKind::Hand),
            scene: anew.contains(&AgentKind::Scene),
            planner: anew.contains(&AgentKind::Planner),
            landmarks,
            speech,
        })
    }

    /// Whether the component that publishes `stream` runs anew (its recorded events are then
    /// dropped, to be produced again).
    pub(super) fn runs(self, stream: &str) -> bool {
        match producer(stream) {
            Some(AgentKind::Hand) => self.hand,
            Some(AgentKind::Scene) => self.scene,
            Some(AgentKind::Planner) => self.planner,
            Some(AgentKind::Panda | AgentKind::Responder) => true,
            Some(AgentKind::Landmarks) => self.landmarks,
            Some(AgentKind::Speech) => self.speech,
            _ => false,
        }
    }

    /// The components that run, with their names as the provenance gives them
    /// (`hand=rules`), in the order they are added to the driver.
    pub(super) fn components(
        self,
        input: &Path,
        swaps: &Swaps,
        scene: &Scene,
        recorded: Recorded,
    ) -> Result<Running, ReplayError> {
        let error = |reason: String| ReplayError::Input {
            path: input.into(),
            reason,
        };
        let mut names = vec!["participant=responder".to_string(), "robot=sim".to_string()];
        let mut components: Vec<Box<dyn Component>> = vec![
            Box::new(Responder::new(scene.world(), recorded.answers)),
            pipeline::robot(scene),
        ];
        if let Some(dir) = &swaps.landmarks {
            names.push(format!("landmarks=mediapipe:{}", dir.display()));
            components.push(pipeline::landmarks_agent(dir).map_err(|e| error(e.to_string()))?);
        }
        if let Some(s) = &swaps.speech {
            names.push(format!("speech={}", s.name()));
            components.push(pipeline::speech_agent(s, recorded.asr).map_err(error)?);
        }
        if self.hand {
            let implementation = swaps.hand.clone().unwrap_or(pipeline::HandImpl::Rules);
            names.push(format!("hand={}", implementation.name()));
            components
                .push(pipeline::hand_with(&implementation).map_err(|e| error(e.to_string()))?);
        }
        if self.scene {
            names.push("scene=depth".into());
            components.push(pipeline::scene_agent(scene));
        }
        if self.planner {
            let (name, planner) = planner(
                input,
                swaps,
                recorded.planner.as_deref(),
                recorded.exchanges,
            )?;
            names.push(name);
            components.push(planner);
        }
        Ok((names, components))
    }
}

/// The planner that runs anew: the swapped one, an LLM, the recorded LLM's answers, or the
/// recorded planner (rules when the recording names none).
fn planner(
    input: &Path,
    swaps: &Swaps,
    recorded_planner: Option<&str>,
    exchanges: Vec<LlmExchange>,
) -> Result<(String, Box<dyn Component>), ReplayError> {
    let error = |reason: String| ReplayError::Input {
        path: input.into(),
        reason,
    };
    let planner_impl = swaps
        .planner
        .or_else(|| recorded_planner.and_then(PlannerImpl::parse))
        .unwrap_or(PlannerImpl::Rules);
    let method = swaps.referent.unwrap_or(Method::Paper);
    let prompt = deixis_planner::llm::Prompt {
        template: deixis_planner::llm::GIRAF_PROMPT.to_string(),
        fidelity: deixis_planner::llm::Fidelity::Label,
    };
    let raycast = if method == Method::Raycast {
        "+raycast"
    } else {
        ""
    };
    if let Some(config) = &swaps.llm {
        let llm = deixis_planner::llm::Llm::new(config.clone(), prompt)
            .map_err(|e| error(e.to_string()))?;
        return Ok((
            format!("planner=llm:{}{raycast}", config.model),
            pipeline::planner_llm(llm, method),
        ));
    }
    if let Some(fallback) = swaps.recorded {
        let fallback_source = fallback.map(|f| {
            Box::new(BuiltIn(pipeline::backend(f))) as Box<dyn deixis_planner::ProgramSource>
        });
        let recorded =
            deixis_planner::llm::Recorded::from_exchanges(prompt, exchanges, fallback_source)
                .ok_or_else(|| {
                    error("planner=recorded: the recording holds no llm/exchange events".into())
                })?;
        return Ok((
            format!("planner=recorded{raycast}"),
            pipeline::planner_source(Box::new(recorded), method),
        ));
    }
    Ok((
        format!("planner={}{raycast}", planner_impl.name()),
        pipeline::planner(planner_impl, method),
    ))
}

/// A built-in planner as a fallback program source.
struct BuiltIn(deixis_planner::Backend);

impl deixis_planner::ProgramSource for BuiltIn {
    fn name(&self) -> String {
        self.0.name()
    }
    fn program(
        &mut self,
        request: &deixis_schemas::PlanRequest,
        _ctx: &mut deixis_runtime::Context<'_>,
    ) -> Result<String, String> {
        self.0
            .built_in_program(request)
            .unwrap_or_else(|| Err("not a built-in planner".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Who feeds whom in a re-run, read from the table of streams.
    #[test]
    fn the_table_says_who_feeds_whom() {
        let mut edges = Vec::new();
        for from in UPSTREAM {
            for to in UPSTREAM {
                if feeds(from, to) {
                    edges.push((from.name(), to.name()));
                }
            }
        }
        edges.sort_unstable();
        assert_eq!(
            edges,
            [
                ("hand", "planner"),
                ("landmarks", "hand"),
                ("scene", "planner"),
                ("speech", "planner"),
            ]
        );
        let mut anew = vec![AgentKind::Landmarks];
        downstream(&mut anew);
        assert_eq!(
            anew,
            [AgentKind::Landmarks, AgentKind::Hand, AgentKind::Planner]
        );
        let mut anew = vec![AgentKind::Planner];
        downstream(&mut anew);
        assert_eq!(
            anew,
            [AgentKind::Planner],
            "nothing re-runs downstream of the planner"
        );
    }
}
