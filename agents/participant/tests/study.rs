//! The synthetic study end to end: camera geometry against rendered depth, determinism of
//! whole session files, and failure rates over a large generated study.

use deixis_participant::camera::{Body, Camera, Renderer};
use deixis_participant::participant::static_bodies;
use deixis_participant::study::DEFAULT_STUDY;
use deixis_participant::{generate, Scene, StudyConfig};
use deixis_schemas::{decode, SpeechWords, StudyTrial, Target, TrialPhase};
use nalgebra::Vector3;

fn small(
    participants: u32,
    width: u32,
    rate: f64,
    targets: u32,
    trials: u32,
) -> (StudyConfig, String) {
    let text = DEFAULT_STUDY
        .replace(
            "participants = 11",
            &format!("participants = {participants}"),
        )
        .replace(
            "native_speakers = 6",
            &format!("native_speakers = {}", participants / 2),
        )
        .replace("width = 320", &format!("width = {width}"))
        .replace("height = 240", &format!("height = {}", width * 3 / 4))
        .replace("rate_hz = 15.0", &format!("rate_hz = {rate}"))
        // Thumbnails smaller than H.264's 16 x 16 go as raw frames.
        .replace(
            "[cameras]\n",
            if width * 3 / 4 < 16 {
                "[cameras]\nrgb = \"raw\"\n"
            } else {
                "[cameras]\n"
            },
        )
        .replace(
            "targets_per_task = 3",
            &format!("targets_per_task = {targets}"),
        )
        .replace(
            "max_trials_per_target = 3",
            &format!("max_trials_per_target = {trials}"),
        );
    (StudyConfig::parse(&text, "test").unwrap(), text)
}

#[test]
fn depth_images_deproject_onto_the_scene() {
    let scene = Scene::built_in("fetch_tools").unwrap();
    let world = scene.world();
    let statics: Vec<Body> = static_bodies(&scene, &world);
    for cam in Camera::study_rig(320, 240) {
        let r = Renderer::new(cam.clone(), &statics);
        let frame = r.render(&[]);
        // The top face centre of every tool: its pixel's depth deprojects back onto it.
        for o in &world.objects {
            let top = Vector3::new(o.center[0], o.center[1], o.center[2] + o.half_extents[2]);
            let (u, v, z) = cam.project(&top).unwrap();
            let (pu, pv) = (u.floor(), v.floor());
            let d = f64::from(frame.depth_mm[pv as usize * 320 + pu as usize]) / 1000.0;
            let back = cam.deproject(pu + 0.5, pv + 0.5, d);
            // Within a pixel's footprint and a millimetre of depth.
            assert!(
                (d - z).abs() < 0.012,
                "camera {} object {}: depth {d} vs {z}",
                cam.id,
                o.id
            );
            assert!(
                (back.z - top.z).abs() < 0.004,
                "camera {} object {}: z {}",
                cam.id,
                o.id,
                back.z
            );
        }
        // Table pixels far from everything deproject to the table top within a millimetre.
        let p = Vector3::new(1.05, 0.5, 0.0);
        if let Some((u, v, _)) = cam.project(&p) {
            if cam.contains(u, v) {
                let i = v.floor() as usize * 320 + u.floor() as usize;
                let d = f64::from(frame.depth_mm[i]) / 1000.0;
                let back = cam.deproject(u.floor() + 0.5, v.floor() + 0.5, d);
                assert!(
                    back.z.abs() < 0.0015,
                    "camera {}: table at z {}",
                    cam.id,
                    back.z
                );
            }
        }
    }
}

#[test]
fn same_seed_gives_byte_identical_session_files() {
    let (config, text) = small(2, 32, 5.0, 1, 1);
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let ra = generate(&config, &text, a.path(), &mut |_, _, _| {}).unwrap();
    let rb = generate(&config, &text, b.path(), &mut |_, _, _| {}).unwrap();
    assert_eq!(ra.sessions.len(), 2 * 2 * 2);
    for (x, y) in ra.sessions.iter().zip(&rb.sessions) {
        let (bx, by) = (
            std::fs::read(&x.path).unwrap(),
            std::fs::read(&y.path).unwrap(),
        );
        assert!(bx == by, "{} differs", x.session);
        assert!(x.messages > 10);
    }
    // Another seed, other bytes.
    let (mut other, text) = small(2, 32, 5.0, 1, 1);
    other.seed += 1;
    let c = tempfile::tempdir().unwrap();
    let rc = generate(&other, &text, c.path(), &mut |_, _, _| {}).unwrap();
    assert_ne!(
        std::fs::read(&rc.sessions[0].path).unwrap(),
        std::fs::read(&ra.sessions[0].path).unwrap()
    );
}

/// What the simulated recogniser hears instead of a word (participant.rs's confusions).
const MISHEARD: [&str; 11] = [
    "door",
    "crew driver",
    "rose",
    "calm",
    "tree",
    "two",
    "the",
    "players",
    "hammock",
    "hope",
    "uh",
];

