//! The speech agent with real offline ASR: espeak-ng speaks into a WAV, Whisper tiny.en
//! (faster-whisper, in the worker process) or the same model behind an OpenAI-compatible HTTP
//! endpoint hears it; and an endpoint that never answers is one clear error, not words.

use std::io::BufRead as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use deixis_grounding::speech::{
    default_python, read_wav, HttpRecogniser, Recogniser, SpeechAgent, WavSource, WhisperWorker,
    WORKER_SCRIPT,
};
use deixis_runtime::SimDriver;
use deixis_schemas::{decode, SpeechWords};

fn speak(text: &str, dir: &Path) -> deixis_grounding::speech::Wav {
    let path = dir.join("said.wav");
    let status = Command::new("espeak-ng")
        .arg("-w")
        .arg(&path)
        .arg(text)
        .status()
        .expect("espeak-ng is not installed (just setup installs it)");
    assert!(status.success());
    read_wav(&std::fs::read(&path).unwrap()).unwrap()
}

/// Runs a WAV through the speech agent; returns the utterances heard and the errors.
fn hear(
    wav: deixis_grounding::speech::Wav,
    recogniser: Box<dyn Recogniser>,
) -> (Vec<SpeechWords>, Vec<String>) {
    let mut sim = SimDriver::new(1, 5_000_000_000);
    sim.add(Box::new(WavSource::new(wav, "mic0"))).unwrap();
    sim.add(Box::new(SpeechAgent::new(recogniser))).unwrap();
    let mut heard = Vec::new();
    let mut chunks = 0;
    sim.run_until(u64::MAX, &mut |m| {
        if m.stream == "speech/words" {
            heard.push(decode::<SpeechWords>(&m.payload).unwrap());
        } else if m.stream == "audio/mic0" {
            chunks += 1;
        }
    });
    assert!(
        chunks > 10,
        "the microphone kept publishing: {chunks} chunks"
    );
    let errors = sim.errors().iter().map(ToString::to_string).collect();
    (heard, errors)
}

fn normalised(w: &str) -> String {
    w.chars()
        .filter(|c| c.is_alphanumeric())
        .collect::<String>()
        .to_lowercase()
}

/// "give", "that", "tool" appear in this order, with increasing times after the audio began.
fn assert_heard_give_me_that_tool(heard: &[SpeechWords]) {
    assert_eq!(heard.len(), 1, "{heard:?}");
    let words = &heard[0].words;
    let mut at = 0;
    let mut last_ns = 5_000_000_000;
    for wanted in ["give", "that", "tool"] {
        let k = words[at..]
            .iter()
            .position(|w| normalised(&w.text) == wanted)
            .unwrap_or_else(|| panic!("{wanted:?} not heard in order in {:?}", heard[0].text))
            + at;
        assert!(words[k].start_ns >= last_ns, "{words:?}");
        assert!(words[k].end_ns > words[k].start_ns);
        last_ns = words[k].start_ns;
        at = k + 1;
    }
    // The words lie within the 0.9 s of speech (plus the pre-roll), not anywhere.
    assert!(words.last().unwrap().end_ns < 5_000_000_000 + 2_500_000_000);
}

#[test]
fn whisper_hears_what_espeak_says() {
    let dir = tempfile::tempdir().unwrap();
    let wav = speak("give me that tool", dir.path());
    let worker = WhisperWorker::start(&default_python()).unwrap_or_else(|e| panic!("{e}"));
    // The build id names the model the worker loaded, by name and by its weights' hash.
    let name = worker.name();
    let hash = name.strip_prefix("whisper-tiny.en-").unwrap_or_default();
    assert!(
        hash.len() == 12 && hash.chars().all(|c| c.is_ascii_hexdigit()),
        "{name}"
    );
    let (heard, errors) = hear(wav, Box::new(worker));
    assert!(errors.is_empty(), "{errors:?}");
    assert_heard_give_me_that_tool(&heard);
    assert!(
        heard.iter().all(|w| w.envelope.build.contains(&name)),
        "{heard:?}"
    );
}

