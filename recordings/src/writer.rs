//! Writing a session: channels per key, schemas per kind, time- and size-bounded chunks.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use deixis_schemas::EventKind;
use mcap::records::{MessageHeader, Metadata};

use crate::{RecordingError, SCHEMA_VERSION_KEY, UNKNOWN_KEY};

/// The MCAP library identifier, pinned so golden files do not change with crate upgrades.
pub const LIBRARY: &str = "deixis-recordings/1";
/// The MCAP profile.
pub const PROFILE: &str = "deixis";

/// How a session file is written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WriteOptions {
    /// Close a chunk once it holds this many uncompressed bytes.
    pub chunk_bytes: u64,
    /// Close a chunk once its first message is this old (bounds what a crash loses), ns.
    pub chunk_max_age_ns: u64,
    /// zstd level (1 is fast; 0 means zstd's default).
    pub zstd_level: u32,
}

impl Default for WriteOptions {
    fn default() -> Self {
        Self {
            chunk_bytes: 4 << 20,
            chunk_max_age_ns: 1_000_000_000,
            zstd_level: 1,
        }
    }
}

/// Whether a message decoded as its stream's schema.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum ChannelClass {
    /// A valid event of this kind.
    Known(EventKind),
    /// Not a valid event for its key; stored as it came on a channel marked unknown.
    Unknown,
}

/// Counts kept while writing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WriterStats {
    /// Messages written.
    pub messages: u64,
    /// Of which on unknown channels.
    pub unknown: u64,
    /// Payload bytes written.
    pub payload_bytes: u64,
    /// Chunks closed.
    pub chunks: u64,
    /// Earliest log time, ns.
    pub start_ns: Option<u64>,
    /// Latest log time, ns.
    pub end_ns: Option<u64>,
}

/// Writes one session to an MCAP file.
pub struct SessionWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    path: PathBuf,
    options: WriteOptions,
    schemas: BTreeMap<&'static str, u16>,
    /// Channel ids per topic and class (by topic first, so a lookup allocates nothing).
    channels: BTreeMap<String, Vec<(ChannelClass, u16)>>,
    unknown_seq: BTreeMap<u16, u32>,
    chunk_opened_ns: Option<u64>,
    chunk_bytes: u64,
    stats: WriterStats,
    owns_file: bool,
}

impl SessionWriter<BufWriter<File>> {
    /// Creates (or replaces) a session file.
    pub fn create(path: &Path, options: WriteOptions) -> Result<Self, RecordingError> {
        let file = File::create(path).map_err(|source| RecordingError::Io {
            source,
            path: path.to_path_buf(),
        })?;
        let mut writer = Self::new(BufWriter::with_capacity(1 << 20, file), path, options)?;
        writer.owns_file = true;
        Ok(writer)
    }
}