#[test]
fn misrecognition_rates_match_the_configured_ones() {
    // 60 participants (30 native), both tasks, both conditions, 3 targets, one trial each.
    let (config, text) = small(60, 16, 1.0, 3, 1);
    let dir = tempfile::tempdir().unwrap();
    let report = generate(&config, &text, dir.path(), &mut |_, _, _| {}).unwrap();
    let (mut counts, mut errors) = ([0_u32; 2], [0_u32; 2]);
    for s in &report.sessions {
        let native = s
            .session
            .trim_start_matches('p')
            .split('-')
            .next()
            .unwrap()
            .parse::<u32>()
            .unwrap()
            <= 30;
        let bytes = std::fs::read(&s.path).unwrap();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic.ends_with("speech/words") {
                let words: SpeechWords = decode(&m.data).unwrap();
                counts[usize::from(native)] += 1;
                errors[usize::from(native)] +=
                    u32::from(words.words.iter().any(|w| w.confidence < 0.6));
                // The word the recogniser is unsure of is the one it got wrong: a confusion's
                // replacement (or "uh" for a word without one).
                for w in words.words.iter().filter(|w| w.confidence < 0.6) {
                    assert!(
                        MISHEARD.contains(&w.text.as_str()),
                        "{:?} has low confidence in {:?}",
                        w.text,
                        words.text
                    );
                }
            }
        }
    }
    for (i, expected) in [(0, 0.46), (1, 0.27)] {
        let n = f64::from(counts[i]);
        let rate = f64::from(errors[i]) / n;
        let sigma = (expected * (1.0 - expected) / n).sqrt();
        assert!(n >= 300.0, "{n} utterances");
        assert!(
            (rate - expected).abs() < 3.5 * sigma,
            "native={i}: {rate:.3} vs {expected} (n {n})"
        );
    }
}

/// What each trial's instruction said, with the trial's start marker, in a session file.
fn instructions(path: &std::path::Path) -> Vec<(StudyTrial, String)> {
    let bytes = std::fs::read(path).unwrap();
    let mut messages: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .collect();
    messages.sort_by_key(|m| m.log_time);
    let mut start = None;
    let mut out = Vec::new();
    for m in messages {
        if m.channel.topic.ends_with("study/trial") {
            let t: StudyTrial = decode(&m.data).unwrap();
            if t.phase == TrialPhase::Start {
                start = Some(t);
            }
        } else if m.channel.topic.ends_with("speech/words") {
            let w: SpeechWords = decode(&m.data).unwrap();
            if w.is_final {
                out.push((start.clone().unwrap(), w.text));
            }
        }
    }
    out
}

/// The row and column named in "open the drawer in row three column five" (0-based).
fn named_drawer(text: &str) -> (u32, u32) {
    const N: [&str; 8] = [
        "one", "two", "three", "four", "five", "six", "seven", "eight",
    ];
    let at = |key: &str| {
        let w = text.split(' ').skip_while(|w| *w != key).nth(1).unwrap();
        N.iter().position(|n| *n == w).unwrap() as u32
    };
    (at("row"), at("column"))
}

/// Language only: miscounts are off by one row or column and repeated on a retry unless
/// recounted, at the configured rates; people who lack the tools' names say the scene's
/// vague descriptions. With the rates at 0 every target is named exactly.
#[test]
fn language_only_naming_follows_the_model() {
    let run = |miscount: f64, recount: f64, lacks: f64| {
        let (_, text) = small(4, 16, 1.0, 3, 3);
        let text = text
            .replace("conditions = [\"M\", \"N\"]", "conditions = [\"M\"]")
            .replace("asr_error_native = 0.27", "asr_error_native = 0.0")
            .replace("asr_error_non_native = 0.46", "asr_error_non_native = 0.0")
            .replace(
                "miscount_rate = 0.3",
                &format!("miscount_rate = {miscount}"),
            )
            .replace("recount_fix = 0.3", &format!("recount_fix = {recount}"))
            .replace(
                "lacks_tool_names_fraction = 0.5",
                &format!("lacks_tool_names_fraction = {lacks}"),
            );
        let config = StudyConfig::parse(&text, "test").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let report = generate(&config, &text, dir.path(), &mut |_, _, _| {}).unwrap();
        let said: Vec<_> = report
            .sessions
            .iter()
            .enumerate()
            .flat_map(|(i, s)| {
                instructions(&s.path)
                    .into_iter()
                    .map(move |(t, w)| (i, t, w))
            })
            .collect();
        // 4 people x 2 tasks x 3 targets x 3 trials (no robot: every trial is tried).
        assert_eq!(said.len(), 72);
        said
    };
    let off_by = |t: &StudyTrial, text: &str| match t.target {
        Target::Drawer { row, col } => {
            let (r, c) = named_drawer(text);
            Some(r.abs_diff(row) + c.abs_diff(col))
        }
        Target::Object { .. } => None,
    };
    // Always miscounted, never recounted: every trial of a drawer names the same wrong one.
    let said = run(1.0, 0.0, 0.0);
    for (session, t, text) in &said {
        if let Some(off) = off_by(t, text) {
            assert_eq!(off, 1, "{text} for {:?}", t.target);
            let first = said
                .iter()
                .find(|(s, u, _)| {
                    s == session && u.target_index == t.target_index && u.attempt == 0
                })
                .unwrap();
            assert_eq!(text, &first.2, "the retry repeats the miscount");
        }
    }
    // Always recounted: only the first trial of each drawer is wrong.
    for (_, t, text) in &run(1.0, 1.0, 0.0) {
        if let Some(off) = off_by(t, text) {
            assert_eq!(off, u32::from(t.attempt == 0), "{text} for {:?}", t.target);
        }
    }
    // No miscounts; everyone lacks the tools' names.
    let vague = [
        ("obj-1", "give me the screwdriver"),
        ("obj-2", "give me the screwdriver"),
        ("obj-4", "give me the red pliers"),
    ];
    let mut vague_said = 0;
    for (_, t, text) in &run(0.0, 0.0, 1.0) {
        match &t.target {
            Target::Drawer { .. } => assert_eq!(off_by(t, text), Some(0), "{text}"),
            Target::Object { id, .. } => {
                if let Some((_, words)) = vague.iter().find(|(v, _)| v == id) {
                    assert_eq!(text, words);
                    vague_said += 1;
                } else {
                    // The others have no vague description: their own.
                    let scene = Scene::built_in("fetch_tools").unwrap();
                    let o = scene.objects.iter().find(|o| &o.id == id).unwrap();
                    assert_eq!(text, &format!("give me {}", o.description));
                }
            }
        }
    }
    assert!(vague_said > 0);
}

