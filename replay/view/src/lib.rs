//! rerun output for deixis: the layer that turns sessions and simulated geometry into rerun
//! entities. Kept in its own crate so rerun's heavy dependency tree stays out of the agents.

/// A failure to create or write a rerun recording.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// rerun could not open the sink.
    #[error("cannot write rerun recording {path}: {reason}")]
    Sink {
        /// Why.
        reason: String,
        /// The .rrd file.
        path: std::path::PathBuf,
    },
}

/// Opens a recording stream that saves to an `.rrd` file.
pub fn save_to(
    application: &str,
    path: &std::path::Path,
) -> Result<rerun::RecordingStream, ViewError> {
    let id =
        rerun::ApplicationId::try_from(application.to_string()).map_err(|e| ViewError::Sink {
            reason: format!("application id {application:?}: {e}"),
            path: path.to_path_buf(),
        })?;
    rerun::RecordingStreamBuilder::new(id)
        .save(path)
        .map_err(|e| ViewError::Sink {
            reason: e.to_string(),
            path: path.to_path_buf(),
        })
}

/// What was sent.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ViewStats {
    /// Messages read.
    pub messages: u64,
    /// Log calls made (one per message shown, plus a camera's placement when it changes).
    pub logged: u64,
    /// The entities logged to, by path.
    pub entities: std::collections::BTreeSet<String>,
    /// Camera frames left out: they did not decode, their pixels are not what their fields
    /// say, or (video) a gap before them in their group left them without their reference.
    pub bad_frames: u64,
}

/// The entity of a camera's images: under its Pinhole, which is under its Transform3D, so the
/// images sit in the 3D view where the camera is and the 3D entities project into them.
fn camera_entity(frame_id: &str) -> String {
    format!("world/cameras/{frame_id}")
}

fn stream_of(topic: &str) -> &str {
    deixis_schemas::Key::stream_of(topic).unwrap_or(topic)
}

