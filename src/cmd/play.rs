//! `deixis play`: republish recorded sessions on Zenoh with their original timing.
//!
//! Messages of all files are merged in log-time order (a file deixis wrote is streamed through
//! its chunk index, a chunk per lane at a time, so memory does not grow with the session) and
//! each is sent when the monotonic clock reaches its recorded offset (divided by the rate): the schedule is absolute, so a
//! late message does not delay the ones after it (no sleeping of gaps). The last 200 µs before
//! a deadline are spun, not slept. In a terminal, the space bar pauses and resumes (the
//! schedule shifts by the pause); `q` stops.
#![allow(clippy::disallowed_methods)] // playback is wall-clock by nature; it records nothing

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Args;
use deixis_recordings::MappedFile;
use deixis_schemas::Key;

use crate::bus::{stop_on_signals, BusArgs};

#[derive(Args, Debug)]
pub struct PlayArgs {
    /// Session files (merged in time order).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Playback rate (1 = recorded timing; 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Start over at the end.
    #[arg(long = "loop")]
    repeat: bool,
    /// Skip the first S seconds.
    #[arg(long, value_name = "S")]
    start: Option<f64>,
    /// Stop at E seconds.
    #[arg(long, value_name = "E")]
    end: Option<f64>,
    /// Only topics matching this regular expression.
    #[arg(long, value_name = "REGEX")]
    topics: Option<String>,
    /// Leave out topics matching this regular expression.
    #[arg(long, value_name = "REGEX")]
    exclude: Option<String>,
    /// Publish under another session key (`deixis/<study>/<SESSION>/...`).
    #[arg(long, value_name = "SESSION")]
    session: Option<String>,
    #[command(flatten)]
    bus: BusArgs,
}

/// What the reader thread hands the player, in order.
enum Play {
    /// A pass over the files starts; offsets count from `from` (ns of log time).
    Pass { from: u64 },
    /// A message to send.
    Message {
        log_ns: u64,
        topic: Arc<str>,
        data: Vec<u8>,
    },
}

/// How many messages the reader may be ahead of the player: memory holds at most these (and
/// a chunk per lane per file being read), however long the session.
const READ_AHEAD: usize = 64;

/// The longest record (and a chunk's compressed or uncompressed length) the indexed reader
/// accepts from another writer's file: past it the file is refused, not allocated for.
const MAX_RECORD: usize = 1 << 30;

/// A message of one file: (log time, channel id, payload).
type Owned = (u64, u16, Vec<u8>);

/// One file's messages in log-time order, streamed: memory holds what the file's index says
/// must be open at once, not the file.
enum Ordered<'a> {
    /// A file this version wrote, through its chunk index: each of its two lanes is in time
    /// order, and the two are merged a chunk at a time.
    Streamed(Box<deixis_replay::source::Source<'a>>),
    /// Any other file with a chunk index (another writer's, an older deixis's): the mcap
    /// crate's indexed reader opens the chunks whose times overlap and yields their messages
    /// in log-time order (equal times in file order).
    Indexed {
        reader: Box<mcap::sans_io::indexed_reader::IndexedReader>,
        bytes: &'a [u8],
    },
    /// A file without a chunk index (no summary, or unchunked), in file order: it plays only
    /// while its log times do not go back; a message older than the one before it ends the
    /// play with where it is, since ordering it would mean holding the file.
    Linear {
        stream: Box<mcap::MessageStream<'a>>,
        last: u64,
        read: u64,
    },
}