#[test]
fn bad_configs_name_the_key_and_write_nothing() {
    let text = DEFAULT_STUDY.replace("seed = 2023", "seed = 2023\nsed = 1");
    let e = StudyConfig::parse(&text, "study.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("study.toml") && e.contains("sed"), "{e}");
    let text = DEFAULT_STUDY.replace("targets_per_task = 3", "targets_per_task = 9");
    let e = StudyConfig::parse(&text, "study.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("targets_per_task") && e.contains("fetch_tools"),
        "{e}"
    );
    // Drawer targets are drawn from the highlighted 4 x 4 area: a 17th is refused, not
    // silently left out.
    let text = DEFAULT_STUDY
        .replace("targets_per_task = 3", "targets_per_task = 17")
        .replace("\"open_drawers\", \"fetch_tools\"", "\"open_drawers\"");
    let e = StudyConfig::parse(&text, "study.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("targets_per_task = 17") && e.contains("open_drawers has 16 targets"),
        "{e}"
    );
    let text = DEFAULT_STUDY.replace("\"fetch_tools\"]", "\"kitchen\"]");
    let e = StudyConfig::parse(&text, "study.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("tasks[1]") && e.contains("kitchen"), "{e}");
}

/// A partial config is the default study with its keys changed: a table merged key by key, and
/// the effective text (what sessions record) is a complete config that parses to the same.
#[test]
fn a_partial_config_overrides_the_defaults() {
    let default = StudyConfig::parse(DEFAULT_STUDY, "default").unwrap();
    let (config, effective) =
        StudyConfig::resolve("[speech]\nasr_error_native = 0.1\n", "partial.toml").unwrap();
    assert!((config.speech.asr_error_native - 0.1).abs() < 1e-12);
    assert!(
        (config.speech.asr_error_non_native - default.speech.asr_error_non_native).abs() < 1e-12
    );
    let mut want = default.clone();
    want.speech.asr_error_native = 0.1;
    assert_eq!(config, want, "only the key given changed");
    assert!(effective.starts_with("# partial.toml, merged onto the default study config"));
    assert_eq!(StudyConfig::parse(&effective, "again").unwrap(), config);
    // A complete file is recorded as written, comments and all.
    let (_, same) = StudyConfig::resolve(DEFAULT_STUDY, "full.toml").unwrap();
    assert_eq!(same, DEFAULT_STUDY);
    // Mistakes in a partial file are still reported as such, with their place.
    let e = StudyConfig::parse("[speech]\nasr_eror_native = 0.1\n", "partial.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("asr_eror_native") && e.contains("line 2"), "{e}");
    let e = StudyConfig::parse("participants = \"many\"\n", "partial.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("participants") || e.contains("line 1"), "{e}");
    // Checks run on the merged config.
    let e = StudyConfig::parse("native_speakers = 40\n", "partial.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("native_speakers = 40 exceeds participants = 11"),
        "{e}"
    );
    // Overrides on top of a complete config (`study generate --participants/--seed`).
    let (quick, text) = StudyConfig::resolve_over(
        DEFAULT_STUDY,
        "default",
        "participants = 2\nnative_speakers = 2\nseed = 5\n",
        "flags",
    )
    .unwrap();
    assert_eq!((quick.participants, quick.seed), (2, 5));
    assert_eq!(quick.tasks, default.tasks);
    assert_eq!(StudyConfig::parse(&text, "again").unwrap(), quick);
}
