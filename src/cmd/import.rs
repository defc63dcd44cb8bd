//! `deixis import`: a lab's earlier recordings (ROS 1 bags, ROS 2 MCAP files) as deixis
//! sessions. Mapped topics become deixis streams with their original times: `sensor_msgs/Image`
//! to `camera/<id>/rgb` (rgb8, bgr8, rgba8, bgra8, mono8) or `camera/<id>/depth` (16UC1 mm, or
//! 32FC1 m), `sensor_msgs/CameraInfo` to the session's `calibration` (and each camera image's
//! intrinsics), and `audio_common_msgs/AudioData[Stamped]` (16-bit PCM) to `audio/<mic>`. The
//! session then replays like a recorded one (`deixis replay --swap landmarks=mediapipe --swap
//! speech=whisper`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context as _};
use clap::Args;
use deixis_recordings::ros::{
    is_bag, read_bag, read_ros2_mcap, RosAudio, RosCameraInfo, RosImage, RosMessage,
};
use deixis_recordings::{ChannelClass, SessionWriter, WriteOptions, SESSION_METADATA};
use deixis_schemas::{
    streams, AudioChunk, Calibration, CameraCalibration, CameraImage, Envelope, EventKind,
    FoxgloveTime, Intrinsics, Pose, DEPTH_ENCODING, RGB_ENCODING,
};

#[derive(Args, Debug)]
pub struct ImportArgs {
    /// A ROS 1 bag (format 2.0, uncompressed or LZ4) or a ROS 2 MCAP file (CDR).
    input: PathBuf,
    /// TOPIC=STREAM, one per topic to bring in: camera/<id>/rgb, camera/<id>/depth,
    /// camera/<id>/calibration (a CameraInfo topic) or audio/<mic>. Other topics are left out.
    #[arg(long = "map", value_name = "TOPIC=STREAM", required = true)]
    maps: Vec<String>,
    /// The session file to write.
    #[arg(long, value_name = "SESSION.mcap")]
    out: PathBuf,
    /// The scene the session took place in (the simulated Panda's world in a replay): a built-in
    /// name (fetch_tools, open_drawers, referent_*).
    #[arg(long, default_value = "fetch_tools")]
    scene: String,
    /// Study name (in the topics and metadata).
    #[arg(long, default_value = "imported")]
    study: String,
    /// Session name (default: the input's file stem).
    #[arg(long)]
    session: Option<String>,
    /// The audio's sample rate, Hz (AudioData carries none).
    #[arg(long, default_value_t = 16_000)]
    audio_rate_hz: u32,
    /// The audio's interleaved channels.
    #[arg(long, default_value_t = 1)]
    audio_channels: u16,
}

/// What a mapped topic becomes.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Target {
    Rgb(String),
    Depth(String),
    Info(String),
    Audio(String),
}

impl Target {
    fn parse(stream: &str) -> Option<Self> {
        let id_ok = |s: &str| {
            !s.is_empty()
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        };
        if let Some(mic) = streams::AUDIO.id_of(stream) {
            return id_ok(mic).then(|| Self::Audio(mic.into()));
        }
        match EventKind::of_camera_stream(stream)? {
            (id, _) if !id_ok(id) => None,
            (id, EventKind::CameraImage) => Some(Self::Rgb(id.into())),
            (id, EventKind::DepthImage) => Some(Self::Depth(id.into())),
            (id, EventKind::FoxgloveCalibration) => Some(Self::Info(id.into())),
            _ => None,
        }
    }
}

