//! The grounding agents as their own processes on Zenoh: the hand agent (with the ONNX gesture
//! model) and the scene agent on a synthetic participant's camera streams, and the speech agent
//! (offline Whisper) on espeak-ng's voice.

// Deadlines for the agents to answer are on the wall clock; nothing recorded depends on them.
#![allow(clippy::disallowed_methods)]

mod common;

use std::time::{Duration, Instant};

use common::{deixis, endpoint, Guard};
use deixis_grounding::speech::read_wav;
use deixis_participant::{Participant, Scene};
use deixis_runtime::SimDriver;
use deixis_schemas::{
    decode, encode, AudioChunk, Envelope, Gesture, PointingRay, SceneObjects, SpeechWords,
};
use zenoh::qos::CongestionControl;
use zenoh::Wait as _;

/// A session listening on `ep` (the agents connect to it).
fn listening(ep: &str) -> zenoh::Session {
    let config = deixis_runtime::BusConfig {
        listen: vec![ep.to_string()],
        ..Default::default()
    };
    deixis_runtime::open_session(&config).expect("session")
}

/// Waits until a subscriber matches `publisher` (the agent is up and listening).
fn wait_for_subscriber(publisher: &zenoh::pubsub::Publisher<'_>, what: &str) {
    let start = Instant::now();
    while !publisher.matching_status().wait().unwrap().matching() {
        assert!(
            start.elapsed() < Duration::from_mins(1),
            "{what} never subscribed"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn agent(args: &[&str], ep: &str) -> Guard {
    let mut all: Vec<&str> = args.to_vec();
    all.extend([
        "--connect",
        ep,
        "--study",
        "t",
        "--session",
        "s",
        "--duration",
        "120",
    ]);
    Guard::spawn(deixis().args(&all))
}

#[test]
fn hand_and_scene_agents_ground_a_participant_over_zenoh() {
    // A synthetic pointing trial, generated up front (virtual time) and then sent over the bus.
    let scene = Scene::built_in("fetch_tools").unwrap();
    let mut sim = SimDriver::new(7, 0);
    sim.add(Box::new(
        Participant::pointing_trial("obj-5", 320, 240, 1.0).unwrap(),
    ))
    .unwrap();
    let mut messages = Vec::new();
    sim.run_until(u64::MAX, &mut |m| {
        // What the hand and scene agents read.
        if m.stream == "calibration" || m.stream.starts_with("camera/") {
            messages.push((m.stream.clone(), m.payload.clone()));
        }
    });
    assert!(messages.len() > 100);

    let ep = endpoint();
    let session = listening(&ep);
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/models/gesture_static.onnx");
    let _hand = agent(&["agent", "hand", "--classifier", model], &ep);
    let _scene = agent(&["agent", "scene", "--scene", "fetch_tools"], &ep);
    // Only what the agents publish, into an unbounded channel (a bounded subscriber queue of
    // frames, not drained while they are sent, would hold the publisher up).
    let (tx, out) = std::sync::mpsc::channel::<(String, Vec<u8>)>();
    let _out = session
        .declare_subscriber("deixis/t/s/**")
        .callback(move |sample| {
            let key = sample.key_expr().as_str().to_string();
            if key.contains("/hand/") || key.contains("/scene/") {
                let _ = tx.send((key, sample.payload().to_bytes().into_owned()));
            }
        })
        .wait()
        .unwrap();
    let publishers: std::collections::BTreeMap<String, zenoh::pubsub::Publisher<'_>> = messages
        .iter()
        .map(|(stream, _)| stream.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .map(|stream| {
            let p = session
                .declare_publisher(format!("deixis/t/s/{stream}"))
                .congestion_control(CongestionControl::Block)
                .wait()
                .unwrap();
            (stream, p)
        })
        .collect();
    wait_for_subscriber(&publishers["calibration"], "the hand and scene agents");
    wait_for_subscriber(&publishers["camera/0/hands"], "the hand agent");
    // Both agents read calibration and depth: wait until both have subscribed to depth.
    std::thread::sleep(Duration::from_millis(500));
    // A malformed message first: the agents say so and keep going.
    publishers["camera/0/hands"]
        .put(b"{not json".to_vec())
        .wait()
        .unwrap();
    // The calibration a few times: a put right after the subscriber matches can still miss a
    // peer that is finishing its declarations (seen here with zenoh 1.10 on loopback).
    for _ in 0..3 {
        std::thread::sleep(Duration::from_millis(300));
        let (stream, payload) = messages.iter().find(|(s, _)| s == "calibration").unwrap();
        publishers[stream].put(payload.clone()).wait().unwrap();
    }
    for (stream, payload) in &messages {
        publishers[stream].put(payload.clone()).wait().unwrap();
        std::thread::sleep(Duration::from_micros(300));
    }
    let (mut pointing, mut rays, mut objects) = (false, 0, None::<SceneObjects>);
    let start = Instant::now();
    while !(pointing && rays > 5 && objects.is_some()) {
        assert!(
            start.elapsed() < Duration::from_mins(2),
            "pointing {pointing}, rays {rays}, objects {}",
            objects.is_some()
        );
        let Ok((key, bytes)) = out.recv_timeout(Duration::from_secs(1)) else {
            continue;
        };
        if key.ends_with("hand/gesture") {
            let g: Gesture = decode(&bytes).unwrap();
            pointing |= g.label == "pointing";
        } else if key.ends_with("hand/ray") {
            let _: PointingRay = decode(&bytes).unwrap();
            rays += 1;
        } else if key.ends_with("scene/objects") {
            objects = Some(decode(&bytes).unwrap());
        }
    }
    let objects = objects.unwrap();
    for o in &scene.objects {
        let seen = objects
            .objects
            .iter()
            .find(|s| s.id == o.id)
            .unwrap_or_else(|| panic!("{} not seen: {:?}", o.id, objects.objects));
        assert_eq!(seen.label, o.label);
    }
}

#[test]
fn speech_agent_hears_espeak_over_zenoh() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("said.wav");
    let status = std::process::Command::new("espeak-ng")
        .arg("-w")
        .arg(&path)
        .arg("give me that tool")
        .status()
        .expect("espeak-ng is not installed (just setup installs it)");
    assert!(status.success());
    let wav = read_wav(&std::fs::read(&path).unwrap()).unwrap();

    let ep = endpoint();
    let session = listening(&ep);
    let _speech = agent(&["agent", "speech", "--asr", "whisper"], &ep);
    let words = session
        .declare_subscriber("deixis/t/s/speech/words")
        .wait()
        .unwrap();
    let mic = session
        .declare_publisher("deixis/t/s/audio/mic0")
        .congestion_control(CongestionControl::Block)
        .wait()
        .unwrap();
    wait_for_subscriber(&mic, "the speech agent");
    // As with the calibration above: give the peer a moment to finish its declarations.
    std::thread::sleep(Duration::from_millis(500));
    mic.put(b"not audio".to_vec()).wait().unwrap();
    // 100 ms chunks, then a second of silence so the utterance ends.
    let rate = wav.rate_hz as usize;
    let mut samples = wav.mono();
    samples.extend(std::iter::repeat_n(0, rate));
    let t0 = 9_000_000_000u64;
    for (k, chunk) in samples.chunks(rate / 10).enumerate() {
        let chunk_event = AudioChunk {
            envelope: Envelope {
                source: "test-mic".into(),
                build: "t".into(),
                stream: "audio/mic0".into(),
                seq: k as u64,
                stamp_ns: t0 + k as u64 * 100_000_000,
                causes: vec![],
            },
            stamp_ns: t0 + k as u64 * 100_000_000,
            sample_rate_hz: wav.rate_hz,
            channels: 1,
            data: chunk.iter().flat_map(|s| s.to_le_bytes()).collect(),
        };
        mic.put(encode(&chunk_event)).wait().unwrap();
    }
    let sample = words
        .recv_timeout(Duration::from_mins(2))
        .unwrap()
        .expect("words within two minutes");
    let heard: SpeechWords = decode(&sample.payload().to_bytes()).unwrap();
    let text: Vec<String> = heard
        .words
        .iter()
        .map(|w| {
            w.text
                .chars()
                .filter(|c| c.is_alphanumeric())
                .collect::<String>()
                .to_lowercase()
        })
        .collect();
    let find = |w: &str| {
        text.iter()
            .position(|t| t == w)
            .unwrap_or_else(|| panic!("{w:?} not in {text:?}"))
    };
    let (g, t, l) = (find("give"), find("that"), find("tool"));
    assert!(g < t && t < l, "{text:?}");
    assert!(heard.words[g].start_ns >= t0 && heard.words[g].start_ns < heard.words[l].start_ns);
}

#[test]
fn landmark_agent_finds_hands_in_rgb_over_zenoh() {
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(
        Participant::pointing_trial("obj-2", 640, 480, 1.0).unwrap(),
    ))
    .unwrap();
    let mut frames = Vec::new();
    sim.run_until(u64::MAX, &mut |m| {
        if m.stream.ends_with("/rgb") {
            frames.push((m.stream.clone(), m.payload.clone()));
        }
    });
    let ep = endpoint();
    let session = listening(&ep);
    let _agent = agent(&["agent", "landmarks"], &ep);
    let (tx, out) = std::sync::mpsc::channel::<Vec<u8>>();
    let _sub = session
        .declare_subscriber("deixis/t/s/camera/*/hands")
        .callback(move |s| {
            let _ = tx.send(s.payload().to_bytes().into_owned());
        })
        .wait()
        .unwrap();
    let publishers: std::collections::BTreeMap<String, zenoh::pubsub::Publisher<'_>> = (0..3)
        .map(|c| {
            let stream = format!("camera/{c}/rgb");
            let p = session
                .declare_publisher(format!("deixis/t/s/{stream}"))
                .congestion_control(CongestionControl::Block)
                .wait()
                .unwrap();
            (stream, p)
        })
        .collect();
    wait_for_subscriber(&publishers["camera/0/rgb"], "the landmark agent");
    std::thread::sleep(Duration::from_millis(500));
    // The pointing part of the trial (the middle of the session), every other frame.
    let middle = &frames[frames.len() / 3..frames.len() * 2 / 3];
    for (stream, payload) in middle.iter().step_by(2) {
        publishers[stream].put(payload.clone()).wait().unwrap();
    }
    let start = Instant::now();
    let (mut answered, mut found) = (0, 0);
    while answered < middle.len() / 2 && found == 0 {
        assert!(
            start.elapsed() < Duration::from_mins(3),
            "{answered} frames answered, no hand found"
        );
        let Ok(bytes) = out.recv_timeout(Duration::from_secs(1)) else {
            continue;
        };
        let hands: deixis_schemas::CameraHands = decode(&bytes).unwrap();
        answered += 1;
        found += hands.hands.len();
    }
    assert!(found > 0, "MediaPipe found no hand in {answered} frames");
}
