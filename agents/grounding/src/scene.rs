//! The scene agent: objects on the table from the depth frames.
//!
//! Every camera's depth pixels are de-projected into the base frame and pooled (that is the
//! fusion across cameras), the table plane is found as the dominant height and removed, points
//! on the arm are masked out (its capsules from the latest robot state), the rest is
//! voxelised at 1 cm and split into connected clusters. Each cluster is measured (centre,
//! extent along its principal axes, yaw, mean colour) and labelled from the study's known
//! object list by size, colour and position. Clusters too small (noise) or too large (the
//! cabinet, a rack) are not objects; objects the cameras cannot see are not invented.

use std::collections::{BTreeMap, BTreeSet};

use deixis_panda::collision::arm_capsules;
use deixis_panda::kinematics::forward;
use deixis_runtime::{Component, ComponentError, Context, Incoming};
use deixis_schemas::{streams, EventKind};
use deixis_schemas::{
    Calibration, CameraImage, Color, CompressedVideo, CubePrimitive, Envelope, FoxglovePose,
    Quaternion, RobotState, SceneEntity, SceneEntityDeletion, SceneObject, SceneObjects,
    SceneUpdate, TextPrimitive,
};
use nalgebra::{Matrix2, Vector3};
use serde::Deserialize;

use crate::camera::Camera;
use crate::depth::DepthView;

/// Version of the scene agent's behaviour, part of its build id. 3: a cluster as long as
/// several known objects side by side is cut into them.
pub const COMPONENT_VERSION: u32 = 3;

/// The label of a cluster that fits none of the known objects (a piece of furniture the
/// cameras see in parts, the person's arm over the table, a thing the study does not list).
pub const UNKNOWN_LABEL: &str = "unknown";

const VOXEL_M: f64 = 0.01;
/// Points this close above the table are the table.
const TABLE_MARGIN_M: f64 = 0.006;
/// Tallest object considered.
const MAX_HEIGHT_M: f64 = 0.20;
/// Largest footprint an object may have (bigger clusters are furniture).
const MAX_EXTENT_M: f64 = 0.40;
const MIN_POINTS: usize = 6;
/// Points within this distance of the arm's capsules belong to the arm.
const ARM_MARGIN_M: f64 = 0.03;

/// An object the study knows may be there.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KnownObject {
    /// Id.
    pub id: String,
    /// Label.
    pub label: String,
    /// Size (length, width, height), metres.
    pub size_m: [f64; 3],
    /// Colour.
    pub color: [u8; 3],
    /// Where it was placed (x, y), if known.
    #[serde(default)]
    pub xy_m: Option<[f64; 2]>,
}

/// What the scene agent knows before it looks.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneConfig {
    /// Known objects.
    pub objects: Vec<KnownObject>,
    /// Workspace on the table: min (x, y), metres.
    #[serde(default = "default_min")]
    pub workspace_min_m: [f64; 2],
    /// Workspace on the table: max (x, y), metres.
    #[serde(default = "default_max")]
    pub workspace_max_m: [f64; 2],
    /// Seconds between two scene updates.
    #[serde(default = "default_period")]
    pub period_s: f64,
}

fn default_min() -> [f64; 2] {
    [0.15, -0.6]
}
fn default_max() -> [f64; 2] {
    [1.0, 0.6]
}
fn default_period() -> f64 {
    2.0
}

impl SceneConfig {
    /// A configuration with these known objects and the default workspace.
    pub fn with_objects(objects: Vec<KnownObject>) -> Self {
        Self {
            objects,
            workspace_min_m: default_min(),
            workspace_max_m: default_max(),
            period_s: default_period(),
        }
    }
}

/// A measured cluster.
#[derive(Clone, Debug, PartialEq)]
pub struct Cluster {
    /// Centre of the footprint and mid-height, metres.
    pub center: [f64; 3],
    /// Length, width (along its principal axes) and height, metres.
    pub extent: [f64; 3],
    /// Yaw of the long axis.
    pub yaw: f64,
    /// Mean colour.
    pub color: [u8; 3],
    /// Points.
    pub points: usize,
}

#[derive(Default, Clone, Copy)]
struct Cell {
    n: usize,
    sum: [f64; 3],
    rgb: [f64; 3],
}

/// A colored point.
pub type Point = (Vector3<f64>, [u8; 3]);

