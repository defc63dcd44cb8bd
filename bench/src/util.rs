//! What the benchmarks share: the `deixis` binary they drive, ports, processes, statistics and
//! their one way of writing a result.

use std::path::{Path, PathBuf};

use anyhow::Context as _;

/// The `deixis` binary built beside this one (`cargo build -p deixis -p deixis-bench` puts both
/// in one target directory); `DEIXIS_BIN` overrides.
pub fn deixis_exe() -> anyhow::Result<PathBuf> {
    if let Some(path) = std::env::var_os("DEIXIS_BIN") {
        return Ok(PathBuf::from(path));
    }
    let me = std::env::current_exe().context("cannot find this benchmark's own binary")?;
    let exe = me.with_file_name(format!("deixis{}", std::env::consts::EXE_SUFFIX));
    anyhow::ensure!(
        exe.exists(),
        "{} does not exist: build it with `cargo build --release -p deixis` (or set DEIXIS_BIN)",
        exe.display()
    );
    Ok(exe)
}

/// This benchmark's own binary (its `publish` and `count` helpers run as processes of their own).
pub fn bench_exe() -> anyhow::Result<PathBuf> {
    std::env::current_exe().context("cannot find this benchmark's own binary")
}

/// A loopback TCP port nobody listens on (yet).
pub fn free_port() -> anyhow::Result<u16> {
    deixis_runtime::process::free_loopback_port().context("cannot find a free loopback port")
}

/// Sends SIGINT to a child, as Ctrl-C would.
pub fn interrupt(child: &std::process::Child) -> anyhow::Result<()> {
    deixis_runtime::process::interrupt(child).context("cannot interrupt a child")
}

/// CPU time a process has used so far, all its threads, user and system, seconds (Linux:
/// `/proc/PID/stat`, in the kernel's fixed 100 ticks a second). `pid` may be `self`.
pub fn cpu_seconds(pid: &str) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The fields after the command name, which is in parentheses and may hold spaces.
    let mut fields = stat.get(stat.rfind(')')? + 2..)?.split_whitespace();
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name.
    let user: f64 = fields.nth(11)?.parse().ok()?;
    let system: f64 = fields.next()?.parse().ok()?;
    Some((user + system) / 100.0)
}

/// Peak resident memory of a running process (a pid, or "self"), bytes (Linux VmHWM).
pub fn peak_rss(pid: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace()
        .nth(1)?
        .parse::<u64>()
        .ok()
        .map(|kb| kb * 1024)
}

/// The value at fraction `p` of sorted values (nearest rank); 0 when there are none.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// The median of some values (the upper one of an even count).
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// Writes a benchmark's JSON result (and prints it).
pub fn write_result(out: &Path, result: &serde_json::Value) -> anyhow::Result<()> {
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let text = serde_json::to_string_pretty(result)?;
    std::fs::write(out, text.clone() + "\n")
        .with_context(|| format!("cannot write {}", out.display()))?;
    println!("{text}");
    Ok(())
}

/// A scratch folder of this run, under the system's temporary folder.
pub fn scratch(name: &str) -> anyhow::Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("deixis-bench-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    Ok(dir)
}

/// `--connect` and `--listen`: how a benchmark's helper process joins the bus (a peer with
/// the defaults of config/default.toml otherwise).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct Endpoints {
    /// Zenoh endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long, value_name = "EP")]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable).
    #[arg(long, value_name = "EP")]
    pub listen: Vec<String>,
}

impl Endpoints {
    /// The bus configuration of a peer on these endpoints.
    pub fn bus(&self) -> deixis_runtime::BusConfig {
        deixis_runtime::BusConfig {
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            ..deixis_runtime::BusConfig::default()
        }
    }
}

