//! Scenes: the data files (TOML) that say what is on the table, where the person stands, and
//! what they look like. The same file builds the simulated Panda's world model, so the robot,
//! the cameras and the participant share one geometry.

use std::path::Path;

use deixis_panda::world::{Object, World, TABLE_TOP_Z};
use serde::{Deserialize, Serialize};

/// Which study task a scene is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// The 8 x 8 drawer cabinet.
    OpenDrawers,
    /// Similar, specialised tools on the table.
    FetchTools,
    /// Three identical targets for the referent-detection experiment.
    Referent,
}

impl Task {
    /// The name used in trial markers.
    pub fn name(self) -> &'static str {
        match self {
            Self::OpenDrawers => "open_drawers",
            Self::FetchTools => "fetch_tools",
            Self::Referent => "referent",
        }
    }
}

/// Which hand the person points with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandSide {
    /// Left hand.
    Left,
    /// Right hand.
    Right,
}

/// Where the person is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersonSpec {
    /// Standing position on the floor (x, y), base frame, metres.
    pub standing_m: [f64; 2],
    /// Shoulder height above the table top, metres.
    pub shoulder_height_m: f64,
    /// The pointing hand.
    pub hand: HandSide,
}

/// One object on the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Stable id (`obj-3`).
    pub id: String,
    /// Label from the study's object list.
    pub label: String,
    /// How a person would describe it without knowing its name.
    pub description: String,
    /// What a person who lacks the words for such tools says of it instead ("the
    /// screwdriver" for either screwdriver); `description` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vague_description: Option<String>,
    /// Centre of its footprint on the table, metres.
    pub xy_m: [f64; 2],
    /// Full size along its own axes (x, y, z), metres.
    pub size_m: [f64; 3],
    /// Rotation about z, radians.
    pub yaw_rad: f64,
    /// Colour (RGB).
    pub color: [u8; 3],
}

/// One calibrated camera of a scene's rig.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Where the camera is, base frame, metres.
    pub eye_m: [f64; 3],
    /// The point it looks at (the image centre), metres.
    pub target_m: [f64; 3],
    /// Horizontal field of view, degrees.
    #[serde(default = "default_hfov")]
    pub hfov_deg: f64,
}

fn default_hfov() -> f64 {
    69.0
}

/// A scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name.
    pub name: String,
    /// Task.
    pub task: Task,
    /// The person.
    pub person: PersonSpec,
    /// Objects on the table (none for the drawers task).
    #[serde(default)]
    pub objects: Vec<ObjectSpec>,
    /// The camera rig, placed where it sees the person's pointing hand in this scene; the
    /// default rig ([`Camera::study_rig`](crate::camera::Camera::study_rig)) when empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<CameraSpec>,
}

/// Why a scene was refused.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene {path}: {reason}")]
    Read {
        /// Path.
        path: String,
        /// Why.
        reason: String,
    },
    /// The TOML is malformed or has unknown keys.
    #[error("scene {path}: {reason}")]
    Parse {
        /// Path.
        path: String,
        /// The parser's message (names the key).
        reason: String,
    },
    /// The scene is impossible.
    #[error("scene {path}: {reason}")]
    Invalid {
        /// Path.
        path: String,
        /// What is wrong, naming the object.
        reason: String,
    },
}

/// The person's distance from the objects in the referent-detection experiment, metres (the
/// same as `deixis bench referent` uses).
pub const PERSON_DISTANCES: [(&str, f64); 3] = [("close", 0.45), ("neutral", 0.80), ("far", 1.30)];

/// The scenes shipped with deixis, by name.
pub const BUILT_IN: [(&str, &str); 5] = [
    ("fetch_tools", include_str!("../scenes/fetch_tools.toml")),
    ("open_drawers", include_str!("../scenes/open_drawers.toml")),
    (
        "referent_compact",
        include_str!("../scenes/referent_compact.toml"),
    ),
    (
        "referent_neutral",
        include_str!("../scenes/referent_neutral.toml"),
    ),
    (
        "referent_sparse",
        include_str!("../scenes/referent_sparse.toml"),
    ),
];

