//! Recognisers: Whisper tiny.en in a faster-whisper worker process, and an OpenAI-compatible
//! transcription endpoint.

use std::io::{BufRead, BufReader, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use base64::Engine as _;
use serde::Deserialize;

use super::wav::wav_bytes;
use super::{HeardWord, Recogniser, SpeechError, WORKER_SCRIPT};

/// The project's venv Python (`just setup` installs faster-whisper and the model there), or
/// `DEIXIS_PYTHON`.
pub fn default_python() -> PathBuf {
    if let Some(p) = std::env::var_os("DEIXIS_PYTHON") {
        return PathBuf::from(p);
    }
    let home = std::env::var_os("HOME").unwrap_or_default();
    Path::new(&home).join(".cache/deixis/venv/bin/python")
}

#[derive(Deserialize)]
struct WorkerWord {
    text: String,
    start: f64,
    end: f64,
    p: f64,
}

#[derive(Deserialize)]
struct WorkerAnswer {
    #[serde(default)]
    words: Option<Vec<WorkerWord>>,
    #[serde(default)]
    error: Option<String>,
    #[serde(default)]
    ready: Option<bool>,
    #[serde(default)]
    model: Option<String>,
}

/// How long the worker may take to load its model.
const WORKER_START_TIMEOUT: Duration = Duration::from_mins(2);
/// How long the worker may take over one utterance before it is given up for dead.
const WORKER_ANSWER_TIMEOUT: Duration = Duration::from_secs(30);

/// Whisper tiny.en through faster-whisper, in a worker process. A worker that dies or hangs
/// (no answer in 30 s) is killed and that utterance dropped; the next one starts a new worker.
pub struct WhisperWorker {
    child: Child,
    stdin: ChildStdin,
    /// The worker's answer lines, read by a thread of their own (closed at its end).
    lines: Receiver<String>,
    /// The worker's last line on stderr, kept by a thread that reads all of it (a worker
    /// whose logging filled an unread pipe would block).
    last_stderr: Arc<Mutex<String>>,
    /// Closed when the stderr reader has read everything.
    stderr_done: Receiver<()>,
    python: PathBuf,
    dead: bool,
    /// The model as the worker names it (`whisper-tiny.en-<12 hex of its weights' SHA-256>`),
    /// for the build id.
    model: String,
}

/// The worker's model name as a build id may carry it: letters, digits, `.`, `_` and `-`
/// only, at most 80 of them (a worker is not trusted to name itself tidily).
fn model_name(reported: Option<String>) -> String {
    let name: String = reported
        .unwrap_or_default()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
        .take(80)
        .collect();
    if name.is_empty() {
        "whisper-unnamed".into()
    } else {
        name
    }
}

/// Spawns `command`, retrying a few times while the executable is busy (`ETXTBSY`): on Linux
/// a file just written (a venv's interpreter, a test's stand-in) stays busy while any other
/// thread of this process has forked and not yet exec'd, since the child holds the write
/// descriptor until then. The window is short; other errors return at once.
fn spawn_retrying_busy(command: &mut Command) -> std::io::Result<Child> {
    let mut tries = 0;
    loop {
        match command.spawn() {
            Err(e) if e.kind() == std::io::ErrorKind::ExecutableFileBusy && tries < 50 => {
                tries += 1;
                std::thread::sleep(Duration::from_millis(20));
            }
            other => return other,
        }
    }
}

impl WhisperWorker {
    /// Starts the worker with `python` (and waits until the model is loaded).
    pub fn start(python: &Path) -> Result<Self, SpeechError> {
        let mut child = spawn_retrying_busy(
            Command::new(python)
                .arg("-c")
                .arg(WORKER_SCRIPT)
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped()),
        )
        .map_err(|source| SpeechError::WorkerStart {
            python: python.to_path_buf(),
            source,
        })?;
        let no = |what: &str| SpeechError::WorkerAnswer(format!("no {what}"));
        let stdin = child.stdin.take().ok_or_else(|| no("stdin"))?;
        let stdout = BufReader::new(child.stdout.take().ok_or_else(|| no("stdout"))?);
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in stdout.lines() {
                let Ok(line) = line else { return };
                if tx.send(line).is_err() {
                    return;
                }
            }
        });
        let last_stderr = Arc::new(Mutex::new(String::new()));
        let (done, stderr_done) = channel::<()>();
        if let Some(stderr) = child.stderr.take() {
            let last = Arc::clone(&last_stderr);
            std::thread::spawn(move || {
                let _done = done;
                for line in BufReader::new(stderr).lines() {
                    let Ok(line) = line else { return };
                    if !line.trim().is_empty() {
                        if let Ok(mut l) = last.lock() {
                            *l = line;
                        }
                    }
                }
            });
        }
        let mut worker = Self {
            child,
            stdin,
            lines,
            last_stderr,
            stderr_done,
            python: python.to_path_buf(),
            dead: false,
            model: String::new(),
        };
        let ready = worker.answer(WORKER_START_TIMEOUT)?;
        if ready.ready != Some(true) {
            return Err(SpeechError::Worker {
                python: python.to_path_buf(),
                reason: format!(
                    "the ASR worker did not start: {}",
                    ready.error.unwrap_or_default()
                ),
            });
        }
        worker.model = model_name(ready.model);
        Ok(worker)
    }

    /// The worker's last words on stderr, for an error message.
    fn stderr_tail(&mut self) -> String {
        let _ = self.child.kill();
        // The reader sees the pipe close once the worker is gone.
        let _ = self.child.wait();
        let _ = self.stderr_done.recv_timeout(Duration::from_secs(1));
        self.last_stderr
            .lock()
            .map(|l| l.clone())
            .unwrap_or_default()
    }

    fn answer(&mut self, timeout: Duration) -> Result<WorkerAnswer, SpeechError> {
        let line = match self.lines.recv_timeout(timeout) {
            Ok(line) => line,
            Err(RecvTimeoutError::Timeout) => {
                self.dead = true;
                let _ = self.child.kill();
                return Err(SpeechError::Worker {
                    python: self.python.clone(),
                    reason: format!(
                        "the ASR worker did not answer within {} s (killed; the next utterance starts a new one)",
                        timeout.as_secs()
                    ),
                });
            }
            Err(RecvTimeoutError::Disconnected) => {
                self.dead = true;
                let why = self.stderr_tail();
                return Err(SpeechError::Worker {
                    python: self.python.clone(),
                    reason: format!("the ASR worker exited: {why}"),
                });
            }
        };
        serde_json::from_str(&line)
            .map_err(|e| SpeechError::WorkerAnswer(format!("bad answer {line:?}: {e}")))
    }
}

