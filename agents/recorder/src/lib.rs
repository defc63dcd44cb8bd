//! The recorder agent: subscribes to a key expression and writes every message, as it came,
//! into one MCAP file.
//!
//! Zenoh's callback thread only copies the payload into a byte-bounded queue; this thread
//! polls it, checks each payload against its stream's schema as it copies it into a chunk,
//! counts sequence gaps and writes. When the queue is full the callback blocks, which with
//! reliable, blocking publishers slows the publishers instead of dropping messages.

mod queue;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use deixis_recordings::{
    ImageCompression, RecordingError, SessionWriter, WriteOptions, RECORDER_METADATA,
    SESSION_METADATA,
};
use deixis_runtime::{wall_clock_ns, StopFlag};
use deixis_schemas::{Envelope, EventKind, Key};
use zenoh::Wait as _;

use crate::queue::ByteQueue;

/// How long the writer sleeps when it found nothing queued.
const IDLE_POLL: Duration = Duration::from_millis(5);
/// How long it sleeps after a batch shorter than [`SHORT_BATCH`] bytes.
const BUSY_POLL: Duration = Duration::from_millis(1);
const SHORT_BATCH: usize = 256 << 10;

/// A recorder failure.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The file could not be written.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The subscription could not be declared.
    #[error("cannot subscribe to `{key}`: {reason}")]
    Subscribe {
        /// Why.
        reason: String,
        /// The key expression.
        key: String,
    },
}

/// What to record and how.
#[derive(Clone, Debug)]
pub struct RecorderConfig {
    /// Output file.
    pub out: PathBuf,
    /// Key expression to subscribe to.
    pub key: String,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// MCAP options.
    pub write: WriteOptions,
    /// Values of the session metadata record (study, session, participant, host, versions).
    pub session: BTreeMap<String, String>,
    /// Files to attach: (name, media type, bytes).
    pub attachments: Vec<(String, String, Vec<u8>)>,
    /// Bound on bytes waiting between zenoh and the writer.
    pub queue_bytes: usize,
    /// Store image chunks uncompressed while the writer is behind ([`Backlog`]), so that
    /// compressing them never holds a camera back.
    pub image_raw_when_behind: bool,
    /// More values for the closing `deixis.recorder` metadata, filled while recording (the
    /// lab's clock offsets).
    pub closing: Arc<std::sync::Mutex<BTreeMap<String, String>>>,
}

impl RecorderConfig {
    /// Defaults for recording `deixis/**` into `out`.
    pub fn new(out: PathBuf) -> Self {
        Self {
            out,
            key: deixis_schemas::key::EVERYTHING.into(),
            duration: None,
            write: WriteOptions::default(),
            session: BTreeMap::new(),
            attachments: Vec::new(),
            queue_bytes: 64 << 20,
            image_raw_when_behind: true,
            closing: Arc::default(),
        }
    }
}

/// What a recording holds when it is closed.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecordReport {
    /// Messages written.
    pub messages: u64,
    /// Of which did not decode as their stream's schema.
    pub unknown: u64,
    /// Payload bytes.
    pub payload_bytes: u64,
    /// Messages lost, from sequence gaps, in all.
    pub gaps: u64,
    /// Gaps per publisher (`source stream`), only those with gaps.
    pub gaps_by_publisher: BTreeMap<String, u64>,
    /// Messages whose sequence number went backwards (a restarted publisher, duplicates).
    pub out_of_order: u64,
    /// Publishers seen (at most [`MAX_TRACKED`] are tracked).
    pub publishers: u64,
    /// Messages from publishers or on keys beyond [`MAX_TRACKED`]: recorded, their gaps not
    /// counted.
    pub untracked: u64,
    /// First and last log time, ns.
    pub span_ns: Option<(u64, u64)>,
    /// Chunks of camera images closed.
    pub image_chunks: u64,
    /// Of which stored uncompressed (the writer was behind, or `image_compression = "none"`).
    pub image_chunks_uncompressed: u64,
}

/// Whether the writer is behind, from the bytes each batch it takes from the queue holds. A
/// writer that keeps up takes what a few milliseconds bring; one that falls behind takes more
/// each time, until the queue is full and zenoh holds the publishers back, and a camera that is
/// held back drops frames. So while it is behind, image chunks are stored as they are (about a
/// quarter of a zstd chunk's CPU on noisy frames), and compression resumes once it has caught up.
/// With hysteresis: behind from a batch of a quarter of the queue's bound, caught up again at a
/// batch of a thirty-second, and no sooner than [`BEHIND_HOLD_NS`] after the last batch of a
/// quarter. Without the hold, a load just past what zstd keeps up with swings between the two
/// every few chunks, and every swing back compresses a queue's worth on the cores the cameras
/// need.
#[derive(Clone, Copy, Debug)]
struct Backlog {
    budget: usize,
    behind: bool,
    /// When the last batch of a quarter of the bound was taken.
    last_big_ns: u64,
}

