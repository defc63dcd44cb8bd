//! Issue 18, item 4: session files place the study in Foxglove's 3D panel. A recorded (here:
//! generated) session, its replay and its release carry `foxglove.CameraCalibration` per
//! camera, `foxglove.FrameTransforms` for the cameras, the table and the arm, and
//! `foxglove.SceneUpdate` for the arm, the objects and the pointing rays. Every one of those
//! messages passes Foxglove's own JSON schemas (tests/data/foxglove, checked by Python's
//! `jsonschema` in the venv), and each says the same as the deixis event it comes from.

mod common;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::{run, scratch};
use deixis_schemas::{
    decode, Calibration, FoxgloveCalibration, FrameTransforms, PointingRay, RobotState,
    SceneObjects, SceneUpdate,
};

const STUDY: &str = r#"name = "fox"
seed = 11
participants = 1
native_speakers = 1
tasks = ["fetch_tools"]
conditions = ["N"]
targets_per_task = 1
max_trials_per_target = 1
response_timeout_s = 2.0

[cameras]
width = 64
height = 48
rate_hz = 4.0

[speech]
asr_error_native = 0.0
asr_error_non_native = 0.0

[pointing]
std_deg_min = 2.0
std_deg_max = 2.0
vague_fraction = 0.0
"#;

/// One message: its stream relative to the session, its schema name and its payload.
type Message = (String, String, Vec<u8>);

/// Every message of a file, in order.
fn messages(path: &Path) -> Vec<Message> {
    let bytes = std::fs::read(path).unwrap();
    let mut out: Vec<(u64, String, String, Vec<u8>)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let stream = deixis_schemas::Key::parse(&m.channel.topic)
                .map(|k| k.stream)
                .unwrap_or_default();
            let schema = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            (m.log_time, stream, schema, m.data.to_vec())
        })
        .collect();
    out.sort_by_key(|m| m.0);
    out.into_iter().map(|(_, s, n, d)| (s, n, d)).collect()
}

/// The chunk records of a file that hold camera images only, as bytes, in file order.
fn image_chunks(path: &Path) -> Vec<Vec<u8>> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let images: Vec<u16> = summary
        .channels
        .values()
        .filter(|c| {
            c.schema.as_ref().is_some_and(|s| {
                s.name == "foxglove.RawImage"
                    || s.name == "foxglove.CompressedVideo"
                    || s.name == "foxglove.CompressedImage"
            })
        })
        .map(|c| c.id)
        .collect();
    let mut chunks: Vec<_> = summary
        .chunk_indexes
        .iter()
        .filter(|c| c.message_index_offsets.keys().all(|id| images.contains(id)))
        .collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    chunks
        .iter()
        .map(|c| {
            let start = c.chunk_start_offset as usize;
            bytes[start..start + c.chunk_length as usize].to_vec()
        })
        .collect()
}

/// Checks every `foxglove.*` message of `files` against Foxglove's schemas; the checker's
/// output (schema and count per line), or its complaint.
fn check_with_foxglove_schemas(
    files: &[(&str, Vec<Message>)],
    out: &Path,
) -> Result<String, String> {
    let mut lines = String::new();
    for (name, messages) in files {
        for (i, (stream, schema, data)) in messages.iter().enumerate() {
            if !schema.starts_with("foxglove.") {
                continue;
            }
            // A camera frame is protobuf (tests/frames_protobuf.rs reads it with Foxglove's
            // protobuf schemas); its JSON form is checked here against the JSON schema.
            let message: serde_json::Value = if data.first() == Some(&b'{') {
                serde_json::from_slice(data).unwrap()
            } else {
                deixis_schemas::EventKind::of_stream(stream)
                    .unwrap()
                    .to_json(data)
                    .unwrap()
            };
            let item = serde_json::json!({
                "schema": schema,
                "where": format!("{name} {stream} message {i}"),
                "message": message,
            });
            writeln!(lines, "{item}").unwrap();
        }
    }
    std::fs::write(out, lines).unwrap();
    let result = Command::new(common::venv_python())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scripts/check_foxglove.py"
        ))
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/foxglove"))
        .arg(out)
        .output()
        .expect("the venv's python runs (just setup)");
    let stdout = String::from_utf8_lossy(&result.stdout).to_string();
    if result.status.success() {
        Ok(stdout)
    } else {
        Err(format!(
            "{stdout}{}",
            String::from_utf8_lossy(&result.stderr)
        ))
    }
}

fn close(a: [f64; 3], b: [f64; 3], what: &str) {
    let d = (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
    assert!(d < 1e-9, "{what}: {a:?} against {b:?}");
}

/// Rotates `v` by the unit quaternion (x, y, z, w).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [x, y, z, w] = q;
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [
        v[0] + w * t[0] + ut[0],
        v[1] + w * t[1] + ut[1],
        v[2] + w * t[2] + ut[2],
    ]
}

