//! Grounding on synthetic sensor data: the hand agent's rays and gestures, the scene agent's
//! objects, and referent detection, against the ground truth the participant model knows.

use deixis_grounding::camera::Camera;
use deixis_grounding::depth::DepthView;
use deixis_grounding::hand::{fuse_hands, pointing_ray, Steadier, STEADY_FRAMES};
use deixis_grounding::referent::{choose, Candidate, Method, Taxonomy};
use deixis_grounding::scene::{KnownObject, SceneConfig};
use deixis_grounding::{HandAgent, SceneAgent};
use deixis_participant::camera::Renderer;
use deixis_participant::hand::{detect, DetectorModel, Hand, HandShape};
use deixis_participant::participant::static_bodies;
use deixis_participant::{Participant, Person, Protocol, Scene};
use deixis_runtime::SimDriver;
use deixis_schemas::{
    decode, CameraImage, Condition, FoxgloveTime, Gesture, Handedness, Intrinsics, PointingRay,
    SceneObjects, StudyTrial, Target, TrialPhase,
};
use nalgebra::Vector3;
use rand::SeedableRng;

fn known(scene: &Scene) -> SceneConfig {
    SceneConfig::with_objects(
        scene
            .objects
            .iter()
            .map(|o| KnownObject {
                id: o.id.clone(),
                label: o.label.clone(),
                size_m: o.size_m,
                color: o.color,
                xy_m: None,
            })
            .collect(),
    )
}

fn depth_image(cam: &Camera, depth_mm: &[u16]) -> CameraImage {
    let k: Intrinsics = cam.intrinsics;
    CameraImage {
        envelope: deixis_schemas::Envelope::default(),
        timestamp: FoxgloveTime::from_ns(0),
        frame_id: format!("camera_{}", cam.id),
        width: k.width,
        height: k.height,
        encoding: "16UC1".into(),
        step: k.width * 2,
        data: depth_mm.iter().flat_map(|d| d.to_le_bytes()).collect(),
        intrinsics: k,
    }
}

/// Pointing direction error over many hands across the workspace, with the detector's noise:
/// median under 5 degrees.
#[test]
fn pointing_direction_median_error_is_small() {
    let scene = Scene::built_in("fetch_tools").unwrap();
    let statics = static_bodies(&scene, &scene.world());
    let cameras = Camera::study_rig(320, 240);
    let renderers: Vec<Renderer> = cameras
        .iter()
        .map(|c| Renderer::new(c.clone(), &statics))
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut errors = Vec::new();
    let mut single_errors = Vec::new();
    for k in 0..40 {
        let wrist = Vector3::new(
            1.05 - 0.004 * f64::from(k),
            -0.2 + 0.01 * f64::from(k),
            0.45,
        );
        let target = Vector3::new(0.45, 0.1 - 0.005 * f64::from(k), 0.0);
        let forward = (target - wrist).normalize();
        let side = forward.cross(&Vector3::z()).normalize();
        let normal = -side.cross(&forward).normalize();
        let hand = Hand {
            wrist,
            forward,
            normal: (normal * 0.3 + side * 0.95).normalize(),
            shape: HandShape::Pointing,
            side: Handedness::Right,
            flex: [0.0; 5],
        };
        let bodies = hand.bodies([220, 180, 150]);
        let frames: Vec<_> = renderers.iter().map(|r| r.render(&bodies)).collect();
        let images: Vec<CameraImage> = cameras
            .iter()
            .zip(&frames)
            .map(|(c, f)| depth_image(c, &f.depth_mm))
            .collect();
        let views: Vec<DepthView<'_>> = images.iter().map(|i| DepthView::new(i).unwrap()).collect();
        // The hand holds still for a second and a half while the detector's noise changes.
        let mut steadier = Steadier::default();
        let mut ray = None;
        for _ in 0..STEADY_FRAMES {
            let seen: Vec<(usize, deixis_schemas::Hand2D)> = cameras
                .iter()
                .enumerate()
                .filter_map(|(i, c)| {
                    let occluded = |p: &Vector3<f64>| renderers[i].occluded(p, &statics);
                    detect(c, &hand, &DetectorModel::default(), &occluded, &mut rng).map(|h| (i, h))
                })
                .collect();
            let obs: Vec<_> = seen.iter().map(|(i, h)| (*i, &views[*i], h)).collect();
            let fused = fuse_hands(&cameras, &obs);
            let Some(h) = fused.first() else { continue };
            let single = pointing_ray(&h.landmarks_base_m, h.cameras.len()).1;
            single_errors.push(
                Vector3::from(single)
                    .angle(&hand.pointing_ray().1)
                    .to_degrees(),
            );
            let (steady, n) = steadier.push(&h.landmarks_base_m);
            ray = Some(pointing_ray(&steady, n * h.cameras.len()));
        }
        let Some((_, dir, _)) = ray else { continue };
        let (_, truth) = hand.pointing_ray();
        let err = Vector3::from(dir).angle(&truth).to_degrees();
        errors.push(err);
    }
    assert!(
        errors.len() >= 30,
        "hands fused in only {} of 40 poses",
        errors.len()
    );
    errors.sort_by(f64::total_cmp);
    single_errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    let single = single_errors[single_errors.len() / 2];
    eprintln!("median pointing error: {median:.2} deg held, {single:.2} deg single frame");
    assert!(
        median < 5.0,
        "median pointing error {median:.2} deg; all {errors:?}"
    );
    assert!(
        median < single,
        "holding does not help: {median:.2} vs {single:.2}"
    );
}

