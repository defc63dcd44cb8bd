//! `deixis play`: republish recorded sessions on Zenoh with their original timing.
//!
//! Messages of all files are merged in log-time order and each is sent when the monotonic
//! clock reaches its recorded offset (divided by the rate): the schedule is absolute, so a
//! late message does not delay the ones after it (no sleeping of gaps). The last 200 µs before
//! a deadline are spun, not slept. In a terminal, the space bar pauses and resumes (the
//! schedule shifts by the pause); `q` stops.
#![allow(clippy::disallowed_methods)] // playback is wall-clock by nature; it records nothing

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Args;
use deixis_recordings::MappedFile;
use zenoh::qos::CongestionControl;
use zenoh::Wait as _;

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
    /// Write each message's send-time error (ns) to this file, one per line (for benchmarks).
    #[arg(long, hide = true)]
    timing_out: Option<PathBuf>,
    #[command(flatten)]
    bus: BusArgs,
}

struct Item {
    log_ns: u64,
    file: usize,
    topic: String,
    data: Vec<u8>,
}

/// Every selected message of the files, merged by (log time, file, order in file). Streams
/// each file once (memory holds only the selected messages' index).
fn messages(args: &PlayArgs, maps: &[MappedFile]) -> anyhow::Result<Vec<Item>> {
    let include = args
        .topics
        .as_deref()
        .map(regex::Regex::new)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--topics: {e}"))?;
    let exclude = args
        .exclude
        .as_deref()
        .map(regex::Regex::new)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--exclude: {e}"))?;
    let mut all = Vec::new();
    for (i, m) in maps.iter().enumerate() {
        let stream = mcap::MessageStream::new(m.bytes())
            .map_err(|e| anyhow::anyhow!("{}: {e}", m.path().display()))?;
        for msg in stream {
            let msg = msg.map_err(|e| {
                anyhow::anyhow!(
                    "{}: {e} (a cut file can be recovered with `deixis recover`)",
                    m.path().display()
                )
            })?;
            let topic = &msg.channel.topic;
            if include.as_ref().is_some_and(|r| !r.is_match(topic))
                || exclude.as_ref().is_some_and(|r| r.is_match(topic))
            {
                continue;
            }
            let topic = match &args.session {
                Some(s) => {
                    let mut parts: Vec<&str> = topic.splitn(4, '/').collect();
                    if parts.len() == 4 {
                        parts[2] = s;
                    }
                    parts.join("/")
                }
                None => topic.clone(),
            };
            all.push(Item {
                log_ns: msg.log_time,
                file: i,
                topic,
                data: msg.data.into_owned(),
            });
        }
    }
    all.sort_by_key(|m| (m.log_ns, m.file));
    Ok(all)
}

pub fn run(args: &PlayArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.rate.is_finite() && args.rate >= 0.0,
        "--rate must be 0 or more, not {}",
        args.rate
    );
    let maps: Vec<MappedFile> = args
        .files
        .iter()
        .map(|p| deixis_recordings::info(p).and_then(|_| MappedFile::open(p)))
        .collect::<Result<_, _>>()?;
    let all = messages(args, &maps)?;
    let Some(first) = all.first().map(|m| m.log_ns) else {
        anyhow::bail!("nothing to play: no message matches");
    };
    let from = first + args.start.map_or(0, |s| (s.max(0.0) * 1e9) as u64);
    let to = args
        .end
        .map_or(u64::MAX, |e| first + (e.max(0.0) * 1e9) as u64);
    let items: Vec<&Item> = all
        .iter()
        .filter(|m| m.log_ns >= from && m.log_ns <= to)
        .collect();
    anyhow::ensure!(
        !items.is_empty(),
        "nothing to play between --start and --end"
    );
    let config = args.bus.resolve()?;
    let stop = stop_on_signals()?;
    let session = deixis_runtime::open_session(&config.bus)?;
    let mut publishers = std::collections::BTreeMap::new();
    let keys = Keys::start();
    let mut errors: Vec<i64> = Vec::new();
    let total = items.len();
    let mut sent = 0_u64;
    'outer: loop {
        let mut t0 = Instant::now();
        let mut last_progress = Instant::now();
        for (k, m) in items.iter().enumerate() {
            let offset = m.log_ns - from;
            if args.rate > 0.0 {
                let due = t0 + Duration::from_secs_f64(offset as f64 / 1e9 / args.rate);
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
                    if now >= t0 + Duration::from_secs_f64(offset as f64 / 1e9 / args.rate) {
                        break;
                    }
                    let left = t0 + Duration::from_secs_f64(offset as f64 / 1e9 / args.rate) - now;
                    if left > Duration::from_micros(300) {
                        std::thread::sleep(
                            left.saturating_sub(Duration::from_micros(200))
                                .min(Duration::from_millis(50)),
                        );
                    } else {
                        std::hint::spin_loop();
                    }
                }
                let late = Instant::now().saturating_duration_since(due).as_nanos() as i64;
                if args.timing_out.is_some() {
                    errors.push(late);
                }
            } else if stop.is_set() {
                break 'outer;
            }
            if !publishers.contains_key(&m.topic) {
                let p = session
                    .declare_publisher(m.topic.clone())
                    .congestion_control(CongestionControl::Block)
                    .wait()
                    .map_err(|e| anyhow::anyhow!("publisher {}: {e}", m.topic))?;
                publishers.insert(m.topic.clone(), p);
            }
            if let Some(p) = publishers.get(&m.topic) {
                p.put(m.data.clone())
                    .wait()
                    .map_err(|e| anyhow::anyhow!("publish {}: {e}", m.topic))?;
            }
            sent += 1;
            if last_progress.elapsed() > Duration::from_millis(500) {
                eprint!(
                    "\rplaying {}/{total} at {:.3} s{}   ",
                    k + 1,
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
        if !args.repeat {
            break;
        }
    }
    keys.restore();
    eprintln!("\rplayed {sent} messages from {} files", args.files.len());
    if let Some(path) = &args.timing_out {
        let text = errors.iter().fold(String::new(), |mut s, e| {
            use std::fmt::Write as _;
            let _ = writeln!(s, "{e}");
            s
        });
        std::fs::write(path, text)?;
    }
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
