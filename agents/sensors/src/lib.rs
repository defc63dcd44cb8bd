//! A load generator with a realistic shape: three calibrated RGB-D cameras at 30 Hz, per-camera
//! hand landmarks, the fused hand state, and an utterance with a pointing gesture every few
//! seconds. Deterministic: a component on the runtime, drawing noise from its seeded RNG.
//!
//! It stands in for real sensors in demos, tests and benchmarks; the simulated participant and
//! ray-cast cameras of a synthetic study are a different agent.

use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::streams;
use deixis_schemas::{
    Calibration, CameraCalibration, CameraHands, CameraImage, Envelope, FoxgloveTime, Gesture,
    Hand2D, Hand3D, HandState, Handedness, Intrinsics, Landmark2D, Pose, SpeechWords, Word,
    DEPTH_ENCODING, LANDMARK_COUNT, RGB_ENCODING,
};
use rand::RngCore;

/// What to publish.
#[derive(Clone, Debug, PartialEq)]
pub struct FakeSensorsConfig {
    /// Number of cameras.
    pub cameras: u32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Stop after this many frame sets (None: run until stopped).
    pub frames: Option<u64>,
    /// Seconds between utterances.
    pub utterance_every_s: f64,
    /// The cameras' RGB as H.264 on `camera/<id>/video` with these settings (`None`: raw
    /// `rgb8` frames on `camera/<id>/rgb`).
    pub video: Option<deixis_video::H264Settings>,
    /// The cameras' depth as lossless RVL on `camera/<id>/compressed_depth` (`false`: raw
    /// `16UC1` frames on `camera/<id>/depth`).
    pub rvl_depth: bool,
}

impl Default for FakeSensorsConfig {
    fn default() -> Self {
        Self {
            cameras: 3,
            width: 320,
            height: 240,
            rate_hz: 30.0,
            frames: None,
            utterance_every_s: 4.0,
            video: None,
            rvl_depth: false,
        }
    }
}

/// The fake sensor agent.
pub struct FakeSensors {
    config: FakeSensorsConfig,
    frame: u64,
    started_ns: u64,
    rgb: Vec<u8>,
    depth: Vec<u8>,
    /// One row's noise.
    noise: Vec<u8>,
    /// The cameras' encoders (the video lane).
    encoders: Option<deixis_video::VideoPublisher>,
}

const TOKEN_FRAME: u64 = 0;

impl FakeSensors {
    /// A generator with this configuration.
    pub fn new(config: FakeSensorsConfig) -> Self {
        Self {
            frame: 0,
            started_ns: 0,
            rgb: Vec::new(),
            depth: Vec::new(),
            noise: Vec::new(),
            encoders: config.video.map(deixis_video::VideoPublisher::new),
            config,
        }
    }

    fn intrinsics(&self) -> Intrinsics {
        let (w, h) = (f64::from(self.config.width), f64::from(self.config.height));
        Intrinsics {
            width: self.config.width,
            height: self.config.height,
            fx: w * 0.9,
            fy: w * 0.9,
            cx: w / 2.0,
            cy: h / 2.0,
        }
    }

    fn period_ns(&self) -> u64 {
        (1e9 / self.config.rate_hz.max(0.001)) as u64
    }

