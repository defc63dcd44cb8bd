//! Re-runs of generated sessions: byte-identical outputs across runs and thread counts, per
//! trial diffs, raw sessions run the whole pipeline, and bad inputs.

use std::path::{Path, PathBuf};

use deixis_grounding::referent::Method;
use deixis_participant::StudyConfig;
use deixis_replay::pipeline::components;
use deixis_replay::{replay_session, PlannerImpl, Swaps};

const CONFIG: &str = r#"
name = "replaytest"
seed = 3
participants = 1
native_speakers = 1
tasks = ["open_drawers"]
conditions = ["M"]
targets_per_task = 2
max_trials_per_target = 1
response_timeout_s = 25.0

[cameras]
width = 96
height = 72
rate_hz = 4.0

[speech]
asr_error_native = 0.0
asr_error_non_native = 0.0

[pointing]
std_deg_min = 2.0
std_deg_max = 2.0
vague_fraction = 0.0
"#;

fn generate(out: &Path, pipeline: bool) -> PathBuf {
    let config = StudyConfig::parse(CONFIG, "test").unwrap();
    let extra = |scene: &deixis_participant::Scene| {
        if pipeline {
            components(scene, PlannerImpl::Rules, Method::Paper)
        } else {
            Vec::new()
        }
    };
    let report =
        deixis_participant::generate_with(&config, CONFIG, out, &extra, &mut |_, _, _| {}).unwrap();
    report.sessions[0].path.clone()
}

#[test]
fn replay_is_byte_identical_and_diffs_per_trial() {
    let dir = tempfile::tempdir().unwrap();
    let input = generate(&dir.path().join("rec"), true);
    let mut swaps = Swaps::default();
    swaps.add("planner=language-baseline").unwrap();
    let a = replay_session(&input, &dir.path().join("a"), &swaps).unwrap();
    let b = replay_session(&input, &dir.path().join("b"), &swaps).unwrap();
    let (ba, bb) = (
        std::fs::read(&a.output).unwrap(),
        std::fs::read(&b.output).unwrap(),
    );
    assert!(ba == bb, "two replays differ");
    // In parallel with another session on a second thread: still the same bytes.
    let c = std::thread::scope(|s| {
        let h = s.spawn(|| replay_session(&input, &dir.path().join("c"), &swaps).unwrap());
        let _other = replay_session(&input, &dir.path().join("d"), &Swaps::default()).unwrap();
        h.join().unwrap()
    });
    assert!(
        std::fs::read(&c.output).unwrap() == ba,
        "replay on a second thread differs"
    );
    assert_eq!(a.trials.len(), 2);
    for t in &a.trials {
        // Both planners open a drawer named by row and column; the programs differ (the
        // baseline ignores gestures and says so).
        assert_eq!(t.recorded.planning_ok, Some(true), "{t:?}");
        assert_eq!(t.replayed.planning_ok, Some(true), "{t:?}");
        assert_eq!(t.replayed.execution_ok, Some(true), "{t:?}");
        assert!(t.program_changed);
        assert!(!t.referent_changed && !t.outcome_changed);
        assert!(!t.regressed() && !t.improved());
    }
    assert!(a.anew.iter().any(|x| x == "planner=language-baseline"));
    // The camera images were not re-encoded: each of the input's image chunks is in the
    // output byte for byte, and the output holds the same images.
    let bi = std::fs::read(&input).unwrap();
    let si = mcap::Summary::read(&bi).unwrap().unwrap();
    let image_ids = image_channels(&si);
    let image_chunks: Vec<_> = si
        .chunk_indexes
        .iter()
        .filter(|c| {
            c.message_index_offsets
                .keys()
                .all(|id| image_ids.contains(id))
        })
        .collect();
    assert!(!image_chunks.is_empty());
    for c in &image_chunks {
        let start = c.chunk_start_offset as usize;
        let record = &bi[start..start + c.chunk_length as usize];
        assert!(
            ba.windows(record.len()).any(|w| w == record),
            "a chunk was re-encoded"
        );
    }
    let images = |bytes: &[u8]| -> Vec<(u64, String, Vec<u8>)> {
        let mut v: Vec<_> = mcap::MessageStream::new(bytes)
            .unwrap()
            .map(Result::unwrap)
            .filter(|m| {
                let t = &m.channel.topic;
                t.ends_with("/rgb")
                    || t.ends_with("/video")
                    || t.ends_with("/depth")
                    || t.ends_with("/compressed_depth")
            })
            .map(|m| (m.log_time, m.channel.topic.clone(), m.data.to_vec()))
            .collect();
        v.sort();
        v
    };
    assert_eq!(images(&ba), images(&bi));
    let first = a.first_divergence.as_ref().expect("the plan changed");
    assert_eq!(first.stream, "plan/program", "{first:?}");
    // Provenance: the input's hash and the swap.
    let info = deixis_recordings::info(&a.output).unwrap();
    let prov = &info
        .metadata
        .iter()
        .find(|(n, _)| n == deixis_replay::rerun::REPLAY_METADATA)
        .unwrap()
        .1;
    assert_eq!(prov["swapped"], "planner=language-baseline");
    assert_eq!(prov["input_sha256"].len(), 64);
    // Replaying with nothing swapped keeps the recorded planner and reproduces its outcomes.
    let same = replay_session(&input, &dir.path().join("e"), &Swaps::default()).unwrap();
    assert!(
        same.trials
            .iter()
            .all(|t| !t.program_changed && !t.outcome_changed),
        "{:?}",
        same.trials
    );
}

