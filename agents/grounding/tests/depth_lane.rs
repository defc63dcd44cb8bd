//! The depth lane's frames as the hand agent reads them: an RVL frame that does not decode is
//! the agent's error naming the message (a re-run stops on it, saying so), never a frame set
//! quietly lifted without depth; a good RVL frame is lifted like the raw frame it encodes.

use deixis_grounding::camera::Camera;
use deixis_grounding::HandAgent;
use deixis_runtime::SimDriver;
use deixis_schemas::{
    encode, CameraHands, CompressedImage, Envelope, Hand2D, Handedness, Landmark2D, LANDMARK_COUNT,
};

fn envelope(stream: &str, seq: u64, stamp_ns: u64) -> Envelope {
    Envelope {
        source: "test".into(),
        build: "t".into(),
        stream: stream.into(),
        seq,
        stamp_ns,
        causes: vec![],
    }
}

/// One camera, one frame: its depth (a flat wall 1.2 m away, as RVL, then cut to `keep` bytes)
/// and a hand in the middle of the image; the hand agent's errors and what it published.
fn one_frame(keep: Option<usize>) -> (Vec<String>, Vec<String>) {
    let camera = Camera::study_rig(64, 48).remove(0);
    let k = camera.intrinsics;
    let mut sim = SimDriver::new(1, 0);
    sim.add(Box::new(HandAgent::new())).unwrap();
    let calibration = deixis_schemas::Calibration {
        envelope: envelope("calibration", 0, 0),
        cameras: vec![camera.calibration()],
    };
    sim.inject("calibration", encode(&calibration), 0).unwrap();
    let stamp = 100_000_000;
    let mm = vec![1200_u16; (k.width * k.height) as usize];
    let mut depth: CompressedImage =
        deixis_video::rvl::compressed(stamp, "camera_0", k, &mm).unwrap();
    if let Some(keep) = keep {
        depth.data.truncate(keep);
    }
    let stream = format!("camera/{}/compressed_depth", camera.id);
    depth.envelope = envelope(&stream, 7, stamp);
    sim.inject(&stream, encode(&depth), stamp).unwrap();
    let mut landmarks = [Landmark2D::default(); LANDMARK_COUNT];
    for (i, l) in landmarks.iter_mut().enumerate() {
        *l = Landmark2D {
            x: 0.45 + 0.004 * i as f32,
            y: 0.5 + 0.003 * i as f32,
            z: 0.0,
            score: 0.9,
        };
    }
    let hands_stream = format!("camera/{}/hands", camera.id);
    let hands = CameraHands {
        envelope: envelope(&hands_stream, 0, stamp),
        camera_id: camera.id.clone(),
        frame_stamp_ns: stamp,
        hands: vec![Hand2D {
            handedness: Handedness::Right,
            score: 0.9,
            landmarks,
        }],
    };
    sim.inject(&hands_stream, encode(&hands), stamp + 1)
        .unwrap();
    let mut published = Vec::new();
    sim.run_until(u64::MAX, &mut |m| published.push(m.stream.clone()));
    let errors = sim.errors().iter().map(ToString::to_string).collect();
    (errors, published)
}

#[test]
fn a_corrupt_rvl_frame_is_the_hand_agents_error_naming_it() {
    let (errors, published) = one_frame(None);
    assert!(errors.is_empty(), "{errors:?}");
    assert!(published.iter().any(|s| s == "hand/state"), "{published:?}");
    let (errors, published) = one_frame(Some(40));
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains("camera/0/compressed_depth message 7")
            && errors[0].contains("RVL depth: the stream ends before the last pixel"),
        "{}",
        errors[0]
    );
    assert!(
        !published.iter().any(|s| s == "hand/state"),
        "{published:?}"
    );
}
