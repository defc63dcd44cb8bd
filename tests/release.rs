//! Issue 18: a generated study released as a dataset. Some participants lack consent for
//! video or transcripts and one withdrew; a name from the register is planted in a transcript
//! and in an LLM exchange. The release holds only what was consented, no name, and tables
//! that pandas' and polars' readers (pyarrow, polars from PyPI, in the venv) read with the
//! counts of the MCAP files.

mod common;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use common::{run, scratch, walk};
use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions, SESSION_METADATA};

const STUDY: &str = r#"name = "rel"
seed = 5
participants = 4
native_speakers = 4
tasks = ["fetch_tools"]
conditions = ["N"]
targets_per_task = 1
max_trials_per_target = 1
response_timeout_s = 2.0

[cameras]
width = 64
height = 48
rate_hz = 2.0

[speech]
asr_error_native = 0.0
asr_error_non_native = 0.0

[pointing]
std_deg_min = 2.0
std_deg_max = 2.0
vague_fraction = 0.0

[consent]
no_video = ["P02"]
no_transcript = ["P03"]
withdrawn = ["P04"]
"#;

/// The register's name of participant `id`.
fn name_of(register: &Path, id: &str) -> String {
    let text = std::fs::read_to_string(register).unwrap();
    let value: toml::Value = toml::from_str(&text).unwrap();
    value["participant"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["id"].as_str() == Some(id))
        .and_then(|p| p["name"].as_str())
        .unwrap()
        .to_string()
}

/// Rewrites a session file with two more events that mention `name`: what a participant
/// says ("thank you, NAME") and an LLM prompt that quotes it.
fn plant(path: &Path, name: &str) {
    let info = deixis_recordings::info(path).unwrap();
    let meta = info
        .metadata
        .iter()
        .find(|(n, _)| n == SESSION_METADATA)
        .map(|(_, m)| m.clone())
        .unwrap();
    let prefix = format!("deixis/{}/{}/", meta["study"], meta["session"]);
    let messages = common::messages(path);
    let at = messages[messages.len() / 2].1;
    let planted = path.with_extension("planted");
    let mut writer = SessionWriter::create(&planted, WriteOptions::default()).unwrap();
    writer.metadata(SESSION_METADATA, &meta).unwrap();
    for (topic, log, publish, data) in &messages {
        let stream = topic.strip_prefix(&prefix).unwrap();
        let kind = deixis_schemas::EventKind::of_stream(stream).unwrap();
        writer
            .write(topic, ChannelClass::Known(kind), data, *log, *publish, 0)
            .unwrap();
    }
    let envelope = |stream: &str| deixis_schemas::Envelope {
        source: "participant".into(),
        stream: stream.into(),
        seq: 900,
        stamp_ns: at,
        ..Default::default()
    };
    let words = deixis_schemas::SpeechWords {
        envelope: envelope("speech/words"),
        utterance: 99,
        words: Vec::new(),
        text: format!("thank you {name}"),
        is_final: true,
    };
    let mut add = |stream: &str, kind: deixis_schemas::EventKind, payload: Vec<u8>| {
        writer
            .write(
                &format!("{prefix}{stream}"),
                ChannelClass::Known(kind),
                &payload,
                at,
                at,
                0,
            )
            .unwrap();
    };
    add(
        "speech/words",
        deixis_schemas::EventKind::SpeechWords,
        deixis_schemas::encode(&words),
    );
    let surname = name.split_whitespace().last().unwrap();
    let exchange = deixis_schemas::LlmExchange {
        envelope: envelope("llm/exchange"),
        request_hash: "0".repeat(64),
        endpoint: "http://127.0.0.1:1/v1".into(),
        model: "m".into(),
        prompt: format!("# Instruction: hand it to {}", surname.to_uppercase()),
        parameters: deixis_schemas::LlmParameters::default(),
        response: "say('ok')".into(),
        latency_ms: Some(1.0),
        error: None,
    };
    add(
        "llm/exchange",
        deixis_schemas::EventKind::LlmExchange,
        deixis_schemas::encode(&exchange),
    );
    writer.finish().unwrap();
    std::fs::rename(&planted, path).unwrap();
}

