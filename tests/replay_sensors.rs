//! Issue 19: a session re-run from pixels and sound. A synthetic study with audio (espeak-ng's
//! voice over room noise) is replayed with `--swap landmarks=mediapipe --swap speech=whisper`:
//! MediaPipe's hand landmarks from the recorded RGB frames and Whisper's words from the
//! recorded microphone replace what the simulated detector and recogniser said, and everything
//! downstream (hand agent, planner, robot) follows from them, byte for byte on every run.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{generate_study, messages, one_trial_study, run, scratch, stream_of as stream};
use deixis_schemas::{decode, CameraHands, Gesture, PlanRequest, SpeechWords};

fn of<'a>(
    all: &'a [(String, u64, u64, Vec<u8>)],
    want: &'a str,
) -> impl Iterator<Item = &'a (String, u64, u64, Vec<u8>)> + 'a {
    all.iter().filter(move |m| stream(&m.0) == want)
}

fn replay(input: &Path, out: &Path) -> serde_json::Value {
    let o = run(&[
        "replay",
        input.to_str().unwrap(),
        "--swap",
        "landmarks=mediapipe",
        "--swap",
        "speech=whisper",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        o.status.success(),
        "replay failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("replay --json prints JSON")
}

#[test]
fn a_study_with_sound_replays_through_mediapipe_and_whisper_byte_for_byte() {
    let dir = scratch();
    let study = generate_study(
        dir.path(),
        &one_trial_study("sound", 5, "fetch_tools", (640, 480, 3.0), "audio = true\n"),
    );
    let session = study.join("p01-fetch-tools-n.mcap");
    let recorded = messages(&session);
    // The microphone ran from the session's start to the last trial's end, chunk after chunk.
    let audio: Vec<_> = of(&recorded, "audio/mic0").collect();
    let chunks: Vec<deixis_schemas::AudioChunk> =
        audio.iter().map(|m| decode(&m.3).unwrap()).collect();
    assert!(chunks
        .windows(2)
        .all(|w| w[1].stamp_ns - w[0].stamp_ns == 100_000_000
            || w[1].stamp_ns - w[0].stamp_ns == 99_999_999));
    let last_trial = of(&recorded, "study/trial").map(|m| m.1).max().unwrap();
    assert!(
        chunks[0].stamp_ns <= recorded[0].1 + 1
            && audio.last().unwrap().1 + 100_000_000 >= last_trial,
        "audio from {} to {}, session from {} to the last trial at {last_trial}",
        chunks[0].stamp_ns,
        audio.last().unwrap().1,
        recorded[0].1
    );
    let simulated: Vec<SpeechWords> = of(&recorded, "speech/words")
        .map(|m| decode(&m.3).unwrap())
        .collect();
    // The instruction, then the answer to the robot's question, said aloud as well.
    let answers: Vec<deixis_schemas::ParticipantAnswer> = of(&recorded, "participant/answer")
        .map(|m| decode(&m.3).unwrap())
        .collect();
    assert_eq!(simulated.len(), 1 + answers.len());
    assert_eq!(simulated[0].text, "give me that tool");
    for (said, answer) in simulated[1..].iter().zip(&answers) {
        let expected = if answer.answer == deixis_schemas::Answer::Yes {
            "yes"
        } else {
            "no"
        };
        assert_eq!(said.text, expected);
    }

    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let report = replay(&study, &a);
    replay(&study, &b);
    let (x, y) = (
        std::fs::read(a.join("p01-fetch-tools-n.mcap")).unwrap(),
        std::fs::read(b.join("p01-fetch-tools-n.mcap")).unwrap(),
    );
    assert!(
        x == y,
        "two re-runs differ ({} vs {} bytes)",
        x.len(),
        y.len()
    );
    let anew = report.to_string();
    assert!(
        anew.contains("landmarks=mediapipe") && anew.contains("speech=whisper"),
        "{anew}"
    );

    let replayed = messages(&a.join("p01-fetch-tools-n.mcap"));
    // Whisper's words, not the simulated recogniser's: its own casing and punctuation, timed
    // inside the audio it heard.
    let heard: Vec<(u64, SpeechWords)> = of(&replayed, "speech/words")
        .map(|m| (m.1, decode(&m.3).unwrap()))
        .collect();
    assert_eq!(
        heard.len(),
        simulated.len(),
        "every utterance heard: {heard:?}"
    );
    let (heard_at, words) = &heard[0];
    assert_ne!(
        words.text, simulated[0].text,
        "the recorded words were replaced"
    );
    let plain: String = words
        .text
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == ' ')
        .collect();
    assert_eq!(plain, "give me that tool", "Whisper heard {:?}", words.text);
    let first_audio = audio[0].1;
    assert!(words
        .words
        .iter()
        .all(|w| w.start_ns >= first_audio && w.end_ns <= *heard_at));
    // The planner planned what Whisper heard.
    let requests: Vec<PlanRequest> = of(&replayed, "plan/request")
        .map(|m| decode(&m.3).unwrap())
        .collect();
    assert!(
        requests.iter().any(|r| r.instruction == words.text),
        "{requests:?}"
    );
    // The spoken answers, as Whisper wrote them, are answers: never planned as instructions.
    for (_, answer) in &heard[1..] {
        assert!(
            deixis_planner::agent::spoken_answer(&answer.text).is_some(),
            "Whisper heard the answer as {:?}",
            answer.text
        );
    }
    assert_eq!(requests.len(), 1, "{requests:?}");

    // Every frame got MediaPipe's answer (from the landmark agent), and the hand agent's
    // gestures are caused by those answers.
    let frames = (0..3)
        .map(|c| of(&recorded, &format!("camera/{c}/video")).count())
        .sum::<usize>();
    let hands: Vec<(String, CameraHands)> = replayed
        .iter()
        .filter(|m| stream(&m.0).ends_with("/hands"))
        .map(|m| (stream(&m.0).to_string(), decode(&m.3).unwrap()))
        .collect();
    assert_eq!(hands.len(), frames, "one answer per recorded frame");
    assert!(hands.iter().all(|(_, h)| h.envelope.source == "landmarks"));
    let found: usize = hands.iter().map(|(_, h)| h.hands.len()).sum();
    let by_id: BTreeMap<String, usize> = hands
        .iter()
        .map(|(s, h)| (format!("{s}#{}", h.envelope.seq), h.hands.len()))
        .collect();
    let gestures: Vec<Gesture> = of(&replayed, "hand/gesture")
        .map(|m| decode(&m.3).unwrap())
        .collect();
    for g in &gestures {
        assert!(
            !g.envelope.causes.is_empty()
                && g.envelope
                    .causes
                    .iter()
                    .all(|c| by_id.contains_key(&format!("{}#{}", c.stream, c.seq))),
            "gesture {:?} not caused by the landmark agent's answers: {:?}",
            g.label,
            g.envelope.causes
        );
    }
    // MediaPipe finds the rendered hand in a few of these frames; no gesture without a hand.
    assert!(
        gestures.is_empty() || found > 0,
        "{found} hands, {} gestures",
        gestures.len()
    );
    // The trial's outcome follows from what they produced: the program is planned for the
    // gesture the hand agent made of MediaPipe's hands (or none), and the robot pointed only
    // if the program asked it to.
    let trial = &report[0]["trials"][0];
    let program = trial["replayed"]["program"].as_str();
    let gesture = gestures
        .iter()
        .rfind(|g| g.label != "unknown")
        .map(|g| g.label.clone());
    let said: Vec<String> = of(&replayed, "robot/say")
        .map(|m| decode::<deixis_schemas::RobotSay>(&m.3).unwrap().text)
        .collect();
    match (&gesture, program) {
        // "give me that tool" with no gesture seen: the planner says it did not see where
        // the person pointed, plans nothing, and the robot never points.
        (None, None) => {
            assert!(
                said.iter()
                    .any(|s| s.contains("did not see where you pointed")),
                "{said:?}"
            );
            assert!(trial["replayed"]["pointed_m"].is_null(), "{trial}");
        }
        (Some(g), Some(p)) => assert!(p.contains(&format!("# Gesture: {g}")), "{g}: {p}"),
        (g, p) => panic!("gesture {g:?} but program {p:?}"),
    }
    eprintln!(
        "MediaPipe: {found} hands in {frames} frames, {} gestures; Whisper: {:?}; trial: {trial}",
        gestures.len(),
        words.text
    );
}

/// `speech=http:URL` records the endpoint's answers (`asr/exchange`); `speech=recorded` serves
/// them again with the endpoint gone, and the re-run comes out message for message the same.
#[test]
fn an_endpoints_answers_are_recorded_and_served_again_offline() {
    use std::io::BufRead as _;
    let dir = scratch();
    let study = generate_study(
        dir.path(),
        &one_trial_study("asr", 6, "fetch_tools", (96, 72, 2.0), "audio = true\n"),
    );
    // Whisper behind an OpenAI-compatible endpoint on a free port.
    let mut server = std::process::Command::new(common::venv_python())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scripts/asr_worker.py"
        ))
        .args(["--serve", "127.0.0.1:0"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("the venv's python runs (just setup)");
    let mut line = String::new();
    std::io::BufReader::new(server.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let ready: serde_json::Value = serde_json::from_str(&line).unwrap_or_else(|e| {
        let _ = server.kill();
        panic!("the endpoint did not start ({line:?}): {e}")
    });
    let url = format!("http://{}/v1", ready["listening"].as_str().unwrap());
    let asked = dir.path().join("asked");
    let o = run(&[
        "replay",
        study.to_str().unwrap(),
        "--swap",
        &format!("speech=http:{url}"),
        "--out",
        asked.to_str().unwrap(),
    ]);
    let _ = server.kill();
    let _ = server.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let first = messages(&asked.join("p01-fetch-tools-n.mcap"));
    let exchanges: Vec<deixis_schemas::AsrExchange> = of(&first, "asr/exchange")
        .map(|m| decode(&m.3).unwrap())
        .collect();
    let words: Vec<SpeechWords> = of(&first, "speech/words")
        .map(|m| decode(&m.3).unwrap())
        .collect();
    assert_eq!((exchanges.len(), words.len()), (1, 1));
    assert_eq!(exchanges[0].endpoint, format!("{url}/audio/transcriptions"));
    let said: Vec<&str> = exchanges[0].words.iter().map(|w| w.text.as_str()).collect();
    assert_eq!(said.join(" "), words[0].text);

    // The endpoint is gone: the recorded answers serve the same utterance.
    let served = dir.path().join("served");
    let o = run(&[
        "replay",
        asked.join("p01-fetch-tools-n.mcap").to_str().unwrap(),
        "--swap",
        "speech=recorded",
        "--out",
        served.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again = messages(&served.join("p01-fetch-tools-n.mcap"));
    // A re-run lets the robot run 2 s past the input's last message: the served one, whose
    // input is the first re-run, ends 2 s later with the robot's idle state alone.
    let end = first.last().unwrap().1;
    let (within, after): (Vec<_>, Vec<_>) = again.into_iter().partition(|m| m.1 <= end);
    // The same messages, but for the build id of the speech agent (its recogniser is named
    // in it: `http-whisper-1` against `recorded`).
    let unbuilt = |m: &(String, u64, u64, Vec<u8>)| {
        let mut v = common::json_of(&m.0, &m.3);
        if v["envelope"]["source"] == "speech" {
            v["envelope"]["build"] = serde_json::Value::Null;
        }
        (m.0.clone(), m.1, m.2, v)
    };
    let speech_builds = |all: &[(String, u64, u64, Vec<u8>)]| {
        all.iter()
            .map(|m| common::json_of(&m.0, &m.3))
            .filter(|v| v["envelope"]["source"] == "speech")
            .map(|v| {
                v["envelope"]["build"]
                    .as_str()
                    .unwrap_or_default()
                    .to_string()
            })
            .collect::<std::collections::BTreeSet<_>>()
    };
    assert!(speech_builds(&first)
        .iter()
        .all(|b| b.contains("+speech+http-whisper-1+")));
    assert!(speech_builds(&within)
        .iter()
        .all(|b| b.contains("+speech+recorded+")));
    if let Some((a, b)) = first
        .iter()
        .map(unbuilt)
        .zip(within.iter().map(unbuilt))
        .find(|(a, b)| a != b)
    {
        panic!("the served re-run differs from the one that asked: {a:?}\nvs {b:?}");
    }
    assert_eq!(within.len(), first.len());
    assert!(after
        .iter()
        .all(|m| ["robot/state", "robot/tf", "robot/3d"].contains(&stream(&m.0))));
    // A recording without answers cannot be served.
    let o = run(&[
        "replay",
        study.to_str().unwrap(),
        "--swap",
        "speech=recorded",
        "--out",
        dir.path().join("none").to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("holds no asr/exchange events"),
        "{e}"
    );
}
