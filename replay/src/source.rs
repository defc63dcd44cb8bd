//! A recorded session's messages in time order, for the re-run. deixis files keep camera
//! images in chunks of their own (a lane), so the file order is not time order: the two lanes
//! are merged by log time. When nothing that runs anew needs the images, their chunks are not
//! read at all but handed over whole, to be copied into the output compressed as they are.

use std::collections::BTreeSet;

use deixis_recordings::{ChannelClass, RawChunk};
use deixis_schemas::EventKind;
use mcap::records::ChunkIndex;
use mcap::{Message, Summary};

/// The next thing the re-run sees.
pub enum Item<'a> {
    /// A message (in log-time order).
    Message(Message<'a>),
    /// A chunk of camera images to copy whole: every message in it ends before the next
    /// message yielded.
    Copy(RawChunk<'a>),
}

/// A channel to declare in the output with its input id: (id, topic, class).
pub type Declared = (u16, String, ChannelClass);

type Messages<'a> = Box<dyn Iterator<Item = mcap::McapResult<Message<'a>>> + 'a>;

/// One lane: its chunks in file order, read one at a time.
struct Lane<'a> {
    bytes: &'a [u8],
    summary: &'a Summary,
    chunks: std::vec::IntoIter<&'a ChunkIndex>,
    current: Option<Messages<'a>>,
    peeked: Option<Message<'a>>,
}

impl<'a> Lane<'a> {
    fn peek(&mut self) -> Result<Option<&Message<'a>>, String> {
        while self.peeked.is_none() {
            if let Some(m) = self.current.as_mut().and_then(Iterator::next) {
                self.peeked = Some(m.map_err(|e| e.to_string())?);
                break;
            }
            let Some(chunk) = self.chunks.next() else {
                return Ok(None);
            };
            self.current = Some(Box::new(
                self.summary
                    .stream_chunk(self.bytes, chunk)
                    .map_err(|e| e.to_string())?,
            ));
        }
        Ok(self.peeked.as_ref())
    }
}

/// The ordered messages of a session file with a chunk index.
pub struct Source<'a> {
    events: Lane<'a>,
    frames: Lane<'a>,
    /// Image chunks to copy rather than read, in file (and time) order.
    copies: std::collections::VecDeque<(RawChunk<'a>, u64)>,
}

/// Whether a channel's messages are camera images (the writer's image lane).
fn is_image(topic: &str, metadata: &std::collections::BTreeMap<String, String>) -> bool {
    !metadata.contains_key(deixis_recordings::UNKNOWN_KEY)
        && crate::rerun::stream_of(topic)
            .and_then(EventKind::of_stream)
            .is_some_and(EventKind::is_image)
}

impl<'a> Source<'a> {
    /// `None` when the file has no usable chunk index (then read it in file order). With
    /// `copy_images`, image-only chunks of a file this version wrote are handed over whole.
    pub fn new(
        bytes: &'a [u8],
        summary: &'a Summary,
        copy_images: bool,
    ) -> Option<(Self, Vec<Declared>)> {
        if summary.chunk_indexes.is_empty()
            || summary
                .chunk_indexes
                .iter()
                .any(|c| c.message_index_offsets.is_empty())
        {
            return None;
        }
        let images: BTreeSet<u16> = summary
            .channels
            .values()
            .filter(|c| is_image(&c.topic, &c.metadata))
            .map(|c| c.id)
            .collect();
        let mut chunks: Vec<&ChunkIndex> = summary.chunk_indexes.iter().collect();
        chunks.sort_by_key(|c| c.chunk_start_offset);
        let (image_chunks, event_chunks): (Vec<_>, Vec<_>) = chunks
            .into_iter()
            .partition(|c| c.message_index_offsets.keys().all(|id| images.contains(id)));
        let mut copies = std::collections::VecDeque::new();
        let mut declared = Vec::new();
        let frames = if copy_images {
            for c in &image_chunks {
                copies.push_back((RawChunk::at(bytes, c)?, c.message_end_time));
            }
            for c in summary.channels.values().filter(|c| images.contains(&c.id)) {
                let class = crate::rerun::stream_of(&c.topic)
                    .and_then(EventKind::of_stream)
                    .map_or(ChannelClass::Unknown, |kind| {
                        // Copied whole: a recording's JSON frames stay on a JSON channel.
                        if kind.is_protobuf() && c.message_encoding == "json" {
                            ChannelClass::Legacy(kind)
                        } else {
                            ChannelClass::Known(kind)
                        }
                    });
                declared.push((c.id, c.topic.clone(), class));
            }
            // The summary's channels are a hash map: declare them in id order.
            declared.sort_by_key(|d| d.0);
            Vec::new()
        } else {
            image_chunks
        };
        let lane = |chunks: Vec<&'a ChunkIndex>| Lane {
            bytes,
            summary,
            chunks: chunks.into_iter(),
            current: None,
            peeked: None,
        };
        Some((
            Self {
                events: lane(event_chunks),
                frames: lane(frames),
                copies,
            },
            declared,
        ))
    }

    /// The latest log time of the chunks handed over whole.
    pub fn copied_end_ns(&self) -> Option<u64> {
        self.copies.iter().map(|c| c.1).max()
    }
}

