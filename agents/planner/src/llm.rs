//! Program sources outside the process: an OpenAI-compatible LLM endpoint over HTTP, and the
//! answers a recording holds for the same requests.
//!
//! The prompt is a template file ([`Prompt`]) filled with the objects in view, the instruction
//! and the gesture (as its label, or a description of the hand shape at `description`
//! fidelity). A request is keyed by the SHA-256 of endpoint kind, model, parameters and prompt;
//! every exchange is published on `llm/exchange`, so a recording holds what the model said and
//! [`Recorded`] can serve it again without any LLM.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

use deixis_runtime::{Context, Stopwatch};
use deixis_schemas::streams;
use deixis_schemas::{Envelope, LlmExchange, LlmParameters, PlanRequest};
use serde::Deserialize;
use sha2::Digest;

use crate::agent::ProgramSource;

/// The built-in few-shot prompt (language and gesture).
pub const GIRAF_PROMPT: &str = include_str!("../prompts/giraf.txt");
/// The built-in language-only prompt.
pub const LANGUAGE_ONLY_PROMPT: &str = include_str!("../prompts/language_only.txt");

/// How the gesture is put into the prompt.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fidelity {
    /// Its label (`pointing`).
    #[default]
    Label,
    /// A description of the hand's shape.
    Description,
}

/// A description of the hand shape for each label (GestureInstruct's wording).
pub fn describe(label: &str) -> &'static str {
    match label {
        "pointing" => "index finger extends out and points, other fingers curl inward",
        "palm_up" => "all fingers extend, palm facing up",
        "stop" => "all fingers extend, palm facing the robot",
        "fist" => "all fingers curl inward",
        "thumbs_up" => "thumb extends out and points upward while other fingers curl inward",
        "thumbs_down" => "thumb extends out and points downward while other fingers curl inward",
        "ok" => "thumb and index finger tips touch, other fingers extend",
        "pinch" => "thumb and index finger nearly touch, showing a small size, other fingers curl",
        _ => "no gesture",
    }
}

/// Why the LLM planner could not get a program; each names the file or endpoint.
#[derive(Debug, thiserror::Error)]
pub enum LlmError {
    /// A prompt, endpoint or key file could not be read.
    #[error("{what}{}: {source}", path.display())]
    File {
        /// What the file is, with a trailing space (`prompt `), or nothing.
        what: &'static str,
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// An endpoint file that does not parse.
    #[error("{}: {reason}", path.display())]
    Config {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong, with its line.
        reason: String,
    },
    /// The HTTP client could not be built.
    #[error("HTTP client: {0}")]
    Client(#[source] reqwest::Error),
    /// The endpoint refused or answered with something that is not a completion.
    #[error("{url}: {reason}")]
    Endpoint {
        /// The endpoint.
        url: String,
        /// What happened.
        reason: String,
    },
    /// Every attempt failed for a reason worth retrying (a server error, a timeout).
    #[error("{last} (after {attempts} attempts)")]
    Retries {
        /// The last attempt's failure.
        last: String,
        /// How many were made.
        attempts: u32,
    },
    /// The answer holds no program (empty, or prose).
    #[error("{0}")]
    NoProgram(String),
    /// The recorded exchange says the endpoint failed.
    #[error("{0}")]
    Recorded(String),
}

/// A prompt template.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Prompt {
    /// Template text (`{{objects}}`, `{{instruction}}`, `{{gesture}}`; `#!` lines dropped).
    pub template: String,
    /// How the gesture is given.
    pub fidelity: Fidelity,
}

impl Prompt {
    /// Loads a template file.
    pub fn load(path: &Path, fidelity: Fidelity) -> Result<Self, LlmError> {
        let template = std::fs::read_to_string(path).map_err(|source| LlmError::File {
            what: "prompt ",
            path: path.into(),
            source,
        })?;
        Ok(Self { template, fidelity })
    }

