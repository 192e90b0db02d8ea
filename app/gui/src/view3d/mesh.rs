//! The 3-D view's geometry, built on the CPU from the state: shaded triangles (table, objects,
//! the arm and its ghosts, GMM ellipsoids) and coloured lines (TCP frames, the camera frustum),
//! all in world coordinates (metres, z up). Rebuilt only when the scene version changes.

use crate::state::AppState;
use k::nalgebra::{Isometry3, Matrix3, Point3, SymmetricEigen, Vector3};
use rgmp::geometry::{Shape, ShapeKind};
use rgmp::robot::LinkPoses;

/// One vertex: position, normal (zero for lines: unlit), colour (linear RGBA).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
    pub color: [f32; 4],
}

/// What the view draws this frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneMesh {
    /// Opaque triangles.
    pub opaque: Vec<Vertex>,
    /// Translucent triangles (ghost arms, ellipsoids), drawn after the opaque ones.
    pub ghost: Vec<Vertex>,
    /// Line segments (pairs of vertices).
    pub lines: Vec<Vertex>,
}

pub const A_IN_COLOUR: [f32; 4] = [1.0, 0.63, 0.16, 0.45];
pub const A_STAR_COLOUR: [f32; 4] = [0.16, 0.8, 0.35, 0.5];
pub const EXPERT_COLOUR: [f32; 4] = [0.55, 0.55, 0.9, 0.4];
const SEGMENTS: usize = 24;