/// The study of [`STUDY`] with its first participant only, generated into `dir/study`.
fn one_participant_study(dir: &Path) -> std::path::PathBuf {
    let study = dir.join("study");
    let config = dir.join("study.toml");
    std::fs::write(
        &config,
        STUDY
            .replace("participants = 4", "participants = 1")
            .replace("native_speakers = 4", "native_speakers = 1"),
    )
    .unwrap();
    let o = run(&[
        "study",
        "generate",
        "--config",
        config.to_str().unwrap(),
        "--out",
        study.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    study
}

/// `deixis export STUDY --out OUT --key KEY` and more.
fn export(study: &Path, out: &Path, key: &Path, more: &[&str]) -> std::process::Output {
    let mut args = vec![
        "export",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--key",
        key.to_str().unwrap(),
    ];
    args.extend_from_slice(more);
    run(&args)
}

fn streams_of(path: &Path) -> BTreeMap<String, usize> {
    let mut out = BTreeMap::new();
    for (topic, ..) in common::messages(path) {
        let stream = topic.splitn(4, '/').nth(3).unwrap().to_string();
        *out.entry(stream).or_insert(0) += 1;
    }
    out
}

fn all_text(path: &Path) -> String {
    let mut text = String::new();
    for entry in walk(path) {
        if entry.extension().is_some_and(|e| e == "mcap") {
            for (_, _, _, data) in common::messages(&entry) {
                text.push_str(&String::from_utf8_lossy(&data));
            }
            let info = deixis_recordings::info(&entry).unwrap();
            let _ = write!(text, "{:?}", info.metadata);
        } else {
            text.push_str(&String::from_utf8_lossy(&std::fs::read(&entry).unwrap()));
        }
    }
    text.to_lowercase()
}

#[test]
fn a_study_is_released_with_consent_pseudonyms_no_names_and_tables() {
    let dir = scratch();
    let config = dir.path().join("study.toml");
    std::fs::write(&config, STUDY).unwrap();
    let study = dir.path().join("study");
    let out = run(&[
        "study",
        "generate",
        "--config",
        config.to_str().unwrap(),
        "--out",
        study.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let register = study.join("register.toml");
    let name = name_of(&register, "P01");
    // Consent is in every session's metadata; the register's names in none.
    let session = study.join("p02-fetch-tools-n.mcap");
    let info = deixis_recordings::info(&session).unwrap();
    let meta = &info
        .metadata
        .iter()
        .find(|(n, _)| n == SESSION_METADATA)
        .unwrap()
        .1;
    assert_eq!(meta["consent/video"], "false");
    assert_eq!(meta["consent/audio"], "true");
    assert_eq!(meta["consent/withdrawn"], "false");
    plant(&study.join("p01-fetch-tools-n.mcap"), &name);
    assert!(all_text(&study).contains(&name.to_lowercase()));

    // A release made without the register keeps the planted name: validate catches it, in the
    // transcript, the LLM exchange and the Parquet tables.
    let empty = dir.path().join("empty.toml");
    std::fs::write(&empty, "").unwrap();
    let key = dir.path().join("release.key");
    std::fs::write(&key, "a release key of the lab, 32 bytes").unwrap();
    let leaky = dir.path().join("out/leaky");
    let out = export(
        &study,
        &leaky,
        &key,
        &["--register", empty.to_str().unwrap()],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run(&[
        "validate",
        leaky.to_str().unwrap(),
        "--register",
        register.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let problems = String::from_utf8_lossy(&out.stderr);
    for place in [
        "speech/words message",
        "llm/exchange message",
        "tables/speech_words.parquet",
        "tables/llm_exchange.parquet",
    ] {
        assert!(
            problems.contains(place),
            "{place} not reported:\n{problems}"
        );
    }

    // The real release.
    let release = dir.path().join("out/release");
    let out = export(&study, &release, &key, &["--shift-dates", "-30"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = String::from_utf8_lossy(&out.stdout);
    assert!(
        summary.contains("released 3 sessions of 3 participants"),
        "{summary}"
    );
    assert!(
        summary.contains("1 sessions of withdrawn participants left out"),
        "{summary}"
    );
    let out = run(&[
        "validate",
        release.to_str().unwrap(),
        "--register",
        register.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // No name of the register anywhere, in any case; no participant id either.
    let text = all_text(&release);
    let surname = name.split_whitespace().last().unwrap().to_lowercase();
    assert!(!text.contains(&surname), "the surname is in the release");
    assert!(
        text.contains("thank you [name]"),
        "the planted words are gone, not scrubbed"
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(release.join("manifest.json")).unwrap()).unwrap();
    let sessions = manifest["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 3);
    // Issue 43: sessions in pseudonym order, not the recorded ids'.
    let order: Vec<&str> = sessions
        .iter()
        .map(|s| s["participant"].as_str().unwrap())
        .collect();
    let mut sorted = order.clone();
    sorted.sort_unstable();
    assert_eq!(order, sorted);
    for s in sessions {
        assert!(s["participant"].as_str().unwrap().starts_with('p'));
        let file = s["file"].as_str().unwrap();
        assert!(
            (1..=4).all(|i| !file.starts_with(&format!("sessions/p0{i}-"))),
            "{file} is named by the participant's id"
        );
    }
    // Consent: P02's sessions have no video, P03's no transcript; the others have both.
    let pseudonym =
        |id: &str| deixis_release::pseudonym(std::fs::read(&key).unwrap().trim_ascii(), id);
    let file_of = |id: &str| release.join(format!("sessions/{}-fetch-tools-n.mcap", pseudonym(id)));
    assert!(!file_of("P04").exists());
    let (p1, p2, p3) = (
        streams_of(&file_of("P01")),
        streams_of(&file_of("P02")),
        streams_of(&file_of("P03")),
    );
    assert!(p1.contains_key("camera/0/video") && p1.contains_key("speech/words"));
    assert!(
        !p2.keys()
            .any(|s| s.ends_with("/rgb") || s.ends_with("/video"))
            && p2.contains_key("camera/0/compressed_depth")
    );
    assert!(!p3.contains_key("speech/words") && p3.contains_key("camera/0/video"));
    // Issue 43: what P03 said leaves in no field of theirs: not the trial markers' `said`,
    // not the robot's words quoting it, not the planner's program or detail.
    let said: Vec<String> = common::messages(&study.join("p03-fetch-tools-n.mcap"))
        .into_iter()
        .filter(|(topic, ..)| topic.ends_with("/study/trial"))
        .filter_map(|(_, _, _, data)| {
            deixis_schemas::decode::<deixis_schemas::StudyTrial>(&data)
                .ok()?
                .said
        })
        .collect();
    assert!(!said.is_empty(), "P03's trials record what was said");
    let mut fields = 0;
    for (topic, _, _, data) in common::messages(&file_of("P03")) {
        let text = String::from_utf8_lossy(&data).to_lowercase();
        for phrase in &said {
            assert!(
                !text.contains(&phrase.to_lowercase()),
                "{topic} quotes {phrase:?}"
            );
        }
        let value = common::json_of(&topic, &data);
        let blank = |field: &str| value.get(field).is_none_or(|v| v.is_null() || v == "");
        let withheld: &[&str] = match deixis_schemas::Key::stream_of(&topic).unwrap_or("") {
            "study/trial" => &["said"],
            "robot/say" => &["text"],
            "plan/program" => &["program", "detail"],
            _ => &[],
        };
        for field in withheld {
            assert!(
                blank(field),
                "{topic}.{field} left without transcript consent"
            );
            fields += 1;
        }
    }
    assert!(
        fields > 0,
        "P03's release holds no trial markers, words or programs"
    );
    // Issue 43: no bare hash of personal content: the planted exchange's request hash is
    // re-keyed with the release key.
    let hashes: Vec<String> = common::messages(&file_of("P01"))
        .into_iter()
        .filter(|(topic, ..)| topic.ends_with("/llm/exchange"))
        .map(|(_, _, _, data)| {
            deixis_schemas::decode::<deixis_schemas::LlmExchange>(&data)
                .unwrap()
                .request_hash
        })
        .collect();
    assert!(!hashes.is_empty(), "P01's release has the planted exchange");
    assert!(
        hashes.iter().all(|h| h.len() == 64 && *h != "0".repeat(64)),
        "{hashes:?}"
    );
    // Blurring faces keeps what places the cameras in 3D (they are not images); without video
    // consent they go with the images.
    for stream in ["camera/0/calibration", "camera/tf"] {
        assert_eq!(
            p1.get(stream),
            Some(&p1["camera/0/video"]),
            "{stream}: {p1:?}"
        );
        assert!(!p2.contains_key(stream), "{stream}: {p2:?}");
    }
    // Dates: 30 days earlier than the study's.
    let first = |path: &Path| common::messages(path)[0].1;
    let original = first(&study.join("p01-fetch-tools-n.mcap"));
    assert_eq!(original - first(&file_of("P01")), 30 * 86_400_000_000_000);
    // The calibration attachment is a calibration message like any: its times shift too
    // (copied as it was, it told the real date).
    let attachments = |path: &Path| -> Vec<(String, u64, Vec<u8>)> {
        let bytes = std::fs::read(path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        summary
            .attachment_indexes
            .iter()
            .map(|index| {
                let a = mcap::read::attachment(&bytes, index).unwrap();
                (a.name.clone(), a.log_time, a.data.to_vec())
            })
            .collect()
    };
    let (before, after) = (
        attachments(&study.join("p03-fetch-tools-n.mcap")),
        attachments(&file_of("P03")),
    );
    assert_eq!(before.len(), 1, "the study's session has its calibration");
    assert_eq!(after.len(), 1, "the release's session has its calibration");
    assert_eq!(after[0].0, "calibration.json");
    assert_eq!(before[0].1 - after[0].1, 30 * 86_400_000_000_000);
    let stamp = |data: &[u8]| {
        deixis_schemas::decode::<deixis_schemas::Calibration>(data)
            .unwrap()
            .envelope
            .stamp_ns
    };
    assert_eq!(
        stamp(&before[0].2) - stamp(&after[0].2),
        30 * 86_400_000_000_000,
        "the calibration's envelope tells the real date"
    );
    // Splits: each participant in one.
    let splits = manifest["splits"].as_object().unwrap();
    assert_eq!(splits.len(), 3);

    // The tables, read by pyarrow and polars, have the counts of the MCAP files.
    let script = r#"
import json, sys, pyarrow.parquet as pq, polars as pl
release = sys.argv[1]
manifest = json.load(open(release + "/manifest.json"))
out = {}
for file in manifest["tables"]:
    a = pq.read_table(release + "/" + file)
    b = pl.read_parquet(release + "/" + file)
    assert a.num_rows == b.height, file
    assert set(["session", "participant", "trial", "log_time_ns"]) <= set(b.columns), b.columns
    out[file] = b.height
    # In pseudonym order, then session and time (issue 43).
    keys = list(zip(b["participant"].to_list(), b["session"].to_list(), b["log_time_ns"].to_list()))
    assert keys == sorted(keys), file
print(json.dumps(out))
"#;
    let out = Command::new(common::venv_python())
        .args(["-c", script, release.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: BTreeMap<String, u64> = serde_json::from_slice(&out.stdout).unwrap();
    let mut counted: BTreeMap<String, u64> = BTreeMap::new();
    for s in sessions {
        for (stream, n) in s["streams"].as_object().unwrap() {
            let table = format!("tables/{}.parquet", stream.replace('/', "_"));
            if rows.contains_key(&table) {
                *counted.entry(table).or_insert(0) += n.as_u64().unwrap();
            }
        }
    }
    assert_eq!(rows, counted);
    assert!(rows["tables/study_trial.parquet"] >= 6);
    // The card and the datasheet are there, with what a person must still write marked.
    let card = std::fs::read_to_string(release.join("README.md")).unwrap();
    assert!(card.starts_with("---\n") && card.contains("data_files: tables/speech_words.parquet"));
    let sheet = std::fs::read_to_string(release.join("DATASHEET.md")).unwrap();
    assert!(sheet.contains("TO BE WRITTEN") && sheet.contains("## Collection process"));

    // Issue 43: a withdrawn id that matches nobody is an error (never a silent release of
    // the participant it meant); one in another case is that participant.
    let typo = dir.path().join("out/typo");
    let out = export(&study, &typo, &key, &["--withdrawn", "P1"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--withdrawn P1: no participant"), "{err}");
    assert!(!typo.exists());
    let lower = dir.path().join("out/lower");
    let out = export(&study, &lower, &key, &["--withdrawn", "p01"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!lower
        .join(format!("sessions/{}-fetch-tools-n.mcap", pseudonym("P01")))
        .exists());

    // Issue 43: splits are stable: withdrawing P01 moves nobody else.
    let lower_manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(lower.join("manifest.json")).unwrap()).unwrap();
    for id in ["P02", "P03"] {
        assert_eq!(
            lower_manifest["splits"][pseudonym(id)],
            manifest["splits"][pseudonym(id)],
            "{id} moved split when P01 withdrew"
        );
    }

    // A file changed after the release fails its checksum.
    let target = file_of("P01");
    let mut bytes = std::fs::read(&target).unwrap();
    let n = bytes.len() / 2;
    bytes[n] ^= 0xff;
    std::fs::write(&target, bytes).unwrap();
    let out = run(&["validate", release.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is not the manifest's"));
}

#[test]
fn a_failed_export_leaves_nothing_that_looks_like_a_release() {
    let dir = scratch();
    let study = dir.path().join("study");
    std::fs::create_dir_all(&study).unwrap();
    std::fs::write(study.join("cut.mcap"), b"\x89MCAP0\r\nnot a recording").unwrap();
    let release = dir.path().join("out/release");
    let key = dir.path().join("release.key");
    let export = |flag: &str| {
        run(&[
            "export",
            study.to_str().unwrap(),
            "--out",
            release.to_str().unwrap(),
            flag,
            key.to_str().unwrap(),
            "--no-register",
        ])
    };
    let out = export("--new-key");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cut.mcap"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!release.exists());
    assert!(!dir.path().join("out/.release.partial").exists());
    // The key made for it is kept (so a retry uses the same pseudonyms), mode 0600, and is
    // never made again over itself.
    let mode =
        std::os::unix::fs::PermissionsExt::mode(&std::fs::metadata(&key).unwrap().permissions());
    assert_eq!(mode & 0o777, 0o600);
    let again = export("--new-key");
    assert!(String::from_utf8_lossy(&again.stderr).contains("a key is never written over"));
    assert!(String::from_utf8_lossy(&export("--key").stderr).contains("cut.mcap"));
}

/// Issue 43: a release key is never inside the folder the release is made in (whoever gets
/// that folder gets the key), and export makes none unasked.
#[test]
fn a_release_key_is_kept_out_of_the_releases_folder() {
    let dir = scratch();
    let study = dir.path().join("study");
    std::fs::create_dir_all(&study).unwrap();
    let out_dir = dir.path().join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    let release = out_dir.join("release");
    let export = |args: &[&str]| {
        let mut all = vec![
            "export",
            study.to_str().unwrap(),
            "--out",
            release.to_str().unwrap(),
        ];
        all.extend_from_slice(args);
        run(&all)
    };
    let o = export(&[]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for key in [
        out_dir.join("release.key"),
        out_dir.join("keys/k"),
        out_dir.join("..").join("out").join("k"),
    ] {
        for flag in ["--key", "--new-key"] {
            let o = export(&[flag, key.to_str().unwrap()]);
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success(), "{flag} {}", key.display());
            assert!(err.contains("the folder the release is made in"), "{err}");
        }
    }
    assert!(!out_dir.join("release.key").exists() && !out_dir.join("keys").exists());
}

/// Issue 43: a study without a participant register is released only when told, and the
/// datasheet then says no name was scrubbed.
#[test]
fn a_study_without_a_register_is_refused_unless_told() {
    let dir = scratch();
    let study = one_participant_study(dir.path());
    std::fs::remove_file(study.join("register.toml")).unwrap();
    let key = dir.path().join("k");
    std::fs::write(&key, "a release key of the lab, 32 bytes").unwrap();
    let release = dir.path().join("out/release");
    let o = export(&study, &release, &key, &[]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no participant register") && err.contains("--no-register"),
        "{err}"
    );
    assert!(!release.exists());
    let o = export(&study, &release, &key, &["--no-register"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sheet = std::fs::read_to_string(release.join("DATASHEET.md")).unwrap();
    assert!(sheet.contains("no name was scrubbed"), "{sheet}");
    assert!(!sheet.contains("names of the participant register replaced"));
}

/// scikit-image's astronaut photo (`just setup` takes it out of the scikit-image wheel), as
/// an `rgb8` camera image.
fn astronaut() -> deixis_schemas::CameraImage {
    let path = deixis_grounding::mediapipe::default_dir().join("astronaut.png");
    let file = std::fs::File::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run `just setup`)", path.display()));
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().unwrap();
    let mut data = vec![0; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut data).unwrap();
    assert_eq!(frame.color_type, png::ColorType::Rgb, "the photo is RGB");
    data.truncate(frame.buffer_size());
    deixis_schemas::CameraImage {
        envelope: deixis_schemas::Envelope {
            source: "camera-0".into(),
            stream: "camera/0/rgb".into(),
            ..Default::default()
        },
        timestamp: deixis_schemas::FoxgloveTime {
            sec: 1_699_228_800,
            nsec: 0,
        },
        frame_id: "camera_0".into(),
        width: frame.width,
        height: frame.height,
        encoding: "rgb8".into(),
        step: frame.width * 3,
        data,
        intrinsics: deixis_schemas::Intrinsics {
            width: frame.width,
            height: frame.height,
            fx: 400.0,
            fy: 400.0,
            cx: f64::from(frame.width) / 2.0,
            cy: f64::from(frame.height) / 2.0,
        },
    }
}

fn variance(
    image: &deixis_schemas::CameraImage,
    (x0, y0, x1, y1): (usize, usize, usize, usize),
) -> f64 {
    let step = image.step as usize;
    let values: Vec<f64> = (y0..y1)
        .flat_map(|y| (x0 * 3..x1 * 3).map(move |x| y * step + x))
        .map(|i| f64::from(image.data[i]))
        .collect();
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len() as f64
}

#[test]
fn a_face_in_a_camera_stream_is_blurred_in_the_release() {
    let dir = scratch();
    let study = dir.path().join("study");
    std::fs::create_dir_all(&study).unwrap();
    let photo = astronaut();
    let mut meta: BTreeMap<String, String> = [
        ("study", "faces"),
        ("session", "p01-photo-n"),
        ("participant", "P01"),
        ("task", "fetch_tools"),
        ("condition", "N"),
    ]
    .iter()
    .map(|(k, v)| ((*k).to_string(), (*v).to_string()))
    .collect();
    for kind in deixis_schemas::Consent::ASKED {
        meta.insert(format!("consent/{kind}"), "true".into());
    }
    meta.insert("consent/withdrawn".into(), "false".into());
    let session = study.join("p01-photo-n.mcap");
    let mut writer = SessionWriter::create(&session, WriteOptions::default()).unwrap();
    writer.metadata(SESSION_METADATA, &meta).unwrap();
    for seq in 0..3_u64 {
        let mut frame = photo.clone();
        frame.envelope.seq = seq;
        frame.envelope.stamp_ns = 1_699_228_800_000_000_000 + seq * 100_000_000;
        let at = frame.envelope.stamp_ns;
        writer
            .write(
                "deixis/faces/p01-photo-n/camera/0/rgb",
                ChannelClass::Known(deixis_schemas::EventKind::CameraImage),
                &deixis_schemas::encode(&frame),
                at,
                at,
                seq,
            )
            .unwrap();
    }
    writer.finish().unwrap();

    // The detector finds the astronaut's face in the photo as it is.
    let mut detector =
        deixis_grounding::face::FaceDetector::load(&deixis_grounding::mediapipe::default_dir())
            .unwrap_or_else(|e| panic!("{e} (run `just setup`)"));
    let faces = detector.detect(&photo).unwrap();
    assert_eq!(faces.len(), 1, "{faces:?}");
    let (w, h) = (photo.width as usize, photo.height as usize);
    let face = faces[0].bounds(0.0, w, h);

    let release = dir.path().join("out/release");
    let key = dir.path().join("key");
    std::fs::write(&key, "another release key of 32 bytes!").unwrap();
    let out = export(&study, &release, &key, &["--no-register", "--blur-faces"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("3 faces blurred"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let file = walk(&release.join("sessions")).pop().unwrap();
    let frames = common::messages(&file);
    assert_eq!(frames.len(), 3);
    let blurred: deixis_schemas::CameraImage = deixis_schemas::decode(&frames[0].3).unwrap();
    // The face is a blur (its detail mostly gone), and the detector no longer sees a face;
    // away from it the photo is as it was.
    let (before, after) = (variance(&photo, face), variance(&blurred, face));
    assert!(
        after < before * 0.5,
        "variance in the face box {before:.0} -> {after:.0}"
    );
    assert!(
        detector.detect(&blurred).unwrap().is_empty(),
        "a face is still found"
    );
    let corner = |image: &deixis_schemas::CameraImage| -> Vec<u8> {
        let step = image.step as usize;
        (h - 60..h)
            .flat_map(|y| image.data[y * step + (w - 60) * 3..y * step + w * 3].to_vec())
            .collect()
    };
    assert_eq!(
        corner(&photo),
        corner(&blurred),
        "away from the face the photo changed"
    );
    let out = run(&["validate", release.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Issue 42's depth lane, fail closed: a released session whose RVL depth frame no longer
/// decodes (cut short, its protobuf intact) is not valid, and validate names the message.
#[test]
fn validate_refuses_a_depth_frame_that_does_not_decode() {
    let dir = scratch();
    let study = one_participant_study(dir.path());
    let key = dir.path().join("k");
    std::fs::write(&key, "a release key of the lab, 32 bytes").unwrap();
    let release = dir.path().join("out/release");
    let o = export(&study, &release, &key, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&["validate", release.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let session = walk(&release)
        .into_iter()
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    // The session rewritten with its fourth depth frame's RVL cut to 28 bytes.
    let meta = deixis_recordings::info(&session)
        .unwrap()
        .metadata
        .into_iter()
        .find(|(n, _)| n == SESSION_METADATA)
        .map(|(_, m)| m)
        .unwrap();
    let cut = session.with_extension("cut");
    let mut writer = SessionWriter::create(&cut, WriteOptions::default()).unwrap();
    writer.metadata(SESSION_METADATA, &meta).unwrap();
    let mut depth_frames = 0;
    let mut cut_at = None;
    for (i, (topic, log, publish, data)) in common::messages(&session).into_iter().enumerate() {
        let stream = deixis_schemas::Key::stream_of(&topic).unwrap().to_string();
        let kind = deixis_schemas::EventKind::of_stream(&stream).unwrap();
        let mut data = data;
        if kind == deixis_schemas::EventKind::CompressedDepth {
            depth_frames += 1;
            if depth_frames == 4 {
                let mut frame: deixis_schemas::CompressedImage =
                    deixis_schemas::decode(&data).unwrap();
                frame.data.truncate(28);
                data = deixis_schemas::encode(&frame);
                cut_at = Some((stream.clone(), i));
            }
        }
        writer
            .write(&topic, ChannelClass::Known(kind), &data, log, publish, 0)
            .unwrap();
    }
    writer.finish().unwrap();
    std::fs::rename(&cut, &session).unwrap();
    let (stream, _) = cut_at.expect("the session has depth frames");
    let o = run(&["validate", release.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{said}");
    assert!(
        said.contains(&format!("{stream} message"))
            && said.contains(
                "its depth does not decode: RVL depth: the stream ends before the last pixel"
            ),
        "{said}"
    );
}
