//! Calibrated pinhole cameras: optical frames (x right, y down, z forward), poses in the robot
//! base frame, made from or written to the session's calibration record.

use deixis_schemas::{CameraCalibration, Intrinsics, Pose};
use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A calibrated camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Id (`0`), also the stream name's part (`camera/0/rgb`).
    pub id: String,
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Camera (optical frame) pose in the robot base frame.
    pub base_from_camera: Isometry3<f64>,
}

impl Camera {
    /// A camera at `eye` looking at `target` (z up in the world), with a horizontal field of
    /// view in radians.
    pub fn look_at(
        id: &str,
        eye: [f64; 3],
        target: [f64; 3],
        width: u32,
        height: u32,
        hfov: f64,
    ) -> Self {
        let eye = Vector3::from(eye);
        let z = (Vector3::from(target) - eye).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::from_columns(&[x, y, z]),
        ));
        let fx = f64::from(width) / 2.0 / (hfov / 2.0).tan();
        Self {
            id: id.into(),
            intrinsics: Intrinsics {
                width,
                height,
                fx,
                fy: fx,
                cx: f64::from(width) / 2.0,
                cy: f64::from(height) / 2.0,
            },
            base_from_camera: Isometry3::from_parts(Translation3::from(eye), rot),
        }
    }

    /// The three cameras of a study, placed around the workspace.
    pub fn study_rig(width: u32, height: u32) -> Vec<Self> {
        let hfov = 69_f64.to_radians();
        vec![
            Self::look_at(
                "0",
                [0.75, 1.10, 0.80],
                [0.75, 0.0, 0.15],
                width,
                height,
                hfov,
            ),
            Self::look_at(
                "1",
                [0.75, -1.10, 0.80],
                [0.75, 0.0, 0.15],
                width,
                height,
                hfov,
            ),
            Self::look_at(
                "2",
                [0.85, 0.02, 1.45],
                [0.75, 0.0, 0.0],
                width,
                height,
                hfov,
            ),
        ]
    }

    /// A point in the base frame to (u, v) pixels and depth (metres), if in front.
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.base_from_camera.inverse_transform_point(&(*p).into());
        if c.z <= 1e-6 {
            return None;
        }
        let k = &self.intrinsics;
        Some((k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy, c.z))
    }

    /// A pixel and its depth (metres) back to a point in the base frame.
    pub fn deproject(&self, u: f64, v: f64, depth: f64) -> Vector3<f64> {
        let k = &self.intrinsics;
        let c = Vector3::new((u - k.cx) / k.fx * depth, (v - k.cy) / k.fy * depth, depth);
        self.base_from_camera.transform_point(&c.into()).coords
    }

    /// The ray through a pixel centre: (origin, unit direction) in the base frame.
    pub fn ray(&self, u: f64, v: f64) -> (Vector3<f64>, Vector3<f64>) {
        let k = &self.intrinsics;
        let d = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        (
            self.base_from_camera.translation.vector,
            (self.base_from_camera.rotation * d).normalize(),
        )
    }

    /// Whether a pixel position is inside the image.
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= 0.0
            && v >= 0.0
            && u < f64::from(self.intrinsics.width)
            && v < f64::from(self.intrinsics.height)
    }

    /// The camera a calibration record describes.
    pub fn from_calibration(c: &CameraCalibration) -> Self {
        let [x, y, z, w] = c.base_from_camera.rotation_xyzw;
        let rot = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        Self {
            id: c.camera_id.clone(),
            intrinsics: c.intrinsics,
            base_from_camera: Isometry3::from_parts(
                Translation3::from(Vector3::from(c.base_from_camera.translation_m)),
                rot,
            ),
        }
    }

    /// The calibration record of this camera.
    pub fn calibration(&self) -> CameraCalibration {
        let q = self.base_from_camera.rotation.quaternion();
        CameraCalibration {
            camera_id: self.id.clone(),
            frame_id: format!("camera_{}", self.id),
            intrinsics: self.intrinsics,
            base_from_camera: Pose {
                translation_m: self.base_from_camera.translation.vector.into(),
                rotation_xyzw: [q.i, q.j, q.k, q.w],
            },
        }
    }
}