/// What the 3D messages of a session say agrees with the deixis events they come from.
fn check_agreement(name: &str, messages: &[Message]) {
    let of = |stream: &str| -> Vec<&Vec<u8>> {
        messages
            .iter()
            .filter(|(s, ..)| s == stream)
            .map(|(.., d)| d)
            .collect()
    };
    let schema_of = |stream: &str| {
        messages
            .iter()
            .find(|(s, ..)| s == stream)
            .map(|(_, n, _)| n.as_str())
    };
    for (stream, schema) in [
        ("camera/0/calibration", "foxglove.CameraCalibration"),
        ("camera/tf", "foxglove.FrameTransforms"),
        ("robot/tf", "foxglove.FrameTransforms"),
        ("robot/3d", "foxglove.SceneUpdate"),
        ("scene/3d", "foxglove.SceneUpdate"),
        ("hand/3d", "foxglove.SceneUpdate"),
    ] {
        assert_eq!(schema_of(stream), Some(schema), "{name}: {stream}");
    }

    // Cameras: each image has its calibration beside it, with the image's intrinsics; the
    // cameras' transforms are the session's calibration.
    let calibration: Calibration = decode(of("calibration")[0]).unwrap();
    for camera in &calibration.cameras {
        let images = of(&format!("camera/{}/video", camera.camera_id));
        let calibrations = of(&format!("camera/{}/calibration", camera.camera_id));
        assert_eq!(images.len(), calibrations.len(), "{name}");
        let (image, fox): (deixis_schemas::CompressedVideo, FoxgloveCalibration) =
            (decode(images[0]).unwrap(), decode(calibrations[0]).unwrap());
        let k = image.intrinsics;
        assert_eq!(fox.timestamp, image.timestamp);
        assert_eq!(fox.frame_id, image.frame_id);
        assert_eq!((fox.width, fox.height), (k.width, k.height));
        // Copied, not computed: equal to the bit.
        assert_eq!(
            fox.k.map(f64::to_bits),
            [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0].map(f64::to_bits)
        );
    }
    let tf: FrameTransforms = decode(of("camera/tf")[0]).unwrap();
    assert_eq!(tf.transforms.len(), calibration.cameras.len());
    for (t, camera) in tf.transforms.iter().zip(&calibration.cameras) {
        assert_eq!(t.parent_frame_id, "base");
        assert_eq!(t.child_frame_id, camera.frame_id);
        let p = camera.base_from_camera;
        close(
            [t.translation.x, t.translation.y, t.translation.z],
            p.translation_m,
            "camera origin",
        );
        let q = [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w];
        close(
            [q[0], q[1], q[2]],
            [p.rotation_xyzw[0], p.rotation_xyzw[1], p.rotation_xyzw[2]],
            "camera rotation",
        );
    }

    // The arm: the TCP frame is where the robot's state puts it.
    let states: BTreeMap<u64, RobotState> = of("robot/state")
        .into_iter()
        .map(|d| {
            let s: RobotState = decode(d).unwrap();
            (s.envelope.stamp_ns, s)
        })
        .collect();
    let arm_tfs = of("robot/tf");
    assert!(arm_tfs.len() * 12 > states.len() && arm_tfs.len() * 8 < states.len());
    let mut compared = 0;
    for d in arm_tfs {
        let tf: FrameTransforms = decode(d).unwrap();
        let tcp = tf
            .transforms
            .iter()
            .find(|t| t.child_frame_id == "panda_tcp")
            .unwrap();
        let names: Vec<&str> = tf
            .transforms
            .iter()
            .map(|t| t.child_frame_id.as_str())
            .collect();
        assert!(names.contains(&"panda_link7") && names.contains(&"table"));
        if let Some(state) = states.get(&tf.envelope.stamp_ns) {
            close(
                [tcp.translation.x, tcp.translation.y, tcp.translation.z],
                state.tcp_pos_base_m,
                "TCP",
            );
            compared += 1;
        }
    }
    assert!(compared > 10, "{name}: {compared} TCP frames compared");
    let first: SceneUpdate = decode(of("robot/3d")[0]).unwrap();
    let ids: Vec<&str> = first.entities.iter().map(|e| e.id.as_str()).collect();
    assert!(
        ids.contains(&"arm") && ids.contains(&"fixture/table"),
        "{ids:?}"
    );
    assert_eq!(
        first.entities[0].cylinders.len(),
        deixis_panda::collision::ARM_CAPSULES
    );
    assert!(ids.iter().filter(|i| i.starts_with("object/")).count() >= 3);

    // Objects: one box per object the scene agent saw in the same frame set.
    let objects = of("scene/objects");
    let boxes = of("scene/3d");
    assert_eq!(objects.len(), boxes.len(), "{name}");
    for (o, b) in objects.iter().zip(&boxes) {
        let (o, b): (SceneObjects, SceneUpdate) = (decode(o).unwrap(), decode(b).unwrap());
        assert_eq!(o.objects.len(), b.entities.len());
        for (object, entity) in o.objects.iter().zip(&b.entities) {
            let p = entity.cubes[0].pose.position;
            close([p.x, p.y, p.z], object.center_base_m, "object box");
        }
    }

    // Rays: an arrow from the fingertip along the ray.
    let rays = of("hand/ray");
    let arrows = of("hand/3d");
    assert!(!rays.is_empty(), "{name}: the participant never pointed");
    assert_eq!(rays.len(), arrows.len());
    for (r, a) in rays.iter().zip(&arrows) {
        let (r, a): (PointingRay, SceneUpdate) = (decode(r).unwrap(), decode(a).unwrap());
        let arrow = &a.entities[0].arrows[0];
        let p = arrow.pose.position;
        close([p.x, p.y, p.z], r.origin_base_m, "ray origin");
        let o = arrow.pose.orientation;
        close(
            rotate([o.x, o.y, o.z, o.w], [1.0, 0.0, 0.0]),
            r.direction_base,
            "ray direction",
        );
    }
}