/// How long the writer stays behind after a batch of a quarter of the queue's bound.
const BEHIND_HOLD_NS: u64 = 1_000_000_000;

impl Backlog {
    fn new(budget: usize) -> Self {
        Self {
            budget,
            behind: false,
            last_big_ns: 0,
        }
    }

    /// Takes the size of the batch just taken at `now_ns`; returns whether the writer is
    /// behind.
    fn after_batch(&mut self, moved: usize, now_ns: u64) -> bool {
        if moved >= self.budget / 4 {
            self.behind = true;
            self.last_big_ns = now_ns;
        } else if self.behind {
            self.behind = moved > self.budget / 32
                || now_ns.saturating_sub(self.last_big_ns) < BEHIND_HOLD_NS;
        }
        self.behind
    }
}

/// Publishers (stream and source) and key expressions the recorder keeps track of, at most:
/// both are named by whoever publishes, so a hostile client could otherwise grow them without
/// bound. Messages beyond are still recorded; their gaps are not counted
/// ([`RecordReport::untracked`]).
const MAX_TRACKED: usize = 65_536;

/// Key expressions the recorder declares on its session, at most (a lab's session has a few
/// dozen streams): zenoh 1.10 caches a data route only for a key its routing tables hold, so a
/// message on a key it does not hold is matched against every subscription again where it
/// arrives. Declared once it has been seen, a key's messages take the cached route: at 200,000
/// small events a second that matching was about 30 % of the recorder's CPU (bench/README.md).
const MAX_DECLARED: usize = 1024;

struct Tracker {
    /// Last sequence number per stream and source (nested so a lookup allocates nothing).
    last: BTreeMap<String, BTreeMap<String, u64>>,
    /// Publishers in `last`.
    tracked: usize,
    /// What each key expression carries: its session stream and event kind, worked out once.
    kinds: BTreeMap<String, Option<(String, EventKind)>>,
    report: RecordReport,
    calibration: Option<Vec<u8>>,
    /// Keys seen for the first time, to declare on the session (the first [`MAX_DECLARED`]).
    new_keys: Vec<String>,
}

impl Tracker {
    fn new() -> Self {
        Self {
            last: BTreeMap::new(),
            tracked: 0,
            kinds: BTreeMap::new(),
            report: RecordReport::default(),
            calibration: None,
            new_keys: Vec::new(),
        }
    }

    fn publishers(&self) -> u64 {
        self.tracked as u64
    }

    /// The kind of event a key carries, worked out once per key; `None` for keys outside the
    /// session layout or streams of no known kind.
    fn kind_of(&mut self, key: &str) -> Option<EventKind> {
        if !self.kinds.contains_key(key) {
            let kind = Key::parse(key).ok().and_then(|parsed| {
                EventKind::of_stream(&parsed.stream).map(|kind| (parsed.stream, kind))
            });
            if self.kinds.len() >= MAX_TRACKED {
                // Worked out, not kept: a flood of made-up keys costs time, not memory.
                self.report.untracked += 1;
                return None;
            }
            self.kinds.insert(key.to_string(), kind);
            if self.kinds.len() <= MAX_DECLARED {
                self.new_keys.push(key.to_string());
            }
        }
        self.kinds
            .get(key)
            .and_then(|k| k.as_ref().map(|(_, kind)| *kind))
    }