/// A camera image chunk changed on disk: the file's CRC no longer holds, so each copied chunk
/// is checked, the corrupt one is named with the input, and no output is left.
/// The ids of a recording's camera image channels (RGB and depth).
fn image_channels(summary: &mcap::Summary) -> Vec<u16> {
    summary
        .channels
        .values()
        .filter(|c| {
            c.topic.ends_with("/rgb")
                || c.topic.ends_with("/video")
                || c.topic.ends_with("/depth")
                || c.topic.ends_with("/compressed_depth")
        })
        .map(|c| c.id)
        .collect()
}

#[test]
fn a_corrupt_image_chunk_is_refused_not_copied() {
    let dir = tempfile::tempdir().unwrap();
    // Recorded with the pipeline, so a planner swap copies the image chunks whole.
    let input = generate(&dir.path().join("rec"), true);
    let mut bytes = std::fs::read(&input).unwrap();
    assert_eq!(
        deixis_recordings::check_data_section(&bytes),
        deixis_recordings::DataSection::Holds
    );
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let images = image_channels(&summary);
    let chunk = summary
        .chunk_indexes
        .iter()
        .find(|c| c.message_index_offsets.keys().all(|id| images.contains(id)))
        .expect("an image chunk");
    // A byte in the middle of its compressed records.
    let at = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    bytes[at] ^= 0x5a;
    assert_eq!(
        deixis_recordings::check_data_section(&bytes),
        deixis_recordings::DataSection::Broken
    );
    let corrupt = dir.path().join("corrupt.mcap");
    std::fs::write(&corrupt, &bytes).unwrap();
    let mut swaps = Swaps::default();
    swaps.add("planner=language-baseline").unwrap();
    let e = replay_session(&corrupt, &dir.path().join("out"), &swaps)
        .unwrap_err()
        .to_string();
    assert!(e.contains("corrupt.mcap"), "{e}");
    assert!(
        e.contains(&format!("the chunk at byte {}", chunk.chunk_start_offset)),
        "{e}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path().join("out"))
        .map(|d| d.map(|e| e.unwrap().file_name()).collect())
        .unwrap_or_default();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn raw_session_runs_the_whole_pipeline() {
    let dir = tempfile::tempdir().unwrap();
    let input = generate(&dir.path().join("raw"), false);
    let d = replay_session(&input, &dir.path().join("out"), &Swaps::default()).unwrap();
    for c in ["hand=rules", "scene=depth", "planner=rules"] {
        assert!(d.anew.iter().any(|x| x == c), "{:?}", d.anew);
    }
    assert_eq!(d.trials.len(), 2);
    for t in &d.trials {
        assert_eq!(t.recorded.planning_ok, None);
        assert_eq!(t.replayed.planning_ok, Some(true), "{t:?}");
        assert!(t.improved());
        assert!(t
            .replayed
            .program
            .as_deref()
            .unwrap()
            .contains("get_drawer_pos"));
    }
    let e = deixis_replay::eval::evaluate(std::slice::from_ref(&d.output)).unwrap();
    let cell = &e.cells["open_drawers M"];
    assert_eq!(
        (cell.targets, cell.planning_success, cell.execution_success),
        (2, 2, 2)
    );
    let run = deixis_replay::report::Run {
        name: "replayed".into(),
        inputs: vec![d.output.clone()],
        evaluation: e,
    };
    let html = deixis_replay::report::html(&[run], "t", &dir.path().join("r.html"));
    assert!(
        html.contains("<svg")
            && html.contains("open drawers, language only (M)")
            && html.contains("2 of 2 targets (100 %)"),
        "{html}"
    );
    assert!(!html.contains("<script"), "the report runs no scripts");
}

#[test]
fn bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").unwrap();
    let e = replay_session(&junk, &dir.path().join("out"), &Swaps::default()).unwrap_err();
    assert!(e.to_string().contains("junk.mcap"), "{e}");
    assert!(!dir.path().join("out").join("junk.mcap").exists());
    let mut s = Swaps::default();
    assert!(s
        .add("planner=gpt5")
        .unwrap_err()
        .contains("unknown planner"));
    assert!(s.add("arm=ur5").unwrap_err().contains("unknown component"));
    assert!(s.add("planner").unwrap_err().contains("COMPONENT=IMPL"));
}

/// An OpenAI-style server that answers every request with `program`.
fn llm_server(program: &'static str) -> String {
    use std::io::{BufRead, BufReader, Read, Write};
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { return };
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut length = 0;
            loop {
                let mut line = String::new();
                if reader.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
                    break;
                }
                if let Some(v) = line.to_lowercase().strip_prefix("content-length:") {
                    length = v.trim().parse().unwrap();
                }
            }
            let mut body = vec![0; length];
            let _ = reader.read_exact(&mut body);
            let answer =
                serde_json::json!({"choices": [{"message": {"content": program}}]}).to_string();
            let _ = write!(
                stream,
                "HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{answer}",
                answer.len()
            );
        }
    });
    url
}

