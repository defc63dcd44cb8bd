//! Calibrated pinhole RGB-D cameras and a ray-casting renderer over the shared geometry.
//!
//! Camera frames are optical frames: x right, y down, z forward. Depth is the z coordinate in
//! that frame, in millimetres (0: no return). Static geometry is rendered once per camera and
//! cached; each frame re-renders only the pixels that the moving bodies (the person's arm and
//! hand, the robot) can cover.

use nalgebra::Vector3;
use parry3d::math::{Pose as PPose, Vector};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::Cuboid;

pub use deixis_grounding::camera::Camera;

/// A shape to render.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A box: centre, half extents, yaw about z.
    Box {
        /// Centre, metres.
        center: [f64; 3],
        /// Half extents, metres.
        half: [f64; 3],
        /// Rotation about z, radians.
        yaw: f64,
    },
    /// A capsule between two points.
    Capsule {
        /// End, metres.
        a: [f64; 3],
        /// End, metres.
        b: [f64; 3],
        /// Radius, metres.
        radius: f64,
    },
}

/// A coloured shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// Geometry.
    pub shape: Shape,
    /// Colour.
    pub color: [u8; 3],
}

impl Body {
    fn corners(&self) -> Vec<Vector3<f64>> {
        match self.shape {
            Shape::Box { center, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                let mut out = Vec::with_capacity(8);
                for sx in [-1.0, 1.0] {
                    for sy in [-1.0, 1.0] {
                        for sz in [-1.0, 1.0] {
                            let (x, y) = (sx * half[0], sy * half[1]);
                            out.push(Vector3::new(
                                center[0] + c * x - s * y,
                                center[1] + s * x + c * y,
                                center[2] + sz * half[2],
                            ));
                        }
                    }
                }
                out
            }
            Shape::Capsule { a, b, radius } => {
                let (a, b) = (Vector3::from(a), Vector3::from(b));
                let lo = a.inf(&b) - Vector3::repeat(radius);
                let hi = a.sup(&b) + Vector3::repeat(radius);
                let mut out = Vec::with_capacity(8);
                for x in [lo.x, hi.x] {
                    for y in [lo.y, hi.y] {
                        for z in [lo.z, hi.z] {
                            out.push(Vector3::new(x, y, z));
                        }
                    }
                }
                out
            }
        }
    }

    /// The body prepared for rays from `origin`.
    fn caster(&self, origin: &Vector3<f64>) -> Caster {
        match self.shape {
            Shape::Box { center, half, yaw } => Caster::Box {
                shape: Cuboid::new(Vector::new(half[0] as f32, half[1] as f32, half[2] as f32)),
                pose: PPose::new(
                    Vector::new(center[0] as f32, center[1] as f32, center[2] as f32),
                    Vector::new(0.0, 0.0, yaw as f32),
                ),
                origin: Vector::new(origin.x as f32, origin.y as f32, origin.z as f32),
            },
            Shape::Capsule { a, b, radius } => Caster::Capsule(CapsuleCast::new(
                &Vector3::from(a),
                &Vector3::from(b),
                radius,
                origin,
            )),
        }
    }
}

/// A body ready for rays from one origin.
enum Caster {
    Box {
        shape: Cuboid,
        pose: PPose,
        origin: Vector,
    },
    Capsule(CapsuleCast),
}

impl Caster {
    /// Ray cast along the unit `dir`: distance along the ray and the surface normal.
    fn cast(&self, dir: &Vector3<f64>, max: f64) -> Option<(f64, Vector3<f64>)> {
        match self {
            Self::Box {
                shape,
                pose,
                origin,
            } => {
                let ray = Ray::new(
                    *origin,
                    Vector::new(dir.x as f32, dir.y as f32, dir.z as f32),
                );
                let hit = shape.cast_ray_and_get_normal(pose, &ray, max as f32, true)?;
                let n = hit.normal;
                Some((
                    f64::from(hit.time_of_impact),
                    Vector3::new(f64::from(n.x), f64::from(n.y), f64::from(n.z)),
                ))
            }
            Self::Capsule(c) => c.cast(dir, max),
        }
    }
}

