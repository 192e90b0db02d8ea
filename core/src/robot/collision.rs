//! Collision checks of the arm's links against the table, the scene's objects and itself.
//!
//! Links and obstacles are primitives ([`Shape`]). A pair collides when a surface sample of
//! one lies more than [`CollisionWorld::contact_tolerance`] inside the other (tested both
//! ways, so a thin object inside a thick link is found too).
//!
//! Each primitive keeps its own samples and bounding sphere, so a check tests a sample only
//! against the primitives whose sphere it is near, in the primitive's own frame (one transform
//! per sample). The result is the same as testing every sample against every primitive: a
//! sample farther than the tolerance from a primitive's sphere cannot be that deep in it.

use super::{LinkPoses, Robot};
use crate::geometry::Shape;
use k::nalgebra::{Isometry3, Point3, Vector3};

/// Surface sample spacing of obstacles, metres.
const OBSTACLE_SPACING_M: f64 = 0.006;

/// Consecutive surface samples per cluster (see [`SampledShape::clusters`]).
const CLUSTER_LEN: usize = 16;

/// A primitive with its surface samples, in one frame.
#[derive(Debug, Clone)]
pub(crate) struct SampledShape {
    pub shape: Shape,
    /// Surface samples, in the same frame as `shape`.
    pub samples: Vec<Point3<f64>>,
    /// A bounding sphere (centre, radius) of each run of [`CLUSTER_LEN`] consecutive samples
    /// (neighbours on the surface), so a check skips a run whose sphere is out of reach.
    clusters: Vec<(Point3<f64>, f64)>,
}

impl SampledShape {
    pub(crate) fn new(shape: Shape, spacing: f64) -> Self {
        let samples = shape.surface_points(spacing);
        let clusters = samples
            .chunks(CLUSTER_LEN)
            .map(|run| {
                let c = Point3::from(
                    run.iter().map(|p| p.coords).sum::<Vector3<f64>>() / run.len() as f64,
                );
                let r = run.iter().map(|p| (p - c).norm()).fold(0.0, f64::max);
                (c, r)
            })
            .collect();
        SampledShape {
            samples,
            clusters,
            shape,
        }
    }

    /// Bounding sphere (centre, radius) of the primitive and its samples.
    fn sphere(&self) -> (Point3<f64>, f64) {
        (self.shape.center(), self.shape.kind.bounding_radius())
    }
}

/// Something the arm must not penetrate: one scene object (possibly several primitives).
#[derive(Debug, Clone)]
pub struct Obstacle {
    /// Index of the object in its scene.
    pub object: usize,
    pub name: String,
    /// Primitives in the world frame.
    pub shapes: Vec<Shape>,
    /// Each primitive with its surface samples (world frame).
    pub(crate) parts: Vec<SampledShape>,
    sphere: (Point3<f64>, f64),
}

impl Obstacle {
    pub fn new(object: usize, name: &str, shapes: Vec<Shape>) -> Self {
        let parts: Vec<SampledShape> = shapes
            .iter()
            .map(|s| SampledShape::new(*s, OBSTACLE_SPACING_M))
            .collect();
        Obstacle {
            object,
            name: name.to_string(),
            sphere: bounding_sphere(&shapes),
            shapes,
            parts,
        }
    }
}

/// The static world the arm moves in: a table top plane and obstacles.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    /// Height of the table top (world z).
    pub table_z: f64,
    /// Table extent in x and y, world frame: ([x_min, x_max], [y_min, y_max]).
    pub table_extent: ([f64; 2], [f64; 2]),
    pub obstacles: Vec<Obstacle>,
    /// Penetration depth below which contact is not a collision (metres). A negative value
    /// asks for that much clearance from the table and the obstacles (the arm's own links
    /// are then held to a tolerance of 0).
    pub contact_tolerance: f64,
}

/// What a link hit.
#[derive(Debug, Clone, PartialEq)]
pub enum Collision {
    Table {
        link: String,
        depth: f64,
    },
    Object {
        link: String,
        object: usize,
        name: String,
        depth: f64,
    },
    SelfCollision {
        link: String,
        other: String,
        depth: f64,
    },
}

