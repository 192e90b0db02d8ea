//! The arm (or any set of primitives) drawn from its collision primitives: boxes, circular
//! cylinders, spheres, and elliptic cylinders as a mesh.

use k::nalgebra::{Isometry3, Point3};
use rerun::components::FillMode;
use rerun::{Boxes3D, Color, Cylinders3D, Ellipsoids3D, Mesh3D, Quaternion, RecordingStream};
use rgmp::geometry::{Shape, ShapeKind};
use rgmp::robot::{LinkPoses, Robot};

use crate::error::log_at;
use crate::RerunError;

/// Segments around an elliptic cylinder's mesh.
const ELLIPTIC_SEGMENTS: usize = 24;

/// Logs every link's collision primitives at `poses` (from [`Robot::fk`]) in the world frame,
/// all in `colour` (RGBA; alpha below 255 draws the arm translucent), labelled with the link
/// names. Sub-entities of `entity`: `boxes`, `cylinders`, `spheres`, `elliptic_cylinders`, each
/// logged only when the robot has such primitives.
pub fn log_robot(
    rec: &RecordingStream,
    entity: &str,
    robot: &Robot,
    poses: &LinkPoses,
    colour: [u8; 4],
) -> Result<(), RerunError> {
    if poses.world_from_link.len() != robot.links().len() {
        return Err(RerunError::data(
            entity,
            format!(
                "{} link poses for a robot with {} links",
                poses.world_from_link.len(),
                robot.links().len()
            ),
        ));
    }
    let shapes: Vec<(&str, Shape)> = robot
        .world_shapes(poses)
        .into_iter()
        .map(|(link, shape)| (robot.links()[link].name.as_str(), shape))
        .collect();
    log_shapes(rec, entity, &shapes, colour)
}

/// Logs primitives (each labelled) in `entity`'s frame, all in `colour` (RGBA). Sub-entities:
/// `boxes`, `cylinders`, `spheres`, `elliptic_cylinders`, each only when there are such shapes.
pub fn log_shapes(
    rec: &RecordingStream,
    entity: &str,
    shapes: &[(&str, Shape)],
    colour: [u8; 4],
) -> Result<(), RerunError> {
    let mut boxes = Prims::default();
    let mut cylinders = Prims::default();
    let mut spheres = Prims::default();
    let mut mesh = Mesh::default();
    for (name, shape) in shapes {
        let name = *name;
        let pose = &shape.frame_from_shape;
        match shape.kind {
            ShapeKind::Box { half } => {
                boxes.push(pose, [half.x, half.y, half.z], 0.0, name);
            }
            ShapeKind::Sphere { r } => spheres.push(pose, [r, r, r], 0.0, name),
            ShapeKind::Cylinder { rx, ry, half_len } if (rx - ry).abs() <= 1e-9 * rx.max(ry) => {
                cylinders.push(pose, [rx, rx, half_len], 2.0 * half_len, name);
            }
            ShapeKind::Cylinder { rx, ry, half_len } => mesh.add_cylinder(pose, rx, ry, half_len),
        }
    }
    let [r, g, b, a] = colour;
    let colour = Color::from_unmultiplied_rgba(r, g, b, a);
    if !boxes.is_empty() {
        let path = format!("{entity}/boxes");
        let arch = Boxes3D::from_centers_and_half_sizes(boxes.centers, boxes.half_sizes)
            .with_quaternions(boxes.quaternions)
            .with_labels(boxes.labels)
            .with_show_labels(false)
            .with_fill_mode(FillMode::Solid)
            .with_colors([colour]);
        log_at(rec, &path, &arch)?;
    }
    if !cylinders.is_empty() {
        let path = format!("{entity}/cylinders");
        let radii: Vec<f32> = cylinders.half_sizes.iter().map(|h| h[0]).collect();
        let arch = Cylinders3D::from_lengths_and_radii(cylinders.lengths, radii)
            .with_centers(cylinders.centers)
            .with_quaternions(cylinders.quaternions)
            .with_labels(cylinders.labels)
            .with_show_labels(false)
            .with_fill_mode(FillMode::Solid)
            .with_colors([colour]);
        log_at(rec, &path, &arch)?;
    }
    if !spheres.is_empty() {
        let path = format!("{entity}/spheres");
        let arch = Ellipsoids3D::from_centers_and_half_sizes(spheres.centers, spheres.half_sizes)
            .with_labels(spheres.labels)
            .with_show_labels(false)
            .with_fill_mode(FillMode::Solid)
            .with_colors([colour]);
        log_at(rec, &path, &arch)?;
    }
    if !mesh.triangles.is_empty() {
        let path = format!("{entity}/elliptic_cylinders");
        let arch = Mesh3D::new(mesh.vertices)
            .with_triangle_indices(mesh.triangles)
            .with_albedo_factor(colour.0);
        log_at(rec, &path, &arch)?;
    }
    Ok(())
}

/// Batched primitive placements for one archetype.
#[derive(Default)]
struct Prims {
    centers: Vec<[f32; 3]>,
    quaternions: Vec<Quaternion>,
    half_sizes: Vec<[f32; 3]>,
    lengths: Vec<f32>,
    labels: Vec<String>,
}

impl Prims {
    fn push(&mut self, pose: &Isometry3<f64>, half: [f64; 3], length: f64, label: &str) {
        let t = pose.translation.vector;
        let q = pose.rotation.coords; // (i, j, k, w)
        self.centers.push([t.x as f32, t.y as f32, t.z as f32]);
        self.quaternions.push(Quaternion::from_xyzw([
            q.x as f32, q.y as f32, q.z as f32, q.w as f32,
        ]));
        self.half_sizes.push(half.map(|v| v as f32));
        self.lengths.push(length as f32);
        self.labels.push(label.to_owned());
    }

    fn is_empty(&self) -> bool {
        self.centers.is_empty()
    }
}

/// A triangle mesh in the world frame.
#[derive(Default)]
struct Mesh {
    vertices: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// A closed cylinder along the shape's local z with elliptic radii `rx`, `ry`.
    fn add_cylinder(&mut self, pose: &Isometry3<f64>, rx: f64, ry: f64, half_len: f64) {
        let base = self.vertices.len() as u32;
        let n = ELLIPTIC_SEGMENTS as u32;
        let mut put = |x: f64, y: f64, z: f64| {
            let p = pose * Point3::new(x, y, z);
            self.vertices.push([p.x as f32, p.y as f32, p.z as f32]);
        };
        // Ring vertices: bottom 0..n, top n..2n, then the two cap centres.
        for z in [-half_len, half_len] {
            for i in 0..ELLIPTIC_SEGMENTS {
                let a = std::f64::consts::TAU * i as f64 / ELLIPTIC_SEGMENTS as f64;
                put(rx * a.cos(), ry * a.sin(), z);
            }
        }
        put(0.0, 0.0, -half_len);
        put(0.0, 0.0, half_len);
        let (bottom_c, top_c) = (base + 2 * n, base + 2 * n + 1);
        for i in 0..n {
            let j = (i + 1) % n;
            let (b0, b1, t0, t1) = (base + i, base + j, base + n + i, base + n + j);
            self.triangles.push([b0, b1, t1]);
            self.triangles.push([b0, t1, t0]);
            self.triangles.push([bottom_c, b1, b0]);
            self.triangles.push([top_c, t0, t1]);
        }
    }
}
