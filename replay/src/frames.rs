//! Camera frames of a recording: which cameras it has, and one camera's image by index, by
//! time or at a trial's deictic word, as RGB (depth as grey levels). `deixis frame` and the
//! report's thumbnails both read frames through here.
//!
//! A camera recorded on the video lane (`camera/<id>/video`) is decoded from its group's
//! keyframe to the frame wanted, through the same decoder and colour matrix the live agents
//! use (deixis-video), so a frame read here is the frame they saw. Depth on the RVL lane
//! (`camera/<id>/compressed_depth`) decodes to the millimetres the camera made.

use std::path::Path;

use deixis_panda::render::Image;
use deixis_recordings::MappedFile;
use deixis_schemas::{
    decode, streams, CameraImage, CompressedImage, CompressedVideo, Key, DEPTH_ENCODING,
    RGB_ENCODING,
};

use crate::rerun::ReplayError;

/// Which frame of a camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pick {
    /// The n-th, from 0.
    Index(usize),
    /// The first at or after this log time, ns (else the last before it).
    At(u64),
}

/// A frame found.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Its topic.
    pub topic: String,
    /// Its index among the camera's frames.
    pub index: usize,
    /// Its log time, ns.
    pub log_time: u64,
    /// The picture.
    pub image: Image,
}

fn input(path: &Path, reason: String) -> ReplayError {
    ReplayError::Input {
        path: path.to_path_buf(),
        reason,
    }
}

/// The camera ids of a recording (from its RGB, video and depth channels), sorted.
pub fn cameras(path: &Path) -> Result<Vec<String>, ReplayError> {
    let info = deixis_recordings::info(path)?;
    let mut ids: Vec<String> = info
        .channels
        .iter()
        .filter_map(|c| {
            let stream = Key::stream_of(&c.topic)?;
            streams::CAMERA_RGB
                .id_of(stream)
                .or_else(|| streams::CAMERA_VIDEO.id_of(stream))
                .or_else(|| streams::CAMERA_DEPTH.id_of(stream))
                .or_else(|| streams::CAMERA_COMPRESSED_DEPTH.id_of(stream))
                .map(str::to_string)
        })
        .collect();
    ids.sort();
    ids.dedup();
    Ok(ids)
}