    /// Counts a valid event: its publisher's sequence gaps, and keeps the calibration.
    fn track(&mut self, key: &str, kind: EventKind, envelope: &Envelope, payload: &[u8]) {
        let Some(Some((stream, _))) = self.kinds.get(key) else {
            return;
        };
        if kind == EventKind::Calibration {
            self.calibration = Some(payload.to_vec());
        }
        if !self.last.contains_key(stream.as_str()) {
            if self.tracked >= MAX_TRACKED {
                self.report.untracked += 1;
                return;
            }
            self.last.insert(stream.clone(), BTreeMap::new());
        }
        let sources = self
            .last
            .get_mut(stream.as_str())
            .unwrap_or_else(|| unreachable!());
        match sources.get_mut(envelope.source.as_str()) {
            Some(last) => {
                // Sequence numbers come from the publisher: a hostile u64::MAX must not
                // overflow anything.
                if envelope.seq > last.saturating_add(1) {
                    let lost = envelope.seq - *last - 1;
                    self.report.gaps = self.report.gaps.saturating_add(lost);
                    let by = self
                        .report
                        .gaps_by_publisher
                        .entry(format!("{} {}", envelope.source, stream))
                        .or_insert(0);
                    *by = by.saturating_add(lost);
                }
                if envelope.seq <= *last {
                    self.report.out_of_order += 1;
                } else {
                    *last = envelope.seq;
                }
            }
            None if self.tracked < MAX_TRACKED => {
                sources.insert(envelope.source.clone(), envelope.seq);
                self.tracked += 1;
            }
            None => self.report.untracked += 1,
        }
    }
}

/// How a recording is going, for a status line (wall-clock figures: shown, never recorded).
#[derive(Clone, Debug, PartialEq)]
pub struct RecordStatus {
    /// Seconds since the recording started.
    pub elapsed_s: f64,
    /// Seconds since the last message arrived (the whole recording when none has).
    pub idle_s: f64,
    /// Messages written so far.
    pub messages: u64,
    /// Of which did not decode as their stream's schema.
    pub unknown: u64,
    /// Payload bytes so far.
    pub payload_bytes: u64,
    /// Messages lost in sequence gaps so far.
    pub gaps: u64,
    /// Publishers seen (at most [`MAX_TRACKED`] are tracked).
    pub publishers: u64,
    /// Messages from publishers or on keys beyond [`MAX_TRACKED`]: recorded, their gaps not
    /// counted.
    pub untracked: u64,
}

/// Records from `session` until `stop` is set or the duration passes, then closes the file.
pub fn record(
    session: &zenoh::Session,
    config: &RecorderConfig,
    stop: &StopFlag,
) -> Result<RecordReport, RecorderError> {
    record_with_status(session, config, stop, None, &mut |_| {})
}