    /// The prompt for a request.
    pub fn render(&self, request: &PlanRequest) -> String {
        let gesture = request.gesture.as_deref().unwrap_or("none");
        let gesture = match self.fidelity {
            Fidelity::Label => gesture.replace('_', " "),
            Fidelity::Description => describe(gesture).to_string(),
        };
        let objects = if request.scene_labels.is_empty() {
            "drawers".to_string()
        } else {
            request.scene_labels.join(", ")
        };
        let mut out = String::new();
        for line in self.template.lines().filter(|l| !l.starts_with("#!")) {
            let _ = writeln!(
                out,
                "{}",
                line.replace("{{objects}}", &objects)
                    .replace("{{instruction}}", &request.instruction.replace('\n', " "))
                    .replace("{{gesture}}", &gesture)
            );
        }
        out
    }
}

/// Endpoint flavour.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Api {
    /// `POST /chat/completions`.
    #[default]
    Chat,
    /// `POST /completions`.
    Completions,
}

/// An LLM endpoint.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LlmConfig {
    /// Base URL (`http://127.0.0.1:8000/v1`).
    pub base_url: String,
    /// Model name.
    pub model: String,
    /// File holding the API key (none: no Authorization header).
    #[serde(default)]
    pub api_key_file: Option<PathBuf>,
    /// Chat or completions.
    #[serde(default)]
    pub api: Api,
    /// Sampling temperature (0: greedy).
    #[serde(default)]
    pub temperature: f64,
    /// Longest answer, tokens.
    #[serde(default = "default_max_tokens")]
    pub max_tokens: u32,
    /// Stop sequences.
    #[serde(default = "default_stop")]
    pub stop: Vec<String>,
    /// Per-request timeout, seconds.
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// Retries after the first attempt (with doubling backoff from 0.5 s).
    #[serde(default = "default_retries")]
    pub retries: u32,
}

fn default_max_tokens() -> u32 {
    256
}
/// Where the next example would begin: a scene line, or an instruction line (numbered in the
/// GIRAF prompt, `# Instruction 7:`, bare in the language-only one).
fn default_stop() -> Vec<String> {
    vec!["# Objects:".into(), "# Instruction".into()]
}
fn default_timeout() -> f64 {
    60.0
}
fn default_retries() -> u32 {
    2
}

impl LlmConfig {
    /// Reads an endpoint file (TOML: base_url, model, api_key_file, api, ...).
    pub fn load(path: &Path) -> Result<Self, LlmError> {
        let text = std::fs::read_to_string(path).map_err(|source| LlmError::File {
            what: "",
            path: path.into(),
            source,
        })?;
        toml::from_str(&text).map_err(|e| LlmError::Config {
            path: path.into(),
            reason: deixis_runtime::toml_error(&text, &e),
        })
    }

    /// A config for a base URL and model, everything else default.
    pub fn new(base_url: &str, model: &str) -> Self {
        Self {
            base_url: base_url.into(),
            model: model.into(),
            api_key_file: None,
            api: Api::Chat,
            temperature: 0.0,
            max_tokens: default_max_tokens(),
            stop: default_stop(),
            timeout_s: default_timeout(),
            retries: default_retries(),
        }
    }

    fn parameters(&self) -> LlmParameters {
        let mut extra = BTreeMap::new();
        extra.insert(
            "api".to_string(),
            match self.api {
                Api::Chat => "chat".to_string(),
                Api::Completions => "completions".to_string(),
            },
        );
        LlmParameters {
            temperature: self.temperature,
            max_tokens: self.max_tokens,
            stop: self.stop.clone(),
            extra,
        }
    }
}