/// De-projects a camera's depth image (with colours from its RGB image when the sizes match).
pub fn points(camera: &Camera, depth: &DepthView<'_>, rgb: Option<&CameraImage>) -> Vec<Point> {
    let (w, h) = depth.size();
    let colours = rgb.filter(|i| i.encoding == "rgb8" && i.data.len() == w * h * 3);
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if let Some(d) = depth.at(x, y) {
                let p = camera.deproject(x as f64 + 0.5, y as f64 + 0.5, d);
                let c = colours.map_or([128; 3], |i| {
                    let k = (y * w + x) * 3;
                    [i.data[k], i.data[k + 1], i.data[k + 2]]
                });
                out.push((p, c));
            }
        }
    }
    out
}

/// The table's height: the most common height among the points (5 mm bins), refined by the
/// mean of the points within a bin of it.
pub fn table_height(points: &[Point]) -> Option<f64> {
    let mut bins: BTreeMap<i64, usize> = BTreeMap::new();
    for (p, _) in points {
        if p.z.abs() < 1.0 {
            *bins.entry((p.z / 0.005).floor() as i64).or_default() += 1;
        }
    }
    let (&bin, _) = bins.iter().max_by_key(|(b, n)| (**n, -**b))?;
    let centre = (bin as f64 + 0.5) * 0.005;
    let near: Vec<f64> = points
        .iter()
        .map(|(p, _)| p.z)
        .filter(|z| (z - centre).abs() <= 0.005)
        .collect();
    Some(near.iter().sum::<f64>() / near.len().max(1) as f64)
}

/// Clusters the points standing on the table inside the workspace, away from the arm.
pub fn cluster(
    points: &[Point],
    table_z: f64,
    config: &SceneConfig,
    arm: &[(Vector3<f64>, Vector3<f64>, f64)],
) -> Vec<Cluster> {
    let mut cells: BTreeMap<(i64, i64, i64), Cell> = BTreeMap::new();
    let (lo, hi) = (config.workspace_min_m, config.workspace_max_m);
    for (p, c) in points {
        let above = p.z - table_z;
        if !(TABLE_MARGIN_M..=MAX_HEIGHT_M).contains(&above)
            || p.x < lo[0]
            || p.x > hi[0]
            || p.y < lo[1]
            || p.y > hi[1]
        {
            continue;
        }
        if arm
            .iter()
            .any(|(a, b, r)| segment_distance(p, a, b) < r + ARM_MARGIN_M)
        {
            continue;
        }
        let key = (
            (p.x / VOXEL_M).floor() as i64,
            (p.y / VOXEL_M).floor() as i64,
            (p.z / VOXEL_M).floor() as i64,
        );
        let cell = cells.entry(key).or_default();
        cell.n += 1;
        for k in 0..3 {
            cell.sum[k] += p[k];
            cell.rgb[k] += f64::from(c[k]);
        }
    }
    let mut seen: BTreeSet<(i64, i64, i64)> = BTreeSet::new();
    let mut out = Vec::new();
    for &start in cells.keys() {
        if seen.contains(&start) {
            continue;
        }
        let mut stack = vec![start];
        seen.insert(start);
        let mut members = Vec::new();
        while let Some(k) = stack.pop() {
            members.push(k);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let n = (k.0 + dx, k.1 + dy, k.2 + dz);
                        if cells.contains_key(&n) && seen.insert(n) {
                            stack.push(n);
                        }
                    }
                }
            }
        }
        for piece in split_by_known(members, &cells, table_z, &config.objects) {
            if let Some(c) = measure(&piece, &cells, table_z) {
                out.push(c);
            }
        }
    }
    out
}

