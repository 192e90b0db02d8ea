//! The one boundary between rgmp's nalgebra 0.30 math (from `k`) and rapier's glam math.
//! Every pose or vector that crosses into or out of the physics world goes through here.

use k::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Rotation, Vector};

/// A rapier pose from an nalgebra isometry.
pub fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.coords; // (i, j, k, w)
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32).normalize(),
    )
}

/// An nalgebra isometry from a rapier pose.
pub fn to_iso(pose: &Pose) -> Isometry3<f64> {
    let t = pose.translation;
    let q = pose.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(
            q.w as f64, q.x as f64, q.y as f64, q.z as f64,
        )),
    )
}

/// A rapier vector from an nalgebra vector.
pub fn to_vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_round_trip() {
        let iso = Isometry3::from_parts(
            Translation3::new(0.4, -0.1, 0.06),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let back = to_iso(&to_pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-6);
        let p = Vector3::new(0.01, 0.02, 0.03);
        let a = to_iso(&to_pose(&iso)) * k::nalgebra::Point3::from(p);
        let b = to_pose(&iso).transform_point(to_vector(&p));
        assert!((Vector3::new(b.x as f64, b.y as f64, b.z as f64) - a.coords).norm() < 1e-6);
    }
}
