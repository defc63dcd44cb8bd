//! Writing a session: channels per key, schemas per kind, time- and size-bounded chunks.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use crate::mcap_out::{self, op, Body, ChunkEntry, Fields, MAGIC};
use crate::{RecordingError, SCHEMA_VERSION_KEY, UNKNOWN_KEY};
use deixis_schemas::EventKind;

/// The MCAP library identifier, pinned so golden files do not change with crate upgrades.
pub const LIBRARY: &str = "deixis-recordings/2";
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
    /// How the camera images' chunks are compressed (the events' are always zstd).
    pub image_compression: ImageCompression,
}

/// How the image lane's chunks are compressed: what `just bench-compression` weighs (CPU per
/// frame against bytes on disk, on rendered and on noisy frames).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ImageCompression {
    /// zstd at the writer's level.
    #[default]
    Zstd,
    /// LZ4 (frame format, as MCAP's `lz4`).
    Lz4,
    /// None: the records as they are.
    None,
}

impl ImageCompression {
    /// Parses `zstd`, `lz4` or `none`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "zstd" => Some(Self::Zstd),
            "lz4" => Some(Self::Lz4),
            "none" => Some(Self::None),
            _ => None,
        }
    }

    /// The chunk's compression as MCAP names it.
    fn mcap_name(self) -> &'static str {
        match self {
            Self::Zstd => "zstd",
            Self::Lz4 => "lz4",
            Self::None => "",
        }
    }
}

impl Default for WriteOptions {
    fn default() -> Self {
        Self {
            chunk_bytes: 4 << 20,
            chunk_max_age_ns: 1_000_000_000,
            zstd_level: 1,
            image_compression: ImageCompression::Zstd,
        }
    }
}

/// Whether a message decoded as its stream's schema.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum ChannelClass {
    /// A valid event of this kind.
    Known(EventKind),
    /// A valid event of a protobuf kind in its JSON form (a camera frame of a recording made
    /// before protobuf frames, replayed or copied as it was): a channel of its own, with the
    /// kind's JSON Schema and `json` encoding. [`SessionWriter::write`] picks it for such a
    /// payload given as `Known`.
    Legacy(EventKind),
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
    /// Of which held camera images.
    pub image_chunks: u64,
    /// Of those, stored uncompressed (`ImageCompression::None`, chosen or set for the chunk by
    /// [`SessionWriter::set_image_compression`]).
    pub image_chunks_uncompressed: u64,
    /// Earliest log time, ns.
    pub start_ns: Option<u64>,
    /// Latest log time, ns.
    pub end_ns: Option<u64>,
}

/// The most [`SessionWriter`] hands the OS in one write, and its buffer for small records (a
/// piece this long goes past the buffer). The benchmarks' bare writer writes in pieces of the
/// same size.
pub const WRITE_PIECE: usize = 256 << 10;

/// The chunk lanes: camera images go in chunks of their own, so a re-run that keeps them can
/// copy their chunks whole (compressed) instead of decompressing and compressing them again.
const EVENTS: usize = 0;
const FRAMES: usize = 1;

/// Which lane a channel's messages go to.
fn lane_of(class: ChannelClass) -> usize {
    match class {
        ChannelClass::Known(kind) | ChannelClass::Legacy(kind) if kind.is_image() => FRAMES,
        _ => EVENTS,
    }
}

/// One open chunk: its records (uncompressed) and message index.
#[derive(Default)]
struct Lane {
    records: Vec<u8>,
    /// CRC of `records`, kept up as each record is added (while it is still in cache).
    crc: crc32fast::Hasher,
    index: BTreeMap<u16, Vec<u8>>,
    start_ns: u64,
    end_ns: u64,
    opened_ns: Option<u64>,
}

/// A chunk of another deixis file, copied into this one as it is (see
/// [`SessionWriter::copy_chunk`]).
#[derive(Clone, Debug)]
pub struct RawChunk<'a> {
    /// The whole chunk record (opcode, length, body).
    pub record: &'a [u8],
    /// The whole message index records that follow it.
    pub message_indexes: &'a [u8],
}

impl<'a> RawChunk<'a> {
    /// The chunk `index` points at in `bytes`, with its message indexes, which this version's
    /// writer puts right after it; `None` if the index points outside the file.
    pub fn at(bytes: &'a [u8], index: &mcap::records::ChunkIndex) -> Option<Self> {
        let start = usize::try_from(index.chunk_start_offset).ok()?;
        let end = start.checked_add(usize::try_from(index.chunk_length).ok()?)?;
        let index_end = end.checked_add(usize::try_from(index.message_index_length).ok()?)?;
        Some(Self {
            record: bytes.get(start..end)?,
            message_indexes: bytes.get(end..index_end)?,
        })
    }
}

/// The largest chunk [`SessionWriter::copy_chunk`] decompresses to check (this crate writes
/// chunks of a few MB).
const MAX_CHECKED_CHUNK: u64 = 1 << 30;