impl Ordered<'_> {
    fn next(&mut self) -> Option<Result<Owned, String>> {
        match self {
            Self::Streamed(source) => match source.next()? {
                Ok(deixis_replay::source::Item::Message(m)) => {
                    Some(Ok((m.log_time, m.channel.id, m.data.into_owned())))
                }
                // Chunks are handed over whole only when asked for.
                Ok(deixis_replay::source::Item::Copy(_)) => {
                    Some(Err("a chunk to copy, unasked".into()))
                }
                Err(e) => Some(Err(e)),
            },
            Self::Indexed { reader, bytes } => loop {
                use mcap::sans_io::indexed_reader::IndexedReadEvent;
                match reader.next_event()? {
                    Err(e) => return Some(Err(e.to_string())),
                    Ok(IndexedReadEvent::ReadChunkRequest { offset, length }) => {
                        let chunk = usize::try_from(offset)
                            .ok()
                            .and_then(|o| Some(o..o.checked_add(length)?))
                            .and_then(|range| bytes.get(range));
                        let Some(chunk) = chunk else {
                            return Some(Err(format!(
                                "the chunk index points past the file (offset {offset}, {length} bytes)"
                            )));
                        };
                        if let Err(e) = reader.insert_chunk_record_data(offset, chunk) {
                            return Some(Err(e.to_string()));
                        }
                    }
                    Ok(IndexedReadEvent::Message { header, data }) => {
                        return Some(Ok((header.log_time, header.channel_id, data.to_vec())));
                    }
                }
            },
            Self::Linear { stream, last, read } => {
                let message = match stream.next()? {
                    Ok(m) => m,
                    Err(e) => return Some(Err(e.to_string())),
                };
                *read += 1;
                if message.log_time < *last {
                    return Some(Err(format!(
                        "message {} (log time {} ns) is older than the one before it, and the file has no chunk index to order it by; `deixis recover` writes an indexed copy",
                        *read, message.log_time
                    )));
                }
                *last = message.log_time;
                Some(Ok((
                    message.log_time,
                    message.channel.id,
                    message.data.into_owned(),
                )))
            }
        }
    }
}

/// A file ready to be read: its bytes, summary, and the topic each of its channels plays
/// under (`None`: not selected).
struct Input<'a> {
    file: &'a MappedFile,
    summary: Option<mcap::Summary>,
    deixis: bool,
    topics: BTreeMap<u16, Option<Arc<str>>>,
}

impl Input<'_> {
    fn path(&self) -> String {
        self.file.path().display().to_string()
    }

    fn ordered(&self) -> Result<Ordered<'_>, String> {
        let bytes = self.file.bytes();
        if self.deixis {
            if let Some(summary) = &self.summary {
                if let Some((source, _)) = deixis_replay::source::Source::new(bytes, summary, false)
                {
                    return Ok(Ordered::Streamed(Box::new(source)));
                }
            }
        }
        if let Some(summary) = self
            .summary
            .as_ref()
            .filter(|s| !s.chunk_indexes.is_empty())
        {
            let selected = self
                .topics
                .iter()
                .filter(|(_, t)| t.is_some())
                .filter_map(|(id, _)| summary.channels.get(id).map(|c| c.topic.clone()));
            let options = mcap::sans_io::indexed_reader::IndexedReaderOptions::new()
                .include_topics(selected)
                .with_record_length_limit(MAX_RECORD);
            let reader =
                mcap::sans_io::indexed_reader::IndexedReader::new_with_options(summary, options)
                    .map_err(|e| e.to_string())?;
            return Ok(Ordered::Indexed {
                reader: Box::new(reader),
                bytes,
            });
        }
        let stream = mcap::MessageStream::new(bytes).map_err(|e| e.to_string())?;
        Ok(Ordered::Linear {
            stream: Box::new(stream),
            last: 0,
            read: 0,
        })
    }
}

/// The topics of a file's channels as they play: selected by `--topics`/`--exclude`, renamed
/// by `--session`.
fn channel_topics(
    args: &PlayArgs,
    file: &MappedFile,
    summary: Option<&mcap::Summary>,
) -> anyhow::Result<BTreeMap<u16, Option<Arc<str>>>> {
    let pattern = |p: &Option<String>, flag: &str| {
        p.as_deref()
            .map(regex::Regex::new)
            .transpose()
            .map_err(|e| anyhow::anyhow!("{flag}: {e}"))
    };
    let include = pattern(&args.topics, "--topics")?;
    let exclude = pattern(&args.exclude, "--exclude")?;
    let channels: Vec<(u16, String)> = match summary {
        Some(s) if !s.channels.is_empty() => s
            .channels
            .values()
            .map(|c| (c.id, c.topic.clone()))
            .collect(),
        // No summary: the channels as the file declares them.
        _ => {
            let mut out = Vec::new();
            for record in mcap::read::LinearReader::new(file.bytes())
                .map_err(|e| anyhow::anyhow!("{}: {e}", file.path().display()))?
            {
                match record {
                    Ok(mcap::records::Record::Channel(c)) => out.push((c.id, c.topic.clone())),
                    Ok(_) => {}
                    // What cannot be read is reported where the messages are read.
                    Err(_) => break,
                }
            }
            out
        }
    };
    let mut topics = BTreeMap::new();
    for (id, topic) in channels {
        let selected = include.as_ref().is_none_or(|r| r.is_match(&topic))
            && !exclude.as_ref().is_some_and(|r| r.is_match(&topic));
        let played = match (&args.session, Key::parse(&topic)) {
            (Some(s), Ok(key)) => Key::new(&key.study, s, &key.stream)
                .map_err(|e| anyhow::anyhow!("--session: {e}"))?
                .to_string(),
            _ => topic,
        };
        topics.insert(id, selected.then(|| Arc::from(played.as_str())));
    }
    Ok(topics)
}