/// Identical objects standing close in a row (cups 1.5 cm apart, less than two voxels) join
/// into one cluster. A cluster as high and as wide as a known object, too long to be any
/// known object but as long as several of them side by side, is cut across its long axis
/// into that many equal lengths, at most as many as the study lists of that size.
fn split_by_known(
    members: Vec<(i64, i64, i64)>,
    cells: &BTreeMap<(i64, i64, i64), Cell>,
    table_z: f64,
    known: &[KnownObject],
) -> Vec<Vec<(i64, i64, i64)>> {
    let Some(whole) = measure(&members, cells, table_z) else {
        return vec![members];
    };
    let [length, width, height] = whole.extent;
    let footprint = |k: &KnownObject| (k.size_m[0].max(k.size_m[1]), k.size_m[0].min(k.size_m[1]));
    if known.iter().any(|k| footprint(k).0 >= 0.7 * length) {
        return vec![members];
    }
    let fits = |k: &KnownObject| {
        let (long, short) = footprint(k);
        (height - k.size_m[2]).abs() <= 0.3 * k.size_m[2]
            && width <= short * 1.5 + VOXEL_M
            && length >= 1.6 * long
    };
    let Some(model) = known.iter().find(|k| fits(k)) else {
        return vec![members];
    };
    let alike = known
        .iter()
        .filter(|k| (footprint(k).0 - footprint(model).0).abs() < 0.01 && fits(k))
        .count();
    let n = (((length + VOXEL_M) / footprint(model).0).floor() as usize).min(alike);
    if n < 2 {
        return vec![members];
    }
    let axis = nalgebra::Vector2::new(whole.yaw.cos(), whole.yaw.sin());
    let along = |k: &(i64, i64, i64)| {
        let c = &cells[k];
        (c.sum[0] * axis.x + c.sum[1] * axis.y) / c.n as f64
    };
    let (lo, hi) = members
        .iter()
        .map(along)
        .fold((f64::MAX, f64::MIN), |(lo, hi), a| (lo.min(a), hi.max(a)));
    let span = (hi - lo).max(1e-9);
    let mut pieces = vec![Vec::new(); n];
    for k in members {
        let i = (((along(&k) - lo) / span * n as f64) as usize).min(n - 1);
        pieces[i].push(k);
    }
    pieces
}

fn measure(
    members: &[(i64, i64, i64)],
    cells: &BTreeMap<(i64, i64, i64), Cell>,
    table_z: f64,
) -> Option<Cluster> {
    let n: usize = members.iter().map(|k| cells[k].n).sum();
    if n < MIN_POINTS {
        return None;
    }
    let centres: Vec<(Vector3<f64>, usize)> = members
        .iter()
        .map(|k| {
            let c = &cells[k];
            (Vector3::from(c.sum) / c.n as f64, c.n)
        })
        .collect();
    let mean = centres
        .iter()
        .map(|(p, w)| p * *w as f64)
        .sum::<Vector3<f64>>()
        / n as f64;
    let mut cov = Matrix2::zeros();
    for (p, w) in &centres {
        let d = nalgebra::Vector2::new(p.x - mean.x, p.y - mean.y);
        cov += d * d.transpose() * *w as f64;
    }
    let yaw = 0.5 * (2.0 * cov[(0, 1)]).atan2(cov[(0, 0)] - cov[(1, 1)]);
    let (ax, ay) = (
        nalgebra::Vector2::new(yaw.cos(), yaw.sin()),
        nalgebra::Vector2::new(-yaw.sin(), yaw.cos()),
    );
    let (mut min, mut max) = ([f64::MAX; 2], [f64::MIN; 2]);
    let mut top = f64::MIN;
    for (p, _) in &centres {
        let d = nalgebra::Vector2::new(p.x - mean.x, p.y - mean.y);
        for (k, a) in [ax, ay].iter().enumerate() {
            let s = d.dot(a);
            min[k] = min[k].min(s);
            max[k] = max[k].max(s);
        }
        top = top.max(p.z);
    }
    // Voxel centres span one voxel less than the surface they sample.
    let length = max[0] - min[0] + VOXEL_M;
    let width = max[1] - min[1] + VOXEL_M;
    if length > MAX_EXTENT_M || width > MAX_EXTENT_M {
        return None;
    }
    let height = (top - table_z + VOXEL_M / 2.0).max(VOXEL_M);
    let mid = f64::midpoint(min[0], max[0]);
    let mid_w = f64::midpoint(min[1], max[1]);
    let cx = mean.x + ax.x * mid + ay.x * mid_w;
    let cy = mean.y + ax.y * mid + ay.y * mid_w;
    let mut rgb = [0.0; 3];
    for k in members {
        for (i, v) in rgb.iter_mut().enumerate() {
            *v += cells[k].rgb[i];
        }
    }
    Some(Cluster {
        center: [cx, cy, table_z + height / 2.0],
        extent: [length, width, height],
        yaw,
        color: rgb.map(|v| (v / n as f64).round().clamp(0.0, 255.0) as u8),
        points: n,
    })
}

fn segment_distance(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() < 1e-12 {
        0.0
    } else {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    };
    (p - (a + ab * t)).norm()
}

