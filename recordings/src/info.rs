//! `info`: what a recording holds, from its summary when it has one, by a scan when not.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::records::Record;
use serde::Serialize;

use crate::{
    MappedFile, RecordingError, RECORDER_METADATA, RECOVER_METADATA, SCHEMA_VERSION_KEY,
    UNKNOWN_KEY,
};

/// One channel of a recording.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic (the key expression).
    pub topic: String,
    /// Schema name, empty when schemaless.
    pub schema: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Messages on the channel.
    pub messages: u64,
    /// Whether the channel holds messages that did not decode as their stream's schema.
    pub unknown: bool,
    /// deixis schema version the channel declares.
    pub schema_version: Option<u32>,
}

/// One attachment of a recording.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct AttachmentInfo {
    /// Name.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Size in bytes.
    pub bytes: u64,
}

/// What a recording holds.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct FileInfo {
    /// File size in bytes.
    pub bytes: u64,
    /// Whether the figures come from the summary (instant) rather than a scan.
    pub from_summary: bool,
    /// MCAP library that wrote it.
    pub library: String,
    /// MCAP profile.
    pub profile: String,
    /// Messages in all.
    pub messages: u64,
    /// Messages on unknown channels.
    pub unknown_messages: u64,
    /// Sequence gaps the recorder counted (lost messages), if it recorded them.
    pub gaps: Option<u64>,
    /// Earliest message log time, ns.
    pub start_ns: Option<u64>,
    /// Latest message log time, ns.
    pub end_ns: Option<u64>,
    /// Chunks.
    pub chunks: u64,
    /// Channels, sorted by id.
    pub channels: Vec<ChannelInfo>,
    /// Metadata records in file order.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Attachments in file order.
    pub attachments: Vec<AttachmentInfo>,
}

impl FileInfo {
    /// The session's metadata (`deixis.session`), typed; `None` when the file has none.
    pub fn session(&self) -> Option<crate::SessionMeta> {
        self.metadata
            .iter()
            .find(|(name, _)| name == crate::SESSION_METADATA)
            .map(|(_, entries)| crate::SessionMeta::from_entries(entries))
    }
}

/// Describes a recording.
pub fn info(path: &Path) -> Result<FileInfo, RecordingError> {
    let file = MappedFile::open(path)?;
    if !file.is_complete() {
        return Err(RecordingError::Truncated {
            bytes: file.bytes().len() as u64,
            path: path.to_path_buf(),
        });
    }
    let bytes = file.bytes();
    let header = read_header(bytes, path)?;
    // A summary the mcap crate refuses (it may omit records it refers to, which the format
    // allows) is not the end: a full scan still answers, and only if that fails too is the
    // file damaged.
    let summary = match mcap::Summary::read(bytes) {
        Ok(summary) => summary,
        Err(e) => {
            return scan(bytes, path)
                .map(|mut info| {
                    info.library.clone_from(&header.library);
                    info.profile.clone_from(&header.profile);
                    info.bytes = bytes.len() as u64;
                    info.gaps = gaps(&info);
                    info
                })
                .map_err(|_| RecordingError::BadSummary {
                    reason: e.to_string(),
                    path: path.to_path_buf(),
                });
        }
    };
    let mut info = match summary {
        // The summary is enough only when it indexes everything its statistics count.
        Some(summary) if summary_is_complete(&summary) => from_summary(bytes, &summary, path)?,
        _ => scan(bytes, path)?,
    };
    info.library = header.library;
    info.profile = header.profile;
    info.bytes = bytes.len() as u64;
    info.gaps = gaps(&info);
    Ok(info)
}

fn gaps(info: &FileInfo) -> Option<u64> {
    info.metadata
        .iter()
        .filter(|(name, _)| name == RECORDER_METADATA || name == RECOVER_METADATA)
        .filter_map(|(_, values)| values.get("gaps").and_then(|g| g.parse().ok()))
        .next_back()
}

fn summary_is_complete(summary: &mcap::Summary) -> bool {
    summary.stats.as_ref().is_some_and(|stats| {
        stats.attachment_count as usize == summary.attachment_indexes.len()
            && stats.metadata_count as usize == summary.metadata_indexes.len()
            && stats.channel_count as usize == summary.channels.len()
            && stats.channel_message_counts.values().sum::<u64>() == stats.message_count
    })
}

fn read_header(bytes: &[u8], path: &Path) -> Result<mcap::records::Header, RecordingError> {
    match mcap::read::LinearReader::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .map(|mut r| r.next())
    {
        Ok(Some(Ok(Record::Header(header)))) => Ok(header),
        Ok(Some(Err(e))) | Err(e) => Err(RecordingError::BadRecord {
            reason: e.to_string(),
            offset: 8,
            path: path.to_path_buf(),
        }),
        _ => Err(RecordingError::BadRecord {
            reason: "first record is not a header".into(),
            offset: 8,
            path: path.to_path_buf(),
        }),
    }
}

impl FileInfo {
    /// Fails when a channel declares a schema version newer than this build's.
    pub fn check_schema_versions(&self, path: &Path) -> Result<(), RecordingError> {
        let supported = deixis_schemas::SCHEMA_VERSION;
        match self
            .channels
            .iter()
            .find(|c| c.schema_version.is_some_and(|v| v > supported))
        {
            Some(channel) => Err(RecordingError::NewerSchema {
                topic: channel.topic.clone(),
                found: channel.schema_version.unwrap_or_default(),
                supported,
                path: path.to_path_buf(),
            }),
            None => Ok(()),
        }
    }
}