/// Reads the files' selected messages merged by (log time, file, order in file), pass after
/// pass with `--loop`, and hands them to the player through a bounded channel: the reading and
/// decompressing run ahead on their own thread, so a chunk being read never delays a send.
fn read(
    args: &PlayArgs,
    inputs: &[Input<'_>],
    tx: &std::sync::mpsc::SyncSender<Result<Play, String>>,
) {
    let mut window: Option<(u64, u64)> = None;
    loop {
        let mut files = Vec::with_capacity(inputs.len());
        for input in inputs {
            match input.ordered() {
                Ok(o) => files.push((o, None::<Owned>)),
                Err(e) => {
                    let _ = tx.send(Err(format!("{}: {e}", input.path())));
                    return;
                }
            }
        }
        let mut pass_started = false;
        loop {
            // The earliest of the files' next selected messages (the lower file on a tie).
            let mut best: Option<(u64, usize)> = None;
            for (i, (ordered, peeked)) in files.iter_mut().enumerate() {
                while peeked.is_none() {
                    match ordered.next() {
                        None => break,
                        Some(Err(e)) => {
                            let _ = tx.send(Err(format!(
                                "{}: {e} (a cut file can be recovered with `deixis recover`)",
                                inputs[i].path()
                            )));
                            return;
                        }
                        Some(Ok(m)) => {
                            if inputs[i].topics.get(&m.1).is_some_and(Option::is_some) {
                                *peeked = Some(m);
                            }
                        }
                    }
                }
                if let Some(m) = peeked {
                    if best.is_none_or(|(t, _)| m.0 < t) {
                        best = Some((m.0, i));
                    }
                }
            }
            let Some((log_ns, i)) = best else { break };
            let Some((_, channel, data)) = files[i].1.take() else {
                break;
            };
            // The window, from the first selected message of all the files: [start, to].
            let (start, to) = *window.get_or_insert_with(|| {
                let secs = |s: f64| (s.max(0.0) * 1e9) as u64;
                (
                    log_ns + args.start.map_or(0, secs),
                    args.end.map_or(u64::MAX, |e| log_ns + secs(e)),
                )
            });
            if log_ns < start {
                continue;
            }
            if log_ns > to {
                break;
            }
            if !pass_started {
                pass_started = true;
                if tx.send(Ok(Play::Pass { from: start })).is_err() {
                    return;
                }
            }
            let Some(Some(topic)) = inputs[i].topics.get(&channel) else {
                continue;
            };
            let item = Play::Message {
                log_ns,
                topic: Arc::clone(topic),
                data,
            };
            if tx.send(Ok(item)).is_err() {
                return;
            }
        }
        if !pass_started {
            let _ = tx.send(Err(if window.is_none() {
                "nothing to play: no message matches".into()
            } else {
                "nothing to play between --start and --end".into()
            }));
            return;
        }
        if !args.repeat {
            return;
        }
    }
}

pub fn run(args: &PlayArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.rate.is_finite() && args.rate >= 0.0,
        "--rate must be 0 or more, not {}",
        args.rate
    );
    let mut maps = Vec::with_capacity(args.files.len());
    for path in &args.files {
        let info = deixis_recordings::info(path)?;
        maps.push((
            info.library == deixis_recordings::LIBRARY,
            MappedFile::open(path)?,
        ));
    }
    let mut inputs = Vec::with_capacity(maps.len());
    for (deixis, file) in &maps {
        let summary = mcap::Summary::read(file.bytes()).ok().flatten();
        let topics = channel_topics(args, file, summary.as_ref())?;
        inputs.push(Input {
            file,
            summary,
            deixis: *deixis,
            topics,
        });
    }
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Play, String>>(READ_AHEAD);
    std::thread::scope(|scope| {
        let inputs = &inputs;
        scope.spawn(move || read(args, inputs, &tx));
        let result = play(args, &rx);
        // A player that stopped early lets the reader go.
        drop(rx);
        result
    })
}