/// Whether a chunk's records decompress to its stated size and CRC (a CRC of 0: not computed).
fn check_chunk(records: &[u8], compression: &str, size: u64, crc: u32) -> Result<(), String> {
    if size > MAX_CHECKED_CHUNK {
        return Err(format!(
            "a chunk of {size} bytes uncompressed is too large to check"
        ));
    }
    let data: std::borrow::Cow<'_, [u8]> = match compression {
        "" => std::borrow::Cow::Borrowed(records),
        "zstd" => std::borrow::Cow::Owned(
            zstd::bulk::decompress(records, size as usize)
                .map_err(|e| format!("the chunk does not decompress: {e}"))?,
        ),
        "lz4" => {
            let mut out = Vec::new();
            std::io::Read::read_to_end(
                &mut std::io::Read::take(
                    lz4::Decoder::new(records)
                        .map_err(|e| format!("the chunk does not decompress: {e}"))?,
                    size + 1,
                ),
                &mut out,
            )
            .map_err(|e| format!("the chunk does not decompress: {e}"))?;
            std::borrow::Cow::Owned(out)
        }
        other => return Err(format!("cannot check a chunk compressed with {other:?}")),
    };
    if data.len() as u64 != size {
        return Err(format!(
            "the chunk holds {} bytes, its header says {size}",
            data.len()
        ));
    }
    if crc != 0 && crc32fast::hash(&data) != crc {
        return Err("the chunk's CRC does not match: it is corrupt".into());
    }
    Ok(())
}

/// What a file's data-section CRC (in its Data End record) says of the bytes before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DataSection {
    /// The CRC is stated and matches: nothing before the summary changed since it was
    /// written.
    Holds,
    /// The CRC is stated and does not match: some byte before the summary changed.
    Broken,
    /// No Data End record where the footer puts it, or one that states no CRC (0).
    Unstated,
}

/// Where the Data End record of `bytes` (a whole MCAP file) is, found from its footer: the
/// data-section CRC covers the bytes before it and is the record's last 4 bytes. `None` when
/// the file does not end in a footer pointing at one.
pub fn data_end_at(bytes: &[u8]) -> Option<usize> {
    const FOOTER_RECORD: usize = 1 + 8 + 8 + 8 + 4;
    let summary_start = usize::try_from(mcap::read::footer(bytes).ok()?.summary_start).ok()?;
    let data_end = match summary_start {
        // No summary: the Data End record comes right before the footer record.
        0 => bytes.len().checked_sub(MAGIC.len() + FOOTER_RECORD)?,
        start => start,
    }
    .checked_sub(DATA_END_RECORD)?;
    let head = bytes.get(data_end..data_end + 9)?;
    (head[0] == op::DATA_END && head[1..] == 4_u64.to_le_bytes()).then_some(data_end)
}

/// A Data End record's length: opcode, length, CRC.
pub const DATA_END_RECORD: usize = 1 + 8 + 4;

/// Checks `bytes` (a whole MCAP file) against its data-section CRC: one pass over the
/// compressed bytes, where checking each chunk decompresses it.
pub fn check_data_section(bytes: &[u8]) -> DataSection {
    let Some(end) = data_end_at(bytes) else {
        return DataSection::Unstated;
    };
    let stated = bytes
        .get(end + 9..end + DATA_END_RECORD)
        .and_then(|b| b.try_into().ok())
        .map_or(0, u32::from_le_bytes);
    if stated == 0 {
        DataSection::Unstated
    } else if crc32fast::hash(&bytes[..end]) == stated {
        DataSection::Holds
    } else {
        DataSection::Broken
    }
}

/// Writes one session to an MCAP file.
pub struct SessionWriter<W: Write + Seek> {
    out: W,
    /// Bytes written so far: the next record's offset.
    pos: u64,
    data_crc: crc32fast::Hasher,
    path: PathBuf,
    options: WriteOptions,
    compressor: zstd::bulk::Compressor<'static>,
    /// The last chunk's compressed bytes (the buffer is reused).
    compressed: Vec<u8>,
    /// Schema ids by name and schema encoding (a camera type has a protobuf schema and, for
    /// frames of older recordings, a JSON one).
    schemas: BTreeMap<(&'static str, &'static str), u16>,
    schema_records: BTreeMap<u16, Vec<u8>>,
    /// Channel ids per topic and class (by topic first, so a lookup allocates nothing).
    channels: BTreeMap<String, Vec<(ChannelClass, u16)>>,
    channel_records: BTreeMap<u16, Vec<u8>>,
    next_channel: u16,
    unknown_seq: BTreeMap<u16, u32>,
    /// Channels declared as they were in another file, with the class that picks their lane.
    as_is: BTreeMap<u16, ChannelClass>,
    lanes: [Lane; 2],
    chunk_index: Vec<ChunkEntry>,
    attachment_index: Vec<Vec<u8>>,
    metadata_index: Vec<Vec<u8>>,
    channel_counts: BTreeMap<u16, u64>,
    stats: WriterStats,
}

impl SessionWriter<BufWriter<File>> {
    /// Creates (or replaces) a session file.
    pub fn create(path: &Path, options: WriteOptions) -> Result<Self, RecordingError> {
        let file = File::create(path).map_err(|source| RecordingError::Io {
            source,
            path: path.to_path_buf(),
        })?;
        Self::new(BufWriter::with_capacity(WRITE_PIECE, file), path, options)
    }