    /// Renders a shaded gradient with a moving blob (the hand) and sensor noise.
    fn render(&mut self, camera: u32, ctx: &mut Context<'_>) {
        let (w, h) = (self.config.width as usize, self.config.height as usize);
        self.rgb.resize(w * h * 3, 0);
        self.depth.resize(w * h * 2, 0);
        let t = self.frame as f64 / self.config.rate_hz;
        let blob_x = (0.5 + 0.3 * (t * 0.7 + f64::from(camera)).sin()) * w as f64;
        let blob_y = (0.5 + 0.2 * (t * 0.5).cos()) * h as f64;
        let radius2 = (h as f64 * 0.12).powi(2);
        // Sensor noise, drawn anew for every pixel (a pattern that repeated along a row would
        // let a compressor store it as references).
        self.noise.resize(w, 0);
        for y in 0..h {
            ctx.rng().fill_bytes(&mut self.noise);
            for x in 0..w {
                let dx = x as f64 - blob_x;
                let dy = y as f64 - blob_y;
                let in_blob = dx * dx + dy * dy < radius2;
                let n = self.noise[x] >> 5;
                let i = (y * w + x) * 3;
                let (r, g, b) = if in_blob {
                    (210, 160, 130)
                } else {
                    (
                        (60 + y * 120 / h) as u8,
                        (80 + x * 100 / w) as u8,
                        90 + (camera as u8) * 30,
                    )
                };
                self.rgb[i] = r.saturating_add(n);
                self.rgb[i + 1] = g.saturating_add(n);
                self.rgb[i + 2] = b.saturating_add(n);
                let depth_mm: u16 = if in_blob {
                    700
                } else {
                    1200 + (y * 600 / h) as u16
                } + u16::from(n);
                self.depth[(y * w + x) * 2..(y * w + x) * 2 + 2]
                    .copy_from_slice(&depth_mm.to_le_bytes());
            }
        }
    }

    fn hand(t: f64) -> [[f64; 3]; LANDMARK_COUNT] {
        let mut points = [[0.0; 3]; LANDMARK_COUNT];
        for (i, p) in points.iter_mut().enumerate() {
            let finger = i.saturating_sub(1) / 4;
            let joint = i.saturating_sub(1) % 4;
            *p = [
                0.45 + 0.02 * finger as f64 + 0.01 * (t * 0.7).sin(),
                0.30 + 0.015 * joint as f64,
                0.25 + if i == 0 { 0.0 } else { 0.02 },
            ];
        }
        points
    }

    fn publish_frame(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let stamp = ctx.now_ns();
        let t = (stamp - self.started_ns) as f64 / 1e9;
        let intrinsics = self.intrinsics();
        for camera in 0..self.config.cameras {
            self.render(camera, ctx);
            let frame_id = format!("camera_{camera}");
            let image = |encoding: &str, step: u32, data: Vec<u8>| CameraImage {
                envelope: Envelope::default(),
                timestamp: FoxgloveTime::from_ns(stamp),
                frame_id: frame_id.clone(),
                width: intrinsics.width,
                height: intrinsics.height,
                encoding: encoding.into(),
                step,
                data,
                intrinsics,
            };
            if let Some(encoders) = &mut self.encoders {
                let video = encoders
                    .encode(&camera.to_string(), stamp, &frame_id, intrinsics, &self.rgb)
                    .map_err(|e| {
                        ComponentError::new("fake-sensors", format!("camera {camera}: {e}"))
                    })?;
                ctx.publish(streams::CAMERA_VIDEO.of(camera), video);
            } else {
                let rgb = image(RGB_ENCODING, intrinsics.width * 3, self.rgb.clone());
                ctx.publish(streams::CAMERA_RGB.of(camera), rgb);
            }
            let depth = image(DEPTH_ENCODING, intrinsics.width * 2, self.depth.clone());
            if self.config.rvl_depth {
                let rvl = deixis_video::rvl::compress(&depth).map_err(|e| {
                    ComponentError::new("fake-sensors", format!("camera {camera}: {e}"))
                })?;
                ctx.publish(streams::CAMERA_COMPRESSED_DEPTH.of(camera), rvl);
            } else {
                ctx.publish(streams::CAMERA_DEPTH.of(camera), depth);
            }
            let mut landmarks = [Landmark2D::default(); LANDMARK_COUNT];
            for (i, l) in landmarks.iter_mut().enumerate() {
                *l = Landmark2D {
                    x: 0.4 + 0.01 * i as f32 + 0.05 * (t as f32 + camera as f32).sin(),
                    y: 0.5 + 0.005 * i as f32,
                    z: -0.01 * i as f32,
                    score: 0.9,
                };
            }
            let hands = CameraHands {
                envelope: Envelope::default(),
                camera_id: camera.to_string(),
                frame_stamp_ns: stamp,
                hands: vec![Hand2D {
                    handedness: Handedness::Right,
                    score: 0.95,
                    landmarks,
                }],
            };
            ctx.publish(streams::CAMERA_HANDS.of(camera), hands);
        }
        let state = HandState {
            envelope: Envelope::default(),
            frame_stamp_ns: stamp,
            hands: vec![Hand3D {
                handedness: Handedness::Right,
                score: 0.9,
                landmarks_base_m: Self::hand(t),
                cameras: (0..self.config.cameras).map(|c| c.to_string()).collect(),
            }],
        };
        ctx.publish(streams::HAND_STATE, state);
        let every = (self.config.utterance_every_s * self.config.rate_hz).max(1.0) as u64;
        if self.frame % every == every / 2 {
            let words: Vec<Word> = ["give", "me", "that", "tool"]
                .iter()
                .enumerate()
                .map(|(i, w)| Word {
                    text: (*w).to_string(),
                    start_ns: stamp + i as u64 * 300_000_000,
                    end_ns: stamp + i as u64 * 300_000_000 + 250_000_000,
                    confidence: 0.9,
                })
                .collect();
            let text = "give me that tool".to_string();
            ctx.publish(
                streams::SPEECH_WORDS,
                SpeechWords {
                    envelope: Envelope::default(),
                    utterance: self.frame / every,
                    words,
                    text,
                    is_final: true,
                },
            );
            ctx.publish(
                streams::HAND_GESTURE,
                Gesture {
                    envelope: Envelope::default(),
                    handedness: Handedness::Right,
                    label: "pointing".into(),
                    confidence: 0.93,
                    start_ns: stamp,
                    end_ns: stamp + 1_000_000_000,
                    size_m: None,
                },
            );
        }
        Ok(())
    }
}