/// One camera's frame: `camera`'s RGB (or depth) image chosen by `pick`.
pub fn frame(path: &Path, camera: &str, depth: bool, pick: Pick) -> Result<Frame, ReplayError> {
    let known = cameras(path)?;
    if !known.iter().any(|c| c == camera) {
        return Err(input(
            path,
            format!(
                "no camera {camera:?} (cameras: {})",
                if known.is_empty() {
                    "none".to_string()
                } else {
                    known.join(", ")
                }
            ),
        ));
    }
    let file = MappedFile::open(path)?;
    let stream = if depth {
        depth_stream(path, camera)?
    } else {
        rgb_stream(path, camera)?
    };
    let video = streams::CAMERA_VIDEO.id_of(&stream).is_some();
    let bad = |e: mcap::McapError| {
        input(
            path,
            format!("{e} (a cut file can be recovered with `deixis recover`)"),
        )
    };
    let mut seen = 0;
    let mut last: Option<(usize, mcap::Message<'_>)> = None;
    let mut group = Group::default();
    for message in mcap::MessageStream::new(file.bytes()).map_err(bad)? {
        let message = message.map_err(bad)?;
        if Key::stream_of(&message.channel.topic) != Some(stream.as_str()) {
            continue;
        }
        if video {
            group.push(path, &message)?;
        }
        let hit = match pick {
            Pick::Index(n) => seen == n,
            Pick::At(t) => message.log_time >= t,
        };
        if hit {
            return if video {
                group.picture(path, seen, &message)
            } else {
                picture(path, seen, &message)
            };
        }
        last = Some((seen, message));
        seen += 1;
    }
    match (pick, last) {
        (Pick::At(_), Some((index, message))) if video => group.picture(path, index, &message),
        (Pick::At(_), Some((index, message))) => picture(path, index, &message),
        (Pick::Index(n), _) => Err(input(
            path,
            format!(
                "no frame {n} on {stream} ({seen} frames, 0 to {})",
                seen.saturating_sub(1)
            ),
        )),
        (Pick::At(_), None) => Err(input(path, format!("no frames on {stream}"))),
    }
}

fn picture(path: &Path, index: usize, message: &mcap::Message<'_>) -> Result<Frame, ReplayError> {
    let bad = |e: String| {
        input(
            path,
            format!("{}: frame {index}: {e}", message.channel.topic),
        )
    };
    let compressed_depth = Key::stream_of(&message.channel.topic)
        .is_some_and(|s| streams::CAMERA_COMPRESSED_DEPTH.id_of(s).is_some());
    let image: CameraImage = if compressed_depth {
        let frame: CompressedImage = decode(&message.data).map_err(|e| bad(e.to_string()))?;
        deixis_video::rvl::decompress(&frame).map_err(|e| bad(e.to_string()))?
    } else {
        decode(&message.data).map_err(|e| bad(e.to_string()))?
    };
    let (w, h) = (image.width as usize, image.height as usize);
    let rgb: Vec<u8> = match image.encoding.as_str() {
        RGB_ENCODING if Some(image.data.len()) == w.checked_mul(h * 3) => image.data,
        DEPTH_ENCODING if Some(image.data.len()) == w.checked_mul(h * 2) => {
            let depth: Vec<u16> = image
                .data
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]]))
                .collect();
            let max = depth.iter().copied().max().unwrap_or(1).max(1);
            depth
                .iter()
                .flat_map(|d| [(u32::from(*d) * 255 / u32::from(max)) as u8; 3])
                .collect()
        }
        other => {
            return Err(input(
                path,
                format!(
                    "{}: frame {index} has encoding {other} and {} bytes for {w} x {h}",
                    message.channel.topic,
                    image.data.len()
                ),
            ))
        }
    };
    Ok(Frame {
        topic: message.channel.topic.clone(),
        index,
        log_time: message.log_time,
        image: Image {
            width: w,
            height: h,
            rgb,
        },
    })
}

/// `image` scaled down (box filter) to at most `max_width` pixels wide, for thumbnails.
pub fn thumbnail(image: &Image, max_width: usize) -> Image {
    if image.width <= max_width || image.width == 0 || image.height == 0 {
        return image.clone();
    }
    let width = max_width.max(1);
    let height = (image.height * width / image.width).max(1);
    let mut rgb = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        let (y0, y1) = (
            y * image.height / height,
            ((y + 1) * image.height / height).max(y * image.height / height + 1),
        );
        for x in 0..width {
            let (x0, x1) = (
                x * image.width / width,
                ((x + 1) * image.width / width).max(x * image.width / width + 1),
            );
            let mut sum = [0_u32; 3];
            for yy in y0..y1 {
                for xx in x0..x1 {
                    let i = (yy * image.width + xx) * 3;
                    for (total, v) in sum.iter_mut().zip(&image.rgb[i..i + 3]) {
                        *total += u32::from(*v);
                    }
                }
            }
            let n = ((y1 - y0) * (x1 - x0)) as u32;
            rgb.extend(sum.map(|s| (s / n) as u8));
        }
    }
    Image { width, height, rgb }
}