/// How badly a cluster fits a known object (lower is better): relative size, colour and, when
/// the object's place is known, distance from it.
pub fn match_cost(c: &Cluster, k: &KnownObject) -> f64 {
    let mut size = [k.size_m[0], k.size_m[1]];
    size.sort_by(|a, b| b.total_cmp(a));
    let rel = |m: f64, e: f64| (m - e).abs() / e.max(0.01);
    let size_cost =
        (rel(c.extent[0], size[0]) + rel(c.extent[1], size[1]) + rel(c.extent[2], k.size_m[2]))
            / 3.0;
    // Shading darkens colours: compare chromaticity and brightness separately.
    let chroma = |c: [u8; 3]| {
        let s = f64::from(c[0]) + f64::from(c[1]) + f64::from(c[2]) + 1.0;
        [
            f64::from(c[0]) / s,
            f64::from(c[1]) / s,
            f64::from(c[2]) / s,
        ]
    };
    let (a, b) = (chroma(c.color), chroma(k.color));
    let colour_cost =
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt() * 4.0;
    let place_cost = k.xy_m.map_or(0.0, |xy| {
        ((c.center[0] - xy[0]).powi(2) + (c.center[1] - xy[1]).powi(2)).sqrt() / 0.3
    });
    size_cost + colour_cost + place_cost
}

/// Labels clusters from the known objects: the cheapest pairs first, each object used once;
/// a cluster that fits none is `unknown`.
pub fn label(clusters: &[Cluster], known: &[KnownObject]) -> Vec<SceneObject> {
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, c) in clusters.iter().enumerate() {
        for (j, k) in known.iter().enumerate() {
            pairs.push((match_cost(c, k), i, j));
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut of_cluster: Vec<Option<(usize, f64)>> = vec![None; clusters.len()];
    let mut used = vec![false; known.len()];
    for (cost, i, j) in pairs {
        if cost > 1.5 || of_cluster[i].is_some() || used[j] {
            continue;
        }
        of_cluster[i] = Some((j, cost));
        used[j] = true;
    }
    let mut out: Vec<SceneObject> = clusters
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (id, label, confidence) = match of_cluster[i] {
                Some((j, cost)) => (
                    known[j].id.clone(),
                    known[j].label.clone(),
                    (1.0 - cost / 1.5).clamp(0.05, 1.0) as f32,
                ),
                None => (format!("cluster-{i}"), UNKNOWN_LABEL.to_string(), 0.1),
            };
            SceneObject {
                id,
                label,
                center_base_m: c.center,
                extent_m: c.extent,
                yaw_rad: c.yaw,
                color_rgb: Some(c.color),
                confidence,
            }
        })
        .collect();
    out.sort_by(|a, b| a.id.cmp(&b.id));
    out
}

/// The scene agent.
pub struct SceneAgent {
    id: String,
    config: SceneConfig,
    cameras: Vec<Camera>,
    depth: BTreeMap<String, (u64, CameraImage)>,
    rgb: BTreeMap<String, (u64, CameraImage)>,
    /// The cameras' video decoders (the RGB of a session recorded with the h264 lane).
    video: deixis_video::VideoFrames,
    robot: Option<RobotState>,
    /// The latest object list from a detector on the bus (`detector/objects`).
    detected: Option<SceneObjects>,
    last_ns: Option<u64>,
    /// Frames that could not be used (wrong size or encoding).
    pub problems: u64,
}

impl SceneAgent {
    /// A scene agent that knows these objects may be there.
    pub fn new(config: SceneConfig) -> Self {
        Self {
            id: "scene".into(),
            config,
            cameras: Vec::new(),
            depth: BTreeMap::new(),
            rgb: BTreeMap::new(),
            video: deixis_video::VideoFrames::new(),
            robot: None,
            detected: None,
            last_ns: None,
            problems: 0,
        }
    }

