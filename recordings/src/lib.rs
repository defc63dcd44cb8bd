//! The deixis session file format: one MCAP file per session.
//!
//! A channel per key expression with its JSON Schema, zstd chunks bounded by size and by time
//! (so a crash loses at most a bounded stretch), metadata records for the session and the
//! recorder's counts, attachments for calibration and prompts, and a pinned library id so
//! golden files stay byte-stable. Readers work on a memory map: [`info`] reads only the
//! summary when there is one; [`recover`] rebuilds an indexed file from a truncated one.

mod error;
mod info;
mod map;
mod mcap_out;
mod recover;
pub mod ros;
mod session_meta;
mod writer;

pub use error::RecordingError;
pub use info::{info, AttachmentInfo, ChannelInfo, FileInfo};
pub use map::MappedFile;
pub use recover::{recover, RecoverReport};
pub use session_meta::SessionMeta;
pub use writer::{
    check_data_section, data_end_at, rename_synced, ChannelClass, DataSection, ImageCompression,
    RawChunk, SessionWriter, WriteOptions, WriterStats, DATA_END_RECORD, LIBRARY, PROFILE,
    WRITE_PIECE,
};

/// Metadata record written when a session starts: study, session, participant, versions.
pub const SESSION_METADATA: &str = "deixis.session";
/// Metadata record written at close: message, unknown and gap counts.
pub const RECORDER_METADATA: &str = "deixis.recorder";
/// Metadata record written by `recover`.
pub const RECOVER_METADATA: &str = "deixis.recover";
/// Channel metadata key marking messages that did not decode as their stream's schema.
pub const UNKNOWN_KEY: &str = "deixis.unknown";
/// Channel metadata key holding the schema version.
pub const SCHEMA_VERSION_KEY: &str = "deixis.schema_version";
/// The attachment holding a session's calibration message (a `calibration` stream's payload:
/// every camera's intrinsics and pose), for readers that look for it without the stream.
pub const CALIBRATION_ATTACHMENT: &str = "calibration.json";