/// The key of a request: SHA-256 over model, parameters and prompt.
pub fn request_hash(model: &str, parameters: &LlmParameters, prompt: &str) -> String {
    let mut h = sha2::Sha256::new();
    h.update(model.as_bytes());
    h.update([0]);
    h.update(
        serde_json::to_string(parameters)
            .unwrap_or_default()
            .as_bytes(),
    );
    h.update([0]);
    h.update(prompt.as_bytes());
    h.finalize().iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// The program in an LLM's answer: the code of a fenced block if there is one, else the text;
/// an answer with no line that looks like code (a call or an assignment) is prose.
pub fn extract_program(answer: &str) -> Result<String, LlmError> {
    let text = if let Some(start) = answer.find("```") {
        let rest = &answer[start + 3..];
        let rest = rest.split_once('\n').map_or("", |(_, r)| r);
        rest.split("```").next().unwrap_or("")
    } else {
        answer
    };
    let text = text.trim_matches('\n');
    let code_like = text.lines().any(|l| {
        let t = l.trim();
        !t.starts_with('#') && (t.contains('(') || t.contains('=')) && !t.ends_with('.')
    });
    if text.trim().is_empty() {
        return Err(LlmError::NoProgram("the LLM's answer is empty".into()));
    }
    if !code_like {
        let first: String = text.lines().next().unwrap_or("").chars().take(60).collect();
        return Err(LlmError::NoProgram(format!(
            "the LLM answered in prose, not a program: {first:?}"
        )));
    }
    Ok(format!("{text}\n"))
}

/// An OpenAI-compatible endpoint.
pub struct Llm {
    config: LlmConfig,
    prompt: Prompt,
    key: Option<String>,
    client: reqwest::blocking::Client,
}

impl Llm {
    /// A client for an endpoint; reads the key file now.
    pub fn new(config: LlmConfig, prompt: Prompt) -> Result<Self, LlmError> {
        let key = match &config.api_key_file {
            Some(p) => Some(
                std::fs::read_to_string(p)
                    .map_err(|source| LlmError::File {
                        what: "API key file ",
                        path: p.clone(),
                        source,
                    })?
                    .trim()
                    .to_string(),
            ),
            None => None,
        };
        let client = reqwest::blocking::Client::builder()
            .timeout(Duration::from_secs_f64(config.timeout_s.max(0.1)))
            .build()
            .map_err(LlmError::Client)?;
        Ok(Self {
            config,
            prompt,
            key,
            client,
        })
    }

    fn url(&self) -> String {
        let base = self.config.base_url.trim_end_matches('/');
        match self.config.api {
            Api::Chat => format!("{base}/chat/completions"),
            Api::Completions => format!("{base}/completions"),
        }
    }

    fn ask(&self, prompt: &str) -> Result<String, LlmError> {
        let c = &self.config;
        let body = match c.api {
            Api::Chat => serde_json::json!({
                "model": c.model,
                "messages": [
                    {"role": "system", "content": "You write short Python robot programs. Answer with code only."},
                    {"role": "user", "content": prompt},
                ],
                "temperature": c.temperature,
                "max_tokens": c.max_tokens,
                "stop": c.stop,
            }),
            Api::Completions => serde_json::json!({
                "model": c.model,
                "prompt": prompt,
                "temperature": c.temperature,
                "max_tokens": c.max_tokens,
                "stop": c.stop,
            }),
        };
        let url = self.url();
        let endpoint = |reason: String| LlmError::Endpoint {
            url: url.clone(),
            reason,
        };
        let mut last = String::new();
        for attempt in 0..=c.retries {
            if attempt > 0 {
                std::thread::sleep(Duration::from_millis(500 << (attempt - 1).min(6)));
            }
            let mut req = self
                .client
                .post(&url)
                .header("content-type", "application/json")
                .body(body.to_string());
            if let Some(k) = &self.key {
                req = req.bearer_auth(k);
            }
            match req.send() {
                Ok(resp) => {
                    let status = resp.status();
                    let text = resp
                        .text()
                        .map_err(|e| endpoint(format!("reading the answer: {e}")))?;
                    if status.is_server_error() || status.as_u16() == 429 {
                        last = format!("{url}: HTTP {status}");
                        continue;
                    }
                    if !status.is_success() {
                        return Err(endpoint(format!(
                            "HTTP {status}: {}",
                            text.chars().take(200).collect::<String>()
                        )));
                    }
                    let v: serde_json::Value = serde_json::from_str(&text)
                        .map_err(|e| endpoint(format!("the answer is not JSON: {e}")))?;
                    let choice = &v["choices"][0];
                    let content = match c.api {
                        Api::Chat => choice["message"]["content"].as_str(),
                        Api::Completions => choice["text"].as_str(),
                    };
                    return content
                        .map(str::to_string)
                        .ok_or_else(|| endpoint("the answer has no choices[0] text".into()));
                }
                Err(e) => last = format!("{url}: {e}"),
            }
        }
        Err(LlmError::Retries {
            last,
            attempts: c.retries + 1,
        })
    }
}

impl Llm {
    /// Asks the endpoint for a request's program (blocking: up to `retries + 1` timeouts);
    /// the exchange, with `envelope`, whatever came of it. Its latency is measured only when
    /// `timed` (off on a virtual clock, [`deixis_runtime::Context::virtual_clock`]).
    pub fn exchange(&self, request: &PlanRequest, envelope: Envelope, timed: bool) -> LlmExchange {
        let prompt = self.prompt.render(request);
        let parameters = self.config.parameters();
        let hash = request_hash(&self.config.model, &parameters, &prompt);
        let watch = Stopwatch::start();
        let answer = self.ask(&prompt);
        let latency_ms = timed.then(|| watch.elapsed_ms());
        LlmExchange {
            envelope,
            request_hash: hash,
            endpoint: self.url(),
            model: self.config.model.clone(),
            prompt,
            parameters,
            latency_ms,
            error: answer.as_ref().err().map(ToString::to_string),
            response: answer.unwrap_or_default(),
        }
    }

    /// The model's name, as plan events give it (`llm:model`).
    pub fn planner_name(&self) -> String {
        format!("llm:{}", self.config.model)
    }
}

/// The program an exchange answered with, or why there is none.
pub fn exchange_program(exchange: &LlmExchange) -> Result<String, LlmError> {
    match &exchange.error {
        Some(e) => Err(LlmError::Recorded(e.clone())),
        None => extract_program(&exchange.response),
    }
}

impl ProgramSource for Llm {
    fn name(&self) -> String {
        self.planner_name()
    }

    fn program(&mut self, request: &PlanRequest, ctx: &mut Context<'_>) -> Result<String, String> {
        let exchange = self.exchange(request, Envelope::default(), !ctx.virtual_clock());
        let answer = exchange_program(&exchange).map_err(|e| e.to_string());
        ctx.publish(streams::LLM_EXCHANGE, exchange);
        answer
    }
}

/// Answers recorded for the same requests (from a session's `llm/exchange` events).
pub struct Recorded {
    model: String,
    parameters: LlmParameters,
    prompt: Prompt,
    answers: BTreeMap<String, LlmExchange>,
    fallback: Option<Box<dyn ProgramSource>>,
}

impl Recorded {
    /// Serves `exchanges` for requests made with this model, parameters and prompt; a miss
    /// goes to `fallback`, or is an error naming the request.
    pub fn new(
        config: &LlmConfig,
        prompt: Prompt,
        exchanges: Vec<LlmExchange>,
        fallback: Option<Box<dyn ProgramSource>>,
    ) -> Self {
        Self {
            model: config.model.clone(),
            parameters: config.parameters(),
            prompt,
            answers: exchanges
                .into_iter()
                .filter(|e| e.error.is_none())
                .map(|e| (e.request_hash.clone(), e))
                .collect(),
            fallback,
        }
    }
}

impl Recorded {
    /// Serves `exchanges` with the model and parameters they were made with (the first
    /// exchange's); `None` when there are none.
    pub fn from_exchanges(
        prompt: Prompt,
        exchanges: Vec<LlmExchange>,
        fallback: Option<Box<dyn ProgramSource>>,
    ) -> Option<Self> {
        let first = exchanges.first()?.clone();
        Some(Self {
            model: first.model.clone(),
            parameters: first.parameters.clone(),
            prompt,
            answers: exchanges
                .into_iter()
                .filter(|e| e.error.is_none())
                .map(|e| (e.request_hash.clone(), e))
                .collect(),
            fallback,
        })
    }
}

impl ProgramSource for Recorded {
    fn name(&self) -> String {
        format!("recorded:{}", self.model)
    }

    fn program(&mut self, request: &PlanRequest, ctx: &mut Context<'_>) -> Result<String, String> {
        let prompt = self.prompt.render(request);
        let hash = request_hash(&self.model, &self.parameters, &prompt);
        match self.answers.get(&hash) {
            Some(e) => {
                let mut again = e.clone();
                again.envelope = Envelope::default();
                ctx.publish(streams::LLM_EXCHANGE, again);
                extract_program(&e.response).map_err(|e| e.to_string())
            }
            None => match &mut self.fallback {
                Some(f) => f.program(request, ctx),
                None => Err(format!(
                    "no recorded LLM answer for request {} (instruction {:?}): the prompt or the grounding changed",
                    &hash[..12],
                    request.instruction
                )),
            },
        }
    }
}