impl Drop for WhisperWorker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Recogniser for WhisperWorker {
    fn name(&self) -> String {
        self.model.clone()
    }

    fn transcribe(&mut self, pcm: &[i16], rate_hz: u32) -> Result<Vec<HeardWord>, SpeechError> {
        if self.dead {
            // The build id was taken from the first worker: a restarted one must run the same
            // model, or its words would be recorded under another model's name.
            let model = self.model.clone();
            *self = Self::start(&self.python.clone())?;
            if self.model != model {
                let now = std::mem::replace(&mut self.model, model.clone());
                self.dead = true;
                return Err(SpeechError::WorkerAnswer(format!(
                    "restarted with model {now}, not {model}; the utterance is dropped"
                )));
            }
        }
        let bytes: Vec<u8> = pcm.iter().flat_map(|s| s.to_le_bytes()).collect();
        let request = serde_json::json!({
            "rate": rate_hz,
            "pcm": base64::engine::general_purpose::STANDARD.encode(bytes),
        });
        if let Err(e) = writeln!(self.stdin, "{request}").and_then(|()| self.stdin.flush()) {
            self.dead = true;
            return Err(SpeechError::WorkerPipe(e));
        }
        let answer = self.answer(WORKER_ANSWER_TIMEOUT)?;
        if let Some(e) = answer.error {
            return Err(SpeechError::WorkerAnswer(e));
        }
        Ok(answer
            .words
            .unwrap_or_default()
            .into_iter()
            .map(|w| HeardWord {
                text: w.text,
                start_s: w.start,
                end_s: w.end,
                confidence: w.p as f32,
            })
            .collect())
    }
}

/// An OpenAI-compatible transcription endpoint (`POST {base}/audio/transcriptions`, verbose
/// JSON with word timestamps).
pub struct HttpRecogniser {
    client: reqwest::blocking::Client,
    url: String,
    model: String,
    api_key: Option<String>,
}

#[derive(Deserialize)]
struct HttpWord {
    word: String,
    start: f64,
    end: f64,
}

#[derive(Deserialize)]
struct HttpAnswer {
    #[serde(default)]
    words: Option<Vec<HttpWord>>,
}