impl std::fmt::Display for Collision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Collision::Table { link, depth } => {
                write!(
                    f,
                    "collision: {link} is {:.1} mm into the table",
                    depth * 1e3
                )
            }
            Collision::Object {
                link, name, depth, ..
            } => {
                write!(
                    f,
                    "collision: {link} is {:.1} mm inside {name}",
                    depth * 1e3
                )
            }
            Collision::SelfCollision { link, other, depth } => {
                write!(
                    f,
                    "collision: {link} is {:.1} mm inside {other}",
                    depth * 1e3
                )
            }
        }
    }
}

/// One posed link: its sampled primitives (link frame), where it is, and its world sphere.
struct Posed<'a> {
    parts: &'a [SampledShape],
    world_from_link: &'a Isometry3<f64>,
    /// World-frame bounding sphere of each part, and of the whole link.
    spheres: Vec<(Point3<f64>, f64)>,
    sphere: (Point3<f64>, f64),
}

impl Robot {
    /// Every collision of the arm at `poses`. Links in `fingers_may_touch` (the gripper
    /// fingers) are allowed to touch object number `grasped` (the target being grasped).
    pub fn collisions(
        &self,
        poses: &LinkPoses,
        world: &CollisionWorld,
        grasped: Option<usize>,
    ) -> Vec<Collision> {
        self.collisions_up_to(poses, world, grasped, usize::MAX)
    }

    /// The first of [`Robot::collisions`] (in its order: table, objects, self), found
    /// without testing the rest.
    pub fn first_collision(
        &self,
        poses: &LinkPoses,
        world: &CollisionWorld,
        grasped: Option<usize>,
    ) -> Option<Collision> {
        self.collisions_up_to(poses, world, grasped, 1).pop()
    }

    fn collisions_up_to(
        &self,
        poses: &LinkPoses,
        world: &CollisionWorld,
        grasped: Option<usize>,
        limit: usize,
    ) -> Vec<Collision> {
        let tol = world.contact_tolerance;
        // A sample farther than this from a primitive's sphere cannot be `tol` deep in it.
        let margin = (-tol).max(0.0) + 1e-9;
        let links = self.links();
        let posed: Vec<Posed> = links
            .iter()
            .zip(&poses.world_from_link)
            .map(|(l, pose)| {
                let spheres: Vec<_> = l
                    .parts
                    .iter()
                    .map(|p| {
                        let (c, r) = p.sphere();
                        (pose * c, r)
                    })
                    .collect();
                Posed {
                    parts: &l.parts,
                    world_from_link: pose,
                    sphere: union_sphere(&spheres),
                    spheres,
                }
            })
            .collect();
        let mut out = Vec::new();

        // Table: only links the arm moves (the base stands on the table).
        let ([x0, x1], [y0, y1]) = world.table_extent;
        for (i, l) in links.iter().enumerate() {
            if !l.moves_with_arm {
                continue;
            }
            let p = &posed[i];
            // Every sample lies in the link's sphere: none can be `tol` below the top.
            if p.sphere.0.z - p.sphere.1 >= world.table_z - tol {
                continue;
            }
            // Nor can a part's samples, when its own sphere is above it.
            let depth = p
                .parts
                .iter()
                .zip(&p.spheres)
                .filter(|(_, (c, r))| c.z - r < world.table_z - tol)
                .flat_map(|(part, _)| part.samples.iter())
                .map(|s| p.world_from_link * s)
                .filter(|q| q.x >= x0 && q.x <= x1 && q.y >= y0 && q.y <= y1)
                .map(|q| world.table_z - q.z)
                .fold(f64::NEG_INFINITY, f64::max);
            if depth > tol {
                out.push(Collision::Table {
                    link: l.name.clone(),
                    depth,
                });
                if out.len() >= limit {
                    return out;
                }
            }
        }

        // Objects.
        let identity = Isometry3::identity();
        for ob in &world.obstacles {
            let ob_spheres: Vec<_> = ob.parts.iter().map(SampledShape::sphere).collect();
            for (i, l) in links.iter().enumerate() {
                if l.is_finger && grasped == Some(ob.object) {
                    continue;
                }
                let p = &posed[i];
                if !spheres_near(p.sphere, ob.sphere, margin) {
                    continue;
                }
                let mut depth = f64::NEG_INFINITY;
                for (a, link_part) in p.parts.iter().enumerate() {
                    for (b, ob_part) in ob.parts.iter().enumerate() {
                        if !spheres_near(p.spheres[a], ob_spheres[b], margin) {
                            continue;
                        }
                        // The link's samples in the object's primitive, and the object's in
                        // the link's.
                        depth = depth.max(deepest(
                            link_part,
                            p.world_from_link,
                            &ob_part.shape,
                            &identity,
                            margin,
                        ));
                        depth = depth.max(deepest(
                            ob_part,
                            &identity,
                            &link_part.shape,
                            p.world_from_link,
                            margin,
                        ));
                    }
                }
                if depth > tol {
                    out.push(Collision::Object {
                        link: l.name.clone(),
                        object: ob.object,
                        name: ob.name.clone(),
                        depth,
                    });
                    if out.len() >= limit {
                        return out;
                    }
                }
            }
        }

        // Self: pairs at least three links apart in the tree. A clearance asked of the world
        // (a negative tolerance) is not asked of the arm's own links, which pass each other
        // closer by design.
        let self_tol = tol.max(0.0);
        let margin = 1e-9;
        for (a, b) in self.self_collision_pairs() {
            let (pa, pb) = (&posed[a], &posed[b]);
            if !spheres_near(pa.sphere, pb.sphere, margin) {
                continue;
            }
            let mut depth = f64::NEG_INFINITY;
            for (i, part_a) in pa.parts.iter().enumerate() {
                for (j, part_b) in pb.parts.iter().enumerate() {
                    if !spheres_near(pa.spheres[i], pb.spheres[j], margin) {
                        continue;
                    }
                    depth = depth.max(deepest(
                        part_a,
                        pa.world_from_link,
                        &part_b.shape,
                        pb.world_from_link,
                        margin,
                    ));
                    depth = depth.max(deepest(
                        part_b,
                        pb.world_from_link,
                        &part_a.shape,
                        pa.world_from_link,
                        margin,
                    ));
                }
            }
            if depth > self_tol {
                out.push(Collision::SelfCollision {
                    link: links[a].name.clone(),
                    other: links[b].name.clone(),
                    depth,
                });
                if out.len() >= limit {
                    return out;
                }
            }
        }
        out
    }
}

