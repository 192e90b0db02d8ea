//! The calibrated pinhole camera: intrinsics, extrinsics (`world_from_camera`), projection and
//! back-projection. Camera frame convention: x right, y down, z forward (OpenCV / ROS optical).

use k::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics in pixels for an image of `width` × `height`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// Square pixels, principal point at the centre, the given horizontal field of view.
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64) -> Self {
        let fx = (width as f64 / 2.0) / (hfov_deg.to_radians() / 2.0).tan();
        Intrinsics {
            width,
            height,
            fx,
            fy: fx,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
        }
    }

    /// The same camera at another resolution (intrinsics scaled per axis).
    pub fn resized(&self, width: u32, height: u32) -> Self {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Intrinsics {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
        }
    }
}

/// A calibrated camera: intrinsics plus the pose of the camera in the world.
///
/// ```
/// use rgmp::scene::Camera;
/// use k::nalgebra::Point3;
/// let cam = Camera::head(640, 480);
/// let p = Point3::new(0.4, 0.0, 0.0);
/// let px = cam.project(&p).unwrap();
/// let back = cam.ray_through(px[0], px[1]);
/// let t = -back.0.z / back.1.z; // intersect the table plane z = 0
/// let q = back.0 + back.1 * t;
/// assert!((q - p).norm() < 1e-9);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    /// Pose of the camera (optical frame) in the world frame.
    #[serde(with = "iso_serde")]
    pub world_from_camera: Isometry3<f64>,
}

impl Camera {
    /// Position of rgmp's simulated head camera (world frame, metres).
    pub const HEAD_EYE: [f64; 3] = [-0.16, 0.0, 0.92];
    /// Point the head camera looks at.
    pub const HEAD_TARGET: [f64; 3] = [0.42, 0.0, 0.0];
    /// Horizontal field of view of the head camera, degrees.
    pub const HEAD_HFOV_DEG: f64 = 58.0;

    /// The humanoid-style head camera above and behind the arm, looking down at the table.
    pub fn head(width: u32, height: u32) -> Self {
        let eye = Point3::from(Self::HEAD_EYE);
        let target = Point3::from(Self::HEAD_TARGET);
        Camera {
            intrinsics: Intrinsics::from_hfov(640, 480, Self::HEAD_HFOV_DEG).resized(width, height),
            world_from_camera: look_at(&eye, &target, &Vector3::z()),
        }
    }

    /// Pixel coordinates (sub-pixel, origin at the top-left pixel's corner) of a world point,
    /// or `None` when it is behind the camera.
    pub fn project(&self, p_world: &Point3<f64>) -> Option<[f64; 2]> {
        let p = self.world_from_camera.inverse_transform_point(p_world);
        if p.z <= 1e-9 {
            return None;
        }
        let k = &self.intrinsics;
        Some([k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy])
    }

    /// Depth (camera z) of a world point.
    pub fn depth_of(&self, p_world: &Point3<f64>) -> f64 {
        self.world_from_camera.inverse_transform_point(p_world).z
    }

    /// The ray through pixel coordinates (u, v): origin and unit direction in the world frame.
    pub fn ray_through(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let k = &self.intrinsics;
        let d_cam = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        let d = self.world_from_camera.rotation * d_cam;
        (
            Point3::from(self.world_from_camera.translation.vector),
            d.normalize(),
        )
    }

    /// The point on the horizontal plane `z = height` seen at pixel (u, v), if in front.
    pub fn unproject_to_plane(&self, u: f64, v: f64, height: f64) -> Option<Point3<f64>> {
        let (o, d) = self.ray_through(u, v);
        if d.z.abs() < 1e-12 {
            return None;
        }
        let t = (height - o.z) / d.z;
        (t > 0.0).then(|| o + d * t)
    }

    /// The same camera moved by `delta` (applied in the camera frame): used for camera shake.
    pub fn perturbed(&self, delta: &Isometry3<f64>) -> Self {
        Camera {
            intrinsics: self.intrinsics,
            world_from_camera: self.world_from_camera * delta,
        }
    }
}

/// Optical-frame pose at `eye` looking at `target` (z forward, y down, x right).
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>, up: &Vector3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = z.cross(up).normalize();
    let y = z.cross(&x);
    let rot = k::nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// Serialises an isometry as `{"translation":[x,y,z],"rotation_xyzw":[x,y,z,w]}`.
pub mod iso_serde {
    use k::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    struct Repr {
        translation: [f64; 3],
        rotation_xyzw: [f64; 4],
    }

    pub fn serialize<S: Serializer>(iso: &Isometry3<f64>, s: S) -> Result<S::Ok, S::Error> {
        let t = iso.translation.vector;
        let q = iso.rotation.coords; // (i, j, k, w)
        Repr {
            translation: [t.x, t.y, t.z],
            rotation_xyzw: [q.x, q.y, q.z, q.w],
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Isometry3<f64>, D::Error> {
        let r = Repr::deserialize(d)?;
        let [x, y, z, w] = r.rotation_xyzw;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if n.is_nan() || n <= 1e-9 || r.translation.iter().any(|v| !v.is_finite()) {
            return Err(serde::de::Error::custom(
                "pose has a zero/NaN quaternion or a non-finite translation",
            ));
        }
        Ok(Isometry3::from_parts(
            Translation3::from(r.translation),
            UnitQuaternion::from_quaternion(q),
        ))
    }
}