/// A capsule prepared for rays from one origin (a camera): what does not depend on the ray's
/// direction is computed once. The hit is exact (a cylinder between two spheres), in f64.
struct CapsuleCast {
    ba: Vector3<f64>,
    oa: Vector3<f64>,
    ob: Vector3<f64>,
    radius: f64,
    baba: f64,
    baoa: f64,
    /// |oa|^2 - r^2 and |ob|^2 - r^2: the end spheres' terms.
    oa_c: f64,
    ob_c: f64,
    /// baba |oa|^2 - baoa^2 - r^2 baba: the cylinder's term.
    cyl_c: f64,
    /// The origin is inside the capsule.
    inside: bool,
}

impl CapsuleCast {
    fn new(a: &Vector3<f64>, b: &Vector3<f64>, radius: f64, origin: &Vector3<f64>) -> Self {
        let ba = b - a;
        let oa = origin - a;
        let baba = ba.norm_squared();
        let baoa = ba.dot(&oa);
        let oaoa = oa.norm_squared();
        let s = if baba > 0.0 {
            (baoa / baba).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Self {
            ba,
            oa,
            ob: origin - b,
            radius,
            baba,
            baoa,
            oa_c: oaoa - radius * radius,
            ob_c: (origin - b).norm_squared() - radius * radius,
            cyl_c: baba * oaoa - baoa * baoa - radius * radius * baba,
            inside: (oa - ba * s).norm_squared() <= radius * radius,
        }
    }

    /// The nearest hit along the unit ray `dir` no farther than `max`: distance and outward
    /// normal. An origin inside the capsule hits at 0 (a solid, as parry's `solid` casts).
    fn cast(&self, dir: &Vector3<f64>, max: f64) -> Option<(f64, Vector3<f64>)> {
        if self.inside {
            return (max >= 0.0).then(|| (0.0, -dir));
        }
        let bard = self.ba.dot(dir);
        let mut t = None;
        // The side: the first point within `radius` of the axis line comes before any point
        // of the end spheres, so a side hit between the ends is the nearest hit.
        let qa = self.baba - bard * bard;
        if qa > 1e-12 {
            let qb = self.baba * dir.dot(&self.oa) - self.baoa * bard;
            let h = qb * qb - qa * self.cyl_c;
            if h < 0.0 {
                // The ray's line misses the infinite cylinder, so the capsule too.
                return None;
            }
            let tc = (-qb - h.sqrt()) / qa;
            let y = self.baoa + tc * bard;
            if tc >= 0.0 && y > 0.0 && y < self.baba {
                t = Some(tc);
            }
        }
        if t.is_none() {
            // Else an end sphere, the nearer entry in front of the origin.
            let sphere = |oc: &Vector3<f64>, c: f64| {
                let b = dir.dot(oc);
                let h = b * b - c;
                let t = -b - h.sqrt();
                (h >= 0.0 && t >= 0.0).then_some(t)
            };
            t = match (sphere(&self.oa, self.oa_c), sphere(&self.ob, self.ob_c)) {
                (Some(x), Some(y)) => Some(x.min(y)),
                (x, y) => x.or(y),
            };
        }
        let t = t.filter(|t| *t <= max)?;
        let p = self.oa + dir * t;
        let s = if self.baba > 0.0 {
            (p.dot(&self.ba) / self.baba).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Some((t, (p - self.ba * s) / self.radius))
    }
}

/// Screen rectangle (u0, v0, u1, v1), clamped, that a body can cover; the whole image when a
/// corner is behind the camera.
fn screen_rect(cam: &Camera, body: &Body) -> (usize, usize, usize, usize) {
    let (w, h) = (
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );
    let mut rect = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for c in body.corners() {
        let Some((u, v, _)) = cam.project(&c) else {
            return (0, 0, w, h);
        };
        rect = (rect.0.min(u), rect.1.min(v), rect.2.max(u), rect.3.max(v));
    }
    let clamp = |x: f64, hi: usize| (x.max(0.0) as usize).min(hi);
    (
        clamp(rect.0.floor(), w),
        clamp(rect.1.floor(), h),
        clamp(rect.2.ceil() + 1.0, w),
        clamp(rect.3.ceil() + 1.0, h),
    )
}

/// One camera's images.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// Row-major RGB8.
    pub rgb: Vec<u8>,
    /// Row-major 16-bit depth, millimetres, 0 where nothing was hit.
    pub depth_mm: Vec<u16>,
}

const MAX_RANGE_M: f64 = 6.0;
const SKY: [u8; 3] = [235, 235, 240];

/// Renders static geometry once and moving bodies over it every frame.
pub struct Renderer {
    camera: Camera,
    rays: Vec<Vector3<f64>>,
    static_depth: Vec<f64>,
    static_frame: Frame,
}

fn shade(color: [u8; 3], normal: &Vector3<f64>, dir: &Vector3<f64>) -> [u8; 3] {
    // A head light: surfaces facing the camera are brightest.
    let lambert = (-normal.dot(dir)).clamp(0.0, 1.0);
    let f = 0.35 + 0.65 * lambert;
    color.map(|c| (f64::from(c) * f).round().min(255.0) as u8)
}

impl Renderer {
    /// A renderer for a camera over static bodies.
    pub fn new(camera: Camera, statics: &[Body]) -> Self {
        let (w, h) = (
            camera.intrinsics.width as usize,
            camera.intrinsics.height as usize,
        );
        let rays = (0..h)
            .flat_map(|v| (0..w).map(move |u| (u, v)))
            .map(|(u, v)| camera.ray(u as f64 + 0.5, v as f64 + 0.5).1)
            .collect();
        let mut r = Self {
            camera,
            rays,
            static_depth: vec![f64::INFINITY; w * h],
            static_frame: Frame {
                rgb: SKY.repeat(w * h),
                depth_mm: vec![0; w * h],
            },
        };
        r.set_static(statics);
        r
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Re-renders the static layer (after a drawer opened or an object moved).
    pub fn set_static(&mut self, statics: &[Body]) {
        let w = self.camera.intrinsics.width as usize;
        self.static_depth.fill(f64::INFINITY);
        self.static_frame
            .rgb
            .chunks_exact_mut(3)
            .for_each(|p| p.copy_from_slice(&SKY));
        self.static_frame.depth_mm.fill(0);
        let origin = self.camera.base_from_camera.translation.vector;
        for body in statics {
            let (u0, v0, u1, v1) = screen_rect(&self.camera, body);
            let caster = body.caster(&origin);
            for v in v0..v1 {
                for u in u0..u1 {
                    let i = v * w + u;
                    let dir = self.rays[i];
                    if let Some((t, n)) = caster.cast(&dir, self.static_depth[i].min(MAX_RANGE_M)) {
                        if t < self.static_depth[i] {
                            self.static_depth[i] = t;
                            self.static_frame.rgb[i * 3..i * 3 + 3]
                                .copy_from_slice(&shade(body.color, &n, &dir));
                        }
                    }
                }
            }
        }
        let rot = self.camera.base_from_camera.rotation;
        for (i, t) in self.static_depth.iter().enumerate() {
            self.static_frame.depth_mm[i] = depth_mm(*t, &(rot.inverse() * self.rays[i]));
        }
    }

    /// A frame: the static layer with the moving bodies drawn over it.
    pub fn render(&self, moving: &[Body]) -> Frame {
        let w = self.camera.intrinsics.width as usize;
        let mut frame = self.static_frame.clone();
        let origin = self.camera.base_from_camera.translation.vector;
        let rot_inv = self.camera.base_from_camera.rotation.inverse();
        let rects: Vec<(usize, usize, usize, usize)> = moving
            .iter()
            .map(|b| screen_rect(&self.camera, b))
            .collect();
        // Nearest hits so far, only over the rectangle the moving bodies can cover.
        let (x0, y0) = (
            rects.iter().map(|r| r.0).min().unwrap_or(0),
            rects.iter().map(|r| r.1).min().unwrap_or(0),
        );
        let (x1, y1) = (
            rects.iter().map(|r| r.2).max().unwrap_or(0),
            rects.iter().map(|r| r.3).max().unwrap_or(0),
        );
        let span = x1.saturating_sub(x0);
        let mut nearest: Vec<f64> = (y0..y1.max(y0))
            .flat_map(|v| (x0..x1.max(x0)).map(move |u| (u, v)))
            .map(|(u, v)| self.static_depth[v * w + u])
            .collect();
        for (body, &(u0, v0, u1, v1)) in moving.iter().zip(&rects) {
            let caster = body.caster(&origin);
            for v in v0..v1 {
                for u in u0..u1 {
                    let i = v * w + u;
                    let k = (v - y0) * span + (u - x0);
                    let dir = self.rays[i];
                    if let Some((t, n)) = caster.cast(&dir, nearest[k].min(MAX_RANGE_M)) {
                        if t < nearest[k] {
                            nearest[k] = t;
                            frame.rgb[i * 3..i * 3 + 3]
                                .copy_from_slice(&shade(body.color, &n, &dir));
                            frame.depth_mm[i] = depth_mm(t, &(rot_inv * dir));
                        }
                    }
                }
            }
        }
        frame
    }

    /// The first static surface along the ray from the camera to `p`, nearer than `p`
    /// (occlusion), as the distance along the ray.
    pub fn occluded(&self, p: &Vector3<f64>, statics: &[Body]) -> bool {
        let origin = self.camera.base_from_camera.translation.vector;
        let to = p - origin;
        let dist = to.norm();
        let dir = to / dist;
        statics
            .iter()
            .any(|b| b.caster(&origin).cast(&dir, dist - 0.02).is_some())
    }
}

fn depth_mm(t: f64, dir_cam: &Vector3<f64>) -> u16 {
    if !t.is_finite() {
        return 0;
    }
    (t * dir_cam.z * 1000.0)
        .round()
        .clamp(0.0, f64::from(u16::MAX)) as u16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_and_deproject_round_trip() {
        let cam = Camera::study_rig(320, 240).remove(0);
        let p = Vector3::new(0.5, 0.1, 0.05);
        let (u, v, z) = cam.project(&p).unwrap();
        assert!(cam.contains(u, v));
        let back = cam.deproject(u, v, z);
        assert!((back - p).norm() < 1e-9);
        // The point the camera looks at lands on the image centre.
        let (u, v, _) = cam.project(&Vector3::new(0.75, 0.0, 0.15)).unwrap();
        assert!((u - 160.0).abs() < 1e-6 && (v - 120.0).abs() < 1e-6);
        // Behind the camera: none.
        assert!(cam.project(&Vector3::new(0.55, 3.0, 2.0)).is_none());
    }

    /// The analytic capsule cast agrees with parry3d's on rays that hit the side, the end
    /// spheres, graze, miss, start inside, and on a degenerate (ball) capsule.
    #[test]
    fn capsule_cast_matches_parry() {
        use parry3d::shape::Capsule;
        let v = |p: &Vector3<f64>| Vector::new(p.x as f32, p.y as f32, p.z as f32);
        let capsules = [
            ([0.3, -0.1, 0.2], [0.5, 0.2, 0.35], 0.03),
            ([0.4, 0.0, 0.1], [0.4, 0.0, 0.1], 0.05),
            ([0.0, 0.0, 0.5], [0.0, 0.0, 0.9], 0.2),
        ];
        let origins = [[0.0, 0.0, 1.0], [1.2, 0.8, 0.6], [0.0, 0.0, 0.7]];
        let (mut hits, mut misses, mut grazing) = (0, 0, 0);
        for (a, b, r) in capsules {
            let (a, b) = (Vector3::from(a), Vector3::from(b));
            let parry = Capsule::new(v(&a), v(&b), r as f32);
            for o in origins {
                let o = Vector3::from(o);
                let mine = CapsuleCast::new(&a, &b, r, &o);
                for i in 0..40 {
                    for j in 0..40 {
                        // Directions around the one towards the capsule's middle.
                        let mid = (a + b) / 2.0 - o;
                        let dir = (mid.normalize()
                            + Vector3::new(f64::from(i) - 19.5, f64::from(j) - 19.5, 3.0) * 0.004)
                            .normalize();
                        let ray = Ray::new(v(&o), v(&dir));
                        let want =
                            parry.cast_ray_and_get_normal(&PPose::IDENTITY, &ray, 10.0, true);
                        let got = mine.cast(&dir, 10.0);
                        match (want, got) {
                            (Some(w), Some((t, n))) => {
                                hits += 1;
                                assert!((f64::from(w.time_of_impact) - t).abs() < 1e-4);
                                if t > 0.0 {
                                    let wn = Vector3::new(
                                        f64::from(w.normal.x),
                                        f64::from(w.normal.y),
                                        f64::from(w.normal.z),
                                    );
                                    assert!((wn - n).norm() < 1e-2, "{wn:?} vs {n:?}");
                                }
                            }
                            (None, None) => misses += 1,
                            // A grazing ray may round either way in parry's f32.
                            _ => grazing += 1,
                        }
                        // A limit nearer than the hit hides it.
                        if let Some((t, _)) = got {
                            if t > 0.01 {
                                assert!(mine.cast(&dir, t - 0.01).is_none());
                            }
                        }
                    }
                }
            }
        }
        assert!(hits > 1000 && misses > 1000, "{hits} hits, {misses} misses");
        assert!(grazing * 500 < hits + misses, "{grazing} disagree");
    }

    #[test]
    fn rendered_depth_matches_the_geometry() {
        let cam = Camera::look_at("t", [0.0, 0.0, 1.0], [0.0001, 0.0, 0.0], 64, 48, 1.0);
        let floor = Body {
            shape: Shape::Box {
                center: [0.0, 0.0, -0.05],
                half: [2.0, 2.0, 0.05],
                yaw: 0.0,
            },
            color: [100, 100, 100],
        };
        let r = Renderer::new(cam.clone(), &[floor]);
        let f = r.render(&[]);
        // Looking straight down from 1 m: every pixel's deprojection lies on the floor plane.
        for v in (0..48).step_by(7) {
            for u in (0..64).step_by(9) {
                let d = f64::from(f.depth_mm[v * 64 + u]) / 1000.0;
                let p = cam.deproject(u as f64 + 0.5, v as f64 + 0.5, d);
                assert!(p.z.abs() < 1e-3, "pixel ({u}, {v}) at z {}", p.z);
            }
        }
        // A ball-ended capsule in front covers the centre and is nearer.
        let stick = Body {
            shape: Shape::Capsule {
                a: [-0.1, 0.0, 0.5],
                b: [0.1, 0.0, 0.5],
                radius: 0.05,
            },
            color: [255, 0, 0],
        };
        let g = r.render(&[stick]);
        let centre = 24 * 64 + 32;
        assert!(
            (f64::from(g.depth_mm[centre]) - 450.0).abs() <= 2.0,
            "{}",
            g.depth_mm[centre]
        );
        assert!(g.rgb[centre * 3] > 200 && g.rgb[centre * 3 + 1] < 10);
        assert_eq!(f.depth_mm[centre], 1000);
    }
}
