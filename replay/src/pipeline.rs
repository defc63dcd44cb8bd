//! The agents of a session and what a re-run swaps.

use std::path::PathBuf;

use deixis_grounding::learned::OnnxClassifier;
use deixis_grounding::referent::Method;
use deixis_grounding::scene::{KnownObject, SceneConfig};
use deixis_grounding::{HandAgent, SceneAgent};
use deixis_panda::{RobotAgent, Safety};
use deixis_participant::Scene;
use deixis_planner::{Backend, PlannerAgent};
use deixis_runtime::Component;

/// Planner implementations a session can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum PlannerImpl {
    /// The fixed gesture library (the offline default).
    Rules,
    /// Language only.
    LanguageBaseline,
}

impl PlannerImpl {
    /// Its name, as in plan events.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rules => "rules",
            Self::LanguageBaseline => "language-baseline",
        }
    }

    /// Parses a name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "rules" => Some(Self::Rules),
            "language-baseline" => Some(Self::LanguageBaseline),
            _ => None,
        }
    }
}

/// The components `--swap` takes and their implementations, as the help, the error for an
/// unknown one and the README list them.
pub const SWAPPABLE: &str = "planner=rules|language-baseline|llm|recorded|recorded+PLANNER, referent=paper|raycast, hand=rules|FILE.onnx, scene=depth, landmarks=mediapipe[:MODELS_DIR], speech=whisper|http:URL|recorded";

/// Components chosen to run anew with a given implementation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Swaps {
    /// `planner=llm`: the endpoint (from `--llm FILE`).
    pub llm: Option<deixis_planner::llm::LlmConfig>,
    /// `planner=recorded`: serve the recording's LLM answers (a miss is an error, or goes to
    /// `planner=recorded+rules`'s fallback).
    pub recorded: Option<Option<PlannerImpl>>,
    /// `planner=rules|language-baseline`.
    pub planner: Option<PlannerImpl>,
    /// `referent=paper|raycast` (the planner's referent detection; runs the planner anew).
    pub referent: Option<Method>,
    /// `hand=rules` or `hand=MODEL.onnx`: the hand agent anew, with that gesture classifier.
    pub hand: Option<HandImpl>,
    /// `scene=depth`: the scene agent anew.
    pub scene: bool,
    /// `landmarks=mediapipe[:DIR]`: MediaPipe's hand landmarks anew from the recorded RGB
    /// frames (the models' folder), and the hand agent after it.
    pub landmarks: Option<PathBuf>,
    /// `speech=whisper|http:URL`: the speech agent anew on the recorded audio.
    pub speech: Option<SpeechImpl>,
    /// `--clock`: the clock that orders the recorded inputs ([`crate::clock`]).
    pub clock: crate::clock::ClockMode,
}

impl Swaps {
    /// Adds one `COMPONENT=IMPL` swap.
    pub fn add(&mut self, spec: &str) -> Result<(), String> {
        let (component, implementation) = spec
            .split_once('=')
            .ok_or_else(|| format!("swap {spec:?}: expected COMPONENT=IMPL"))?;
        match component {
            "planner" if implementation == "llm" => {
                if self.llm.is_none() {
                    return Err(format!(
                        "swap {spec:?}: planner=llm needs the endpoint (--llm FILE)"
                    ));
                }
            }
            "planner" if implementation.starts_with("recorded") => {
                let fallback =
                    match implementation.strip_prefix("recorded+") {
                        Some(f) => Some(PlannerImpl::parse(f).ok_or_else(|| {
                            format!("swap {spec:?}: unknown fallback planner {f:?}")
                        })?),
                        None if implementation == "recorded" => None,
                        None => {
                            return Err(format!(
                                "swap {spec:?}: expected recorded or recorded+PLANNER"
                            ))
                        }
                    };
                self.recorded = Some(fallback);
            }
            "planner" => {
                self.planner = Some(PlannerImpl::parse(implementation).ok_or_else(|| {
                    format!(
                        "swap {spec:?}: unknown planner {implementation:?} ({SWAPPABLE})"
                    )
                })?);
            }
            "referent" => {
                self.referent = Some(
                    implementation
                        .parse()
                        .map_err(|e: String| format!("swap {spec:?}: {e}"))?,
                );
            }
            "hand" if implementation == "rules" => self.hand = Some(HandImpl::Rules),
            "hand"
                if std::path::Path::new(implementation)
                    .extension()
                    .is_some_and(|e| e.eq_ignore_ascii_case("onnx")) =>
            {
                // Loaded now, so a missing or misshapen model stops the replay before it starts.
                let path = PathBuf::from(implementation);
                OnnxClassifier::load(&path).map_err(|e| format!("swap {spec:?}: {e}"))?;
                self.hand = Some(HandImpl::Onnx(path));
            }
            "hand" => {
                return Err(format!(
                    "swap {spec:?}: unknown hand classifier {implementation:?} (rules, or a gesture model FILE.onnx)"
                ))
            }
            "landmarks" if implementation == "mediapipe" || implementation.starts_with("mediapipe:") => {
                let dir = implementation
                    .strip_prefix("mediapipe:")
                    .map_or_else(deixis_grounding::mediapipe::default_dir, PathBuf::from);
                // Loaded now, so missing models stop the replay before it starts.
                deixis_grounding::mediapipe::MediaPipeHands::load(&dir)
                    .map_err(|e| format!("swap {spec:?}: {e}"))?;
                self.landmarks = Some(dir);
            }
            "landmarks" => {
                return Err(format!(
                    "swap {spec:?}: unknown landmark detector {implementation:?} (mediapipe, or mediapipe:MODELS_DIR)"
                ))
            }
            "speech" if implementation == "whisper" => self.speech = Some(SpeechImpl::Whisper),
            "speech" if implementation == "recorded" => self.speech = Some(SpeechImpl::Recorded),
            "speech" if implementation.starts_with("http:") => {
                let url = &implementation["http:".len()..];
                if !(url.starts_with("http://") || url.starts_with("https://")) {
                    return Err(format!(
                        "swap {spec:?}: expected speech=http:URL with the endpoint's base URL (http://HOST:PORT/v1)"
                    ));
                }
                self.speech = Some(SpeechImpl::Http(url.to_string()));
            }
            "speech" => {
                return Err(format!(
                    "swap {spec:?}: unknown recogniser {implementation:?} (whisper, http:URL or recorded)"
                ))
            }
            "scene" if implementation == "depth" => self.scene = true,
            "scene" => {
                return Err(format!(
                    "swap {spec:?}: unknown scene agent {implementation:?} (depth)"
                ))
            }
            other => {
                return Err(format!(
                    "swap {spec:?}: unknown component {other:?} ({SWAPPABLE})"
                ))
            }
        }
        Ok(())
    }