impl<'a> Iterator for Source<'a> {
    type Item = Result<Item<'a>, String>;

    /// The next item: a chunk to copy once every message after it is later than the chunk's
    /// last message, else the earlier of the two lanes' next messages (events first on a tie).
    fn next(&mut self) -> Option<Self::Item> {
        let e = match self.events.peek() {
            Ok(m) => m.map(|m| m.log_time),
            Err(e) => return Some(Err(e)),
        };
        let f = match self.frames.peek() {
            Ok(m) => m.map(|m| m.log_time),
            Err(e) => return Some(Err(e)),
        };
        let next_time = match (e, f) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        if let Some(&(_, end)) = self.copies.front() {
            if next_time.is_none_or(|t| end < t) {
                let (raw, _) = self.copies.pop_front()?;
                return Some(Ok(Item::Copy(raw)));
            }
        }
        let lane = match (e, f) {
            (Some(a), Some(b)) if b < a => &mut self.frames,
            (Some(_), _) => &mut self.events,
            (None, Some(_)) => &mut self.frames,
            (None, None) => return None,
        };
        lane.peeked.take().map(|m| Ok(Item::Message(m)))
    }
}

/// Why [`sparse`] stopped.
#[derive(Debug)]
pub enum SparseError {
    /// The chunk index does not match the file (it needs rebuilding with `deixis recover`).
    Index(mcap::McapError),
    /// A file without a usable chunk index is not MCAP at its start.
    Open(mcap::McapError),
    /// A file without a usable chunk index could not be read on to its end (what came
    /// before was visited).
    Read(mcap::McapError),
}

/// Visits, in file order, the messages of the channels whose stream `wanted` accepts:
/// sparse streams (trial markers, answers, programs) among camera frames. With a chunk index
/// whose chunks all carry message indexes (every file deixis writes), only the chunks that
/// hold such a channel are decompressed, so the image lane is never read; without one (a
/// recovered or foreign file), the whole file is scanned.
pub fn sparse<'a>(
    bytes: &'a [u8],
    summary: Option<&'a Summary>,
    wanted: &dyn Fn(&str) -> bool,
    visit: &mut dyn FnMut(&str, &Message<'a>),
) -> Result<(), SparseError> {
    let indexed = summary.filter(|s| {
        !s.chunk_indexes.is_empty()
            && s.chunk_indexes
                .iter()
                .all(|c| !c.message_index_offsets.is_empty())
    });
    let Some(summary) = indexed else {
        for m in mcap::MessageStream::new(bytes).map_err(SparseError::Open)? {
            let m = m.map_err(SparseError::Read)?;
            if let Some(stream) = crate::rerun::stream_of(&m.channel.topic).filter(|s| wanted(s)) {
                visit(stream, &m);
            }
        }
        return Ok(());
    };
    let channels: BTreeSet<u16> = summary
        .channels
        .values()
        .filter(|c| crate::rerun::stream_of(&c.topic).is_some_and(wanted))
        .map(|c| c.id)
        .collect();
    let mut chunks: Vec<_> = summary
        .chunk_indexes
        .iter()
        .filter(|c| {
            c.message_index_offsets
                .keys()
                .any(|id| channels.contains(id))
        })
        .collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    for chunk in chunks {
        for m in summary
            .stream_chunk(bytes, chunk)
            .map_err(SparseError::Index)?
        {
            let m = m.map_err(SparseError::Index)?;
            if channels.contains(&m.channel.id) {
                if let Some(stream) = crate::rerun::stream_of(&m.channel.topic) {
                    visit(stream, &m);
                }
            }
        }
    }
    Ok(())
}