/// The image as deixis stores it: rgb8, or 16UC1 millimetres for depth.
fn convert(image: &RosImage, depth: bool) -> Result<(String, u32, Vec<u8>), String> {
    let (w, h) = (image.width as usize, image.height as usize);
    let step = image.step as usize;
    let row = |y: usize| &image.data[y * step..];
    if depth {
        let size = if image.encoding == "32FC1" { 4 } else { 2 };
        if step < w * size {
            return Err(format!(
                "step {step} is less than {w} pixels of {size} bytes"
            ));
        }
        let mut out = Vec::with_capacity(w * h * 2);
        match image.encoding.as_str() {
            "16UC1" | "mono16" => {
                for y in 0..h {
                    for x in 0..w {
                        let b = &row(y)[x * 2..x * 2 + 2];
                        let v = if image.is_bigendian {
                            u16::from_be_bytes([b[0], b[1]])
                        } else {
                            u16::from_le_bytes([b[0], b[1]])
                        };
                        out.extend_from_slice(&v.to_le_bytes());
                    }
                }
            }
            "32FC1" => {
                for y in 0..h {
                    for x in 0..w {
                        let b: [u8; 4] = row(y)[x * 4..x * 4 + 4].try_into().unwrap_or([0; 4]);
                        let m = if image.is_bigendian {
                            f32::from_be_bytes(b)
                        } else {
                            f32::from_le_bytes(b)
                        };
                        // No return (NaN, 0, negative) is 0, as deixis's depth images have it.
                        let mm = if m.is_finite() && m > 0.0 {
                            (f64::from(m) * 1000.0).round().min(65535.0) as u16
                        } else {
                            0
                        };
                        out.extend_from_slice(&mm.to_le_bytes());
                    }
                }
            }
            other => {
                return Err(format!(
                    "depth encoding {other:?} (16UC1, mono16 or 32FC1 are read)"
                ))
            }
        }
        return Ok((DEPTH_ENCODING.into(), (w * 2) as u32, out));
    }
    let (channels, order): (usize, [usize; 3]) = match image.encoding.as_str() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" => (1, [0, 0, 0]),
        other => {
            return Err(format!(
                "image encoding {other:?} (rgb8, bgr8, rgba8, bgra8 or mono8 are read)"
            ))
        }
    };
    if step < w * channels {
        return Err(format!(
            "step {step} is less than {w} pixels of {channels} bytes"
        ));
    }
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        let r = row(y);
        for x in 0..w {
            let p = &r[x * channels..];
            out.extend(order.iter().map(|i| p[*i]));
        }
    }
    Ok((RGB_ENCODING.into(), (w * 3) as u32, out))
}

fn intrinsics_of(info: &RosCameraInfo) -> Intrinsics {
    Intrinsics {
        width: info.width,
        height: info.height,
        fx: info.k[0],
        fy: info.k[4],
        cx: info.k[2],
        cy: info.k[5],
    }
}