/// One pass over a session: for each of `times` (ns), `camera`'s first RGB frame at or after
/// it (else the last before it). `None` where the camera has no frames at all.
pub fn frames_at(
    path: &Path,
    camera: &str,
    times: &[u64],
) -> Result<Vec<Option<Frame>>, ReplayError> {
    let file = MappedFile::open(path)?;
    let stream = rgb_stream(path, camera)?;
    let video = streams::CAMERA_VIDEO.id_of(&stream).is_some();
    let mut group = Group::default();
    let bad = |e: mcap::McapError| {
        input(
            path,
            format!("{e} (a cut file can be recovered with `deixis recover`)"),
        )
    };
    let mut out: Vec<Option<Frame>> = vec![None; times.len()];
    let mut open: Vec<usize> = (0..times.len()).collect();
    let mut index = 0;
    let mut last: Option<(usize, mcap::Message<'_>)> = None;
    for message in mcap::MessageStream::new(file.bytes()).map_err(bad)? {
        if open.is_empty() {
            break;
        }
        let message = message.map_err(bad)?;
        if Key::stream_of(&message.channel.topic) != Some(stream.as_str()) {
            continue;
        }
        if video {
            group.push(path, &message)?;
        }
        let (due, rest): (Vec<usize>, Vec<usize>) =
            open.iter().partition(|i| message.log_time >= times[**i]);
        if !due.is_empty() {
            let frame = if video {
                group.picture(path, index, &message)?
            } else {
                picture(path, index, &message)?
            };
            for i in due {
                out[i] = Some(frame.clone());
            }
        }
        open = rest;
        last = Some((index, message));
        index += 1;
    }
    if let (false, Some((i, message))) = (open.is_empty(), last) {
        let frame = if video {
            group.picture(path, i, &message)?
        } else {
            picture(path, i, &message)?
        };
        for j in open {
            out[j] = Some(frame.clone());
        }
    }
    Ok(out)
}

/// The stream of a camera's RGB in this file: its video lane if the file has one, else its raw
/// frames.
fn rgb_stream(path: &Path, camera: &str) -> Result<String, ReplayError> {
    lane_in_file(
        path,
        streams::CAMERA_VIDEO.of(camera).name(),
        streams::CAMERA_RGB.of(camera).name(),
    )
}

/// The stream of a camera's depth in this file: its RVL lane if the file has one, else its raw
/// frames.
fn depth_stream(path: &Path, camera: &str) -> Result<String, ReplayError> {
    lane_in_file(
        path,
        streams::CAMERA_COMPRESSED_DEPTH.of(camera).name(),
        streams::CAMERA_DEPTH.of(camera).name(),
    )
}

/// `compressed` if the file has a channel of that stream, else `raw`.
fn lane_in_file(path: &Path, compressed: &str, raw: &str) -> Result<String, ReplayError> {
    let has = deixis_recordings::info(path)?
        .channels
        .iter()
        .any(|c| Key::stream_of(&c.topic) == Some(compressed));
    Ok(if has { compressed } else { raw }.to_string())
}

/// A video stream's frames since its last keyframe: what decodes the newest of them.
#[derive(Default)]
struct Group {
    frames: Vec<CompressedVideo>,
}

impl Group {
    fn push(&mut self, path: &Path, message: &mcap::Message<'_>) -> Result<(), ReplayError> {
        let frame: CompressedVideo = decode(&message.data)
            .map_err(|e| input(path, format!("{}: {e}", message.channel.topic)))?;
        if deixis_video::is_keyframe(&frame.data) {
            self.frames.clear();
        }
        self.frames.push(frame);
        Ok(())
    }

    /// The newest frame, decoded from its group's keyframe (the frame of `message`).
    fn picture(
        &self,
        path: &Path,
        index: usize,
        message: &mcap::Message<'_>,
    ) -> Result<Frame, ReplayError> {
        let topic = &message.channel.topic;
        let mut frames = deixis_video::VideoFrames::new();
        let mut image = None;
        for frame in &self.frames {
            image = frames
                .push("camera", frame)
                .map_err(|e| input(path, format!("{topic}: frame {index}: {e}")))?;
        }
        let image = image.ok_or_else(|| {
            input(
                path,
                format!(
                    "{topic}: frame {index} cannot be decoded (no keyframe before it, or a \
                     frame of its group is missing)"
                ),
            )
        })?;
        Ok(Frame {
            topic: topic.clone(),
            index,
            log_time: message.log_time,
            image: Image {
                width: image.width as usize,
                height: image.height as usize,
                rgb: image.data,
            },
        })
    }
}