    /// What was swapped, as `component=impl` strings.
    pub fn describe(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.clock == crate::clock::ClockMode::Corrected {
            out.push("clock=corrected".into());
        }
        if let Some(p) = self.planner {
            out.push(format!("planner={}", p.name()));
        }
        if let Some(c) = &self.llm {
            out.push(format!("planner=llm:{}", c.model));
        }
        if let Some(f) = self.recorded {
            out.push(format!(
                "planner=recorded{}",
                f.map_or(String::new(), |f| format!("+{}", f.name()))
            ));
        }
        if let Some(m) = self.referent {
            out.push(format!(
                "referent={}",
                if m == Method::Paper {
                    "paper"
                } else {
                    "raycast"
                }
            ));
        }
        if let Some(h) = &self.hand {
            out.push(format!("hand={}", h.name()));
        }
        if self.scene {
            out.push("scene=depth".into());
        }
        if let Some(dir) = &self.landmarks {
            out.push(format!("landmarks=mediapipe:{}", dir.display()));
        }
        if let Some(s) = &self.speech {
            out.push(format!("speech={}", s.name()));
        }
        out
    }
}

/// What the scene agent knows: the scene's objects (the paper also used ground-truth lists).
pub fn scene_config(scene: &Scene) -> SceneConfig {
    SceneConfig::with_objects(
        scene
            .objects
            .iter()
            .map(|o| KnownObject {
                id: o.id.clone(),
                label: o.label.clone(),
                size_m: o.size_m,
                color: o.color,
                xy_m: None,
            })
            .collect(),
    )
}

/// The speech recogniser of a re-run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SpeechImpl {
    /// Whisper tiny.en, offline, in the project's venv (or `DEIXIS_PYTHON`).
    Whisper,
    /// An OpenAI-compatible transcription endpoint at this base URL.
    Http(String),
    /// The endpoint answers the recording holds (`asr/exchange`), served by audio hash.
    Recorded,
}

impl SpeechImpl {
    /// `whisper` or `http:URL`.
    pub fn name(&self) -> String {
        match self {
            Self::Whisper => "whisper".into(),
            Self::Http(url) => format!("http:{url}"),
            Self::Recorded => "recorded".into(),
        }
    }
}

/// The speech agent with a recogniser (a Whisper worker is started, its model loaded;
/// `recorded` serves `exchanges`, a recording's `asr/exchange` events).
pub fn speech_agent(
    implementation: &SpeechImpl,
    exchanges: Vec<deixis_schemas::AsrExchange>,
) -> Result<Box<dyn Component>, String> {
    use deixis_grounding::speech::{
        default_python, HttpRecogniser, Recogniser, RecordedRecogniser, WhisperWorker,
    };
    let recogniser: Box<dyn Recogniser> = match implementation {
        SpeechImpl::Recorded => Box::new(RecordedRecogniser::from_exchanges(exchanges).ok_or(
            "speech=recorded: the recording holds no asr/exchange events (a re-run with speech=http:URL records them)",
        )?),
        SpeechImpl::Whisper => {
            Box::new(WhisperWorker::start(&default_python()).map_err(|e| e.to_string())?)
        }
        SpeechImpl::Http(url) => Box::new(
            HttpRecogniser::new(url, "whisper-1", None, std::time::Duration::from_mins(1))
                .map_err(|e| e.to_string())?,
        ),
    };
    Ok(Box::new(deixis_grounding::SpeechAgent::new(recogniser)))
}