pub fn run(args: &ImportArgs) -> anyhow::Result<ExitCode> {
    let mut map: BTreeMap<String, Target> = BTreeMap::new();
    for m in &args.maps {
        let (topic, stream) = m
            .split_once('=')
            .with_context(|| format!("--map {m:?}: expected TOPIC=STREAM"))?;
        let target = Target::parse(stream).with_context(|| {
            format!("--map {m:?}: {stream:?} is not camera/<id>/rgb, camera/<id>/depth, camera/<id>/calibration or audio/<mic>")
        })?;
        if map.insert(topic.to_string(), target).is_some() {
            bail!("--map {m:?}: topic {topic} is mapped twice");
        }
    }
    let Some(scene) = deixis_participant::Scene::built_in(&args.scene) else {
        bail!(
            "--scene {:?}: no such scene (built in: fetch_tools, open_drawers, referent_compact, referent_neutral, referent_sparse)",
            args.scene
        );
    };
    anyhow::ensure!(
        args.audio_rate_hz > 0 && args.audio_channels > 0,
        "--audio-rate-hz and --audio-channels must be positive"
    );
    let input = args.input.display().to_string();
    // Read whole: the converted messages are held until they are written in time order.
    let data = std::fs::read(&args.input).with_context(|| input.clone())?;
    let bytes: &[u8] = &data;
    let messages: Vec<RosMessage> = if is_bag(bytes) {
        read_bag(bytes).map_err(|e| anyhow::anyhow!("{input}: {e}"))?
    } else if bytes.starts_with(b"\x89MCAP") {
        read_ros2_mcap(bytes).map_err(|e| anyhow::anyhow!("{input}: {e}"))?
    } else {
        bail!("{input}: neither a ROS 1 bag (#ROSBAG V2.0) nor an MCAP file");
    };
    for topic in map.keys() {
        if !messages.iter().any(|m| &m.topic == topic) {
            let mut topics: Vec<&str> = messages.iter().map(|m| m.topic.as_str()).collect();
            topics.sort_unstable();
            topics.dedup();
            bail!("{input}: --map names topic {topic}, which the recording does not hold (it holds {})", topics.join(", "));
        }
    }
    // The calibration first (images carry their camera's intrinsics).
    let mut infos: BTreeMap<String, (RosCameraInfo, u64)> = BTreeMap::new();
    for m in &messages {
        if let Some(Target::Info(id)) = map.get(&m.topic) {
            if !infos.contains_key(id) {
                let info = RosCameraInfo::decode(m).map_err(|e| anyhow::anyhow!("{input}: {e}"))?;
                infos.insert(id.clone(), (info, m.time_ns));
            }
        }
    }
    let session = args.session.clone().unwrap_or_else(|| {
        args.input
            .file_stem()
            .map_or("imported".into(), |s| s.to_string_lossy().into_owned())
    });
    let partial = PathBuf::from(format!("{}.partial", args.out.display()));
    let result = write(args, &scene, &session, &messages, &map, &infos, &partial);
    match result {
        Ok(report) => {
            deixis_recordings::rename_synced(&partial, &args.out)
                .with_context(|| args.out.display().to_string())?;
            println!(
                "imported {} of {} messages from {input} into {} (session {session}, scene {}): {}",
                report.values().sum::<u64>(),
                messages.len(),
                args.out.display(),
                args.scene,
                report
                    .iter()
                    .map(|(s, n)| format!("{s} {n}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&partial);
            Err(e)
        }
    }
}

fn write(
    args: &ImportArgs,
    scene: &deixis_participant::Scene,
    session: &str,
    messages: &[RosMessage],
    map: &BTreeMap<String, Target>,
    infos: &BTreeMap<String, (RosCameraInfo, u64)>,
    partial: &Path,
) -> anyhow::Result<BTreeMap<String, u64>> {
    let input = args.input.display().to_string();
    let mut writer = SessionWriter::create(partial, WriteOptions::default())?;
    let mut meta = BTreeMap::new();
    meta.insert("study".to_string(), args.study.clone());
    meta.insert("session".to_string(), session.to_string());
    meta.insert("participant".to_string(), "imported".to_string());
    meta.insert("task".to_string(), scene.task.name().to_string());
    meta.insert("scene".to_string(), scene.name.clone());
    meta.insert("seed".to_string(), "0".to_string());
    meta.insert(
        "imported_from".to_string(),
        args.input
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
    );
    meta.insert(
        "generator".to_string(),
        format!("deixis-import/{}", env!("CARGO_PKG_VERSION")),
    );
    meta.insert(
        "schema_version".to_string(),
        deixis_schemas::SCHEMA_VERSION.to_string(),
    );
    writer.metadata(SESSION_METADATA, &meta)?;
    let prefix = deixis_schemas::Key::session_prefix(&args.study, session);
    let mut events = deixis_runtime::OneShot::new(
        "import",
        concat!("deixis-import/", env!("CARGO_PKG_VERSION")),
    );
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut put = |writer: &mut SessionWriter<_>,
                   stream: &str,
                   payload: &[u8],
                   log: u64,
                   publish: u64,
                   seq: u64|
     -> anyhow::Result<()> {
        let class = EventKind::of_stream(stream).map_or(ChannelClass::Unknown, ChannelClass::Known);
        writer.write(
            &format!("{prefix}{stream}"),
            class,
            payload,
            log,
            publish,
            seq,
        )?;
        writer.tick(log)?;
        *counts.entry(stream.to_string()).or_insert(0) += 1;
        Ok(())
    };
    // The calibration, at the first CameraInfo's time.
    let mut calibration = None;
    if let Some(at) = infos.values().map(|(_, t)| *t).min() {
        let cameras = infos
            .iter()
            .map(|(id, (info, _))| CameraCalibration {
                camera_id: id.clone(),
                frame_id: if info.frame_id.is_empty() {
                    format!("camera_{id}")
                } else {
                    info.frame_id.clone()
                },
                intrinsics: intrinsics_of(info),
                // Where each camera stood is not in a CameraInfo: the base frame until a lab
                // calibrates its rig.
                base_from_camera: Pose {
                    translation_m: [0.0; 3],
                    rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                },
            })
            .collect();
        let c = Calibration {
            envelope: Envelope::default(),
            cameras,
        };
        let (seq, payload) = events.encode(&streams::CALIBRATION, c, at);
        put(
            &mut writer,
            streams::CALIBRATION.name(),
            &payload,
            at,
            at,
            seq,
        )?;
        calibration = Some((payload, at));
    }
    for m in messages {
        let Some(target) = map.get(&m.topic) else {
            continue;
        };
        let at = m.time_ns;
        let bad = |e: String| anyhow::anyhow!("{input}: {} message at {at} ns: {e}", m.topic);
        match target {
            Target::Info(_) => {}
            Target::Rgb(id) | Target::Depth(id) => {
                let image = RosImage::decode(m).map_err(|e| anyhow::anyhow!("{input}: {e}"))?;
                let depth = matches!(target, Target::Depth(_));
                let (encoding, step, data) = convert(&image, depth).map_err(bad)?;
                let stream = if depth {
                    streams::CAMERA_DEPTH.of(id)
                } else {
                    streams::CAMERA_RGB.of(id)
                };
                let intrinsics = infos.get(id).map_or_else(
                    // No CameraInfo: a 60-degree lens centred on the image.
                    || {
                        let f = f64::from(image.width) / 2.0 / 30f64.to_radians().tan();
                        Intrinsics {
                            width: image.width,
                            height: image.height,
                            fx: f,
                            fy: f,
                            cx: f64::from(image.width) / 2.0,
                            cy: f64::from(image.height) / 2.0,
                        }
                    },
                    |(info, _)| intrinsics_of(info),
                );
                let stamp = if image.stamp_ns > 0 {
                    image.stamp_ns
                } else {
                    at
                };
                let event = CameraImage {
                    envelope: Envelope::default(),
                    timestamp: FoxgloveTime::from_ns(stamp),
                    frame_id: if image.frame_id.is_empty() {
                        format!("camera_{id}")
                    } else {
                        image.frame_id.clone()
                    },
                    width: image.width,
                    height: image.height,
                    encoding,
                    step,
                    data,
                    intrinsics,
                };
                let (seq, payload) = events.encode(&stream, event, stamp);
                put(&mut writer, stream.name(), &payload, at, stamp, seq)?;
            }
            Target::Audio(mic) => {
                let audio = RosAudio::decode(m).map_err(|e| anyhow::anyhow!("{input}: {e}"))?;
                let frame = 2 * usize::from(args.audio_channels);
                if audio.data.len() % frame != 0 {
                    return Err(bad(format!(
                        "{} bytes is not whole frames of {} channels of 16-bit samples",
                        audio.data.len(),
                        args.audio_channels
                    )));
                }
                let stream = streams::AUDIO.of(mic);
                // An unstamped chunk was captured its own length before it was recorded.
                let captured = audio.stamp_ns.unwrap_or_else(|| {
                    let frames = (audio.data.len() / frame) as u64;
                    at.saturating_sub(frames * 1_000_000_000 / u64::from(args.audio_rate_hz))
                });
                let event = AudioChunk {
                    envelope: Envelope::default(),
                    stamp_ns: captured,
                    sample_rate_hz: args.audio_rate_hz,
                    channels: args.audio_channels,
                    data: audio.data,
                };
                let (seq, payload) = events.encode(&stream, event, captured);
                put(&mut writer, stream.name(), &payload, at, captured, seq)?;
            }
        }
    }
    if let Some((payload, at)) = calibration {
        writer.attach(
            deixis_recordings::CALIBRATION_ATTACHMENT,
            "application/json",
            &payload,
            at,
        )?;
    }
    writer.finish_synced()?;
    Ok(counts)
}