    /// [`finish`](SessionWriter::finish), then the file's bytes are synced to the disk, so a
    /// file renamed into place after this is whole even after a power loss.
    pub fn finish_synced(mut self) -> Result<WriterStats, RecordingError> {
        let stats = self.write_summary()?;
        self.out.get_ref().sync_all().map_err(|e| self.io(e))?;
        Ok(stats)
    }
}

/// Renames a finished file into place and syncs the folder, so the new name survives a
/// power loss (the file's own bytes: [`SessionWriter::finish_synced`]).
pub fn rename_synced(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::rename(from, to)?;
    let folder = match to.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    File::open(folder)?.sync_all()
}

impl<W: Write + Seek> SessionWriter<W> {
    /// Starts a session file on any seekable writer; `path` names it in errors.
    pub fn new(writer: W, path: &Path, options: WriteOptions) -> Result<Self, RecordingError> {
        let level = i32::try_from(options.zstd_level).unwrap_or(i32::MAX);
        // One thread: output bytes must not depend on the machine's core count.
        let compressor =
            zstd::bulk::Compressor::new(level).map_err(|source| RecordingError::Io {
                source,
                path: path.to_path_buf(),
            })?;
        let mut w = Self {
            out: writer,
            pos: 0,
            data_crc: crc32fast::Hasher::new(),
            path: path.to_path_buf(),
            options,
            compressor,
            compressed: Vec::new(),
            schemas: BTreeMap::new(),
            schema_records: BTreeMap::new(),
            channels: BTreeMap::new(),
            channel_records: BTreeMap::new(),
            next_channel: 1,
            unknown_seq: BTreeMap::new(),
            as_is: BTreeMap::new(),
            lanes: [Lane::default(), Lane::default()],
            chunk_index: Vec::new(),
            attachment_index: Vec::new(),
            metadata_index: Vec::new(),
            channel_counts: BTreeMap::new(),
            stats: WriterStats::default(),
        };
        w.emit(MAGIC)?;
        let mut header = Body::default();
        header.str(PROFILE).str(LIBRARY);
        w.emit_record(op::HEADER, &header.0)?;
        Ok(w)
    }

    /// How the image chunks closed from now on are compressed. The recorder stores them as
    /// they are while it is behind (`[record] image_raw_when_behind`), so compression never
    /// holds a camera back; a chunk already open takes the setting in force when it closes.
    pub fn set_image_compression(&mut self, compression: ImageCompression) {
        self.options.image_compression = compression;
    }

    /// Counts so far.
    pub fn stats(&self) -> &WriterStats {
        &self.stats
    }

    fn io(&self, source: std::io::Error) -> RecordingError {
        RecordingError::Io {
            source,
            path: self.path.clone(),
        }
    }

    /// Writes bytes of the data section, in pieces of at most [`WRITE_PIECE`]: each piece's CRC
    /// pulls it into this core's cache and the write copies it from there. On this kernel a
    /// write's length also sets the size of the page-cache folios it fills: one write of a
    /// 4 MiB chunk took 2 to 5 times the system time of the same bytes in 256 KiB writes
    /// (`dd bs=4M` against `bs=256K` here), and the recorder's writer spent 7 times the bare
    /// writer's time in the kernel's copy for the same frames.
    fn emit(&mut self, bytes: &[u8]) -> Result<(), RecordingError> {
        for piece in bytes.chunks(WRITE_PIECE) {
            self.data_crc.update(piece);
            self.out.write_all(piece).map_err(|e| self.io(e))?;
        }
        self.pos += bytes.len() as u64;
        Ok(())
    }

    fn emit_record(&mut self, opcode: u8, body: &[u8]) -> Result<u64, RecordingError> {
        self.emit_record_parts(opcode, &[body])
    }

    /// A record whose body is `parts` one after the other; returns its offset.
    fn emit_record_parts(&mut self, opcode: u8, parts: &[&[u8]]) -> Result<u64, RecordingError> {
        self.emit_record_parts_then(opcode, parts, None)
    }

    /// [`emit_record_parts`](Self::emit_record_parts), then `tail`, whose CRC is already known
    /// (an uncompressed chunk's records: the chunk's own CRC), so it is not read a second time
    /// for the data section's.
    fn emit_record_parts_then(
        &mut self,
        opcode: u8,
        parts: &[&[u8]],
        tail: Option<(&[u8], &crc32fast::Hasher)>,
    ) -> Result<u64, RecordingError> {
        let at = self.pos;
        let mut head = [0u8; 9];
        head[0] = opcode;
        let len: usize =
            parts.iter().map(|p| p.len()).sum::<usize>() + tail.map_or(0, |(t, _)| t.len());
        head[1..].copy_from_slice(&(len as u64).to_le_bytes());
        self.emit(&head)?;
        for part in parts {
            self.emit(part)?;
        }
        if let Some((bytes, crc)) = tail {
            for piece in bytes.chunks(WRITE_PIECE) {
                self.out.write_all(piece).map_err(|e| self.io(e))?;
            }
            self.data_crc.combine(crc);
            self.pos += bytes.len() as u64;
        }
        Ok(at)
    }

