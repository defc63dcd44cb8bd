//! Read-only memory maps of recordings.

use std::path::{Path, PathBuf};

use crate::RecordingError;

/// A recording mapped into memory: only the pages a reader touches are read from disk.
pub struct MappedFile {
    path: PathBuf,
    map: Option<memmap2::Mmap>,
}

impl MappedFile {
    /// Maps a file, checking that it is a non-empty file that starts like an MCAP file.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io {
            source,
            path: path.to_path_buf(),
        };
        let file = std::fs::File::open(path).map_err(io)?;
        let meta = file.metadata().map_err(io)?;
        if meta.is_dir() {
            // Mapping a folder fails with "No such device", which says nothing.
            return Err(io(std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                "is a folder, not a recording",
            )));
        }
        let len = meta.len();
        if len == 0 {
            return Err(RecordingError::Empty {
                path: path.to_path_buf(),
            });
        }
        // SAFETY: the map is read-only and recordings are append-only files; a file truncated
        // by another process while mapped is outside what deixis supports.
        #[allow(unsafe_code)]
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        let mapped = Self {
            path: path.to_path_buf(),
            map: Some(map),
        };
        if !mapped.bytes().starts_with(mcap::MAGIC) {
            return Err(RecordingError::NotMcap {
                path: path.to_path_buf(),
            });
        }
        Ok(mapped)
    }

    /// The file's bytes.
    pub fn bytes(&self) -> &[u8] {
        self.map.as_deref().unwrap_or(&[])
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the file ends with a footer and the closing magic.
    pub fn is_complete(&self) -> bool {
        let bytes = self.bytes();
        bytes.len() >= 2 * mcap::MAGIC.len() + 29 && bytes.ends_with(mcap::MAGIC)
    }
}
