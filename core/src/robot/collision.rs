//! Collision checks of the arm's links against the table, the scene's objects and itself.
//!
//! Links and obstacles are primitives ([`Shape`]). A pair collides when a surface sample of
//! one lies more than [`CollisionWorld::contact_tolerance`] inside the other (tested both
//! ways, so a thin object inside a thick link is found too).

use super::{LinkPoses, Robot};
use crate::geometry::Shape;
use k::nalgebra::Point3;

/// Something the arm must not penetrate: one scene object (possibly several primitives).
#[derive(Debug, Clone)]
pub struct Obstacle {
    /// Index of the object in its scene.
    pub object: usize,
    pub name: String,
    /// Primitives in the world frame.
    pub shapes: Vec<Shape>,
    /// Surface samples in the world frame.
    pub samples: Vec<Point3<f64>>,
}

impl Obstacle {
    pub fn new(object: usize, name: &str, shapes: Vec<Shape>) -> Self {
        let samples = shapes
            .iter()
            .flat_map(|s| s.surface_points(0.006))
            .collect();
        Obstacle {
            object,
            name: name.to_string(),
            shapes,
            samples,
        }
    }

    fn sdf(&self, p: &Point3<f64>) -> f64 {
        self.shapes
            .iter()
            .map(|s| s.sdf(p))
            .fold(f64::INFINITY, f64::min)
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
    /// Penetration depth below which contact is not a collision (metres).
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

impl Robot {
    /// Every collision of the arm at `poses`. Links in `fingers_may_touch` (the gripper
    /// fingers) are allowed to touch object number `grasped` (the target being grasped).
    pub fn collisions(
        &self,
        poses: &LinkPoses,
        world: &CollisionWorld,
        grasped: Option<usize>,
    ) -> Vec<Collision> {
        let tol = world.contact_tolerance;
        let links = self.links();
        let shapes: Vec<Vec<Shape>> = links
            .iter()
            .zip(&poses.world_from_link)
            .map(|(l, pose)| l.shapes.iter().map(|s| s.transformed(pose)).collect())
            .collect();
        let samples: Vec<Vec<Point3<f64>>> = links
            .iter()
            .zip(&poses.world_from_link)
            .map(|(l, pose)| l.samples.iter().map(|p| pose * p).collect())
            .collect();
        let spheres: Vec<(Point3<f64>, f64)> = shapes.iter().map(|s| bounding_sphere(s)).collect();
        let link_sdf = |i: usize, p: &Point3<f64>| {
            shapes[i]
                .iter()
                .map(|s| s.sdf(p))
                .fold(f64::INFINITY, f64::min)
        };
        let mut out = Vec::new();

        // Table: only links the arm moves (the base stands on the table).
        let ([x0, x1], [y0, y1]) = world.table_extent;
        for (i, l) in links.iter().enumerate() {
            if !l.moves_with_arm {
                continue;
            }
            let depth = samples[i]
                .iter()
                .filter(|p| p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1)
                .map(|p| world.table_z - p.z)
                .fold(f64::NEG_INFINITY, f64::max);
            if depth > tol {
                out.push(Collision::Table {
                    link: l.name.clone(),
                    depth,
                });
            }
        }

        // A point farther than this from a shape's bounding sphere cannot be `tol` deep in it,
        // so only the points near the other body's sphere are tested against its SDF.
        let margin = (-tol).max(0.0) + 1e-9;
        let near =
            |(c, r): (Point3<f64>, f64)| move |p: &&Point3<f64>| (*p - c).norm() <= r + margin;

        // Objects.
        for ob in &world.obstacles {
            let ob_sphere = bounding_sphere(&ob.shapes);
            for (i, l) in links.iter().enumerate() {
                if l.is_finger && grasped == Some(ob.object) {
                    continue;
                }
                if (spheres[i].0 - ob_sphere.0).norm() > spheres[i].1 + ob_sphere.1 + margin {
                    continue;
                }
                let d1 = samples[i]
                    .iter()
                    .filter(near(ob_sphere))
                    .map(|p| -ob.sdf(p))
                    .fold(f64::NEG_INFINITY, f64::max);
                let d2 = ob
                    .samples
                    .iter()
                    .filter(near(spheres[i]))
                    .map(|p| -link_sdf(i, p))
                    .fold(f64::NEG_INFINITY, f64::max);
                let depth = d1.max(d2);
                if depth > tol {
                    out.push(Collision::Object {
                        link: l.name.clone(),
                        object: ob.object,
                        name: ob.name.clone(),
                        depth,
                    });
                }
            }
        }

        // Self: pairs at least three links apart in the tree.
        for (a, b) in self.self_collision_pairs() {
            if (spheres[a].0 - spheres[b].0).norm() > spheres[a].1 + spheres[b].1 + margin {
                continue;
            }
            let d1 = samples[a]
                .iter()
                .filter(near(spheres[b]))
                .map(|p| -link_sdf(b, p))
                .fold(f64::NEG_INFINITY, f64::max);
            let d2 = samples[b]
                .iter()
                .filter(near(spheres[a]))
                .map(|p| -link_sdf(a, p))
                .fold(f64::NEG_INFINITY, f64::max);
            let depth = d1.max(d2);
            if depth > tol {
                out.push(Collision::SelfCollision {
                    link: links[a].name.clone(),
                    other: links[b].name.clone(),
                    depth,
                });
            }
        }
        out
    }
}

fn bounding_sphere(shapes: &[Shape]) -> (Point3<f64>, f64) {
    if shapes.is_empty() {
        return (Point3::origin(), 0.0);
    }
    let n = shapes.len() as f64;
    let c = Point3::from(
        shapes
            .iter()
            .map(|s| s.center().coords)
            .sum::<k::nalgebra::Vector3<f64>>()
            / n,
    );
    let r = shapes
        .iter()
        .map(|s| (s.center() - c).norm() + s.kind.bounding_radius())
        .fold(0.0, f64::max);
    (c, r)
}