/// [`record`], calling `on_status` every `every` while it records.
pub fn record_with_status(
    session: &zenoh::Session,
    config: &RecorderConfig,
    stop: &StopFlag,
    every: Option<Duration>,
    on_status: &mut dyn FnMut(&RecordStatus),
) -> Result<RecordReport, RecorderError> {
    let mut writer = SessionWriter::create(&config.out, config.write.clone())?;
    let start_ns = wall_clock_ns();
    let mut session_meta = config.session.clone();
    session_meta.insert("key".into(), config.key.clone());
    session_meta.insert("started_ns".into(), start_ns.to_string());
    writer.metadata(SESSION_METADATA, &session_meta)?;
    for (name, media_type, data) in &config.attachments {
        writer.attach(name, media_type, data, start_ns)?;
    }

    let queue = Arc::new(ByteQueue::new(config.queue_bytes));
    let producer = queue.clone();
    let subscriber = session
        .declare_subscriber(&config.key)
        .callback(move |sample| {
            let recv_ns = wall_clock_ns();
            // A big sample comes in fragments: copied from them straight into the queue.
            let payload = sample.payload();
            producer.push(
                sample.key_expr().as_str(),
                payload.len(),
                payload.slices(),
                recv_ns,
            );
        })
        .wait()
        .map_err(|e| RecorderError::Subscribe {
            reason: e.to_string(),
            key: config.key.clone(),
        })?;
    let token = deixis_runtime::announce(session, deixis_schemas::AgentKind::Recorder.name())
        .map_err(|e| RecorderError::Subscribe {
            reason: e.to_string(),
            key: config.key.clone(),
        })?;

    // However the loop ends (a write error included), the queue is closed first, so a zenoh
    // callback waiting in `push` for room wakes up and returns instead of hanging the
    // process. Declared after the subscriber so it is dropped before it.
    let _close_queue = queue::CloseOnDrop(Arc::clone(&queue));
    let end_ns = config.duration.map(|d| start_ns + d.as_nanos() as u64);
    let mut tracker = Tracker::new();
    let mut batch = queue::Batch::default();
    let every_ns = every.map(|d| d.as_nanos() as u64);
    let mut next_status_ns = every_ns.map(|e| start_ns + e);
    let mut last_message_ns = start_ns;
    let compression = config.write.image_compression;
    let mut backlog = Backlog::new(config.queue_bytes);
    let mut declared = Vec::new();
    loop {
        let stopping = stop.is_set() || end_ns.is_some_and(|end| wall_clock_ns() >= end);
        if stopping {
            // Stop taking new samples, then drain what zenoh already handed over.
            drop(token);
            drop(subscriber);
            let mut idle = 0;
            while idle < 20 {
                if queue.pop_batch(&mut batch) == 0 {
                    idle += 1;
                    std::thread::sleep(Duration::from_millis(1));
                } else {
                    idle = 0;
                    write_batch(&mut writer, &mut tracker, &batch)?;
                }
            }
            queue.close();
            break;
        }
        let moved = queue.pop_batch(&mut batch);
        if config.image_raw_when_behind && compression != ImageCompression::None {
            writer.set_image_compression(if backlog.after_batch(moved, wall_clock_ns()) {
                ImageCompression::None
            } else {
                compression
            });
        }
        write_batch(&mut writer, &mut tracker, &batch)?;
        for key in tracker.new_keys.drain(..) {
            // Only a faster route is lost if a declaration fails.
            if let Ok(expr) = session.declare_keyexpr(key).wait() {
                declared.push(expr);
            }
        }
        let now_ns = wall_clock_ns();
        writer.tick(now_ns)?;
        if moved > 0 {
            last_message_ns = now_ns;
        }
        if let (Some(at), Some(every)) = (next_status_ns, every_ns) {
            if now_ns >= at {
                let stats = writer.stats();
                on_status(&RecordStatus {
                    elapsed_s: (now_ns - start_ns) as f64 / 1e9,
                    idle_s: now_ns.saturating_sub(last_message_ns) as f64 / 1e9,
                    messages: stats.messages,
                    unknown: stats.unknown,
                    payload_bytes: stats.payload_bytes,
                    gaps: tracker.report.gaps,
                    publishers: tracker.publishers(),
                    untracked: tracker.report.untracked,
                });
                next_status_ns = Some(at + every);
            }
        }
        // Polled, not woken: a short batch means the writer is ahead, so it lets samples
        // gather (an idle recorder wakes 200 times a second).
        if moved == 0 {
            std::thread::sleep(IDLE_POLL);
        } else if moved < SHORT_BATCH {
            std::thread::sleep(BUSY_POLL);
        }
    }

    for expr in declared {
        let _ = session.undeclare(expr).wait();
    }
    // The open chunks are closed first, so the counts of image chunks include them.
    writer.close_chunk()?;
    let stats = writer.stats().clone();
    let publishers = tracker.publishers();
    let mut report = tracker.report;
    report.messages = stats.messages;
    report.unknown = stats.unknown;
    report.payload_bytes = stats.payload_bytes;
    report.publishers = publishers;
    report.span_ns = stats.start_ns.zip(stats.end_ns);
    report.image_chunks = stats.image_chunks;
    report.image_chunks_uncompressed = stats.image_chunks_uncompressed;
    if let Some(calibration) = &tracker.calibration {
        writer.attach(
            deixis_recordings::CALIBRATION_ATTACHMENT,
            "application/json",
            calibration,
            stats.end_ns.unwrap_or(start_ns),
        )?;
    }
    let mut closing = BTreeMap::new();
    closing.insert("messages".into(), report.messages.to_string());
    closing.insert("unknown".into(), report.unknown.to_string());
    closing.insert("gaps".into(), report.gaps.to_string());
    closing.insert("out_of_order".into(), report.out_of_order.to_string());
    closing.insert("publishers".into(), report.publishers.to_string());
    closing.insert("untracked".into(), report.untracked.to_string());
    closing.insert("image_chunks".into(), report.image_chunks.to_string());
    closing.insert(
        "image_chunks_uncompressed".into(),
        report.image_chunks_uncompressed.to_string(),
    );
    closing.insert("stopped_ns".into(), wall_clock_ns().to_string());
    for (publisher, gaps) in &report.gaps_by_publisher {
        closing.insert(format!("gaps/{publisher}"), gaps.to_string());
    }
    if let Ok(extra) = config.closing.lock() {
        closing.extend(extra.iter().map(|(k, v)| (k.clone(), v.clone())));
    }
    writer.metadata(RECORDER_METADATA, &closing)?;
    writer.finish()?;
    Ok(report)
}