#[test]
fn the_http_backend_hears_it_too() {
    let dir = tempfile::tempdir().unwrap();
    let wav = speak("give me that tool", dir.path());
    // The same model behind an OpenAI-compatible endpoint, on a free port.
    let mut server = Command::new(default_python())
        .arg("-c")
        .arg(WORKER_SCRIPT)
        .args(["--serve", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(server.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let ready: serde_json::Value = serde_json::from_str(&line).unwrap_or_else(|e| {
        let _ = server.kill();
        panic!("server did not start ({line:?}): {e}")
    });
    let address = ready["listening"].as_str().unwrap().to_string();
    let http = HttpRecogniser::new(
        &format!("http://{address}/v1"),
        "whisper-tiny.en",
        Some("not-a-secret".into()),
        Duration::from_mins(1),
    )
    .unwrap();
    let (heard, errors) = hear(wav, Box::new(http));
    let _ = server.kill();
    let _ = server.wait();
    assert!(errors.is_empty(), "{errors:?}");
    assert_heard_give_me_that_tool(&heard);
}

#[test]
fn an_endpoint_that_never_answers_is_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let wav = speak("give me that tool", dir.path());
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let address = listener.local_addr().unwrap();
    // Accepts and holds the connection without a word.
    std::thread::spawn(move || {
        let held: Vec<_> = listener.incoming().take(4).collect();
        std::thread::sleep(Duration::from_secs(30));
        drop(held);
    });
    let http = HttpRecogniser::new(
        &format!("http://{address}/v1"),
        "whisper-tiny.en",
        None,
        Duration::from_millis(800),
    )
    .unwrap();
    let (heard, errors) = hear(wav, Box::new(http));
    assert!(heard.is_empty(), "words from nowhere: {heard:?}");
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains(&format!("http://{address}/v1/audio/transcriptions"))
            && errors[0].contains("timed out")
            && errors[0].contains("utterance 0"),
        "{}",
        errors[0]
    );
}

#[test]
fn a_missing_python_is_an_error_naming_it() {
    let e = WhisperWorker::start(Path::new("/nonexistent/python3"))
        .err()
        .expect("started")
        .to_string();
    assert!(e.contains("/nonexistent/python3"), "{e}");
}

/// A stand-in for the worker's Python: logs far more than a pipe holds (64 KiB) to stderr
/// before it says it is ready, and exits with a last word on stderr at its first request.
fn chatty_worker(dir: &Path) -> std::path::PathBuf {
    let script = dir.join("chatty-python");
    std::fs::write(
        &script,
        "#!/bin/sh\n\
         head -c 400000 /dev/zero | tr '\\0' 'x' | fold -w 100 >&2\n\
         echo '{\"ready\": true, \"model\": \"stand-in\"}'\n\
         read line\n\
         echo 'the last word' >&2\n\
         exit 3\n",
    )
    .unwrap();
    let mut perms = std::fs::metadata(&script).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&script, perms).unwrap();
    script
}

/// Issue 20: the worker's stderr was piped and read only after it died, so a worker that
/// logged more than 64 KiB blocked on it and never answered.
#[test]
fn a_worker_that_logs_a_lot_is_not_blocked_and_its_last_word_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    // Blocked on its stderr, the stand-in would never say it is ready (start gives up after
    // 2 minutes with an error).
    let mut worker =
        WhisperWorker::start(&chatty_worker(dir.path())).unwrap_or_else(|e| panic!("{e}"));
    let samples = vec![0_i16; 1600];
    let Err(e) = deixis_grounding::speech::Recogniser::transcribe(&mut worker, &samples, 16_000)
    else {
        panic!("the stand-in answers nothing");
    };
    let e = e.to_string();
    assert!(e.contains("exited") && e.contains("the last word"), "{e}");
}