fn v3(p: Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

fn n3(n: Vector3<f64>) -> [f32; 3] {
    let n = n.normalize();
    [n.x as f32, n.y as f32, n.z as f32]
}

impl SceneMesh {
    fn tri(out: &mut Vec<Vertex>, p: [Point3<f64>; 3], n: [Vector3<f64>; 3], color: [f32; 4]) {
        for i in 0..3 {
            out.push(Vertex {
                pos: v3(p[i]),
                normal: n3(n[i]),
                color,
            });
        }
    }

    /// A primitive's surface, placed by `world_from_shape`.
    pub fn shape(out: &mut Vec<Vertex>, shape: &Shape, color: [f32; 4]) {
        let m = shape.frame_from_shape;
        let rot = |v: Vector3<f64>| m.rotation * v;
        match shape.kind {
            ShapeKind::Box { half } => {
                for axis in 0..3 {
                    for sign in [-1.0, 1.0] {
                        let mut n = Vector3::zeros();
                        n[axis] = sign;
                        let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
                        let corner = |a: f64, b: f64| {
                            let mut p = Vector3::zeros();
                            p[axis] = sign * half[axis];
                            p[u] = a * half[u];
                            p[w] = b * half[w];
                            m * Point3::from(p)
                        };
                        let (c0, c1, c2, c3) = (
                            corner(-1.0, -1.0),
                            corner(1.0, -1.0),
                            corner(1.0, 1.0),
                            corner(-1.0, 1.0),
                        );
                        let nn = rot(n);
                        // Drawn without back-face culling: the winding does not matter.
                        Self::tri(out, [c0, c1, c2], [nn; 3], color);
                        Self::tri(out, [c0, c2, c3], [nn; 3], color);
                    }
                }
            }
            ShapeKind::Cylinder { rx, ry, half_len } => {
                let ring = |k: usize, z: f64| {
                    let a = k as f64 / SEGMENTS as f64 * std::f64::consts::TAU;
                    (
                        m * Point3::new(rx * a.cos(), ry * a.sin(), z),
                        rot(Vector3::new(a.cos() / rx, a.sin() / ry, 0.0)),
                    )
                };
                let top = m * Point3::new(0.0, 0.0, half_len);
                let bottom = m * Point3::new(0.0, 0.0, -half_len);
                let up = rot(Vector3::z());
                for k in 0..SEGMENTS {
                    let (p0, n0) = ring(k, -half_len);
                    let (p1, n1) = ring(k + 1, -half_len);
                    let (q0, _) = ring(k, half_len);
                    let (q1, _) = ring(k + 1, half_len);
                    Self::tri(out, [p0, p1, q1], [n0, n1, n1], color);
                    Self::tri(out, [p0, q1, q0], [n0, n1, n0], color);
                    Self::tri(out, [top, q0, q1], [up; 3], color);
                    Self::tri(out, [bottom, p1, p0], [-up; 3], color);
                }
            }
            ShapeKind::Sphere { r } => {
                Self::ellipsoid(out, &m, Vector3::new(r, r, r), color);
            }
        }
    }

    /// An ellipsoid with semi-axes `radii` along the frame's axes.
    pub fn ellipsoid(
        out: &mut Vec<Vertex>,
        frame: &Isometry3<f64>,
        radii: Vector3<f64>,
        color: [f32; 4],
    ) {
        let (rings, seg) = (10, SEGMENTS);
        let at = |i: usize, j: usize| {
            let th = i as f64 / rings as f64 * std::f64::consts::PI;
            let ph = j as f64 / seg as f64 * std::f64::consts::TAU;
            let unit = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            let p = frame * Point3::from(unit.component_mul(&radii));
            let n = frame.rotation * unit.component_div(&radii.map(|r| r.max(1e-9)));
            (p, n)
        };
        for i in 0..rings {
            for j in 0..seg {
                let (a, na) = at(i, j);
                let (b, nb) = at(i + 1, j);
                let (c, nc) = at(i + 1, j + 1);
                let (d, nd) = at(i, j + 1);
                Self::tri(out, [a, b, c], [na, nb, nc], color);
                Self::tri(out, [a, c, d], [na, nc, nd], color);
            }
        }
    }

    fn line(&mut self, a: Point3<f64>, b: Point3<f64>, color: [f32; 4]) {
        for p in [a, b] {
            self.lines.push(Vertex {
                pos: v3(p),
                normal: [0.0; 3],
                color,
            });
        }
    }

    /// The axes of a frame (x red, y green, z blue), `len` metres long.
    fn axes(&mut self, frame: &Isometry3<f64>, len: f64) {
        let o = frame * Point3::origin();
        for (axis, c) in [
            (Vector3::x(), [0.9, 0.1, 0.1, 1.0]),
            (Vector3::y(), [0.1, 0.8, 0.1, 1.0]),
            (Vector3::z(), [0.1, 0.3, 0.95, 1.0]),
        ] {
            self.line(o, o + frame.rotation * axis * len, c);
        }
    }

    fn arm(&mut self, state: &AppState, poses: &LinkPoses, ghost: Option<[f32; 4]>) {
        let links = state.robot.links();
        for (i, shape) in state.robot.world_shapes(poses) {
            match ghost {
                Some(c) => Self::shape(&mut self.ghost, &shape, c),
                None => {
                    let c = links[i].color;
                    Self::shape(&mut self.opaque, &shape, [c[0], c[1], c[2], 1.0]);
                }
            }
        }
        if state.view3d.frames {
            self.axes(&poses.world_from_tcp, 0.06);
        }
    }

    /// Everything the view shows for `state`.
    pub fn build(state: &AppState) -> SceneMesh {
        let mut m = SceneMesh::default();
        let scene = &state.scene;
        // Table top (its surface at z = 0).
        let t = &scene.table;
        let half = Vector3::new(
            (t.x[1] - t.x[0]) / 2.0,
            (t.y[1] - t.y[0]) / 2.0,
            t.thickness / 2.0,
        );
        let centre = Isometry3::translation(
            (t.x[0] + t.x[1]) / 2.0,
            (t.y[0] + t.y[1]) / 2.0,
            -t.thickness / 2.0,
        );
        Self::shape(
            &mut m.opaque,
            &Shape::new(ShapeKind::Box { half }, centre),
            [0.62, 0.52, 0.42, 1.0],
        );
        for o in &scene.objects {
            for p in &o.parts {
                let c = p.material.color;
                Self::shape(&mut m.opaque, &p.shape, [c[0], c[1], c[2], 1.0]);
            }
        }
        // The arm where teleop has it.
        let live = state.robot.fk(&state.teleop.joints, state.teleop.opening);
        m.arm(state, &live, None);
        if let Some(trace) = &state.trace {
            let v = &state.view3d;
            if v.ghost_a_in {
                m.arm(state, &trace.poses.a_in, Some(A_IN_COLOUR));
            }
            if v.ghost_a_star {
                if let Some(p) = state.a_star_poses() {
                    m.arm(state, &p, Some(A_STAR_COLOUR));
                }
            }
            if v.ghost_expert {
                if let Some(p) = &trace.poses.expert {
                    m.arm(state, p, Some(EXPERT_COLOUR));
                }
            }
            if v.gmm {
                if let Some(view) = state.gmm_views.get(&trace.skill) {
                    let chosen = state.refinement().map(|r| r.component);
                    for (i, c) in view.components.iter().enumerate() {
                        let cov = Matrix3::from_fn(|r, k| c.covariance[r][k]);
                        let eig = SymmetricEigen::new(cov);
                        let radii = eig.eigenvalues.map(|l| 2.0 * l.max(1e-10).sqrt());
                        let mut basis = eig.eigenvectors;
                        if basis.determinant() < 0.0 {
                            basis.column_mut(2).neg_mut();
                        }
                        let rot = k::nalgebra::Rotation3::from_matrix_unchecked(basis);
                        let frame = Isometry3::from_parts(
                            Point3::from(c.centre).coords.into(),
                            k::nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
                        );
                        let colour = if Some(i) == chosen {
                            [0.95, 0.2, 0.8, 0.45]
                        } else {
                            [0.4, 0.4, 0.95, 0.22]
                        };
                        Self::ellipsoid(&mut m.ghost, &frame, radii, colour);
                    }
                }
            }
        }
        if state.view3d.frustum {
            m.frustum(&scene.camera, 0.35);
        }
        m
    }

    fn frustum(&mut self, camera: &rgmp::scene::Camera, depth: f64) {
        let k = &camera.intrinsics;
        let (w, h) = (k.width as f64, k.height as f64);
        let c = [0.95, 0.85, 0.2, 1.0];
        let o = camera.world_from_camera * Point3::origin();
        let corner = |u: f64, v: f64| {
            let x = (u - k.cx) / k.fx * depth;
            let y = (v - k.cy) / k.fy * depth;
            camera.world_from_camera * Point3::new(x, y, depth)
        };
        let cs = [
            corner(0.0, 0.0),
            corner(w, 0.0),
            corner(w, h),
            corner(0.0, h),
        ];
        for i in 0..4 {
            self.line(o, cs[i], c);
            self.line(cs[i], cs[(i + 1) % 4], c);
        }
        self.axes(&camera.world_from_camera, 0.08);
    }

    /// Triangles in total (for the bench and the panel's caption).
    pub fn triangles(&self) -> usize {
        (self.opaque.len() + self.ghost.len()) / 3
    }
}