/// Sends a session to a recording stream, on the recording's timeline (`time`, the log time):
/// the cameras' RGB and depth images, 3D hand landmarks, pointing rays, scene objects, the
/// Panda's links and gripper, and text events (speech, plans, robot speech, answers, trials).
pub fn log_session(
    rec: &rerun::RecordingStream,
    path: &std::path::Path,
) -> Result<ViewStats, String> {
    use deixis_schemas::{
        decode, CameraImage, EventKind, FoxgloveCalibration, FrameTransforms, HandState,
        ParticipantAnswer, PlanProgram, PointingRay, RobotSay, RobotState, SceneObjects,
        SpeechWords, StudyTrial,
    };
    // A camera's placement and intrinsics are sent with every frame; logged when they change.
    let mut placed: std::collections::BTreeMap<String, ([f64; 3], [f64; 4])> =
        std::collections::BTreeMap::new();
    let mut intrinsics: std::collections::BTreeMap<String, ([f64; 9], u32, u32)> =
        std::collections::BTreeMap::new();
    let file = deixis_recordings::MappedFile::open(path).map_err(|e| e.to_string())?;
    let mut stats = ViewStats::default();
    let mut video_streams = std::collections::BTreeSet::new();
    let mut video_frames = deixis_video::VideoFrames::new();
    let stream =
        mcap::MessageStream::new(file.bytes()).map_err(|e| format!("{}: {e}", path.display()))?;
    let text = |rec: &rerun::RecordingStream, entity: &str, t: String| {
        (entity.to_string(), rec.log(entity, &rerun::TextLog::new(t)))
    };
    for m in stream {
        let m = m.map_err(|e| {
            format!(
                "{}: {e} (a cut file can be recovered with `deixis recover`)",
                path.display()
            )
        })?;
        stats.messages += 1;
        let s = stream_of(&m.channel.topic);
        let kind = EventKind::of_stream(s);
        rec.set_timestamp_nanos_since_epoch("time", m.log_time as i64);
        let mut log = |entity: String, r: Result<(), rerun::RecordingStreamError>| {
            stats.logged += 1;
            stats.entities.insert(entity);
            r.map_err(|e| e.to_string())
        };
        if kind == Some(EventKind::CameraTransforms) {
            let Ok(tf) = decode::<FrameTransforms>(&m.data) else {
                continue;
            };
            for t in tf.transforms {
                let v = (
                    [t.translation.x, t.translation.y, t.translation.z],
                    [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w],
                );
                let valid = v.0.iter().chain(&v.1).all(|x| x.is_finite());
                if !valid || placed.get(&t.child_frame_id) == Some(&v) {
                    continue;
                }
                let entity = camera_entity(&t.child_frame_id);
                let r = rec.log(
                    entity.as_str(),
                    &rerun::Transform3D::from_translation_rotation(
                        v.0.map(|x| x as f32),
                        rerun::Quaternion::from_xyzw(v.1.map(|x| x as f32)),
                    ),
                );
                log(entity, r)?;
                placed.insert(t.child_frame_id, v);
            }
            continue;
        }
        if kind == Some(EventKind::FoxgloveCalibration) {
            let Ok(c) = decode::<FoxgloveCalibration>(&m.data) else {
                continue;
            };
            let v = (c.k, c.width, c.height);
            if !c.k.iter().all(|x| x.is_finite()) || intrinsics.get(&c.frame_id) == Some(&v) {
                continue;
            }
            let k = c.k.map(|x| x as f32);
            let entity = camera_entity(&c.frame_id);
            // rerun's matrix is column-major; the calibration's K row-major (ROS's).
            let r = rec.log(
                entity.as_str(),
                &rerun::Pinhole::new([[k[0], k[3], k[6]], [k[1], k[4], k[7]], [k[2], k[5], k[8]]])
                    .with_resolution([c.width as f32, c.height as f32])
                    .with_image_plane_distance(0.15),
            );
            log(entity, r)?;
            intrinsics.insert(c.frame_id, v);
            continue;
        }
        if kind == Some(EventKind::CompressedVideo) {
            // The video lane as rerun's VideoStream: the same Annex B bytes, one sample a
            // frame, the codec once per camera (static), so the .rrd plays the recorded stream.
            // Each frame is decoded first, as every reader of the lane does: one that does not
            // decode, or that a gap before it in its group leaves without its reference, is
            // left out and counted, not handed to the viewer.
            let Ok(frame) = decode::<deixis_schemas::CompressedVideo>(&m.data) else {
                stats.bad_frames += 1;
                continue;
            };
            if !matches!(video_frames.push(s, &frame), Ok(Some(_))) {
                stats.bad_frames += 1;
                continue;
            }
            let entity = format!("{}/rgb", camera_entity(&frame.frame_id));
            if video_streams.insert(entity.clone()) {
                let r = rec.log_static(
                    entity.as_str(),
                    &rerun::VideoStream::update_fields()
                        .with_codec(rerun::components::VideoCodec::H264),
                );
                log(entity.clone(), r)?;
            }
            let keyframe = deixis_video::is_keyframe(&frame.data);
            let r = rec.log(
                entity.as_str(),
                &rerun::VideoStream::update_fields()
                    .with_sample(frame.data)
                    .with_is_keyframe(keyframe),
            );
            log(entity, r)?;
            continue;
        }
        if kind == Some(EventKind::CompressedDepth) {
            // The RVL lane as rerun's EncodedDepthImage: the recorded bytes, which rerun
            // decodes itself; a frame is logged only once it decodes here to its camera's size.
            let Some(frame) = decode::<deixis_schemas::CompressedImage>(&m.data)
                .ok()
                .filter(|f| deixis_video::rvl::decompress(f).is_ok())
            else {
                stats.bad_frames += 1;
                continue;
            };
            let entity = format!("{}/depth", camera_entity(&frame.frame_id));
            let r = rec.log(
                entity.as_str(),
                &rerun::EncodedDepthImage::new(frame.data)
                    .with_media_type(rerun::components::MediaType::rvl())
                    .with_meter(1000.0),
            );
            log(entity, r)?;
            continue;
        }
        let logged = if matches!(kind, Some(EventKind::CameraImage | EventKind::DepthImage)) {
            let Some(img) = decode::<CameraImage>(&m.data)
                .ok()
                .filter(|img| img.check_pixels().is_ok())
            else {
                stats.bad_frames += 1;
                continue;
            };
            let size = [img.width, img.height];
            let entity = format!(
                "{}/{}",
                camera_entity(&img.frame_id),
                if img.encoding == "rgb8" {
                    "rgb"
                } else {
                    "depth"
                }
            );
            let r = if img.encoding == "rgb8" {
                rec.log(entity.as_str(), &rerun::Image::from_rgb24(img.data, size))
            } else if img.encoding == "16UC1" {
                rec.log(
                    entity.as_str(),
                    &rerun::DepthImage::from_gray16(img.data, size).with_meter(1000.0),
                )
            } else {
                stats.bad_frames += 1;
                continue;
            };
            (entity, r)
        } else {
            match kind {
                Some(EventKind::HandState) => {
                    let Ok(h) = decode::<HandState>(&m.data) else {
                        continue;
                    };
                    let points: Vec<[f32; 3]> = h
                        .hands
                        .iter()
                        .flat_map(|x| x.landmarks_base_m.iter().map(|p| p.map(|v| v as f32)))
                        .collect();
                    (
                        "world/hand/landmarks".to_string(),
                        rec.log(
                            "world/hand/landmarks",
                            &rerun::Points3D::new(points).with_radii([0.006]),
                        ),
                    )
                }
                Some(EventKind::PointingRay) => {
                    let Ok(r) = decode::<PointingRay>(&m.data) else {
                        continue;
                    };
                    let d = r.direction_base.map(|v| (v * 0.6) as f32);
                    (
                        "world/hand/ray".to_string(),
                        rec.log(
                            "world/hand/ray",
                            &rerun::Arrows3D::from_vectors([d])
                                .with_origins([r.origin_base_m.map(|v| v as f32)]),
                        ),
                    )
                }
                Some(EventKind::SceneObjects) => {
                    let Ok(o) = decode::<SceneObjects>(&m.data) else {
                        continue;
                    };
                    let centers: Vec<[f32; 3]> = o
                        .objects
                        .iter()
                        .map(|x| x.center_base_m.map(|v| v as f32))
                        .collect();
                    let halves: Vec<[f32; 3]> = o
                        .objects
                        .iter()
                        .map(|x| x.extent_m.map(|v| (v / 2.0) as f32))
                        .collect();
                    let labels: Vec<String> = o.objects.iter().map(|x| x.label.clone()).collect();
                    (
                        "world/objects".to_string(),
                        rec.log(
                            "world/objects",
                            &rerun::Boxes3D::from_centers_and_half_sizes(centers, halves)
                                .with_labels(labels),
                        ),
                    )
                }
                Some(EventKind::RobotState) => {
                    let Ok(st) = decode::<RobotState>(&m.data) else {
                        continue;
                    };
                    if !st.joint_pos_rad.iter().all(|v| v.is_finite()) {
                        continue;
                    }
                    let f = deixis_panda::kinematics::forward(&st.joint_pos_rad);
                    let mut strip: Vec<[f32; 3]> = vec![[0.0, 0.0, 0.0]];
                    strip.extend(f.links.iter().map(|l| {
                        let v = l.translation.vector;
                        [v.x as f32, v.y as f32, v.z as f32]
                    }));
                    let t = f.tcp.translation.vector;
                    strip.push([t.x as f32, t.y as f32, t.z as f32]);
                    let links = rec.log(
                        "world/panda/links",
                        &rerun::LineStrips3D::new([strip]).with_radii([0.02]),
                    );
                    log("world/panda/links".to_string(), links)?;
                    let y = f.tcp.rotation * nalgebra::Vector3::y();
                    let w = st.gripper_width_m / 2.0;
                    let a = t + y * w;
                    let b = t - y * w;
                    (
                        "world/panda/gripper".to_string(),
                        rec.log(
                            "world/panda/gripper",
                            &rerun::Points3D::new([
                                [a.x as f32, a.y as f32, a.z as f32],
                                [b.x as f32, b.y as f32, b.z as f32],
                            ])
                            .with_radii([0.01]),
                        ),
                    )
                }
                Some(EventKind::SpeechWords) => match decode::<SpeechWords>(&m.data) {
                    Ok(w) => text(rec, "text/speech", w.text),
                    Err(_) => continue,
                },
                Some(EventKind::PlanProgram) => match decode::<PlanProgram>(&m.data) {
                    Ok(p) => text(rec, "text/plan", p.program),
                    Err(_) => continue,
                },
                Some(EventKind::RobotSay) => match decode::<RobotSay>(&m.data) {
                    Ok(r) => text(rec, "text/robot", r.text),
                    Err(_) => continue,
                },
                Some(EventKind::ParticipantAnswer) => match decode::<ParticipantAnswer>(&m.data) {
                    Ok(a) => text(rec, "text/answer", format!("{:?}", a.answer)),
                    Err(_) => continue,
                },
                Some(EventKind::StudyTrial) => match decode::<StudyTrial>(&m.data) {
                    Ok(t) => text(
                        rec,
                        "text/trial",
                        format!("trial {} {:?} {:?}", t.trial, t.phase, t.target),
                    ),
                    Err(_) => continue,
                },
                _ => continue,
            }
        };
        let (entity, r) = logged;
        log(entity, r)?;
    }
    Ok(stats)
}