/// Sends what the reader hands over, each message when the monotonic clock reaches its
/// offset.
fn play(
    args: &PlayArgs,
    rx: &std::sync::mpsc::Receiver<Result<Play, String>>,
) -> anyhow::Result<ExitCode> {
    // The first item says whether there is anything to play, before the bus is opened.
    let first = match rx.recv() {
        Ok(item) => item.map_err(anyhow::Error::msg)?,
        Err(_) => anyhow::bail!("nothing to play: no message matches"),
    };
    let config = args.bus.resolve()?;
    let stop = stop_on_signals()?;
    let session = deixis_runtime::open_session(&config.bus)?;
    let mut publishers = deixis_runtime::Publishers::default();
    let keys = Keys::start();
    let mut sent = 0_u64;
    let mut from = 0;
    let mut t0 = Instant::now();
    let mut last_progress = Instant::now();
    let mut pending = Some(first);
    'outer: loop {
        let item = match pending.take() {
            Some(item) => item,
            None => match rx.recv() {
                Ok(item) => item.map_err(anyhow::Error::msg)?,
                Err(_) => break,
            },
        };
        let (log_ns, topic, data) = match item {
            Play::Pass { from: f } => {
                from = f;
                t0 = Instant::now();
                continue;
            }
            Play::Message {
                log_ns,
                topic,
                data,
            } => (log_ns, topic, data),
        };
        let offset = log_ns - from;
        if args.rate > 0.0 {
            // The offset of the message from the pass's start, in playback time (a pause
            // moves `t0`, so the due time is taken anew on each turn).
            let after = Duration::from_secs_f64(offset as f64 / 1e9 / args.rate);
            loop {
                if stop.is_set() {
                    break 'outer;
                }
                match keys.poll() {
                    Control::Quit => break 'outer,
                    Control::Paused(d) => {
                        t0 += d;
                        continue;
                    }
                    Control::Go => {}
                }
                let now = Instant::now();
                if now >= t0 + after {
                    break;
                }
                let left = t0 + after - now;
                if left > Duration::from_micros(300) {
                    std::thread::sleep(
                        left.saturating_sub(Duration::from_micros(200))
                            .min(Duration::from_millis(50)),
                    );
                } else {
                    std::hint::spin_loop();
                }
            }
        } else if stop.is_set() {
            break 'outer;
        }
        // A deixis stream goes out as the table says (a frame may be dropped under congestion,
        // a robot command overtakes frames, a latched stream's latest is served to late
        // joiners); another writer's topic blocks, at data priority.
        let stream = deixis_schemas::Key::stream_of(&topic).unwrap_or("");
        publishers
            .put(&session, &topic, stream, data)
            .map_err(|e| anyhow::anyhow!("publish {topic}: {e}"))?;
        sent += 1;
        if last_progress.elapsed() > Duration::from_millis(500) {
            eprint!(
                "\rplaying message {sent} at {:.3} s{}   ",
                offset as f64 / 1e9,
                if keys.interactive() {
                    " (space: pause, q: quit)"
                } else {
                    ""
                }
            );
            last_progress = Instant::now();
        }
    }
    keys.restore();
    eprintln!("\rplayed {sent} messages from {} files", args.files.len());
    Ok(ExitCode::SUCCESS)
}

enum Control {
    Go,
    Quit,
    Paused(Duration),
}

/// The space bar and `q` in a terminal (raw mode while playing); nothing otherwise.
struct Keys {
    interactive: bool,
}