    /// The objects in one frame set (every camera's depth and colour at `stamp`).
    pub fn observe(&mut self, stamp: u64) -> Option<Vec<SceneObject>> {
        let mut all = Vec::new();
        for cam in &self.cameras {
            let Some((_, d)) = self.depth.get(&cam.id).filter(|(s, _)| *s == stamp) else {
                continue;
            };
            let Ok(view) = DepthView::new(d) else {
                self.problems += 1;
                continue;
            };
            let rgb = self
                .rgb
                .get(&cam.id)
                .filter(|(s, _)| *s == stamp)
                .map(|x| &x.1);
            all.extend(points(cam, &view, rgb));
        }
        let table = table_height(&all)?;
        let arm: Vec<(Vector3<f64>, Vector3<f64>, f64)> =
            self.robot.as_ref().map_or_else(Vec::new, |s| {
                arm_capsules(&forward(&s.joint_pos_rad), s.gripper_width_m)
                    .iter()
                    .map(|c| (c.a, c.b, c.radius))
                    .collect()
            });
        let clusters = cluster(&all, table, &self.config, &arm);
        let mut objects = label(&clusters, &self.config.objects);
        if let Some(detected) = &self.detected {
            relabel(&mut objects, &detected.objects);
        }
        Some(objects)
    }
}

impl Component for SceneAgent {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self) -> String {
        format!(
            "deixis-grounding/{}+scene+c{COMPONENT_VERSION}",
            env!("CARGO_PKG_VERSION")
        )
    }

    fn subscriptions(&self) -> Vec<String> {
        vec![
            streams::CALIBRATION.subscription(),
            streams::CAMERA_DEPTH.subscription(),
            streams::CAMERA_COMPRESSED_DEPTH.subscription(),
            streams::CAMERA_RGB.subscription(),
            streams::CAMERA_VIDEO.subscription(),
            streams::DETECTOR_OBJECTS.subscription(),
            streams::ROBOT_STATE.subscription(),
        ]
    }

    fn handle(&mut self, input: &Incoming, ctx: &mut Context<'_>) -> Result<(), ComponentError> {
        let bad = |e: deixis_schemas::DecodeError| {
            ComponentError::new(
                "scene",
                format!("{} message {}: {e}", input.stream, input.envelope.seq),
            )
        };
        if streams::CALIBRATION.is(&input.stream) {
            let c: Calibration = input.decode().map_err(bad)?;
            self.cameras = c.cameras.iter().map(Camera::from_calibration).collect();
            return Ok(());
        }
        if streams::DETECTOR_OBJECTS.is(&input.stream) {
            let d: SceneObjects = input.decode().map_err(bad)?;
            self.detected = Some(d);
            return Ok(());
        }
        if streams::ROBOT_STATE.is(&input.stream) {
            let s: RobotState = input.decode().map_err(bad)?;
            if s.joint_pos_rad.iter().all(|v| v.is_finite()) {
                self.robot = Some(s);
            }
            return Ok(());
        }
        let Some((
            camera,
            kind @ (EventKind::DepthImage
            | EventKind::CompressedDepth
            | EventKind::CameraImage
            | EventKind::CompressedVideo),
        )) = EventKind::of_camera_stream(&input.stream)
        else {
            return Ok(());
        };
        // Video is decoded frame by frame, every frame (each needs the ones before it).
        let decoded = if kind == EventKind::CompressedVideo {
            let frame: CompressedVideo = input.decode().map_err(bad)?;
            match self.video.push(camera, &frame) {
                Ok(Some(image)) => Some(image),
                Ok(None) => return Ok(()),
                Err(e) => {
                    self.problems += 1;
                    return Err(ComponentError::new(
                        "scene",
                        format!("{} message {}: {e}", input.stream, input.envelope.seq),
                    ));
                }
            }
        } else {
            None
        };
        let period_ns = (self.config.period_s * 1e9) as u64;
        let stamp_of = |i: &Incoming| i.envelope.stamp_ns;
        if self
            .last_ns
            .is_some_and(|l| stamp_of(input) < l + period_ns)
        {
            return Ok(());
        }
        let image: CameraImage = match decoded {
            Some(image) => image,
            None if kind == EventKind::CompressedDepth => crate::depth::depth_image(input)
                .map_err(|e| {
                    self.problems += 1;
                    ComponentError::new(
                        "scene",
                        format!("{} message {}: {e}", input.stream, input.envelope.seq),
                    )
                })?,
            None => input.decode().map_err(bad)?,
        };
        let stamp = image.timestamp.to_ns();
        let store = if matches!(kind, EventKind::DepthImage | EventKind::CompressedDepth) {
            &mut self.depth
        } else {
            &mut self.rgb
        };
        store.insert(camera.to_string(), (stamp, image));
        let complete = !self.cameras.is_empty()
            && self.cameras.iter().all(|c| {
                self.depth.get(&c.id).is_some_and(|x| x.0 == stamp)
                    && self.rgb.get(&c.id).is_some_and(|x| x.0 == stamp)
            });
        if complete {
            self.last_ns = Some(stamp);
            if let Some(objects) = self.observe(stamp) {
                ctx.publish(streams::SCENE_3D, scene_update(&objects, stamp));
                ctx.publish(
                    streams::SCENE_OBJECTS,
                    SceneObjects {
                        envelope: Envelope::default(),
                        frame_stamp_ns: stamp,
                        objects,
                    },
                );
            }
        }
        Ok(())
    }
}