/// Condition N, one trial per target, no mishearing, the default detector, 15 Hz.
fn pointing_once(targets: &[Target]) -> Protocol {
    Protocol {
        condition: Condition::N,
        targets: targets.to_vec(),
        max_trials: 1,
        asr_error_native: 0.0,
        asr_error_non_native: 0.0,
        rate_hz: 15.0,
        response_timeout_s: 2.0,
        detector: DetectorModel::default(),
        language: deixis_participant::LanguageModel::default(),
    }
}

fn person() -> Person {
    Person {
        pseudonym: "P01".into(),
        native: true,
        pointing_std_rad: 0.02,
        vague: false,
        lacks_tool_names: false,
    }
}

/// A whole pointing session: the scene agent finds every tool with its label; the hand agent
/// reports pointing gestures and rays; the ray at the deictic word picks the trial's target.
#[test]
fn session_grounds_objects_gestures_and_referents() {
    let scene = Scene::built_in("fetch_tools").unwrap();
    let targets = vec![
        Target::Object {
            id: "obj-2".into(),
            label: "cross_screwdriver".into(),
        },
        Target::Object {
            id: "obj-5".into(),
            label: "hammer".into(),
        },
    ];
    let protocol = pointing_once(&targets);
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(Participant::new(
        scene.clone(),
        person(),
        protocol,
        Camera::study_rig(320, 240),
    )))
    .unwrap();
    sim.add(Box::new(HandAgent::new())).unwrap();
    sim.add(Box::new(SceneAgent::new(known(&scene)))).unwrap();
    let mut out = Vec::new();
    sim.run_until(u64::MAX, &mut |m| {
        if !m.stream.starts_with("camera/") {
            out.push((m.stream.clone(), m.payload.clone()));
        }
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    let scenes: Vec<SceneObjects> = out
        .iter()
        .filter(|(s, _)| s == "scene/objects")
        .map(|(_, p)| decode(p).unwrap())
        .collect();
    assert!(!scenes.is_empty(), "no scene/objects");
    let first = &scenes[0];
    for o in &scene.objects {
        let seen = first
            .objects
            .iter()
            .find(|s| s.id == o.id)
            .unwrap_or_else(|| panic!("{} not found in {:?}", o.id, first.objects));
        assert_eq!(seen.label, o.label);
        let d = ((seen.center_base_m[0] - o.xy_m[0]).powi(2)
            + (seen.center_base_m[1] - o.xy_m[1]).powi(2))
        .sqrt();
        assert!(d < 0.03, "{} seen {d:.3} m from where it lies", o.id);
    }
    let gestures: Vec<Gesture> = out
        .iter()
        .filter(|(s, _)| s == "hand/gesture")
        .map(|(_, p)| decode(p).unwrap())
        .collect();
    assert!(
        gestures.iter().any(|g| g.label == "pointing"),
        "{gestures:?}"
    );
    assert!(gestures.iter().all(|g| g.start_ns <= g.end_ns));
    let rays: Vec<PointingRay> = out
        .iter()
        .filter(|(s, _)| s == "hand/ray")
        .map(|(_, p)| decode(p).unwrap())
        .collect();
    let trials: Vec<StudyTrial> = out
        .iter()
        .filter(|(s, _)| s == "study/trial")
        .map(|(_, p)| decode(p).unwrap())
        .filter(|t: &StudyTrial| t.phase == TrialPhase::Start)
        .collect();
    let words: Vec<deixis_schemas::SpeechWords> = out
        .iter()
        .filter(|(s, _)| s == "speech/words")
        .map(|(_, p)| decode(p).unwrap())
        .collect();
    assert_eq!(trials.len(), 2);
    let taxonomy = Taxonomy::built_in();
    for (trial, said) in trials.iter().zip(&words) {
        let labels: Vec<String> = first.objects.iter().map(|o| o.label.clone()).collect();
        let allowed = taxonomy.filter(&said.text, &labels);
        let candidates: Vec<Candidate> = first
            .objects
            .iter()
            .filter(|o| allowed.contains(&o.label))
            .map(|o| Candidate {
                id: o.id.clone(),
                label: o.label.clone(),
                center: o.center_base_m,
                extent: o.extent_m,
                yaw: o.yaw_rad,
            })
            .collect();
        let t = deixis_grounding::referent::deictic_time(&said.words).unwrap();
        let ray = deixis_grounding::referent::ray_at(&rays, t, 500_000_000, 1_500_000_000)
            .unwrap_or_else(|| panic!("no ray near the deictic word at {t}"));
        let Target::Object { id, .. } = &trial.target else {
            unreachable!()
        };
        for method in [Method::Paper, Method::Raycast] {
            let c = choose(&candidates, ray, method).unwrap();
            assert_eq!(&candidates[c.index].id, id, "{method:?} chose wrong");
            assert!(c.runner_up.is_some());
        }
    }
}

/// Drawers a metre away, 7.5 cm wide, at a slant: a person who sights along the finger
/// without error is seen pointing at the drawer meant (the ray held at the deictic word picks
/// it among all 64 handles), and the resting hand between trials makes no sign (seen from
/// above it once read as thumbs down).
#[test]
fn pointing_at_drawers_picks_the_drawer() {
    let scene = Scene::built_in("open_drawers").unwrap();
    let targets: Vec<Target> = [(0, 0), (1, 6), (3, 3), (5, 1), (6, 7), (7, 4)]
        .into_iter()
        .map(|(row, col)| Target::Drawer { row, col })
        .collect();
    let protocol = pointing_once(&targets);
    let mut steady = person();
    steady.pointing_std_rad = 0.0;
    let mut sim = SimDriver::new(3, 0);
    sim.add(Box::new(Participant::new(
        scene.clone(),
        steady,
        protocol,
        scene.cameras(320, 240),
    )))
    .unwrap();
    sim.add(Box::new(HandAgent::new())).unwrap();
    let mut out = Vec::new();
    sim.run_until(u64::MAX, &mut |m| {
        if !m.stream.starts_with("camera/") {
            out.push((m.stream.clone(), m.payload.clone()));
        }
    });
    assert!(sim.errors().is_empty(), "{:?}", sim.errors());
    let of = |stream: &str| -> Vec<&[u8]> {
        out.iter()
            .filter(|(s, _)| s == stream)
            .map(|(_, p)| p.as_slice())
            .collect()
    };
    let labels: Vec<String> = of("hand/gesture")
        .into_iter()
        .map(|p| decode::<Gesture>(p).unwrap().label)
        .collect();
    assert!(labels.iter().any(|l| l == "pointing"), "{labels:?}");
    assert!(
        labels
            .iter()
            .all(|l| l == "pointing" || l == "none" || l == "unknown"),
        "signs besides pointing: {labels:?}"
    );
    let rays: Vec<PointingRay> = of("hand/ray")
        .into_iter()
        .map(|p| decode(p).unwrap())
        .collect();
    let words: Vec<deixis_schemas::SpeechWords> = of("speech/words")
        .into_iter()
        .map(|p| decode(p).unwrap())
        .collect();
    assert_eq!(words.len(), targets.len());
    let world = scene.world();
    let candidates: Vec<Candidate> = world
        .drawers
        .iter()
        .map(|d| Candidate {
            id: format!("{}-{}", d.row, d.col),
            label: "drawer".into(),
            center: d.handle().into(),
            extent: [0.02, 0.07, 0.07],
            yaw: 0.0,
        })
        .collect();
    let mut hits = Vec::new();
    for (target, said) in targets.iter().zip(&words) {
        let t = deixis_grounding::referent::deictic_time(&said.words).unwrap();
        let Some(ray) = deixis_grounding::referent::ray_at(&rays, t, 500_000_000, 2_000_000_000)
        else {
            hits.push(format!("{target:?}: no ray"));
            continue;
        };
        let c = choose(&candidates, ray, Method::Paper).unwrap();
        let Target::Drawer { row, col } = target else {
            unreachable!()
        };
        if candidates[c.index].id != format!("{row}-{col}") {
            hits.push(format!("{target:?}: chose {}", candidates[c.index].id));
        }
    }
    assert!(hits.len() <= 1, "missed drawers: {hits:?}");
}

#[test]
fn taxonomy_survives_mishearings() {
    let t = Taxonomy::built_in();
    let labels: Vec<String> = [
        "hex_screwdriver",
        "cross_screwdriver",
        "pliers",
        "cup",
        "hammer",
    ]
    .iter()
    .map(|s| (*s).to_string())
    .collect();
    assert_eq!(
        t.filter("give me the crew driver", &labels),
        vec!["hex_screwdriver", "cross_screwdriver"]
    );
    assert_eq!(t.filter("hand me those players", &labels), vec!["pliers"]);
    assert_eq!(t.filter("give me that two", &labels).len(), 4);
    assert_eq!(t.filter("give me that one", &labels).len(), 5);
    assert_eq!(t.filter("the hammock please", &labels), vec!["hammer"]);
}

/// The referent experiment's compact spacing: three identical cups 6 cm apart (1.5 cm
/// between them, under two voxels) join into one cluster of depth points; the scene agent cuts
/// it into the three cups the study lists, each found within 2 cm of where it stands. At the
/// sparse spacing nothing is cut.
#[test]
fn cups_side_by_side_are_found_one_by_one() {
    for name in ["referent_compact", "referent_neutral", "referent_sparse"] {
        let scene = Scene::built_in(name).unwrap();
        let statics = static_bodies(&scene, &scene.world());
        let cameras = scene.cameras(320, 240);
        let mut points = Vec::new();
        for cam in &cameras {
            let frame = Renderer::new(cam.clone(), &statics).render(&[]);
            let image = depth_image(cam, &frame.depth_mm);
            let view = DepthView::new(&image).unwrap();
            let rgb = CameraImage {
                encoding: "rgb8".into(),
                step: image.width * 3,
                data: frame.rgb.clone(),
                ..image.clone()
            };
            points.extend(deixis_grounding::scene::points(cam, &view, Some(&rgb)));
        }
        let table = deixis_grounding::scene::table_height(&points).unwrap();
        let config = known(&scene);
        let clusters = deixis_grounding::scene::cluster(&points, table, &config, &[]);
        let objects = deixis_grounding::scene::label(&clusters, &config.objects);
        let cups: Vec<_> = objects.iter().filter(|o| o.label == "cup").collect();
        assert_eq!(cups.len(), 3, "{name}: {objects:?}");
        // Identical cups: which id goes where is the labeller's guess; where they are is not.
        for o in &scene.objects {
            let off = cups
                .iter()
                .map(|c| {
                    ((c.center_base_m[0] - o.xy_m[0]).powi(2)
                        + (c.center_base_m[1] - o.xy_m[1]).powi(2))
                    .sqrt()
                })
                .fold(f64::MAX, f64::min);
            assert!(off < 0.02, "{name}: {} {off:.3} m off: {objects:?}", o.id);
        }
    }
}