/// Frames a camera would give, `count` of them, no two alike: a shaded table with a hand-sized
/// patch moving across it, and sensor noise (Gaussian, 3 levels per channel, seeded). The frame
/// loads of `bench record` and `bench peers` cycle through them, so a compressor meets new
/// pixels in every frame (one frame sent again and again would be a back-reference to it).
pub fn camera_like_pixels(width: u32, height: u32, count: usize) -> Vec<Vec<u8>> {
    use rand::SeedableRng as _;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (w, h) = (width as usize, height as usize);
    (0..count)
        .map(|k| {
            let (px, py) = ((w / 8 + k * w / (2 * count.max(1))), h / 3);
            let mut data = Vec::with_capacity(w * h * 3);
            for y in 0..h {
                for x in 0..w {
                    let patch = x.abs_diff(px) < w / 10 && y.abs_diff(py) < h / 8;
                    for c in 0..3 {
                        let base = if patch {
                            200.0 - 30.0 * c as f64
                        } else {
                            60.0 + 100.0 * (x as f64 / w as f64) + 50.0 * (y as f64 / h as f64)
                                - 15.0 * c as f64
                        };
                        let n = deixis_participant::hand::gaussian(&mut rng) * 3.0;
                        data.push((base + n).round().clamp(0.0, 255.0) as u8);
                    }
                }
            }
            data
        })
        .collect()
}

/// A `width` x `height` RGB camera image of pseudo-random pixels (the same each time), as the
/// frame loads publish and store it.
pub fn rgb_frame(
    width: u32,
    height: u32,
    frame_id: &str,
    envelope: deixis_schemas::Envelope,
) -> deixis_schemas::CameraImage {
    deixis_schemas::CameraImage {
        envelope,
        timestamp: deixis_schemas::FoxgloveTime::default(),
        frame_id: frame_id.into(),
        width,
        height,
        encoding: "rgb8".into(),
        step: width * 3,
        data: (0..width * height * 3)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect(),
        intrinsics: deixis_schemas::Intrinsics {
            width,
            height,
            fx: f64::from(width) * 0.9,
            fy: f64::from(width) * 0.9,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
        },
    }
}

/// `seq arrival_ns` lines, as the arrival-taking subscribers write them.
pub fn read_arrivals(path: &Path) -> anyhow::Result<Vec<(u64, u64)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(text
        .lines()
        .filter_map(|l| {
            let (seq, at) = l.split_once(' ')?;
            Some((seq.parse().ok()?, at.parse().ok()?))
        })
        .collect())
}

/// A process's memory at its peak, KiB: `hwm` is the kernel's high-water mark of its
/// resident set (VmHWM, pages of mapped files included), `anon` the largest anonymous
/// resident memory seen (RssAnon: the heap and stacks, what a program holds itself).
#[derive(Clone, Copy, Debug, Default)]
pub struct MemoryPeak {
    /// VmHWM at the last sample, KiB.
    pub hwm_kib: u64,
    /// The largest RssAnon sampled, KiB.
    pub anon_kib: u64,
    /// The largest RssFile sampled, KiB.
    pub file_kib: u64,
}