fn write_batch(
    writer: &mut SessionWriter<std::io::BufWriter<std::fs::File>>,
    tracker: &mut Tracker,
    batch: &queue::Batch,
) -> Result<(), RecorderError> {
    for item in batch.items() {
        let Some(kind) = tracker.kind_of(item.key) else {
            writer.write_unknown(item.key, item.payload, item.recv_ns)?;
            continue;
        };
        // Checked as it is copied into the chunk: one read of a frame from the other core's
        // cache, where zenoh's thread put it.
        let mut envelope = None;
        let written = writer.write_checked(item.key, kind, item.recv_ns, |out| {
            let valid = kind.validate_into(item.payload, out)?;
            let times = (valid.stamp_ns, valid.seq);
            envelope = Some(valid);
            Ok::<_, deixis_schemas::DecodeError>(times)
        })?;
        if let (Ok(()), Some(envelope)) = (written, envelope) {
            tracker.track(item.key, kind, &envelope, item.payload);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn envelope(source: &str, seq: u64) -> Envelope {
        Envelope {
            source: source.into(),
            stream: "robot/state".into(),
            seq,
            ..Envelope::default()
        }
    }

    #[test]
    fn hostile_sequence_numbers_saturate_instead_of_overflowing() {
        let mut t = Tracker::new();
        let key = "deixis/s/p01/robot/state";
        let kind = t.kind_of(key).unwrap();
        for seq in [u64::MAX, 0, u64::MAX, u64::MAX - 1, 0, u64::MAX] {
            t.track(key, kind, &envelope("evil", seq), b"{}");
        }
        t.track(key, kind, &envelope("good", 0), b"{}");
        t.track(key, kind, &envelope("good", u64::MAX), b"{}");
        t.track(key, kind, &envelope("good", u64::MAX), b"{}");
        assert_eq!(t.report.gaps, u64::MAX - 1);
        assert_eq!(t.report.gaps_by_publisher["good robot/state"], u64::MAX - 1);
        assert_eq!(t.report.out_of_order, 6);
        // A second such publisher: the total saturates.
        t.track(key, kind, &envelope("also", 0), b"{}");
        t.track(key, kind, &envelope("also", u64::MAX), b"{}");
        assert_eq!(t.report.gaps, u64::MAX);
        assert_eq!(t.publishers(), 3);
    }

    #[test]
    fn made_up_keys_and_sources_are_tracked_only_up_to_the_bound() {
        let mut t = Tracker::new();
        for i in 0..MAX_TRACKED + 10 {
            let key = format!("deixis/s/p01/made/up/{i}");
            assert!(t.kind_of(&key).is_none());
        }
        assert_eq!(t.kinds.len(), MAX_TRACKED);
        assert_eq!(t.report.untracked, 10);
        // Only the first keys are declared on the session, each once.
        assert_eq!(t.new_keys.len(), MAX_DECLARED);
        assert_eq!(
            t.new_keys[MAX_DECLARED - 1],
            format!("deixis/s/p01/made/up/{}", MAX_DECLARED - 1)
        );
        t.kind_of("deixis/s/p01/made/up/0");
        assert_eq!(t.new_keys.len(), MAX_DECLARED);
        let mut t = Tracker::new();
        let key = "deixis/s/p01/robot/state";
        let kind = t.kind_of(key).unwrap();
        for i in 0..MAX_TRACKED + 5 {
            t.track(key, kind, &envelope(&format!("src{i}"), 0), b"{}");
        }
        assert_eq!(t.publishers(), MAX_TRACKED as u64);
        assert_eq!(t.report.untracked, 5);
    }

    /// Behind from a batch of a quarter of the queue's bound, caught up again only at a
    /// thirty-second and a second after the last batch of a quarter: batches between the two
    /// keep whichever state the writer was in.
    #[test]
    fn the_writer_is_behind_from_a_quarter_of_the_queue_until_a_thirty_second_a_second_on() {
        let mut b = Backlog::new(64 << 20);
        let ms = 1_000_000;
        let states: Vec<bool> = [
            (0, 0),
            (1 << 20, 10),
            (15 << 20, 20),
            (16 << 20, 30),
            (8 << 20, 40),
            (1 << 20, 500),
            (3 << 20, 1_100),
            (2 << 20, 1_200),
            (8 << 20, 1_300),
            (20 << 20, 1_400),
            (0, 2_399),
            (0, 2_400),
        ]
        .into_iter()
        .map(|(moved, at)| b.after_batch(moved, at * ms))
        .collect();
        assert_eq!(
            states,
            [false, false, false, true, true, true, true, false, false, true, true, false]
        );
    }
}