impl<W: Write + Seek> SessionWriter<W> {
    /// Starts a session file on any seekable writer; `path` names it in errors.
    pub fn new(writer: W, path: &Path, options: WriteOptions) -> Result<Self, RecordingError> {
        let mcap = mcap::WriteOptions::new()
            .library(LIBRARY)
            .profile(PROFILE)
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.zstd_level)
            // One thread: output bytes must not depend on the machine's core count.
            .compression_threads(0)
            // Chunks are closed here, by size and by age.
            .chunk_size(None)
            .create(writer)
            .map_err(|e| write_error(path, &e))?;
        Ok(Self {
            mcap,
            path: path.to_path_buf(),
            options,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            unknown_seq: BTreeMap::new(),
            chunk_opened_ns: None,
            chunk_bytes: 0,
            stats: WriterStats::default(),
            owns_file: false,
        })
    }

    /// Counts so far.
    pub fn stats(&self) -> &WriterStats {
        &self.stats
    }

    fn channel(&mut self, topic: &str, class: ChannelClass) -> Result<u16, RecordingError> {
        if let Some((_, id)) = self
            .channels
            .get(topic)
            .and_then(|ids| ids.iter().find(|(c, _)| *c == class))
        {
            return Ok(*id);
        }
        let mut metadata = BTreeMap::new();
        let (schema_id, encoding) = match class {
            ChannelClass::Known(kind) => {
                let name = kind.schema_name();
                let schema_id = if let Some(id) = self.schemas.get(name) {
                    *id
                } else {
                    let data = serde_json::to_vec(&kind.json_schema()).unwrap_or_default();
                    let id = self
                        .mcap
                        .add_schema(name, "jsonschema", &data)
                        .map_err(|e| write_error(&self.path, &e))?;
                    self.schemas.insert(name, id);
                    id
                };
                metadata.insert(
                    SCHEMA_VERSION_KEY.to_string(),
                    deixis_schemas::SCHEMA_VERSION.to_string(),
                );
                (schema_id, "json")
            }
            ChannelClass::Unknown => {
                metadata.insert(UNKNOWN_KEY.to_string(), "true".to_string());
                (0, "application/octet-stream")
            }
        };
        let id = self
            .mcap
            .add_channel(schema_id, topic, encoding, &metadata)
            .map_err(|e| write_error(&self.path, &e))?;
        self.channels
            .entry(topic.to_string())
            .or_default()
            .push((class, id));
        Ok(id)
    }

    /// Writes one message as it came: `log_time_ns` is when it was received, `publish_time_ns`
    /// its source stamp, `seq` its envelope sequence (ignored on unknown channels).
    pub fn write(
        &mut self,
        topic: &str,
        class: ChannelClass,
        payload: &[u8],
        log_time_ns: u64,
        publish_time_ns: u64,
        seq: u64,
    ) -> Result<(), RecordingError> {
        let channel_id = self.channel(topic, class)?;
        let sequence = if class == ChannelClass::Unknown {
            let next = self.unknown_seq.entry(channel_id).or_insert(0);
            *next = next.wrapping_add(1);
            *next - 1
        } else {
            seq as u32
        };
        self.mcap
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence,
                    log_time: log_time_ns,
                    publish_time: publish_time_ns,
                },
                payload,
            )
            .map_err(|e| write_error(&self.path, &e))?;
        self.stats.messages += 1;
        self.stats.unknown += u64::from(class == ChannelClass::Unknown);
        self.stats.payload_bytes += payload.len() as u64;
        self.stats.start_ns = Some(
            self.stats
                .start_ns
                .map_or(log_time_ns, |s| s.min(log_time_ns)),
        );
        self.stats.end_ns = Some(
            self.stats
                .end_ns
                .map_or(log_time_ns, |e| e.max(log_time_ns)),
        );
        self.chunk_bytes += payload.len() as u64 + 31;
        let opened = *self.chunk_opened_ns.get_or_insert(log_time_ns);
        if self.chunk_bytes >= self.options.chunk_bytes
            || log_time_ns.saturating_sub(opened) >= self.options.chunk_max_age_ns
        {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Closes the open chunk if it is older than the bound at `now_ns`; call when idle.
    pub fn tick(&mut self, now_ns: u64) -> Result<(), RecordingError> {
        match self.chunk_opened_ns {
            Some(opened) if now_ns.saturating_sub(opened) >= self.options.chunk_max_age_ns => {
                self.close_chunk()
            }
            _ => Ok(()),
        }
    }

    /// Closes the open chunk and hands its bytes to the OS.
    pub fn close_chunk(&mut self) -> Result<(), RecordingError> {
        if self.chunk_opened_ns.take().is_some() {
            self.mcap.flush().map_err(|e| write_error(&self.path, &e))?;
            self.stats.chunks += 1;
            self.chunk_bytes = 0;
        }
        Ok(())
    }

    /// Writes a metadata record.
    pub fn metadata(
        &mut self,
        name: &str,
        values: BTreeMap<String, String>,
    ) -> Result<(), RecordingError> {
        self.mcap
            .write_metadata(&Metadata {
                name: name.to_string(),
                metadata: values,
            })
            .map_err(|e| write_error(&self.path, &e))
    }

    /// Writes an attachment (calibration, prompts, configuration).
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
        log_time_ns: u64,
    ) -> Result<(), RecordingError> {
        self.mcap
            .attach(&mcap::Attachment {
                log_time: log_time_ns,
                create_time: log_time_ns,
                name: name.to_string(),
                media_type: media_type.to_string(),
                data: Cow::Borrowed(data),
            })
            .map_err(|e| write_error(&self.path, &e))
    }

    /// Writes the summary and footer; the file is complete after this.
    pub fn finish(mut self) -> Result<WriterStats, RecordingError> {
        self.close_chunk()?;
        self.mcap
            .finish()
            .map_err(|e| write_error(&self.path, &e))?;
        let mut inner = self.mcap.into_inner();
        inner.flush().map_err(|source| RecordingError::Io {
            source,
            path: self.path.clone(),
        })?;
        drop(inner);
        // Byte-stable output: the same session gives the same file.
        if self.owns_file {
            crate::canonical::canonicalize_summary(&self.path)?;
        }
        Ok(self.stats)
    }
}

fn write_error(path: &Path, error: &mcap::McapError) -> RecordingError {
    RecordingError::Write {
        reason: error.to_string(),
        path: path.to_path_buf(),
    }
}