impl Component for FakeSensors {
    fn id(&self) -> &'static str {
        "fake-sensors"
    }

    fn build(&self) -> String {
        format!("deixis-sensors/{}", env!("CARGO_PKG_VERSION"))
    }

    fn subscriptions(&self) -> Vec<String> {
        Vec::new()
    }

    fn start(&mut self, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        self.started_ns = ctx.now_ns();
        let intrinsics = self.intrinsics();
        let cameras = (0..self.config.cameras)
            .map(|c| {
                let angle = f64::from(c) * 2.0 * std::f64::consts::PI
                    / f64::from(self.config.cameras.max(1));
                CameraCalibration {
                    camera_id: c.to_string(),
                    frame_id: format!("camera_{c}"),
                    intrinsics,
                    base_from_camera: Pose {
                        translation_m: [0.5 + 1.2 * angle.cos(), 1.2 * angle.sin(), 1.0],
                        rotation_xyzw: [0.0, 0.0, (angle / 2.0).sin(), (angle / 2.0).cos()],
                    },
                }
            })
            .collect();
        ctx.publish(
            streams::CALIBRATION,
            Calibration {
                envelope: Envelope::default(),
                cameras,
            },
        );
        ctx.set_timer(ctx.now_ns(), TOKEN_FRAME);
        Ok(())
    }

    fn handle(&mut self, _input: &Incoming, _ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        Ok(())
    }

    fn on_timer(&mut self, _token: u64, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        if self.finished() {
            return Ok(());
        }
        self.publish_frame(ctx)?;
        self.frame += 1;
        // Schedule from the start time, not from now, so the rate does not drift.
        ctx.set_timer(self.started_ns + self.frame * self.period_ns(), TOKEN_FRAME);
        Ok(())
    }

    fn finished(&self) -> bool {
        self.config.frames.is_some_and(|n| self.frame >= n)
    }
}

#[cfg(test)]
mod tests {
    use deixis_runtime::SimDriver;

    use super::*;