impl HttpRecogniser {
    /// A client for `base_url` (for example `http://127.0.0.1:8000/v1`).
    pub fn new(
        base_url: &str,
        model: &str,
        api_key: Option<String>,
        timeout: Duration,
    ) -> Result<Self, SpeechError> {
        let client = reqwest::blocking::Client::builder()
            .timeout(timeout)
            .build()
            .map_err(|source| SpeechError::Http {
                url: base_url.to_string(),
                source,
            })?;
        Ok(Self {
            client,
            url: format!("{}/audio/transcriptions", base_url.trim_end_matches('/')),
            model: model.to_string(),
            api_key,
        })
    }
}

impl Recogniser for HttpRecogniser {
    fn name(&self) -> String {
        format!("http-{}", self.model)
    }

    fn endpoint(&self) -> Option<(String, String)> {
        Some((self.url.clone(), self.model.clone()))
    }

    fn transcribe(&mut self, pcm: &[i16], rate_hz: u32) -> Result<Vec<HeardWord>, SpeechError> {
        // multipart/form-data by hand (a fixed boundary that cannot occur in the text fields).
        let boundary = "deixis-8c1f0d3e2b7a49c6";
        let mut body = Vec::new();
        for (name, value) in [
            ("model", self.model.as_str()),
            ("response_format", "verbose_json"),
            ("timestamp_granularities[]", "word"),
            ("language", "en"),
            ("temperature", "0"),
        ] {
            body.extend_from_slice(
                format!(
                    "--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"\r\n\r\n{value}\r\n"
                )
                .as_bytes(),
            );
        }
        body.extend_from_slice(
            format!(
                "--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"utterance.wav\"\r\nContent-Type: audio/wav\r\n\r\n"
            )
            .as_bytes(),
        );
        body.extend_from_slice(&wav_bytes(pcm, rate_hz));
        body.extend_from_slice(format!("\r\n--{boundary}--\r\n").as_bytes());
        let mut request = self
            .client
            .post(&self.url)
            .header(
                "Content-Type",
                format!("multipart/form-data; boundary={boundary}"),
            )
            .body(body);
        if let Some(key) = &self.api_key {
            request = request.bearer_auth(key);
        }
        let http = |source| SpeechError::Http {
            url: self.url.clone(),
            source,
        };
        let endpoint = |reason: String| SpeechError::Endpoint {
            url: self.url.clone(),
            reason,
        };
        let response = request.send().map_err(http)?;
        let status = response.status();
        let text = response.text().map_err(http)?;
        if !status.is_success() {
            let head: String = text.chars().take(200).collect();
            return Err(endpoint(format!("HTTP {status}: {head}")));
        }
        let answer: HttpAnswer = serde_json::from_str(&text)
            .map_err(|e| endpoint(format!("not a transcription: {e}")))?;
        let words = answer.words.ok_or_else(|| {
            endpoint("the answer has no word timestamps (timestamp_granularities[]=word)".into())
        })?;
        Ok(words
            .into_iter()
            .filter(|w| w.start.is_finite() && w.end.is_finite() && w.end >= w.start)
            .map(|w| HeardWord {
                text: w.word.trim().to_string(),
                start_s: w.start.max(0.0),
                end_s: w.end.max(0.0),
                confidence: 1.0,
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CI failure of stop 50: a stand-in written by one test was busy for a moment while
    /// another test's thread forked, and the worker failed to start with "Text file busy".
    #[test]
    fn an_executable_busy_for_a_moment_is_spawned_once_it_is_free() {
        let dir = tempfile::tempdir().unwrap();
        let script = dir.path().join("stand-in");
        std::fs::write(&script, "#!/bin/sh\nexit 7\n").unwrap();
        let mut perms = std::fs::metadata(&script).unwrap().permissions();
        std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
        std::fs::set_permissions(&script, perms).unwrap();
        // Held open for writing, as a forked child of another thread holds it until exec.
        let held = std::fs::OpenOptions::new()
            .write(true)
            .open(&script)
            .unwrap();
        let busy = Command::new(&script).spawn().unwrap_err();
        assert_eq!(
            busy.kind(),
            std::io::ErrorKind::ExecutableFileBusy,
            "{busy}"
        );
        let release = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(100));
            drop(held);
        });
        let mut child = spawn_retrying_busy(&mut Command::new(&script)).unwrap();
        assert_eq!(child.wait().unwrap().code(), Some(7));
        release.join().unwrap();
    }

    #[test]
    fn a_missing_executable_is_not_retried() {
        let e = spawn_retrying_busy(&mut Command::new("/nonexistent/deixis-stand-in")).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
    }
}