/// The objects as Foxglove shows them: each a box in its measured colour (grey if none) with
/// its label above it; the previous frame set's boxes are deleted first.
fn scene_update(objects: &[SceneObject], stamp: u64) -> SceneUpdate {
    let entities = objects
        .iter()
        .map(|o| {
            let mut e = SceneEntity::new(&format!("seen/{}", o.id), stamp)
                .with("label", &o.label)
                .with("confidence", &format!("{:.2}", o.confidence));
            let c = o.center_base_m;
            e.cubes.push(CubePrimitive {
                pose: FoxglovePose {
                    position: c.into(),
                    orientation: Quaternion::yaw(o.yaw_rad),
                },
                size: o.extent_m.into(),
                color: Color::rgb8(o.color_rgb.unwrap_or([128, 128, 128])).with_alpha(0.6),
            });
            e.texts.push(TextPrimitive {
                pose: FoxglovePose {
                    position: [c[0], c[1], c[2] + o.extent_m[2] / 2.0 + 0.05].into(),
                    ..FoxglovePose::default()
                },
                billboard: true,
                font_size: 12.0,
                scale_invariant: true,
                color: Color::rgb8([255, 230, 120]),
                text: o.label.clone(),
            });
            e
        })
        .collect();
    SceneUpdate {
        envelope: Envelope::default(),
        deletions: vec![SceneEntityDeletion::all(stamp)],
        entities,
    }
}

/// Takes a detector's labels for the clusters it agrees with: each seen object whose centre
/// lies within its extent (at least 5 cm) of a detected object's takes that object's label and
/// confidence. A detected object no cluster matches is not added: what the cameras cannot see
/// is not invented.
pub fn relabel(objects: &mut [SceneObject], detected: &[SceneObject]) {
    for o in objects {
        let reach = (o.extent_m[0].max(o.extent_m[1]) / 2.0).max(0.05);
        let nearest = detected
            .iter()
            .map(|d| {
                let dx = d.center_base_m[0] - o.center_base_m[0];
                let dy = d.center_base_m[1] - o.center_base_m[1];
                (dx.hypot(dy), d)
            })
            .filter(|(dist, d)| *dist <= reach && d.confidence.is_finite() && !d.label.is_empty())
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((_, d)) = nearest {
            o.label.clone_from(&d.label);
            o.confidence = d.confidence.clamp(0.0, 1.0);
        }
    }
}

#[cfg(test)]
mod detector_tests {
    use super::*;

    fn object(id: &str, label: &str, x: f64, y: f64) -> SceneObject {
        SceneObject {
            id: id.into(),
            label: label.into(),
            center_base_m: [x, y, 0.02],
            extent_m: [0.16, 0.03, 0.03],
            yaw_rad: 0.0,
            color_rgb: None,
            confidence: 0.5,
        }
    }

    #[test]
    fn a_detectors_labels_name_the_clusters_it_agrees_with_and_invent_nothing() {
        let mut seen = vec![
            object("obj-1", "hammer", 0.40, 0.10),
            object("obj-2", "pliers", 0.55, -0.10),
        ];
        let detected = vec![
            object("d-1", "cross_screwdriver", 0.42, 0.11),
            object("d-2", "ghost", 1.5, 1.5),
            SceneObject {
                confidence: 0.9,
                ..object("d-3", "wire_cutter", 0.56, -0.09)
            },
        ];
        relabel(&mut seen, &detected);
        assert_eq!(seen.len(), 2, "nothing added");
        assert_eq!(seen[0].label, "cross_screwdriver");
        assert_eq!(seen[1].label, "wire_cutter");
        assert!((seen[1].confidence - 0.9).abs() < 1e-6);
        // Too far from any detection: the label stays.
        let mut lonely = vec![object("obj-3", "hammer", 0.2, 0.3)];
        relabel(&mut lonely, &detected);
        assert_eq!(lonely[0].label, "hammer");
    }
}
