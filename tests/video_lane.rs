//! Issue 42's video lane end to end: a study records each camera's RGB as H.264
//! (`camera/<id>/video`, the default), and every reader turns those bytes into the same frames:
//! the live agents' decoder (deixis_video::VideoFrames, what the landmark and scene agents run)
//! and `deixis frame` (a seek: decoded from its group's keyframe) agree pixel for pixel, the
//! session says how its video was encoded, and a raw-lane study still records `rgb8` frames.
//! The depth lane likewise: RVL depth is the raw lane's millimetres to every reader.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use deixis_replay::frames::{frame, Pick};
use deixis_schemas::{CameraImage, CompressedVideo};

const GOLDEN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/recordings/golden/input/p01-fetch-tools-m.mcap"
);

fn video_frames(path: &Path) -> BTreeMap<String, Vec<CompressedVideo>> {
    let mut out: BTreeMap<String, Vec<CompressedVideo>> = BTreeMap::new();
    for (topic, .., data) in common::messages(path) {
        let stream = topic.splitn(4, '/').nth(3).unwrap().to_string();
        if let Some(id) = deixis_schemas::streams::CAMERA_VIDEO.id_of(&stream) {
            out.entry(id.to_string())
                .or_default()
                .push(deixis_schemas::decode(&data).unwrap());
        }
    }
    out
}

#[test]
fn the_agents_decoder_and_a_seek_see_the_same_pixels() {
    let path = Path::new(GOLDEN);
    let cameras = video_frames(path);
    assert_eq!(cameras.len(), 3, "three cameras on the video lane");
    for (camera, frames) in &cameras {
        let mut live = deixis_video::VideoFrames::new();
        let decoded: Vec<CameraImage> = frames
            .iter()
            .map(|f| {
                live.push(camera, f)
                    .unwrap()
                    .expect("no gap in a recording")
            })
            .collect();
        assert_eq!(live.lost(), 0);
        // Frames in the middle of a group are decoded from its keyframe by a seek.
        for index in [0, 1, frames.len() / 2, frames.len() - 1] {
            let seek = frame(path, camera, false, Pick::Index(index)).unwrap();
            assert_eq!(seek.topic.rsplit('/').next(), Some("video"));
            assert_eq!(
                (seek.image.width, seek.image.height),
                (
                    decoded[index].width as usize,
                    decoded[index].height as usize
                )
            );
            assert!(
                seek.image.rgb == decoded[index].data,
                "camera {camera} frame {index}: the seek decoded other pixels"
            );
        }
        // What an agent is handed is an rgb8 frame with the video frame's envelope.
        assert_eq!(decoded[3].encoding, "rgb8");
        assert_eq!(decoded[3].envelope, frames[3].envelope);
        assert!(decoded[3].check_pixels().is_ok());
    }
}

#[test]
fn a_frame_lost_on_the_bus_costs_the_rest_of_its_group_and_no_more() {
    let cameras = video_frames(Path::new(GOLDEN));
    let frames = &cameras["0"];
    let keyframes: Vec<usize> = (0..frames.len())
        .filter(|&i| deixis_video::is_keyframe(&frames[i].data))
        .collect();
    // 2 Hz cameras, a keyframe every second: every other frame.
    assert_eq!(keyframes[..3], [0, 2, 4]);
    let mut live = deixis_video::VideoFrames::new();
    let mut shown = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        if i == 2 {
            continue; // dropped: the keyframe of the second group
        }
        if live.push("0", f).unwrap().is_some() {
            shown.push(i);
        }
    }
    // Frame 3 needs frame 2: it is not shown decoded against frame 1; both are counted lost.
    assert!(!shown.contains(&3) && shown.contains(&1) && shown.contains(&4));
    assert_eq!(live.lost(), 2);
    // A frame lost just before a keyframe costs itself only.
    let mut live = deixis_video::VideoFrames::new();
    let shown = frames
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != 1)
        .filter(|(_, f)| live.push("0", f).unwrap().is_some())
        .count();
    assert_eq!((shown, live.lost()), (frames.len() - 1, 1));
}