    fn new_channel(
        &mut self,
        id: u16,
        topic: &str,
        class: ChannelClass,
    ) -> Result<u16, RecordingError> {
        let mut metadata = BTreeMap::new();
        let (schema_id, encoding) = match class {
            ChannelClass::Known(kind) | ChannelClass::Legacy(kind) => {
                let name = kind.schema_name();
                // The kind's own schema and encoding; a frame in its older JSON form, its JSON
                // Schema (new channels are rare: the schema is made each time).
                let ((schema_encoding, data), message_encoding) =
                    if matches!(class, ChannelClass::Legacy(_)) {
                        let json = serde_json::to_vec(&kind.json_schema()).unwrap_or_default();
                        (("jsonschema", json), "json")
                    } else {
                        (kind.schema_record(), kind.message_encoding())
                    };
                let schema_id = if let Some(id) = self.schemas.get(&(name, schema_encoding)) {
                    *id
                } else {
                    // The first free id (1, 2, ... when every schema is a known kind's).
                    let id = (1..=u16::MAX)
                        .find(|id| !self.schema_records.contains_key(id))
                        .unwrap_or(u16::MAX);
                    let body = mcap_out::schema(id, name, schema_encoding, &data);
                    self.emit_record(op::SCHEMA, &body)?;
                    self.schema_records.insert(id, body);
                    self.schemas.insert((name, schema_encoding), id);
                    id
                };
                metadata.insert(
                    SCHEMA_VERSION_KEY.to_string(),
                    deixis_schemas::SCHEMA_VERSION.to_string(),
                );
                (schema_id, message_encoding)
            }
            ChannelClass::Unknown => {
                metadata.insert(UNKNOWN_KEY.to_string(), "true".to_string());
                (0, "application/octet-stream")
            }
        };
        let body = mcap_out::channel(id, schema_id, topic, encoding, &metadata);
        self.emit_record(op::CHANNEL, &body)?;
        self.channel_records.insert(id, body);
        self.next_channel = self.next_channel.max(id.saturating_add(1));
        self.channels
            .entry(topic.to_string())
            .or_default()
            .push((class, id));
        Ok(id)
    }

    /// The id of a declared channel.
    fn declared(&self, topic: &str, class: ChannelClass) -> Option<u16> {
        self.channels
            .get(topic)
            .and_then(|ids| ids.iter().find(|(c, _)| *c == class))
            .map(|(_, id)| *id)
    }

    fn channel(&mut self, topic: &str, class: ChannelClass) -> Result<u16, RecordingError> {
        if let Some(id) = self.declared(topic, class) {
            return Ok(id);
        }
        let id = self.next_channel;
        if id == u16::MAX {
            return Err(RecordingError::Write {
                reason: "more than 65534 channels".into(),
                path: self.path.clone(),
            });
        }
        self.new_channel(id, topic, class)
    }

    /// Declares a channel with the id another file gave it, so that file's chunks of it can
    /// be copied here ([`copy_chunk`](Self::copy_chunk)). Call before writing anything else;
    /// refused if the id is taken.
    pub fn channel_with_id(
        &mut self,
        id: u16,
        topic: &str,
        class: ChannelClass,
    ) -> Result<(), RecordingError> {
        if id == 0 || self.channel_records.contains_key(&id) {
            return Err(RecordingError::Write {
                reason: format!("channel id {id} for {topic} is taken"),
                path: self.path.clone(),
            });
        }
        self.new_channel(id, topic, class).map(|_| ())
    }

    /// Declares a schema of another file as it is, under its id (`recover`: a file of any
    /// origin, not only deixis's event kinds). Refused if the id is 0 or taken.
    pub fn schema_as_is(
        &mut self,
        id: u16,
        name: &str,
        encoding: &str,
        data: &[u8],
    ) -> Result<(), RecordingError> {
        if id == 0 || self.schema_records.contains_key(&id) {
            return Err(RecordingError::Write {
                reason: format!("schema id {id} ({name}) is taken"),
                path: self.path.clone(),
            });
        }
        let body = mcap_out::schema(id, name, encoding, data);
        self.emit_record(op::SCHEMA, &body)?;
        self.schema_records.insert(id, body);
        Ok(())
    }