/// Runs `command` to its end, sampling its memory every 10 ms (Linux `/proc/PID/status`); an
/// error names the command and how it ended. A peak between the last sample and the exit is
/// missed, so a figure is a lower bound by at most 10 ms of growth.
pub fn run_sampling_memory(command: &mut std::process::Command) -> anyhow::Result<MemoryPeak> {
    let what = format!("{command:?}");
    let mut child = command
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start {what}"))?;
    let mut peak = MemoryPeak::default();
    loop {
        if let Ok(status) = std::fs::read_to_string(format!("/proc/{}/status", child.id())) {
            let field = |name: &str| -> Option<u64> {
                status
                    .lines()
                    .find(|l| l.starts_with(name))?
                    .split_whitespace()
                    .nth(1)?
                    .parse()
                    .ok()
            };
            peak.hwm_kib = peak.hwm_kib.max(field("VmHWM:").unwrap_or(0));
            peak.anon_kib = peak.anon_kib.max(field("RssAnon:").unwrap_or(0));
            peak.file_kib = peak.file_kib.max(field("RssFile:").unwrap_or(0));
        }
        if let Some(status) = child.try_wait()? {
            anyhow::ensure!(status.success(), "{what} failed: {status}");
            return Ok(peak);
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// The messages an MCAP file holds, read by the mcap crate's message stream (the same reader
/// for every MCAP writer a benchmark compares), up to the first record that does not read: a
/// file a kill -9 cut short counts what it holds before the cut.
pub fn count_mcap_messages(file: &Path) -> anyhow::Result<u64> {
    let map = deixis_recordings::MappedFile::open(file)
        .with_context(|| format!("cannot open {}", file.display()))?;
    let mut n = 0;
    let Ok(stream) = mcap::MessageStream::new(map.bytes()) else {
        return Ok(0);
    };
    for message in stream {
        if message.is_err() {
            break;
        }
        n += 1;
    }
    Ok(n)
}

/// Waits for `child`, reading its CPU seconds and peak RSS from /proc every 10 ms until it has
/// exited (a zombie still shows its CPU time until it is reaped): a process the benchmark does
/// not stop itself, whose figures would be gone by the time `wait` returns.
pub fn wait_measured(
    mut child: std::process::Child,
) -> anyhow::Result<(std::process::ExitStatus, Option<f64>, Option<u64>)> {
    let pid = child.id().to_string();
    let (mut cpu, mut peak) = (None, None);
    loop {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        peak = peak_rss(&pid).max(peak);
        cpu = cpu_seconds(&pid).or(cpu);
        let state = stat.rfind(')').and_then(|i| stat.get(i + 2..i + 3));
        if matches!(state, None | Some("Z")) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let status = child
        .wait()
        .context("cannot wait for a benchmark process")?;
    Ok((status, cpu, peak))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bytes on disk of `frames` written as camera events through the session writer (zstd).
    fn stored(frames: &[Vec<u8>]) -> u64 {
        let path = std::env::temp_dir().join(format!(
            "deixis-bench-frames-{}-{}.mcap",
            std::process::id(),
            frames.as_ptr() as usize
        ));
        let mut writer = deixis_recordings::SessionWriter::create(
            &path,
            deixis_recordings::WriteOptions::default(),
        )
        .unwrap();
        let class = deixis_recordings::ChannelClass::Known(deixis_schemas::EventKind::CameraImage);
        for (seq, data) in frames.iter().enumerate() {
            let image = deixis_schemas::CameraImage {
                data: data.clone(),
                ..rgb_frame(320, 240, "camera_0", deixis_schemas::Envelope::default())
            };
            let payload = deixis_schemas::encode(&image);
            let at = seq as u64 * 1_000_000;
            writer
                .write(
                    "deixis/b/s/camera/0/rgb",
                    class,
                    &payload,
                    at,
                    at,
                    seq as u64,
                )
                .unwrap();
        }
        writer.finish().unwrap();
        let len = std::fs::metadata(&path).unwrap().len();
        std::fs::remove_file(&path).unwrap();
        len
    }

    /// The frame load's frames are each new to the compressor: 8 of them take about 8 times
    /// the room of one, where one frame sent 8 times takes barely more than once.
    #[test]
    fn camera_like_frames_do_not_compress_into_each_other() {
        let frames = camera_like_pixels(320, 240, 8);
        assert_eq!(frames.len(), 8);
        assert!(frames.iter().all(|f| f.len() == 320 * 240 * 3));
        let one = stored(&frames[..1]);
        let distinct = stored(&frames);
        let repeated = stored(&vec![frames[0].clone(); 8]);
        assert!(
            distinct > one * 7,
            "8 distinct frames: {distinct} B, one: {one} B"
        );
        assert!(
            repeated < one * 2,
            "one frame 8 times: {repeated} B, one: {one} B"
        );
        // Still a camera's picture, not noise: zstd keeps it well under its base64 size.
        assert!(one < 320 * 240 * 4, "one frame: {one} B");
    }
}