/// Corners of a rotated footprint.
fn corners(o: &ObjectSpec) -> [[f64; 2]; 4] {
    let (s, c) = o.yaw_rad.sin_cos();
    let (hx, hy) = (o.size_m[0] / 2.0, o.size_m[1] / 2.0);
    [[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]]
        .map(|[x, y]| [o.xy_m[0] + c * x - s * y, o.xy_m[1] + s * x + c * y])
}

/// Whether two rotated footprints overlap (separating axis test).
fn footprints_overlap(a: &ObjectSpec, b: &ObjectSpec) -> bool {
    let (ca, cb) = (corners(a), corners(b));
    for yaw in [a.yaw_rad, b.yaw_rad] {
        for axis in [[yaw.cos(), yaw.sin()], [-yaw.sin(), yaw.cos()]] {
            let proj = |pts: &[[f64; 2]; 4]| {
                let v: Vec<f64> = pts
                    .iter()
                    .map(|p| p[0] * axis[0] + p[1] * axis[1])
                    .collect();
                (
                    v.iter().copied().fold(f64::INFINITY, f64::min),
                    v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                )
            };
            let ((a0, a1), (b0, b1)) = (proj(&ca), proj(&cb));
            if a1 <= b0 || b1 <= a0 {
                return false;
            }
        }
    }
    true
}