    /// Declares a channel of another file as it is, under its id, with its schema (declared
    /// first with [`schema_as_is`](Self::schema_as_is), or 0), encoding and metadata; its
    /// messages go in with [`write_as_is`](Self::write_as_is). A deixis camera stream's
    /// channel goes to the image lane, as [`write`](Self::write) would put it.
    pub fn channel_as_is(
        &mut self,
        id: u16,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<(), RecordingError> {
        if id == 0 || self.channel_records.contains_key(&id) {
            return Err(RecordingError::Write {
                reason: format!("channel id {id} for {topic} is taken"),
                path: self.path.clone(),
            });
        }
        if schema_id != 0 && !self.schema_records.contains_key(&schema_id) {
            return Err(RecordingError::Write {
                reason: format!(
                    "channel {id} ({topic}) names schema {schema_id}, which is not declared"
                ),
                path: self.path.clone(),
            });
        }
        let class = if metadata.contains_key(UNKNOWN_KEY) {
            ChannelClass::Unknown
        } else {
            deixis_schemas::Key::stream_of(topic)
                .and_then(EventKind::of_stream)
                // A camera frame of a recording made before protobuf frames is JSON.
                .filter(|kind| {
                    message_encoding == kind.message_encoding() || message_encoding == "json"
                })
                .map_or(ChannelClass::Unknown, ChannelClass::Known)
        };
        let body = mcap_out::channel(id, schema_id, topic, message_encoding, metadata);
        self.emit_record(op::CHANNEL, &body)?;
        self.channel_records.insert(id, body);
        self.next_channel = self.next_channel.max(id.saturating_add(1));
        self.as_is.insert(id, class);
        Ok(())
    }

    /// Writes one message of a channel declared with [`channel_as_is`](Self::channel_as_is),
    /// its sequence and times as they were.
    pub fn write_as_is(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time_ns: u64,
        publish_time_ns: u64,
        payload: &[u8],
    ) -> Result<(), RecordingError> {
        let Some(&class) = self.as_is.get(&channel_id) else {
            return Err(RecordingError::Write {
                reason: format!("channel {channel_id} is not declared"),
                path: self.path.clone(),
            });
        };
        self.append(
            class,
            channel_id,
            sequence,
            log_time_ns,
            publish_time_ns,
            payload,
        )
    }

    /// Appends a message record of a declared channel to its lane's chunk.
    fn append(
        &mut self,
        class: ChannelClass,
        channel_id: u16,
        sequence: u32,
        log_time_ns: u64,
        publish_time_ns: u64,
        payload: &[u8],
    ) -> Result<(), RecordingError> {
        let which = lane_of(class);
        let lane = &mut self.lanes[which];
        let offset = lane.records.len();
        mcap_out::message(
            &mut lane.records,
            channel_id,
            sequence,
            log_time_ns,
            publish_time_ns,
            payload,
        );
        self.added(which, channel_id, offset, log_time_ns, class)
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
        let class = match class {
            ChannelClass::Known(kind) if kind.is_protobuf() && payload.first() == Some(&b'{') => {
                ChannelClass::Legacy(kind)
            }
            class => class,
        };
        let channel_id = self.channel(topic, class)?;
        let sequence = if class == ChannelClass::Unknown {
            let next = self.unknown_seq.entry(channel_id).or_insert(0);
            *next = next.wrapping_add(1);
            *next - 1
        } else {
            seq as u32
        };
        self.append(
            class,
            channel_id,
            sequence,
            log_time_ns,
            publish_time_ns,
            payload,
        )
    }

    /// Writes one message of a known kind, checked as its payload is copied into the chunk:
    /// `fill` appends the payload to the buffer it is given and returns its (publish time,
    /// sequence) when it is valid. An invalid one goes to the topic's unknown channel instead,
    /// with its log time as publish time, and `fill`'s error is returned.
    pub fn write_checked<E>(
        &mut self,
        topic: &str,
        kind: EventKind,
        log_time_ns: u64,
        fill: impl FnOnce(&mut Vec<u8>) -> Result<(u64, u64), E>,
    ) -> Result<Result<(), E>, RecordingError> {
        let class = ChannelClass::Known(kind);
        let Some(channel_id) = self.declared(topic, class) else {
            // A channel's first message is checked apart, so an invalid one declares no
            // channel of the kind.
            let mut payload = Vec::new();
            return match fill(&mut payload) {
                Ok((publish_ns, seq)) => self
                    .write(topic, class, &payload, log_time_ns, publish_ns, seq)
                    .map(Ok),
                Err(e) => self
                    .write_unknown(topic, &payload, log_time_ns)
                    .map(|()| Err(e)),
            };
        };
        let which = lane_of(class);
        let lane = &mut self.lanes[which];
        let offset = lane.records.len();
        mcap_out::message_header(&mut lane.records, channel_id, 0, log_time_ns, 0, 0);
        match fill(&mut lane.records) {
            Ok((publish_ns, seq))
                if kind.is_protobuf()
                    && lane.records.get(offset + mcap_out::MESSAGE_HEADER) == Some(&b'{') =>
            {
                // A frame in its JSON form (a publisher older than protobuf frames) goes to
                // the JSON channel of its kind.
                let payload = lane.records.split_off(offset + mcap_out::MESSAGE_HEADER);
                lane.records.truncate(offset);
                self.write(topic, class, &payload, log_time_ns, publish_ns, seq)
                    .map(Ok)
            }
            Ok((publish_ns, seq)) => {
                mcap_out::patch_message(&mut lane.records[offset..], seq as u32, publish_ns);
                self.added(which, channel_id, offset, log_time_ns, class)
                    .map(Ok)
            }
            Err(e) => {
                let payload = lane.records.split_off(offset + mcap_out::MESSAGE_HEADER);
                lane.records.truncate(offset);
                self.write_unknown(topic, &payload, log_time_ns)?;
                Ok(Err(e))
            }
        }
    }

    /// A payload that is not a valid event, on its topic's unknown channel (publish time: its
    /// log time).
    pub fn write_unknown(
        &mut self,
        topic: &str,
        payload: &[u8],
        log_time_ns: u64,
    ) -> Result<(), RecordingError> {
        self.write(
            topic,
            ChannelClass::Unknown,
            payload,
            log_time_ns,
            log_time_ns,
            0,
        )
    }

    /// The bookkeeping after a message record was appended to a lane at `offset`.
    fn added(
        &mut self,
        which: usize,
        channel_id: u16,
        offset: usize,
        log_time_ns: u64,
        class: ChannelClass,
    ) -> Result<(), RecordingError> {
        let lane = &mut self.lanes[which];
        let record = &lane.records[offset..];
        lane.crc.update(record);
        let payload_len = (record.len() - mcap_out::MESSAGE_HEADER) as u64;
        let entry = lane.index.entry(channel_id).or_default();
        entry.extend_from_slice(&log_time_ns.to_le_bytes());
        entry.extend_from_slice(&(offset as u64).to_le_bytes());
        let opened = *lane.opened_ns.get_or_insert(log_time_ns);
        if offset == 0 {
            lane.start_ns = log_time_ns;
            lane.end_ns = log_time_ns;
        } else {
            lane.start_ns = lane.start_ns.min(log_time_ns);
            lane.end_ns = lane.end_ns.max(log_time_ns);
        }
        let full = lane.records.len() as u64 >= self.options.chunk_bytes
            || log_time_ns.saturating_sub(opened) >= self.options.chunk_max_age_ns;
        *self.channel_counts.entry(channel_id).or_insert(0) += 1;
        self.count(1, payload_len, log_time_ns, log_time_ns);
        self.stats.unknown += u64::from(class == ChannelClass::Unknown);
        if full {
            self.close_lane(which)?;
        }
        Ok(())
    }

    fn count(&mut self, messages: u64, bytes: u64, start_ns: u64, end_ns: u64) {
        self.stats.messages += messages;
        self.stats.payload_bytes += bytes;
        self.stats.start_ns = Some(self.stats.start_ns.map_or(start_ns, |s| s.min(start_ns)));
        self.stats.end_ns = Some(self.stats.end_ns.map_or(end_ns, |e| e.max(end_ns)));
    }

    /// Closes each open chunk that is older than the bound at `now_ns`; call when idle.
    pub fn tick(&mut self, now_ns: u64) -> Result<(), RecordingError> {
        for which in [EVENTS, FRAMES] {
            if self.lanes[which]
                .opened_ns
                .is_some_and(|o| now_ns.saturating_sub(o) >= self.options.chunk_max_age_ns)
            {
                self.close_lane(which)?;
            }
        }
        Ok(())
    }

    /// Closes the open chunks and hands their bytes to the OS.
    pub fn close_chunk(&mut self) -> Result<(), RecordingError> {
        self.close_lane(EVENTS)?;
        self.close_lane(FRAMES)
    }

    fn close_lane(&mut self, which: usize) -> Result<(), RecordingError> {
        if self.lanes[which].opened_ns.is_none() {
            return Ok(());
        }
        let lane = std::mem::take(&mut self.lanes[which]);
        // Into a buffer kept from chunk to chunk, written as it is after the chunk's header
        // (no fresh pages, no copy into the record body).
        let mut compressed = std::mem::take(&mut self.compressed);
        compressed.clear();
        let compression = if which == FRAMES {
            self.options.image_compression
        } else {
            ImageCompression::Zstd
        };
        match compression {
            ImageCompression::Zstd => {
                compressed.reserve(zstd::zstd_safe::compress_bound(lane.records.len()));
                self.compressor
                    .compress_to_buffer(&lane.records, &mut compressed)
                    .map_err(|e| self.io(e))?;
            }
            ImageCompression::Lz4 => {
                let mut encoder = lz4::EncoderBuilder::new()
                    .level(1)
                    .build(std::mem::take(&mut compressed))
                    .map_err(|e| self.io(e))?;
                encoder.write_all(&lane.records).map_err(|e| self.io(e))?;
                let (out, result) = encoder.finish();
                result.map_err(|e| self.io(e))?;
                compressed = out;
            }
            ImageCompression::None => {}
        }
        let body: &[u8] = if compression == ImageCompression::None {
            &lane.records
        } else {
            &compressed
        };
        let records_crc = lane.crc.clone();
        let mut head = Body::default();
        head.u64(lane.start_ns)
            .u64(lane.end_ns)
            .u64(lane.records.len() as u64)
            .u32(lane.crc.finalize())
            .str(compression.mcap_name())
            .u64(body.len() as u64);
        let compressed_size = body.len() as u64;
        let offset = if compression == ImageCompression::None {
            self.emit_record_parts_then(op::CHUNK, &[&head.0], Some((body, &records_crc)))?
        } else {
            self.emit_record_parts(op::CHUNK, &[&head.0, body])?
        };
        let length = self.pos - offset;
        let mut message_index_offsets = BTreeMap::new();
        let index_start = self.pos;
        for (channel, entries) in &lane.index {
            let mut b = Body::default();
            b.u16(*channel).bytes32(entries);
            message_index_offsets.insert(*channel, self.emit_record(op::MESSAGE_INDEX, &b.0)?);
        }
        self.chunk_index.push(ChunkEntry {
            start_ns: lane.start_ns,
            end_ns: lane.end_ns,
            offset,
            length,
            message_index_offsets,
            message_index_length: self.pos - index_start,
            compression: compression.mcap_name().into(),
            compressed_size,
            uncompressed_size: lane.records.len() as u64,
        });
        self.stats.chunks += 1;
        if which == FRAMES {
            self.stats.image_chunks += 1;
            self.stats.image_chunks_uncompressed +=
                u64::from(compression == ImageCompression::None);
        }
        self.out.flush().map_err(|e| self.io(e))?;
        self.compressed = compressed;
        // Keep the lane's buffers for the next chunk.
        let mut records = lane.records;
        records.clear();
        self.lanes[which].records = records;
        Ok(())
    }

    /// Copies a chunk of another deixis file whole, with its message indexes: every message
    /// in it must be on a channel declared here with [`channel_with_id`](Self::channel_with_id)
    /// under the same id. Refused (nothing written) if the records are malformed or name an
    /// undeclared channel.
    pub fn copy_chunk(&mut self, raw: &RawChunk<'_>) -> Result<(), RecordingError> {
        self.copy_chunk_from(raw, false)
    }

    /// [`copy_chunk`](Self::copy_chunk) from a file whose data-section CRC
    /// [holds](DataSection::Holds): its records are not decompressed again to be checked
    /// (the CRC covers every byte of the chunk as it was written); their framing and message
    /// indexes still are.
    pub fn copy_chunk_of_checked_file(&mut self, raw: &RawChunk<'_>) -> Result<(), RecordingError> {
        self.copy_chunk_from(raw, true)
    }

    fn copy_chunk_from(
        &mut self,
        raw: &RawChunk<'_>,
        file_checked: bool,
    ) -> Result<(), RecordingError> {
        let bad = |reason: String| RecordingError::Write {
            reason: format!("copying a chunk: {reason}"),
            path: self.path.clone(),
        };
        let (opcode, body, end) = mcap_out::record_at(raw.record, 0)
            .ok_or_else(|| bad("the chunk record is cut".into()))?;
        if opcode != op::CHUNK || end != raw.record.len() {
            return Err(bad("not one chunk record".into()));
        }
        let mut f = Fields::new(body);
        let (Some(start_ns), Some(end_ns), Some(uncompressed_size), Some(crc)) =
            (f.u64(), f.u64(), f.u64(), f.u32())
        else {
            return Err(bad("the chunk header is cut".into()));
        };
        let compression = f
            .str()
            .ok_or_else(|| bad("the chunk's compression is cut".into()))?
            .to_string();
        let records = f
            .bytes64()
            .ok_or_else(|| bad("the chunk's records are cut".into()))?;
        let compressed_size = records.len() as u64;
        // Checked before it is copied: a corrupt chunk is not passed on as a good one.
        if !file_checked {
            check_chunk(records, &compression, uncompressed_size, crc).map_err(bad)?;
        }
        // The message indexes: which channels, how many messages.
        let mut indexes = Vec::new();
        let mut at = 0;
        while at < raw.message_indexes.len() {
            let (opcode, body, next) = mcap_out::record_at(raw.message_indexes, at)
                .ok_or_else(|| bad("a message index is cut".into()))?;
            if opcode != op::MESSAGE_INDEX {
                return Err(bad(format!(
                    "record 0x{opcode:02x} among the message indexes"
                )));
            }
            let mut f = Fields::new(body);
            let channel = f
                .u16()
                .ok_or_else(|| bad("a message index is cut".into()))?;
            let entries = f
                .u32()
                .ok_or_else(|| bad("a message index is cut".into()))?;
            if !self.channel_records.contains_key(&channel) {
                return Err(bad(format!("channel {channel} is not declared")));
            }
            indexes.push((
                channel,
                u64::from(entries) / 16,
                &raw.message_indexes[at..next],
            ));
            at = next;
        }
        let offset = self.pos;
        self.emit(raw.record)?;
        let mut message_index_offsets = BTreeMap::new();
        let mut messages = 0;
        for (channel, n, record) in indexes {
            message_index_offsets.insert(channel, self.pos);
            self.emit(record)?;
            *self.channel_counts.entry(channel).or_insert(0) += n;
            messages += n;
        }
        self.chunk_index.push(ChunkEntry {
            start_ns,
            end_ns,
            offset,
            length: raw.record.len() as u64,
            message_index_offsets,
            message_index_length: raw.message_indexes.len() as u64,
            compression,
            compressed_size,
            uncompressed_size,
        });
        // A deixis chunk holds message records only: 31 bytes of record around each payload.
        let payload = uncompressed_size.saturating_sub(31 * messages);
        self.count(messages, payload, start_ns, end_ns);
        self.stats.chunks += 1;
        Ok(())
    }

    /// Writes a metadata record.
    pub fn metadata(
        &mut self,
        name: &str,
        values: &BTreeMap<String, String>,
    ) -> Result<(), RecordingError> {
        let mut body = Body::default();
        body.str(name).str_map(values);
        let offset = self.emit_record(op::METADATA, &body.0)?;
        let mut index = Body::default();
        index.u64(offset).u64(self.pos - offset).str(name);
        self.metadata_index.push(index.0);
        Ok(())
    }

    /// Writes an attachment (calibration, prompts, configuration), created when it is logged.
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
        log_time_ns: u64,
    ) -> Result<(), RecordingError> {
        self.attach_created(name, media_type, data, log_time_ns, log_time_ns)
    }