#[test]
fn recorded_replayed_and_released_sessions_open_in_foxglove_3d() {
    let dir = scratch();
    let config = dir.path().join("study.toml");
    std::fs::write(&config, STUDY).unwrap();
    let study = dir.path().join("study");
    let ok = |args: &[&str]| {
        let out = run(args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let s = |p: &Path| p.to_str().unwrap().to_string();
    ok(&[
        "study",
        "generate",
        "--config",
        &s(&config),
        "--out",
        &s(&study),
    ]);
    let replayed = dir.path().join("replayed");
    ok(&[
        "replay",
        &s(&study),
        "--swap",
        "hand=rules",
        "--out",
        &s(&replayed),
    ]);
    let key = dir.path().join("release.key");
    std::fs::write(&key, "a release key of the lab, 32 bytes").unwrap();
    let release = dir.path().join("out/release");
    let out = run(&[
        "export",
        &s(&study),
        "--out",
        &s(&release),
        "--key",
        &s(&key),
    ]);
    let said = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{said}");
    let released: Vec<PathBuf> = common::walk(&release)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(released.len(), 1);
    // Nothing changes the images here (no blurring, no date shift): their chunks go over
    // whole, byte for byte, and are not decompressed.
    let recorded = study.join("p01-fetch-tools-n.mcap");
    let (a, b) = (image_chunks(&recorded), image_chunks(&released[0]));
    assert!(!a.is_empty());
    assert_eq!(a, b);
    assert!(
        said.contains(&format!("; {} image chunks copied whole", a.len())),
        "{said}"
    );
    let out = run(&["validate", &s(&release)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let files = [
        ("recorded", messages(&study.join("p01-fetch-tools-n.mcap"))),
        (
            "replayed",
            messages(&replayed.join("p01-fetch-tools-n.mcap")),
        ),
        ("released", messages(&released[0])),
    ];
    for (name, m) in &files {
        check_agreement(name, m);
    }
    let report = check_with_foxglove_schemas(&files, &dir.path().join("fox.jsonl"))
        .unwrap_or_else(|e| panic!("{e}"));
    for schema in [
        "foxglove.CameraCalibration",
        "foxglove.FrameTransforms",
        "foxglove.SceneUpdate",
        // The depth lane's RVL frames (a study's default; raw depth is foxglove.RawImage).
        "foxglove.CompressedImage",
        "foxglove.CompressedVideo",
    ] {
        assert!(report.contains(schema), "{report}");
    }

    // The checker is not a formality: a calibration without its intrinsic matrix, or an
    // entity whose arrow lacks a colour, fails it.
    for (stream, field) in [("camera/0/calibration", "K"), ("hand/3d", "color")] {
        let mut broken = files[0].1.clone();
        let message = broken.iter_mut().find(|(s, ..)| s == stream).unwrap();
        let mut value: serde_json::Value = serde_json::from_slice(&message.2).unwrap();
        if field == "K" {
            value.as_object_mut().unwrap().remove("K");
        } else {
            value["entities"][0]["arrows"][0]
                .as_object_mut()
                .unwrap()
                .remove("color");
        }
        message.2 = serde_json::to_vec(&value).unwrap();
        let e = check_with_foxglove_schemas(&[("broken", broken)], &dir.path().join("bad.jsonl"))
            .unwrap_err();
        assert!(e.contains(stream) && e.contains(field), "{e}");
    }
}
