//! The 3-D view: [`mesh`] builds the geometry from the state on the CPU, [`gpu`] renders it
//! offscreen with wgpu; this file holds the orbit camera's matrices.

pub mod gpu;
pub mod mesh;

use crate::state::View3d;
use k::nalgebra::{Matrix4, Perspective3, Point3, Vector3};

/// The eye position of the orbit camera (world, metres).
pub fn eye(v: &View3d) -> Point3<f32> {
    let (yaw, pitch) = (v.yaw_deg.to_radians(), v.pitch_deg.to_radians());
    let t = Point3::from(v.target);
    t + Vector3::new(
        pitch.cos() * yaw.cos(),
        pitch.cos() * yaw.sin(),
        pitch.sin(),
    ) * v.distance
}

/// World -> clip (wgpu's depth range 0..1), column-major for the shader.
pub fn view_proj(v: &View3d, aspect: f32) -> [[f32; 4]; 4] {
    let view = Matrix4::look_at_rh(&eye(v), &Point3::from(v.target), &Vector3::z());
    let proj = Perspective3::new(aspect.max(0.1), 45f32.to_radians(), 0.02, 20.0);
    // OpenGL's z in -1..1 to wgpu's 0..1.
    let gl_to_wgpu = Matrix4::new(
        1.0, 0.0, 0.0, 0.0, //
        0.0, 1.0, 0.0, 0.0, //
        0.0, 0.0, 0.5, 0.5, //
        0.0, 0.0, 0.0, 1.0,
    );
    let m = gl_to_wgpu * proj.to_homogeneous() * view;
    std::array::from_fn(|c| std::array::from_fn(|r| m[(r, c)]))
}

/// Orbit (drag), pan (secondary drag), zoom (scroll) applied to the camera.
pub fn navigate(v: &View3d, drag: egui::Vec2, pan: egui::Vec2, zoom: f32) -> View3d {
    let mut out = *v;
    out.yaw_deg -= drag.x * 0.4;
    out.pitch_deg = (out.pitch_deg + drag.y * 0.4).clamp(-5.0, 89.0);
    out.distance = (out.distance * (-zoom * 0.002).exp()).clamp(0.2, 8.0);
    if pan != egui::Vec2::ZERO {
        let yaw = out.yaw_deg.to_radians();
        let right = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
        let scale = out.distance * 0.0015;
        let t = Vector3::from(out.target) - right * pan.x * scale + Vector3::z() * pan.y * scale;
        out.target = [t.x, t.y, t.z];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_projects_to_the_centre_at_mid_depth() {
        let v = View3d::default();
        let m = view_proj(&v, 1.6);
        let m = Matrix4::from_fn(|r, c| m[c][r]);
        let p = m * k::nalgebra::Vector4::new(v.target[0], v.target[1], v.target[2], 1.0);
        let ndc = p.xyz() / p.w;
        assert!(ndc.x.abs() < 1e-4 && ndc.y.abs() < 1e-4, "{ndc:?}");
        assert!(ndc.z > 0.0 && ndc.z < 1.0, "{ndc:?}");
    }
}