    /// Writes an attachment with its own creation time (`recover` keeps another file's).
    pub fn attach_created(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
        log_time_ns: u64,
        create_time_ns: u64,
    ) -> Result<(), RecordingError> {
        let mut body = Body::default();
        body.u64(log_time_ns)
            .u64(create_time_ns)
            .str(name)
            .str(media_type)
            .bytes64(data);
        let crc = crc32fast::hash(&body.0);
        body.u32(crc);
        let offset = self.emit_record(op::ATTACHMENT, &body.0)?;
        let mut index = Body::default();
        index
            .u64(offset)
            .u64(self.pos - offset)
            .u64(log_time_ns)
            .u64(create_time_ns)
            .u64(data.len() as u64)
            .str(name)
            .str(media_type);
        self.attachment_index.push(index.0);
        Ok(())
    }

    /// Writes the summary and footer; the file is complete after this.
    pub fn finish(mut self) -> Result<WriterStats, RecordingError> {
        self.write_summary()
    }

    /// The summary, footer and closing magic; then flushed.
    fn write_summary(&mut self) -> Result<WriterStats, RecordingError> {
        self.close_chunk()?;
        let crc = std::mem::take(&mut self.data_crc).finalize();
        let mut data_end = Body::default();
        data_end.u32(crc);
        self.emit_record(op::DATA_END, &data_end.0)?;
        // The summary, each group in a fixed order (ids; chunks in file order).
        let summary_start = self.pos;
        let mut summary = Vec::new();
        let mut groups: Vec<(u8, u64, u64)> = Vec::new();
        let mut group =
            |summary: &mut Vec<u8>, opcode: u8, bodies: &mut dyn Iterator<Item = Vec<u8>>| {
                let start = summary.len();
                for b in bodies {
                    mcap_out::record(summary, opcode, &b);
                }
                if summary.len() > start {
                    groups.push((
                        opcode,
                        summary_start + start as u64,
                        (summary.len() - start) as u64,
                    ));
                }
            };
        group(
            &mut summary,
            op::SCHEMA,
            &mut self.schema_records.values().cloned(),
        );
        group(
            &mut summary,
            op::CHANNEL,
            &mut self.channel_records.values().cloned(),
        );
        let mut statistics = Body::default();
        statistics
            .u64(self.stats.messages)
            .u16(self.schema_records.len() as u16)
            .u32(self.channel_records.len() as u32)
            .u32(self.attachment_index.len() as u32)
            .u32(self.metadata_index.len() as u32)
            .u32(self.chunk_index.len() as u32)
            .u64(self.stats.start_ns.unwrap_or(0))
            .u64(self.stats.end_ns.unwrap_or(0))
            .id_map(&self.channel_counts);
        group(
            &mut summary,
            op::STATISTICS,
            &mut std::iter::once(statistics.0),
        );
        group(
            &mut summary,
            op::CHUNK_INDEX,
            &mut self.chunk_index.iter().map(ChunkEntry::body),
        );
        group(
            &mut summary,
            op::ATTACHMENT_INDEX,
            &mut self.attachment_index.iter().cloned(),
        );
        group(
            &mut summary,
            op::METADATA_INDEX,
            &mut self.metadata_index.iter().cloned(),
        );
        let summary_offset_start = summary_start + summary.len() as u64;
        for (opcode, start, length) in groups {
            let mut b = Body::default();
            b.u8(opcode).u64(start).u64(length);
            mcap_out::record(&mut summary, op::SUMMARY_OFFSET, &b.0);
        }
        let mut footer = vec![op::FOOTER];
        footer.extend_from_slice(&20_u64.to_le_bytes());
        footer.extend_from_slice(&summary_start.to_le_bytes());
        footer.extend_from_slice(&summary_offset_start.to_le_bytes());
        let mut hasher = crc32fast::Hasher::new();
        hasher.update(&summary);
        hasher.update(&footer);
        footer.extend_from_slice(&hasher.finalize().to_le_bytes());
        summary.extend_from_slice(&footer);
        summary.extend_from_slice(MAGIC);
        self.out.write_all(&summary).map_err(|e| self.io(e))?;
        self.out.flush().map_err(|e| self.io(e))?;
        Ok(self.stats.clone())
    }
}
