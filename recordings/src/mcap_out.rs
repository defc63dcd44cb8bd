//! The MCAP records deixis writes, encoded by hand (little-endian, as the MCAP specification
//! lays them out): the writer needs to place chunks it compressed itself and chunks copied
//! whole from another file, which the mcap crate's writer cannot.

use std::collections::BTreeMap;

/// MCAP record opcodes: the mcap crate's.
pub(crate) use mcap::records::op;

/// The file's first and last bytes.
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// A record body under construction.
#[derive(Default)]
pub(crate) struct Body(pub Vec<u8>);

impl Body {
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn str(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    /// A u32-length-prefixed byte string.
    pub fn bytes32(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
        self
    }
    /// A u64-length-prefixed byte string.
    pub fn bytes64(&mut self, b: &[u8]) -> &mut Self {
        self.u64(b.len() as u64);
        self.0.extend_from_slice(b);
        self
    }
    /// A string-to-string map (u32 byte length, then key and value strings, in key order).
    pub fn str_map(&mut self, m: &BTreeMap<String, String>) -> &mut Self {
        let mut inner = Body::default();
        for (k, v) in m {
            inner.str(k).str(v);
        }
        self.bytes32(&inner.0)
    }
    /// A u16-to-u64 map.
    pub fn id_map(&mut self, m: &BTreeMap<u16, u64>) -> &mut Self {
        let mut inner = Body::default();
        for (k, v) in m {
            inner.u16(*k).u64(*v);
        }
        self.bytes32(&inner.0)
    }
}

/// Appends a whole record (opcode, u64 length, body) to `out`.
pub(crate) fn record(out: &mut Vec<u8>, opcode: u8, body: &[u8]) {
    out.push(opcode);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

/// A schema record's body.
pub(crate) fn schema(id: u16, name: &str, encoding: &str, data: &[u8]) -> Vec<u8> {
    let mut b = Body::default();
    b.u16(id).str(name).str(encoding).bytes32(data);
    b.0
}

/// A channel record's body.
pub(crate) fn channel(
    id: u16,
    schema_id: u16,
    topic: &str,
    encoding: &str,
    metadata: &BTreeMap<String, String>,
) -> Vec<u8> {
    let mut b = Body::default();
    b.u16(id)
        .u16(schema_id)
        .str(topic)
        .str(encoding)
        .str_map(metadata);
    b.0
}

/// Appends a message record to a chunk's records.
pub(crate) fn message(
    out: &mut Vec<u8>,
    channel_id: u16,
    sequence: u32,
    log_time: u64,
    publish_time: u64,
    data: &[u8],
) {
    message_header(
        out,
        channel_id,
        sequence,
        log_time,
        publish_time,
        data.len(),
    );
    out.extend_from_slice(data);
}

/// The bytes of a message record before its data.
pub(crate) const MESSAGE_HEADER: usize = 1 + 8 + 2 + 4 + 8 + 8;

/// Appends a message record's header, for `data_len` bytes of data to follow.
pub(crate) fn message_header(
    out: &mut Vec<u8>,
    channel_id: u16,
    sequence: u32,
    log_time: u64,
    publish_time: u64,
    data_len: usize,
) {
    out.push(op::MESSAGE);
    out.extend_from_slice(&((MESSAGE_HEADER - 9 + data_len) as u64).to_le_bytes());
    out.extend_from_slice(&channel_id.to_le_bytes());
    out.extend_from_slice(&sequence.to_le_bytes());
    out.extend_from_slice(&log_time.to_le_bytes());
    out.extend_from_slice(&publish_time.to_le_bytes());
}

/// Fills in the length, sequence and publish time of the message record at the start of
/// `record` (its data is what follows the header).
pub(crate) fn patch_message(record: &mut [u8], sequence: u32, publish_time: u64) {
    let data_len = record.len() - MESSAGE_HEADER;
    record[1..9].copy_from_slice(&((MESSAGE_HEADER - 9 + data_len) as u64).to_le_bytes());
    record[11..15].copy_from_slice(&sequence.to_le_bytes());
    record[23..31].copy_from_slice(&publish_time.to_le_bytes());
}

/// What the summary says of one chunk.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct ChunkEntry {
    pub start_ns: u64,
    pub end_ns: u64,
    pub offset: u64,
    pub length: u64,
    pub message_index_offsets: BTreeMap<u16, u64>,
    pub message_index_length: u64,
    pub compression: String,
    pub compressed_size: u64,
    pub uncompressed_size: u64,
}

impl ChunkEntry {
    pub fn body(&self) -> Vec<u8> {
        let mut b = Body::default();
        b.u64(self.start_ns)
            .u64(self.end_ns)
            .u64(self.offset)
            .u64(self.length)
            .id_map(&self.message_index_offsets)
            .u64(self.message_index_length)
            .str(&self.compression)
            .u64(self.compressed_size)
            .u64(self.uncompressed_size);
        b.0
    }
}

/// A little-endian reader over a record body, for the records copied from an input.
pub(crate) struct Fields<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Fields<'a> {
    pub fn new(b: &'a [u8]) -> Self {
        Self { b, at: 0 }
    }
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }
    pub fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }
    pub fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    pub fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    pub fn str(&mut self) -> Option<&'a str> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?).ok()
    }
    pub fn bytes64(&mut self) -> Option<&'a [u8]> {
        let n = usize::try_from(self.u64()?).ok()?;
        self.take(n)
    }
}

/// Reads a record at `at` in `bytes`: (opcode, body, the offset after it).
pub(crate) fn record_at(bytes: &[u8], at: usize) -> Option<(u8, &[u8], usize)> {
    let opcode = *bytes.get(at)?;
    let len = u64::from_le_bytes(bytes.get(at + 1..at + 9)?.try_into().ok()?);
    let start = at + 9;
    let end = start.checked_add(usize::try_from(len).ok()?)?;
    Some((opcode, bytes.get(start..end)?, end))
}
