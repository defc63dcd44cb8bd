//! Errors of the recording library.

use std::path::PathBuf;

/// A recording that cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be opened, created or written.
    #[error("{path}: {source}")]
    Io {
        /// The OS error.
        source: std::io::Error,
        /// The file.
        path: PathBuf,
    },
    /// The file is empty.
    #[error("{path}: empty file, not an MCAP recording")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file does not start with MCAP's magic bytes.
    #[error("{path}: not an MCAP file (bad magic bytes)")]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file ends without footer and magic: a crash or a copy cut short.
    #[error("{path}: truncated (no footer at the end of {bytes} bytes); rebuild it with `deixis recover {path} --out FIXED.mcap`")]
    Truncated {
        /// File size.
        bytes: u64,
        /// The file.
        path: PathBuf,
    },
    /// The summary section cannot be parsed.
    #[error("{path}: damaged summary section ({reason}); rebuild it with `deixis recover {path} --out FIXED.mcap`")]
    BadSummary {
        /// What the MCAP reader said.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// A record in the data section cannot be parsed.
    #[error("{path}: damaged record at byte {offset} ({reason})")]
    BadRecord {
        /// What the MCAP reader said.
        reason: String,
        /// Offset, as far as known.
        offset: u64,
        /// The file.
        path: PathBuf,
    },
    /// Nothing at all could be saved.
    #[error("{path}: nothing recoverable ({reason})")]
    Unrecoverable {
        /// Why.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// The MCAP writer failed.
    #[error("{path}: cannot write MCAP ({reason})")]
    Write {
        /// What the MCAP writer said.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// The recording uses a newer schema version than this build knows.
    #[error("{path}: channel `{topic}` uses schema version {found}, newer than this deixis ({supported}); upgrade deixis")]
    NewerSchema {
        /// Channel topic.
        topic: String,
        /// Version in the file.
        found: u32,
        /// Version this build supports.
        supported: u32,
        /// The file.
        path: PathBuf,
    },
}