impl Keys {
    fn start() -> Self {
        use std::io::IsTerminal as _;
        let interactive =
            std::io::stdin().is_terminal() && crossterm::terminal::enable_raw_mode().is_ok();
        Self { interactive }
    }

    fn interactive(&self) -> bool {
        self.interactive
    }

    fn key(&self) -> Option<char> {
        use crossterm::event::{poll, read, Event, KeyCode};
        if !self.interactive || !poll(Duration::ZERO).unwrap_or(false) {
            return None;
        }
        match read() {
            Ok(Event::Key(k)) => match k.code {
                KeyCode::Char(c) => Some(c),
                _ => None,
            },
            _ => None,
        }
    }

    /// Space pauses until the next space (and says how long); `q` quits.
    fn poll(&self) -> Control {
        match self.key() {
            Some('q') => Control::Quit,
            Some(' ') => Control::Paused(Self::pause()),
            _ => Control::Go,
        }
    }

    fn pause() -> Duration {
        eprint!("\rpaused (space: resume)                          ");
        let start = Instant::now();
        loop {
            if crossterm::event::poll(Duration::from_millis(100)).unwrap_or(false) {
                if let Ok(crossterm::event::Event::Key(k)) = crossterm::event::read() {
                    if k.code == crossterm::event::KeyCode::Char(' ') {
                        return start.elapsed();
                    }
                }
            }
        }
    }

    fn restore(&self) {
        if self.interactive {
            let _ = crossterm::terminal::disable_raw_mode();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Another writer's file (the mcap crate's writer): messages on two channels, written
    /// with their log times out of order across small chunks.
    fn foreign(path: &std::path::Path, chunked: bool, times: &[u64]) {
        let out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        let mut writer = mcap::WriteOptions::new()
            .chunk_size(chunked.then_some(64))
            .use_chunks(chunked)
            .create(out)
            .unwrap();
        let ids: Vec<u16> = ["deixis/s/t/robot/say", "deixis/s/t/speech/words"]
            .iter()
            .map(|topic| {
                writer
                    .add_channel(0, topic, "json", &BTreeMap::new())
                    .unwrap()
            })
            .collect();
        for (i, &t) in times.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: ids[i % 2],
                sequence: u32::try_from(i).unwrap(),
                log_time: t,
                publish_time: t,
            };
            writer
                .write_to_known_channel(&header, format!("{{\"i\":{i}}}").as_bytes())
                .unwrap();
        }
        writer.finish().unwrap();
    }

    fn played(path: &std::path::Path) -> Result<Vec<u64>, String> {
        let file = MappedFile::open(path).unwrap();
        let summary = mcap::Summary::read(file.bytes()).unwrap();
        let topics = summary.as_ref().map_or_else(
            || (1..=2).map(|id| (id, Some(Arc::from("t")))).collect(),
            |s| {
                s.channels
                    .keys()
                    .map(|id| (*id, Some(Arc::from("t"))))
                    .collect()
            },
        );
        let input = Input {
            file: &file,
            summary,
            deixis: false,
            topics,
        };
        let mut ordered = input.ordered()?;
        let mut times = Vec::new();
        while let Some(m) = ordered.next() {
            times.push(m?.0);
        }
        Ok(times)
    }

    #[test]
    fn another_writers_file_streams_in_log_time_order_through_its_chunk_index() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("foreign.mcap");
        let times: Vec<u64> = (0..200).map(|i| (i * 7919) % 200 * 1_000).collect();
        foreign(&path, true, &times);
        let mut sorted = times.clone();
        sorted.sort_unstable();
        assert_eq!(played(&path).unwrap(), sorted);
    }

    #[test]
    fn an_unindexed_file_plays_in_order_and_refuses_a_step_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("linear.mcap");
        let times: Vec<u64> = (0..50).map(|i| i * 1_000).collect();
        foreign(&path, false, &times);
        assert_eq!(played(&path).unwrap(), times);
        let back = dir.path().join("back.mcap");
        foreign(&back, false, &[1_000, 2_000, 1_500, 3_000]);
        let e = played(&back).unwrap_err();
        assert!(
            e.contains("message 3") && e.contains("no chunk index"),
            "{e}"
        );
    }
}
