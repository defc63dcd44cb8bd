//! The MCAP project's conformance suite through every deixis read path: `info` (summary or
//! scan) and `recover` (streaming), on the files as they are and cut short.

use std::path::{Path, PathBuf};

fn suite() -> Vec<PathBuf> {
    // The package's folder at run time (cargo test sets it), so a test binary built from another
    // clone of the repository still reads this clone's data. The suite is vendored in the
    // repository (tests/data/mcap-conformance, MIT, with its origin in its README).
    let here =
        std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").into());
    let root = Path::new(&here).join("tests/data/mcap-conformance");
    let mut files = Vec::new();
    for dir in std::fs::read_dir(&root)
        .unwrap_or_else(|e| panic!("conformance data missing at {}: {e}", root.display()))
    {
        let dir = dir.unwrap().path();
        if dir.is_dir() {
            for file in std::fs::read_dir(&dir).unwrap() {
                let file = file.unwrap().path();
                if file.extension().is_some_and(|e| e == "mcap") {
                    files.push(file);
                }
            }
        }
    }
    files.sort();
    assert!(
        files.len() >= 400,
        "expected the whole suite, found {}",
        files.len()
    );
    files
}

/// (channel topic, log_time, publish_time, sequence, data) of every message record in the
/// expectation file, in order.
type Msg = (String, u64, u64, u32, Vec<u8>);

fn field<'a>(record: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    record["fields"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f[0] == name)
        .map(|f| &f[1])
        .unwrap()
}

fn num(v: &serde_json::Value) -> u64 {
    v.as_str().unwrap().parse().unwrap()
}

fn expected(mcap: &Path) -> (Vec<Msg>, usize, usize) {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(mcap.with_extension("json")).unwrap())
            .unwrap();
    let records = json["records"].as_array().unwrap();
    let mut topics = std::collections::BTreeMap::new();
    let mut messages = Vec::new();
    let (mut metadata, mut attachments) = (0, 0);
    for record in records {
        match record["type"].as_str().unwrap() {
            "Channel" => {
                topics.insert(
                    num(field(record, "id")),
                    field(record, "topic").as_str().unwrap().to_string(),
                );
            }
            "Message" => {
                let data = field(record, "data")
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|b| num(b) as u8)
                    .collect();
                messages.push((
                    topics[&num(field(record, "channel_id"))].clone(),
                    num(field(record, "log_time")),
                    num(field(record, "publish_time")),
                    num(field(record, "sequence")) as u32,
                    data,
                ));
            }
            "Metadata" => metadata += 1,
            "Attachment" => attachments += 1,
            _ => {}
        }
    }
    (messages, metadata, attachments)
}

fn read_messages(path: &Path) -> Vec<Msg> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (
                m.channel.topic.clone(),
                m.log_time,
                m.publish_time,
                m.sequence,
                m.data.to_vec(),
            )
        })
        .collect()
}

#[test]
fn info_agrees_with_every_conformance_file() {
    for file in suite() {
        let (messages, metadata, attachments) = expected(&file);
        let info =
            deixis_recordings::info(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert_eq!(info.messages, messages.len() as u64, "{}", file.display());
        assert_eq!(info.metadata.len(), metadata, "{}", file.display());
        assert_eq!(info.attachments.len(), attachments, "{}", file.display());
        let per_channel: u64 = info.channels.iter().map(|c| c.messages).sum();
        assert_eq!(per_channel, info.messages, "{}", file.display());
        if !messages.is_empty() {
            assert_eq!(
                info.start_ns,
                messages.iter().map(|m| m.1).min(),
                "{}",
                file.display()
            );
            assert_eq!(
                info.end_ns,
                messages.iter().map(|m| m.1).max(),
                "{}",
                file.display()
            );
        }
    }
}

#[test]
fn recover_copies_every_conformance_file_exactly() {
    let dir = tempfile::tempdir().unwrap();
    for file in suite() {
        let (messages, metadata, attachments) = expected(&file);
        let out = dir.path().join("out.mcap");
        let report = deixis_recordings::recover(&file, &out)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(report.input_complete, "{}", file.display());
        assert_eq!(report.metadata as usize, metadata, "{}", file.display());
        assert_eq!(
            report.attachments as usize,
            attachments,
            "{}",
            file.display()
        );
        let mut got = read_messages(&out);
        let mut want = messages;
        // recover keeps file order; the reader yields chunks in log-time order, so compare as sets.
        got.sort();
        want.sort();
        assert_eq!(got, want, "{}", file.display());
    }
}

#[test]
fn cut_conformance_files_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let cut_path = dir.path().join("cut.mcap");
    let out = dir.path().join("out.mcap");
    for file in suite()
        .iter()
        .filter(|f| f.to_string_lossy().contains("TenMessages"))
    {
        let bytes = std::fs::read(file).unwrap();
        let (messages, _, _) = expected(file);
        for cut in (1..bytes.len()).step_by(7) {
            std::fs::write(&cut_path, &bytes[..cut]).unwrap();
            let _ = deixis_recordings::info(&cut_path);
            match deixis_recordings::recover(&cut_path, &out) {
                Ok(report) => {
                    let got = read_messages(&out);
                    assert_eq!(got.len() as u64, report.messages);
                    assert!(got.len() <= messages.len());
                }
                Err(e) => assert!(!e.to_string().is_empty()),
            }
        }
    }
}
