//! What runs anew in a re-run, and the components that do.
//!
//! A component runs anew when it is swapped, when anything upstream of it runs anew (hand and
//! scene feed the planner, the planner feeds the robot), or when the recording lacks its
//! outputs (a raw session). The simulated Panda and the responder always run.

use std::collections::BTreeMap;
use std::path::Path;

use deixis_grounding::referent::Method;
use deixis_participant::responder::Responder;
use deixis_participant::Scene;
use deixis_runtime::Component;
use deixis_schemas::{Answer, AsrExchange, LlmExchange};

use super::ReplayError;
use crate::pipeline::{self, PlannerImpl, Swaps};

/// Streams each component publishes.
pub(super) fn producer(stream: &str) -> &'static str {
    match stream {
        "hand/state" | "hand/gesture" | "hand/ray" | "hand/3d" => "hand",
        "scene/objects" | "scene/3d" => "scene",
        "plan/request" | "plan/program" | "llm/exchange" | "robot/command" => "planner",
        "robot/result" | "robot/state" | "robot/say" | "robot/tf" | "robot/3d" => "robot",
        "participant/answer" | "study/trial" => "responder",
        "speech/words" | "asr/exchange" => "speech",
        s if s.starts_with("camera/") && s.ends_with("/hands") => "landmarks",
        _ => "sensors",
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
        let has = |p: &str| streams.iter().any(|s| producer(s) == p);
        let needs = |swap: &str, what: &str, prefix: &str, suffix: &str| {
            if streams
                .iter()
                .any(|s| s.starts_with(prefix) && s.ends_with(suffix))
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
                "camera/*/rgb frames",
                "camera/",
                "/rgb",
            )?;
        }
        if let Some(s) = &swaps.speech {
            needs(
                &format!("speech={}", s.name()),
                "microphone audio (audio/*; a study records it with `[speech] audio = true`)",
                "audio/",
                "",
            )?;
        }
        let hand = swaps.hand.is_some() || landmarks || !has("hand");
        let scene = swaps.scene || !has("scene");
        let planner = swaps.planner.is_some()
            || swaps.llm.is_some()
            || swaps.recorded.is_some()
            || swaps.referent.is_some()
            || hand
            || scene
            || speech
            || !has("planner");
        Ok(Self {
            hand,
            scene,
            planner,
            landmarks,
            speech,
        })
    }

    /// Whether the component that publishes `stream` runs anew (its recorded events are then
    /// dropped, to be produced again).
    pub(super) fn runs(self, stream: &str) -> bool {
        match producer(stream) {
            "hand" => self.hand,
            "scene" => self.scene,
            "planner" => self.planner,
            "robot" | "responder" => true,
            "landmarks" => self.landmarks,
            "speech" => self.speech,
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
