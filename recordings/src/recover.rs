//! `recover`: rebuild a valid, indexed file from a truncated or damaged one.
//!
//! The input is read front to back, flattening chunks, until the first record that does not
//! parse (or whose chunk CRC fails): everything before it is written again through the
//! session writer, with the original schema and channel ids, into a complete file with a
//! summary (the same byte-stable layout as every file deixis writes).

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use mcap::records::Record;
use serde::Serialize;

use crate::{MappedFile, RecordingError, SessionWriter, WriteOptions, RECOVER_METADATA};

/// What `recover` saved.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct RecoverReport {
    /// Messages saved.
    pub messages: u64,
    /// Earliest saved log time, ns.
    pub start_ns: Option<u64>,
    /// Latest saved log time, ns.
    pub end_ns: Option<u64>,
    /// Whether the input was complete (reached its data end).
    pub input_complete: bool,
    /// Why reading stopped early, if it did.
    pub stopped_because: Option<String>,
    /// Sequence gaps found in the saved deixis messages.
    pub gaps: u64,
    /// Metadata records saved.
    pub metadata: u64,
    /// Attachments saved.
    pub attachments: u64,
}

struct Rewriter {
    out: SessionWriter<BufWriter<File>>,
    schemas: BTreeSet<u16>,
    channels: BTreeMap<u16, (String, bool)>,
    last_seq: BTreeMap<(String, String), u64>,
    report: RecoverReport,
}

impl Rewriter {
    /// Copies one record; returns false at the end of the data section.
    fn copy(&mut self, record: Record<'_>) -> Result<bool, RecordingError> {
        match record {
            Record::Schema { header, data }
                if header.id != 0 && !self.schemas.contains(&header.id) =>
            {
                self.out
                    .schema_as_is(header.id, &header.name, &header.encoding, &data)?;
                self.schemas.insert(header.id);
            }
            Record::Channel(channel)
                if !self.channels.contains_key(&channel.id)
                    && (channel.schema_id == 0 || self.schemas.contains(&channel.schema_id)) =>
            {
                self.out.channel_as_is(
                    channel.id,
                    channel.schema_id,
                    &channel.topic,
                    &channel.message_encoding,
                    &channel.metadata,
                )?;
                let deixis_json = matches!(channel.message_encoding.as_str(), "json" | "protobuf")
                    && channel.topic.starts_with("deixis/");
                self.channels
                    .insert(channel.id, (channel.topic, deixis_json));
            }
            Record::Message { header, data } => {
                let Some((_, deixis_json)) = self.channels.get(&header.channel_id) else {
                    return Ok(true);
                };
                if *deixis_json {
                    self.count_gap(&data);
                }
                self.out.write_as_is(
                    header.channel_id,
                    header.sequence,
                    header.log_time,
                    header.publish_time,
                    &data,
                )?;
                let r = &mut self.report;
                r.messages += 1;
                r.start_ns = Some(
                    r.start_ns
                        .map_or(header.log_time, |s| s.min(header.log_time)),
                );
                r.end_ns = Some(r.end_ns.map_or(header.log_time, |e| e.max(header.log_time)));
            }
            Record::Metadata(metadata) => {
                self.out.metadata(&metadata.name, &metadata.metadata)?;
                self.report.metadata += 1;
            }
            Record::Attachment { header, data, .. } => {
                self.out.attach_created(
                    &header.name,
                    &header.media_type,
                    &data,
                    header.log_time,
                    header.create_time,
                )?;
                self.report.attachments += 1;
            }
            Record::DataEnd(_) => return Ok(false),
            _ => {}
        }
        Ok(true)
    }

    fn count_gap(&mut self, data: &[u8]) {
        if let Ok(envelope) = deixis_schemas::decode_envelope(data) {
            let key = (envelope.source, envelope.stream);
            if let Some(last) = self.last_seq.get(&key) {
                // Hostile sequence numbers (u64::MAX) saturate.
                let lost = envelope.seq.saturating_sub(last.saturating_add(1));
                self.report.gaps = self.report.gaps.saturating_add(lost);
            }
            let entry = self.last_seq.entry(key).or_insert(envelope.seq);
            *entry = (*entry).max(envelope.seq);
        }
    }
}

/// Rebuilds `input` into `output`. The output is written beside it under a temporary name and
/// renamed only when complete, so a failed recover leaves nothing half-written.
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, RecordingError> {
    let file = MappedFile::open(input)?;
    let tmp = output.with_extension("mcap.partial");
    let io = |source, path: &Path| RecordingError::Io {
        source,
        path: path.to_path_buf(),
    };
    let out = SessionWriter::create(&tmp, WriteOptions::default())?;
    let mut rewriter = Rewriter {
        out,
        schemas: BTreeSet::new(),
        channels: BTreeMap::new(),
        last_seq: BTreeMap::new(),
        report: RecoverReport {
            messages: 0,
            start_ns: None,
            end_ns: None,
            input_complete: false,
            stopped_because: None,
            gaps: 0,
            metadata: 0,
            attachments: 0,
        },
    };
    let result = copy_all(&file, &mut rewriter);
    let finished = result.and_then(|()| {
        let r = &rewriter.report;
        let mut values = BTreeMap::new();
        values.insert("source".to_string(), input.display().to_string());
        values.insert("messages".to_string(), r.messages.to_string());
        values.insert("gaps".to_string(), r.gaps.to_string());
        values.insert("input_complete".to_string(), r.input_complete.to_string());
        if let Some(reason) = &r.stopped_because {
            values.insert("stopped_because".to_string(), reason.clone());
        }
        rewriter.out.metadata(RECOVER_METADATA, &values)
    });
    let Rewriter { out, report, .. } = rewriter;
    match finished.and_then(|()| out.finish_synced().map(|_| ())) {
        Ok(()) => {
            std::fs::rename(&tmp, output).map_err(|e| io(e, output))?;
            Ok(report)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn copy_all(file: &MappedFile, rewriter: &mut Rewriter) -> Result<(), RecordingError> {
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let reader =
        mcap::read::ChunkFlattener::new_with_options(file.bytes(), options).map_err(|e| {
            RecordingError::Unrecoverable {
                reason: e.to_string(),
                path: file.path().to_path_buf(),
            }
        })?;
    for record in reader {
        match record {
            Ok(record) => {
                if !rewriter.copy(record)? {
                    rewriter.report.input_complete = true;
                    break;
                }
            }
            Err(e) => {
                rewriter.report.stopped_because = Some(e.to_string());
                break;
            }
        }
    }
    Ok(())
}