#[test]
fn llm_replay_is_served_again_from_the_recording() {
    let dir = tempfile::tempdir().unwrap();
    let input = generate(&dir.path().join("rec"), true);
    // No LLM answers in a rules session: planner=recorded is a clear error.
    let mut recorded = Swaps::default();
    recorded.add("planner=recorded").unwrap();
    let e = replay_session(&input, &dir.path().join("x"), &recorded).unwrap_err();
    assert!(e.to_string().contains("no llm/exchange"), "{e}");
    // Through an LLM (a local OpenAI-style server), then again from its recorded answers.
    let url =
        llm_server("```python\nsay('Opening it.')\nopen_drawer_at_pos(get_drawer_pos(1, 1))\n```");
    let mut llm = Swaps {
        llm: Some(deixis_planner::llm::LlmConfig::new(&url, "fake")),
        ..Swaps::default()
    };
    llm.add("planner=llm").unwrap();
    let a = replay_session(&input, &dir.path().join("llm"), &llm).unwrap();
    assert!(
        a.anew.iter().any(|x| x == "planner=llm:fake"),
        "{:?}",
        a.anew
    );
    assert!(a.trials.iter().all(|t| t
        .replayed
        .program
        .as_deref()
        .is_some_and(|p| p.contains("get_drawer_pos(1, 1)"))));
    // Issue 21: the same answers give the same bytes on every run. The call's wall-clock
    // latency is left out of what a re-run on the virtual clock records.
    let a2 = replay_session(&input, &dir.path().join("llm2"), &llm).unwrap();
    let bytes = std::fs::read(&a.output).unwrap();
    assert!(
        bytes == std::fs::read(&a2.output).unwrap(),
        "two LLM re-runs differ"
    );
    let exchanges: Vec<serde_json::Value> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic.ends_with("/llm/exchange"))
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert!(!exchanges.is_empty());
    for e in &exchanges {
        assert!(e.get("latency_ms").is_none(), "a latency was recorded: {e}");
    }
    let b = replay_session(&a.output, &dir.path().join("again"), &recorded).unwrap();
    for t in &b.trials {
        assert!(!t.program_changed && !t.outcome_changed, "{t:?}");
    }
    let b2 = replay_session(&a.output, &dir.path().join("again2"), &recorded).unwrap();
    assert!(
        std::fs::read(&b.output).unwrap() == std::fs::read(&b2.output).unwrap(),
        "two recorded re-runs differ"
    );
}