/// The deepest penetration (`-sdf`) into `shape` (posed by `world_from_shape_parent`) of the
/// samples of `sampled` (posed by `world_from_samples`) that lie within `margin` of its
/// bounding sphere; `-∞` when none does. A sample outside that sphere is more than `margin`
/// from the shape, and so is every sample of a cluster whose sphere is outside it.
fn deepest(
    sampled: &SampledShape,
    world_from_samples: &Isometry3<f64>,
    shape: &Shape,
    world_from_shape_parent: &Isometry3<f64>,
    margin: f64,
) -> f64 {
    // Samples straight into the primitive's own frame, and its sphere into the samples'.
    let shape_from_samples =
        (world_from_shape_parent * shape.frame_from_shape).inverse() * world_from_samples;
    let centre = shape_from_samples.inverse_transform_point(&Point3::origin());
    let reach = shape.kind.bounding_radius() + margin;
    let reach2 = reach * reach;
    let mut depth = f64::NEG_INFINITY;
    for (run, &(c, r)) in sampled.samples.chunks(CLUSTER_LEN).zip(&sampled.clusters) {
        let near = reach + r;
        if (c - centre).norm_squared() > near * near {
            continue;
        }
        depth = run
            .iter()
            .filter(|s| (*s - centre).norm_squared() <= reach2)
            .map(|s| -shape.kind.sdf_local(&(shape_from_samples * s)))
            .fold(depth, f64::max);
    }
    depth
}

fn spheres_near(a: (Point3<f64>, f64), b: (Point3<f64>, f64), margin: f64) -> bool {
    let r = a.1 + b.1 + margin;
    (a.0 - b.0).norm_squared() <= r * r
}

/// A sphere around spheres (centre at their centres' mean).
fn union_sphere(spheres: &[(Point3<f64>, f64)]) -> (Point3<f64>, f64) {
    if spheres.is_empty() {
        return (Point3::origin(), 0.0);
    }
    let n = spheres.len() as f64;
    let c = Point3::from(spheres.iter().map(|s| s.0.coords).sum::<Vector3<f64>>() / n);
    let r = spheres
        .iter()
        .map(|(sc, sr)| (sc - c).norm() + sr)
        .fold(0.0, f64::max);
    (c, r)
}

fn bounding_sphere(shapes: &[Shape]) -> (Point3<f64>, f64) {
    let spheres: Vec<_> = shapes
        .iter()
        .map(|s| (s.center(), s.kind.bounding_radius()))
        .collect();
    union_sphere(&spheres)
}