    fn run(seed: u64) -> Vec<deixis_runtime::Outgoing> {
        let mut sim = SimDriver::new(seed, 0);
        let config = FakeSensorsConfig {
            width: 32,
            height: 24,
            frames: Some(150),
            ..FakeSensorsConfig::default()
        };
        sim.add(Box::new(FakeSensors::new(config))).unwrap();
        let mut out = Vec::new();
        sim.run_until(u64::MAX, &mut |m| out.push(m.clone()));
        out
    }

    #[test]
    fn publishes_valid_events_at_the_rate() {
        let out = run(1);
        // calibration + 150 frames x (3 x (rgb, depth, hands) + hand state) + speech and gesture.
        assert_eq!(out.len(), 1 + 150 * 10 + 2);
        for message in &out {
            deixis_schemas::validate(&message.stream, &message.payload).unwrap();
        }
        let rgb: Vec<u64> = out
            .iter()
            .filter(|m| m.stream == "camera/0/rgb")
            .map(|m| m.stamp_ns)
            .collect();
        assert_eq!(rgb[1] - rgb[0], 33_333_333);
        assert_eq!(rgb.len(), 150);
    }

    #[test]
    fn the_video_lane_sends_h264_in_place_of_raw_rgb() {
        let mut sim = SimDriver::new(1, 0);
        let config = FakeSensorsConfig {
            width: 32,
            height: 24,
            frames: Some(4),
            video: Some(deixis_video::H264Settings::for_rate(30.0)),
            ..FakeSensorsConfig::default()
        };
        sim.add(Box::new(FakeSensors::new(config))).unwrap();
        let mut out = Vec::new();
        sim.run_until(u64::MAX, &mut |m| out.push(m.clone()));
        assert!(!out.iter().any(|m| m.stream.ends_with("/rgb")));
        let video: Vec<deixis_schemas::CompressedVideo> = out
            .iter()
            .filter(|m| m.stream == "camera/0/video")
            .map(|m| deixis_schemas::decode(&m.payload).unwrap())
            .collect();
        assert_eq!(video.len(), 4);
        assert!(deixis_video::is_keyframe(&video[0].data));
        let mut frames = deixis_video::VideoFrames::new();
        for v in &video {
            let image = frames.push("0", v).unwrap().unwrap();
            assert_eq!((image.width, image.height), (32, 24));
        }
    }

    #[test]
    fn the_depth_lane_sends_rvl_that_decodes_to_the_raw_frames() {
        let depth = |rvl_depth: bool| {
            let mut sim = SimDriver::new(1, 0);
            let config = FakeSensorsConfig {
                width: 32,
                height: 24,
                frames: Some(3),
                rvl_depth,
                ..FakeSensorsConfig::default()
            };
            sim.add(Box::new(FakeSensors::new(config))).unwrap();
            let mut out = Vec::new();
            sim.run_until(u64::MAX, &mut |m| out.push(m.clone()));
            out
        };
        let raw: Vec<CameraImage> = depth(false)
            .iter()
            .filter(|m| m.stream == "camera/1/depth")
            .map(|m| deixis_schemas::decode(&m.payload).unwrap())
            .collect();
        let rvl = depth(true);
        assert!(!rvl.iter().any(|m| m.stream.ends_with("/depth")));
        let decoded: Vec<CameraImage> = rvl
            .iter()
            .filter(|m| m.stream == "camera/1/compressed_depth")
            .map(|m| {
                let frame: deixis_schemas::CompressedImage =
                    deixis_schemas::decode(&m.payload).unwrap();
                assert!(frame.data.len() < raw[0].data.len());
                deixis_video::rvl::decompress(&frame).unwrap()
            })
            .collect();
        assert_eq!(decoded.len(), 3);
        for (a, b) in raw.iter().zip(&decoded) {
            assert_eq!(a.data, b.data);
            assert_eq!(a.timestamp, b.timestamp);
        }
    }

    #[test]
    fn deterministic() {
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }
}