/// MediaPipe's landmark detector with the models in `dir`.
pub fn landmarks_agent(
    dir: &std::path::Path,
) -> Result<Box<dyn Component>, deixis_grounding::onnx::ModelError> {
    Ok(Box::new(deixis_grounding::mediapipe::LandmarkAgent::new(
        deixis_grounding::mediapipe::MediaPipeHands::load(dir)?,
    )))
}

/// The hand agent's gesture classifier.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum HandImpl {
    /// The fixed gesture library.
    Rules,
    /// A learned classifier (ONNX, `scripts/train_gesture.py`).
    Onnx(PathBuf),
}

impl HandImpl {
    /// `rules` or the model's path.
    pub fn name(&self) -> String {
        match self {
            Self::Rules => "rules".into(),
            Self::Onnx(path) => path.display().to_string(),
        }
    }
}

/// The hand agent (with the rule classifier).
pub fn hand() -> Box<dyn Component> {
    Box::new(HandAgent::new())
}

/// The hand agent with a chosen classifier.
pub fn hand_with(
    implementation: &HandImpl,
) -> Result<Box<dyn Component>, deixis_grounding::onnx::ModelError> {
    Ok(match implementation {
        HandImpl::Rules => hand(),
        HandImpl::Onnx(path) => Box::new(HandAgent::with_classifier(Box::new(
            OnnxClassifier::load(path)?,
        ))),
    })
}

/// The scene agent for a scene.
pub fn scene_agent(scene: &Scene) -> Box<dyn Component> {
    Box::new(SceneAgent::new(scene_config(scene)))
}

/// The planner.
pub fn planner(implementation: PlannerImpl, method: Method) -> Box<dyn Component> {
    let backend = match implementation {
        PlannerImpl::Rules => Backend::Rules,
        PlannerImpl::LanguageBaseline => Backend::LanguageBaseline,
    };
    Box::new(PlannerAgent::with_backend(backend, method))
}

/// The planner asking an LLM endpoint for its programs, off its event loop.
pub fn planner_llm(llm: deixis_planner::llm::Llm, method: Method) -> Box<dyn Component> {
    Box::new(PlannerAgent::with_backend(
        Backend::Llm(std::sync::Arc::new(llm)),
        method,
    ))
}

/// The planner with another program source (recorded LLM answers).
pub fn planner_source(
    source: Box<dyn deixis_planner::ProgramSource>,
    method: Method,
) -> Box<dyn Component> {
    Box::new(PlannerAgent::with_backend(Backend::Other(source), method))
}

/// The built-in backend of an implementation.
pub fn backend(implementation: PlannerImpl) -> Backend {
    match implementation {
        PlannerImpl::Rules => Backend::Rules,
        PlannerImpl::LanguageBaseline => Backend::LanguageBaseline,
    }
}

/// The simulated Panda in a scene's world.
pub fn robot(scene: &Scene) -> Box<dyn Component> {
    Box::new(RobotAgent::new(scene.world(), Safety::default()))
}

/// Every agent of a live session beside the participant: hand, scene, planner, robot.
pub fn components(
    scene: &Scene,
    implementation: PlannerImpl,
    method: Method,
) -> Vec<Box<dyn Component>> {
    vec![
        hand(),
        scene_agent(scene),
        planner(implementation, method),
        robot(scene),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use deixis_schemas::AgentKind;

    /// The components `--swap` names are the table's agent kinds (and the planner's
    /// referent detection): a kind renamed in the table fails here, not in a lab's replay.
    #[test]
    fn swappable_components_are_agent_kinds_of_the_table() {
        let named: Vec<&str> = SWAPPABLE
            .split(", ")
            .map(|s| s.split_once('=').unwrap().0)
            .collect();
        assert_eq!(
            named,
            [
                "planner",
                "referent",
                "hand",
                "scene",
                "landmarks",
                "speech"
            ]
        );
        for name in named.iter().filter(|n| **n != "referent") {
            let kind: AgentKind = name.parse().unwrap();
            let e = Swaps::default().add(&format!("{kind}=bogus")).unwrap_err();
            assert!(!e.contains("unknown component"), "{kind}: {e}");
        }
        for kind in AgentKind::lab().filter(|k| !named.contains(&k.name())) {
            let e = Swaps::default().add(&format!("{kind}=rules")).unwrap_err();
            assert!(e.contains("unknown component"), "{kind}: {e}");
        }
    }
}