fn channel_info(channel: &mcap::Channel<'_>, messages: u64) -> ChannelInfo {
    ChannelInfo {
        id: channel.id,
        topic: channel.topic.clone(),
        schema: channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default(),
        message_encoding: channel.message_encoding.clone(),
        messages,
        unknown: channel
            .metadata
            .get(UNKNOWN_KEY)
            .is_some_and(|v| v == "true"),
        schema_version: channel_schema_version(&channel.metadata),
    }
}

fn from_summary(
    bytes: &[u8],
    summary: &mcap::Summary,
    path: &Path,
) -> Result<FileInfo, RecordingError> {
    let stats = summary.stats.clone().unwrap_or_default();
    let mut ids: Vec<u16> = summary.channels.keys().copied().collect();
    ids.sort_unstable();
    let channels: Vec<ChannelInfo> = ids
        .iter()
        .map(|id| {
            channel_info(
                &summary.channels[id],
                stats.channel_message_counts.get(id).copied().unwrap_or(0),
            )
        })
        .collect();
    let mut metadata = Vec::new();
    for index in &summary.metadata_indexes {
        let record =
            mcap::read::metadata(bytes, index).map_err(|e| RecordingError::BadSummary {
                reason: format!("metadata `{}`: {e}", index.name),
                path: path.to_path_buf(),
            })?;
        metadata.push((record.name, record.metadata));
    }
    let attachments = summary
        .attachment_indexes
        .iter()
        .map(|a| AttachmentInfo {
            name: a.name.clone(),
            media_type: a.media_type.clone(),
            bytes: a.data_size,
        })
        .collect();
    let has_messages = stats.message_count > 0;
    Ok(FileInfo {
        bytes: 0,
        from_summary: true,
        library: String::new(),
        profile: String::new(),
        messages: stats.message_count,
        unknown_messages: channels
            .iter()
            .filter(|c| c.unknown)
            .map(|c| c.messages)
            .sum(),
        gaps: None,
        start_ns: has_messages.then_some(stats.message_start_time),
        end_ns: has_messages.then_some(stats.message_end_time),
        chunks: u64::from(stats.chunk_count),
        channels,
        metadata,
        attachments,
    })
}

/// Reads every record; used when a file has no summary statistics.
fn scan(bytes: &[u8], path: &Path) -> Result<FileInfo, RecordingError> {
    let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    let mut schema_names: BTreeMap<u16, String> = BTreeMap::new();
    let mut info = FileInfo {
        bytes: 0,
        from_summary: false,
        library: String::new(),
        profile: String::new(),
        messages: 0,
        unknown_messages: 0,
        gaps: None,
        start_ns: None,
        end_ns: None,
        chunks: 0,
        channels: Vec::new(),
        metadata: Vec::new(),
        attachments: Vec::new(),
    };
    let reader = mcap::read::LinearReader::new(bytes).map_err(|e| RecordingError::BadRecord {
        reason: e.to_string(),
        offset: 8,
        path: path.to_path_buf(),
    })?;
    for record in reader {
        let record = record.map_err(|e| RecordingError::BadRecord {
            reason: e.to_string(),
            offset: 0,
            path: path.to_path_buf(),
        })?;
        match record {
            Record::Chunk { header, data } => {
                info.chunks += 1;
                let inner = mcap::read::ChunkReader::new(header, &data).map_err(|e| {
                    RecordingError::BadRecord {
                        reason: e.to_string(),
                        offset: 0,
                        path: path.to_path_buf(),
                    }
                })?;
                for record in inner {
                    let record = record.map_err(|e| RecordingError::BadRecord {
                        reason: e.to_string(),
                        offset: 0,
                        path: path.to_path_buf(),
                    })?;
                    scan_record(record, &mut info, &mut channels, &mut schema_names);
                }
            }
            other => scan_record(other, &mut info, &mut channels, &mut schema_names),
        }
    }
    info.channels = channels.into_values().collect();
    info.unknown_messages = info
        .channels
        .iter()
        .filter(|c| c.unknown)
        .map(|c| c.messages)
        .sum();
    Ok(info)
}

fn scan_record(
    record: Record<'_>,
    info: &mut FileInfo,
    channels: &mut BTreeMap<u16, ChannelInfo>,
    schema_names: &mut BTreeMap<u16, String>,
) {
    match record {
        Record::Schema { header, .. } => {
            schema_names.insert(header.id, header.name);
        }
        Record::Channel(channel) => {
            let schema = schema_names
                .get(&channel.schema_id)
                .cloned()
                .unwrap_or_default();
            channels.entry(channel.id).or_insert(ChannelInfo {
                id: channel.id,
                topic: channel.topic,
                schema,
                message_encoding: channel.message_encoding,
                messages: 0,
                unknown: channel
                    .metadata
                    .get(UNKNOWN_KEY)
                    .is_some_and(|v| v == "true"),
                schema_version: channel_schema_version(&channel.metadata),
            });
        }
        Record::Message { header, .. } => {
            info.messages += 1;
            if let Some(channel) = channels.get_mut(&header.channel_id) {
                channel.messages += 1;
            }
            info.start_ns = Some(
                info.start_ns
                    .map_or(header.log_time, |s| s.min(header.log_time)),
            );
            info.end_ns = Some(
                info.end_ns
                    .map_or(header.log_time, |e| e.max(header.log_time)),
            );
        }
        Record::Metadata(metadata) => info.metadata.push((metadata.name, metadata.metadata)),
        Record::Attachment { header, data, .. } => info.attachments.push(AttachmentInfo {
            name: header.name,
            media_type: header.media_type,
            bytes: data.len() as u64,
        }),
        _ => {}
    }
}

/// The schema version a channel declares, if any.
fn channel_schema_version(metadata: &BTreeMap<String, String>) -> Option<u32> {
    metadata
        .get(SCHEMA_VERSION_KEY)
        .and_then(|v| v.parse().ok())
}