impl Scene {
    /// Parses a scene; `path` names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, SceneError> {
        let scene: Self = toml::from_str(text).map_err(|e| SceneError::Parse {
            path: path.into(),
            reason: deixis_runtime::toml_error(text, &e),
        })?;
        scene.validate(path)?;
        Ok(scene)
    }

    /// Reads a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Read {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// A scene shipped with deixis. The referent scenes also come with the person standing at
    /// one of the experiment's distances from the objects: `referent_<spacing>_<distance>`,
    /// distance `close`, `neutral` or `far` ([`PERSON_DISTANCES`]).
    pub fn built_in(name: &str) -> Option<Self> {
        if let Some((base, distance)) = name.rsplit_once('_') {
            if let Some((_, d)) = PERSON_DISTANCES.iter().find(|(n, _)| *n == distance) {
                if base.starts_with("referent_") {
                    let mut scene = Self::built_in(base)?;
                    scene.stand_at(*d);
                    scene.name = name.to_string();
                    return Some(scene);
                }
            }
        }
        BUILT_IN
            .iter()
            .find(|(n, _)| *n == name)
            .and_then(|(n, text)| Self::parse(text, n).ok())
    }

    /// Moves the person to stand `distance_m` from the objects' centre, facing them across
    /// the table (along +x, as in every scene here).
    pub fn stand_at(&mut self, distance_m: f64) {
        let n = self.objects.len().max(1) as f64;
        let cx = self.objects.iter().map(|o| o.xy_m[0]).sum::<f64>() / n;
        let cy = self.objects.iter().map(|o| o.xy_m[1]).sum::<f64>() / n;
        self.person.standing_m = [cx + distance_m, cy];
    }

    fn validate(&self, path: &str) -> Result<(), SceneError> {
        let bad = |reason: String| {
            Err(SceneError::Invalid {
                path: path.into(),
                reason,
            })
        };
        let table = World::empty().fixtures[0].clone();
        for (i, o) in self.objects.iter().enumerate() {
            if o.size_m.iter().any(|s| !s.is_finite() || *s <= 0.0)
                || !o.xy_m.iter().all(|v| v.is_finite())
            {
                return bad(format!(
                    "objects[{i}] ({}): size_m and xy_m must be finite and sizes positive",
                    o.id
                ));
            }
            let on_table = corners(o).iter().all(|c| {
                (c[0] - table.center[0]).abs() <= table.half_extents[0]
                    && (c[1] - table.center[1]).abs() <= table.half_extents[1]
            });
            if !on_table {
                return bad(format!("objects[{i}] ({}) is not on the table", o.id));
            }
            if self.objects[..i].iter().any(|p| p.id == o.id) {
                return bad(format!("objects[{i}]: id {} is used twice", o.id));
            }
            if let Some(other) = self.objects[..i].iter().find(|p| footprints_overlap(p, o)) {
                return bad(format!("objects[{i}] ({}) overlaps {}", o.id, other.id));
            }
        }
        if self.task == Task::OpenDrawers && !self.objects.is_empty() {
            return bad("objects: the open-drawers scene has the cabinet in front of the robot, not objects".into());
        }
        if self.task != Task::OpenDrawers && self.objects.is_empty() {
            return bad("objects: the scene has nothing to point at".into());
        }
        if self.cameras.len() > 8 {
            return bad(format!(
                "cameras: {} cameras; a rig has 1 to 8",
                self.cameras.len()
            ));
        }
        for (i, c) in self.cameras.iter().enumerate() {
            let finite = c.eye_m.iter().chain(&c.target_m).all(|v| v.is_finite());
            if !finite || !(20.0..=120.0).contains(&c.hfov_deg) {
                return bad(format!(
                    "cameras[{i}]: eye_m and target_m must be finite and hfov_deg in 20..=120"
                ));
            }
            let d = (0..3)
                .map(|k| (c.eye_m[k] - c.target_m[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            let in_workspace = (-0.5..=1.6).contains(&c.target_m[0])
                && (-1.2..=1.2).contains(&c.target_m[1])
                && (-0.1..=1.2).contains(&c.target_m[2]);
            if d < 0.2 || !in_workspace {
                return bad(format!(
                    "cameras[{i}] sees nothing: it looks at ({:.2}, {:.2}, {:.2}) from {d:.2} m, which is not the workspace",
                    c.target_m[0], c.target_m[1], c.target_m[2]
                ));
            }
        }
        if !(0.3..=1.2).contains(&self.person.shoulder_height_m) {
            return bad(format!("person.shoulder_height_m = {} is not a person's (0.3 to 1.2 m above the table top)", self.person.shoulder_height_m));
        }
        Ok(())
    }

    /// The simulated Panda's world for this scene.
    pub fn world(&self) -> World {
        let mut world = match self.task {
            Task::OpenDrawers => World::open_drawers_task(),
            Task::FetchTools => World::fetch_tools_task(&[]),
            // The paper's referent experiment: three cups on a bare table, no tool rack
            // (which stands where the hand points from and hid it from the side cameras).
            Task::Referent => World::empty(),
        };
        for o in &self.objects {
            world.objects.push(Object::resting(
                &o.id,
                &o.label,
                [o.xy_m[0], o.xy_m[1], TABLE_TOP_Z + o.size_m[2] / 2.0],
                o.yaw_rad,
                [o.size_m[0] / 2.0, o.size_m[1] / 2.0, o.size_m[2] / 2.0],
            ));
        }
        world.objects.sort_by(|a, b| a.id.cmp(&b.id));
        world
    }

    /// The scene's cameras at an image size (ids "0", "1", ...).
    pub fn cameras(&self, width: u32, height: u32) -> Vec<crate::camera::Camera> {
        if self.cameras.is_empty() {
            return crate::camera::Camera::study_rig(width, height);
        }
        self.cameras
            .iter()
            .enumerate()
            .map(|(i, c)| {
                crate::camera::Camera::look_at(
                    &i.to_string(),
                    c.eye_m,
                    c.target_m,
                    width,
                    height,
                    c.hfov_deg.to_radians(),
                )
            })
            .collect()
    }

    /// The colour of an object by id.
    pub fn color(&self, id: &str) -> [u8; 3] {
        self.objects
            .iter()
            .find(|o| o.id == id)
            .map_or([128, 128, 128], |o| o.color)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn built_in_scenes_parse_and_build_worlds() {
        for (name, _) in BUILT_IN {
            let scene = Scene::built_in(name).unwrap_or_else(|| panic!("{name}"));
            let world = scene.world();
            assert_eq!(world.objects.len(), scene.objects.len());
            assert_eq!(
                world.drawers.len(),
                if scene.task == Task::OpenDrawers {
                    64
                } else {
                    0
                }
            );
        }
    }

    #[test]
    fn referent_scenes_come_at_every_distance() {
        for spacing in ["compact", "neutral", "sparse"] {
            let base = Scene::built_in(&format!("referent_{spacing}")).unwrap();
            let mut gaps = Vec::new();
            for (distance, d) in PERSON_DISTANCES {
                let name = format!("referent_{spacing}_{distance}");
                let scene = Scene::built_in(&name).unwrap_or_else(|| panic!("{name}"));
                assert_eq!(scene.name, name);
                assert_eq!(scene.objects, base.objects);
                let middle = &scene.objects[1];
                let gap = scene.person.standing_m[0] - middle.xy_m[0];
                assert!((gap - d).abs() < 1e-9, "{name}: {gap}");
                gaps.push(gap);
            }
            assert!(gaps[0] < gaps[1] && gaps[1] < gaps[2]);
        }
        assert!(Scene::built_in("referent_compact_nearby").is_none());
        assert!(Scene::built_in("fetch_tools_far").is_none());
    }

    /// A scene may carry its own camera rig; a camera that looks at nothing is refused with
    /// its index, and a scene without a rig gets the default one.
    #[test]
    fn scene_cameras_build_the_rig_or_are_refused() {
        let base = Scene::built_in("fetch_tools").unwrap();
        let default = base.cameras(320, 240);
        assert_eq!(default, crate::camera::Camera::study_rig(320, 240));
        // The drawers task brings its own rig (the cabinet hides the hand from the default).
        let drawers = Scene::built_in("open_drawers").unwrap().cameras(320, 240);
        assert_eq!(drawers.len(), 3);
        assert_ne!(drawers, default);
        let text = format!(
            "{}\n[[cameras]]\neye_m = [0.2, -1.1, 1.3]\ntarget_m = [0.6, -0.4, 0.45]\nhfov_deg = 60.0\n",
            BUILT_IN.iter().find(|(n, _)| *n == "fetch_tools").unwrap().1
        );
        let scene = Scene::parse(&text, "s.toml").unwrap();
        let rig = scene.cameras(320, 240);
        assert_eq!(rig.len(), 1);
        let (u, v, _) = rig[0].project(&Vector3::new(0.6, -0.4, 0.45)).unwrap();
        assert!((u - 160.0).abs() < 1e-6 && (v - 120.0).abs() < 1e-6);
        let away = text.replace(
            "target_m = [0.6, -0.4, 0.45]",
            "target_m = [0.6, -0.4, 9.0]",
        );
        let e = Scene::parse(&away, "s.toml").unwrap_err().to_string();
        assert!(
            e.contains("s.toml") && e.contains("cameras[0] sees nothing"),
            "{e}"
        );
        let typo = text.replace("hfov_deg", "fov_deg");
        let e = Scene::parse(&typo, "s.toml").unwrap_err().to_string();
        assert!(e.contains("fov_deg"), "{e}");
    }

    #[test]
    fn unknown_keys_and_impossible_scenes_are_refused() {
        let text = BUILT_IN[0].1.replace(
            "yaw_rad = 0.0\ncolor = [200, 60, 40]",
            "yaw_rad = 0.0\ncolour = [200, 60, 40]",
        );
        let e = Scene::parse(&text, "s.toml").unwrap_err().to_string();
        assert!(e.contains("s.toml") && e.contains("colour"), "{e}");
        let text = BUILT_IN[0]
            .1
            .replace("xy_m = [0.42, 0.12]", "xy_m = [0.42, 0.27]");
        let e = Scene::parse(&text, "s.toml").unwrap_err().to_string();
        assert!(e.contains("obj-2") && e.contains("overlaps obj-1"), "{e}");
        let text = BUILT_IN[0]
            .1
            .replace("xy_m = [0.42, 0.12]", "xy_m = [3.0, 0.12]");
        let e = Scene::parse(&text, "s.toml").unwrap_err().to_string();
        assert!(e.contains("not on the table"), "{e}");
    }
}
