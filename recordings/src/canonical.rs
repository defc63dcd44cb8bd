//! Byte-stable summaries. The mcap crate writes the summary section's schema and channel
//! records in hash-map order, which differs from run to run; this puts each group in id order
//! in place (the groups keep their lengths, so no offset moves) and refreshes the summary CRC.

use std::fs::OpenOptions;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use crate::RecordingError;

const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_FOOTER: u8 = 0x02;
const FOOTER_LEN: usize = 1 + 8 + 8 + 8 + 4;

fn bad(path: &Path, reason: &str) -> RecordingError {
    RecordingError::BadSummary {
        reason: reason.into(),
        path: path.to_path_buf(),
    }
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Sorts runs of same-opcode records (schemas, channels) by their leading u16 id.
fn sort_groups(summary: &mut [u8]) -> Option<()> {
    let mut records: Vec<(u8, usize, usize)> = Vec::new();
    let mut at = 0;
    while at < summary.len() {
        if at + 9 > summary.len() {
            return None;
        }
        let len = usize::try_from(u64_at(summary, at + 1)).ok()?;
        let end = at.checked_add(9)?.checked_add(len)?;
        if end > summary.len() {
            return None;
        }
        records.push((summary[at], at, end));
        at = end;
    }
    let mut i = 0;
    while i < records.len() {
        let op = records[i].0;
        let mut j = i;
        while j < records.len() && records[j].0 == op {
            j += 1;
        }
        if (op == OP_SCHEMA || op == OP_CHANNEL) && j - i > 1 {
            let (start, end) = (records[i].1, records[j - 1].2);
            let mut group: Vec<Vec<u8>> = records[i..j]
                .iter()
                .map(|&(_, s, e)| summary[s..e].to_vec())
                .collect();
            group.sort_by_key(|r| u16::from_le_bytes([r[9], r[10]]));
            let sorted: Vec<u8> = group.concat();
            summary[start..end].copy_from_slice(&sorted);
        }
        i = j;
    }
    Some(())
}

/// Puts a finished file's summary in canonical order. A file without a summary is left alone.
pub fn canonicalize_summary(path: &Path) -> Result<(), RecordingError> {
    let io = |source| RecordingError::Io {
        source,
        path: path.to_path_buf(),
    };
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(io)?;
    let size = file.seek(SeekFrom::End(0)).map_err(io)?;
    let tail_len = (FOOTER_LEN + 8) as u64;
    if size < tail_len + 8 {
        return Err(bad(path, "file too short for a footer"));
    }
    let footer_at = size - tail_len;
    let mut footer = [0u8; FOOTER_LEN];
    file.seek(SeekFrom::Start(footer_at)).map_err(io)?;
    file.read_exact(&mut footer).map_err(io)?;
    if footer[0] != OP_FOOTER {
        return Err(bad(path, "no footer record before the closing magic"));
    }
    let summary_start = u64_at(&footer, 9);
    if summary_start == 0 {
        return Ok(());
    }
    if summary_start > footer_at {
        return Err(bad(path, "summary start is past the footer"));
    }
    let mut summary = vec![
        0u8;
        usize::try_from(footer_at - summary_start)
            .map_err(|_| bad(path, "summary too large"))?
    ];
    file.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    file.read_exact(&mut summary).map_err(io)?;
    // The summary offsets at the end of the section describe groups; sort within them only.
    let summary_offset_start = u64_at(&footer, 17);
    let groups_end = if summary_offset_start > summary_start {
        (summary_offset_start - summary_start) as usize
    } else {
        summary.len()
    };
    let groups_end = groups_end.min(summary.len());
    sort_groups(&mut summary[..groups_end])
        .ok_or_else(|| bad(path, "malformed summary records"))?;
    let mut crc = crc32fast::Hasher::new();
    crc.update(&summary);
    crc.update(&footer[..FOOTER_LEN - 4]);
    let crc = crc.finalize();
    file.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    file.write_all(&summary).map_err(io)?;
    // Keep a zero CRC (meaning "not computed") as it was.
    if footer[FOOTER_LEN - 4..] != [0, 0, 0, 0] {
        file.seek(SeekFrom::Start(footer_at + (FOOTER_LEN - 4) as u64))
            .map_err(io)?;
        file.write_all(&crc.to_le_bytes()).map_err(io)?;
    }
    file.sync_data().map_err(io)
}