/// Issue 42's review: `deixis view` decodes each video frame before it hands it to rerun, so a
/// frame without its reference (a gap before it in its group) is left out and counted, not
/// written into the .rrd; and a release that blurs faces says it left the video out.
#[test]
fn view_leaves_out_what_cannot_decode_and_a_blurring_release_says_the_video_went() {
    let dir = common::scratch();
    let input = Path::new(GOLDEN);
    // The session less camera 0's second keyframe (its frame 2).
    let gap = dir.path().join("gap.mcap");
    let mut writer =
        deixis_recordings::SessionWriter::create(&gap, deixis_recordings::WriteOptions::default())
            .unwrap();
    let mut video0 = 0;
    for (topic, log, publish, data) in common::messages(input) {
        let stream = topic.splitn(4, '/').nth(3).unwrap().to_string();
        let kind = deixis_schemas::EventKind::of_stream(&stream).unwrap();
        if stream == "camera/0/video" {
            video0 += 1;
            if video0 == 3 {
                continue;
            }
        }
        let seq = deixis_schemas::decode_envelope(&data).map_or(0, |e| e.seq);
        writer
            .write(
                &topic,
                deixis_recordings::ChannelClass::Known(kind),
                &data,
                log,
                publish,
                seq,
            )
            .unwrap();
    }
    writer.finish().unwrap();
    let rrd = dir.path().join("gap.rrd");
    let out = common::run(&[
        "view",
        gap.to_str().unwrap(),
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(said.contains(": 1 camera frames left out"), "{said}");

    // Released with faces to blur: the video cannot be, so it is left out, and said so.
    let study = dir.path().join("study");
    std::fs::create_dir_all(&study).unwrap();
    std::fs::copy(input, study.join("p01-fetch-tools-m.mcap")).unwrap();
    let keys = common::scratch();
    let key = keys.path().join("release.key");
    std::fs::write(&key, "a release key of the lab, 32 bytes").unwrap();
    let release = dir.path().join("out/release");
    let out = common::run(&[
        "export",
        study.to_str().unwrap(),
        "--out",
        release.to_str().unwrap(),
        "--key",
        key.to_str().unwrap(),
        "--no-register",
        "--blur-faces",
    ]);
    let said = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let frames: usize = video_frames(input).values().map(Vec::len).sum();
    assert!(
        said.contains(&format!(
            "{frames} compressed camera frames (the RGB video) left out"
        )),
        "{said}"
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(release.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["unblurred_frames_left_out"], frames);
    let datasheet = std::fs::read_to_string(release.join("DATASHEET.md")).unwrap();
    assert!(
        datasheet.contains(&format!(
            "{frames} of them (the cameras' RGB video among them) were left out"
        )),
        "{datasheet}"
    );
    for file in common::walk(&release) {
        if file.extension().is_some_and(|e| e == "mcap") {
            assert!(!common::messages(&file)
                .iter()
                .any(|(t, ..)| t.ends_with("/video")));
        }
    }
}

#[test]
fn the_session_records_its_encoder_and_a_raw_study_records_rgb8() {
    let session_metadata = |path: &Path| -> BTreeMap<String, String> {
        deixis_recordings::info(path)
            .unwrap()
            .metadata
            .into_iter()
            .find(|(name, _)| name == deixis_recordings::SESSION_METADATA)
            .map(|(_, m)| m)
            .unwrap()
    };
    let lane = &session_metadata(Path::new(GOLDEN))["camera/rgb"];
    assert!(
        lane.starts_with("h264: openh264 ")
            && lane.contains("qp 26")
            && lane.contains("IDR every 2 frames"),
        "{lane}"
    );
    let dir = common::scratch();
    let study = common::generate_study(
        dir.path(),
        &common::one_trial_study("raw", 3, "fetch_tools", (64, 48, 2.0), "")
            .replace("[cameras]\n", "[cameras]\nrgb = \"raw\"\n"),
    );
    let session = study.join("p01-fetch-tools-n.mcap");
    let messages = common::messages(&session);
    assert!(messages.iter().any(|(t, ..)| t.ends_with("/camera/0/rgb")));
    assert!(!messages.iter().any(|(t, ..)| t.ends_with("/video")));
    assert_eq!(session_metadata(&session)["camera/rgb"], "raw rgb8");
    // An odd size cannot be 4:2:0 video: the config is refused, naming why.
    let config = dir.path().join("odd.toml");
    std::fs::write(
        &config,
        common::one_trial_study("odd", 3, "fetch_tools", (65, 48, 2.0), ""),
    )
    .unwrap();
    let out = common::run(&[
        "study",
        "generate",
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.path().join("odd").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(said.contains("even width and height"), "{said}");
}

/// The depth lane end to end: a study on the RVL lane (the default) and the same study on the
/// raw lane record the same millimetres, the hand and scene agents that read them publish the
/// same events, and `deixis frame --depth` shows the same picture; each session says its lane.
#[test]
fn rvl_depth_and_raw_depth_are_the_same_millimetres_to_every_reader() {
    let dir = common::scratch();
    let config = common::one_trial_study("depth", 3, "fetch_tools", (64, 48, 2.0), "");
    for lane in ["rvl", "raw"] {
        std::fs::create_dir_all(dir.path().join(lane)).unwrap();
    }
    let rvl =
        common::generate_study(&dir.path().join("rvl"), &config).join("p01-fetch-tools-n.mcap");
    let raw = common::generate_study(
        &dir.path().join("raw"),
        &config.replace("[cameras]\n", "[cameras]\ndepth = \"raw\"\n"),
    )
    .join("p01-fetch-tools-n.mcap");
    let (rvl_messages, raw_messages) = (common::messages(&rvl), common::messages(&raw));
    let depth_of = |messages: &[(String, u64, u64, Vec<u8>)], suffix: &str| -> Vec<CameraImage> {
        messages
            .iter()
            .filter(|(t, ..)| t.ends_with(suffix))
            .map(|(t, .., data)| {
                if t.ends_with("/compressed_depth") {
                    let frame: deixis_schemas::CompressedImage =
                        deixis_schemas::decode(data).unwrap();
                    assert_eq!(frame.format, deixis_schemas::RVL_FORMAT);
                    deixis_video::rvl::decompress(&frame).unwrap()
                } else {
                    deixis_schemas::decode(data).unwrap()
                }
            })
            .collect()
    };
    assert!(!rvl_messages.iter().any(|(t, ..)| t.ends_with("/depth")));
    for camera in ["0", "1", "2"] {
        let from_rvl = depth_of(&rvl_messages, &format!("/camera/{camera}/compressed_depth"));
        let from_raw = depth_of(&raw_messages, &format!("/camera/{camera}/depth"));
        assert!(from_rvl.len() >= 10, "{} depth frames", from_rvl.len());
        assert_eq!(from_rvl.len(), from_raw.len());
        for (a, b) in from_rvl.iter().zip(&from_raw) {
            assert_eq!(a.timestamp, b.timestamp);
            assert!(a.data == b.data, "camera {camera}: other millimetres");
        }
        let seek = |path: &Path| frame(path, camera, true, Pick::Index(3)).unwrap();
        let (a, b) = (seek(&rvl), seek(&raw));
        assert!(a.topic.ends_with("/compressed_depth") && b.topic.ends_with("/depth"));
        assert!(a.image.rgb == b.image.rgb, "deixis frame --depth differs");
    }
    // What the agents that read depth made of it: the same events on both lanes.
    let events = |messages: &[(String, u64, u64, Vec<u8>)], suffix: &str| -> Vec<Vec<u8>> {
        messages
            .iter()
            .filter(|(t, ..)| t.ends_with(suffix))
            .map(|(.., data)| data.clone())
            .collect()
    };
    for suffix in [
        "/hand/state",
        "/scene/objects",
        "/plan/program",
        "/study/trial",
    ] {
        let (a, b) = (events(&rvl_messages, suffix), events(&raw_messages, suffix));
        assert!(!a.is_empty(), "no {suffix}");
        assert!(a == b, "{suffix} differs between the depth lanes");
    }
    let metadata = |path: &Path| {
        deixis_recordings::info(path)
            .unwrap()
            .metadata
            .into_iter()
            .find(|(name, _)| name == deixis_recordings::SESSION_METADATA)
            .map(|(_, m)| m["camera/depth"].clone())
            .unwrap()
    };
    assert!(metadata(&rvl).starts_with("rvl: lossless"));
    assert_eq!(metadata(&raw), "raw 16UC1");
}
