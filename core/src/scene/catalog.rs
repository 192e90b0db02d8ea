//! The object catalog: every object rgmp's world knows, with its geometry (primitives in the
//! object frame, whose origin sits on the table at the object's centre), appearance, ground-truth
//! skill, and how its skill grasps it.

use crate::geometry::{Shape, ShapeKind};
use crate::types::Skill;
use k::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Every object name, in catalog order.
pub const OBJECT_NAMES: [&str; 9] = [
    "fanta",
    "sprite",
    "coke",
    "squashed_coke",
    "tissue",
    "spray",
    "hand",
    "cup",
    "box",
];

/// How a surface is coloured. Colours are linear RGB in 0..1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pattern {
    Plain,
    /// A drink can: body colour, a label band between heights `lo..hi` (fractions −1..1 of the
    /// can's half height), an optional wave of `accent`, silver rims.
    Can {
        band: [f32; 3],
        lo: f32,
        hi: f32,
        accent: [f32; 3],
        wave: bool,
    },
    /// Crumpled aluminium: creases darken the colour; a white wave as on Coke.
    Crumpled {
        accent: [f32; 3],
    },
    /// Quilted tissue paper.
    Quilted,
    /// Skin with finger creases.
    Skin,
    /// Cardboard with a tape stripe along local x on top.
    Cardboard,
    /// A label band on a bottle or cup.
    Band {
        band: [f32; 3],
        lo: f32,
        hi: f32,
    },
    /// Dark inside of an open cup (for its top cap).
    Hollow,
}

/// Surface appearance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    pub color: [f32; 3],
    pub pattern: Pattern,
    /// Blinn-Phong specular strength (0 = matte).
    pub specular: f32,
}

impl Material {
    const fn plain(color: [f32; 3], specular: f32) -> Self {
        Material {
            color,
            pattern: Pattern::Plain,
            specular,
        }
    }
}

/// One primitive of an object, in the object frame.
#[derive(Debug, Clone, Copy)]
pub struct Part {
    pub shape: Shape,
    pub material: Material,
}

/// Where and how a skill grasps an object (object frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspSpec {
    pub skill: Skill,
    /// The point the tool centre must reach.
    pub point: Point3<f64>,
    /// Approach direction for side grasps: `Radial` (from the robot towards the object, any
    /// yaw works), `Fixed` (along this object-frame direction, e.g. the hand's palm) or
    /// `Faces` (along the face normal of a box closest to radial).
    pub approach: Approach,
    /// For overhead skills: the closing axis must be perpendicular to this object-frame axis
    /// (e.g. across a lying can's body); `None` = any yaw.
    pub close_across: Option<Vector3<f64>>,
    /// Gripper opening (distance between the fingers), metres.
    pub opening: f64,
}

/// Approach direction of a grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Approach {
    /// Horizontal, from the robot base towards the object.
    Radial,
    /// Horizontal, along this object-frame direction.
    Fixed(Vector3<f64>),
    /// Horizontal, along whichever of ±x, ±y of the object frame is closest to radial.
    Faces,
    /// Straight down.
    Down,
}

/// A catalog entry.
#[derive(Debug, Clone)]
pub struct CatalogEntry {
    pub name: &'static str,
    /// Ground-truth skill.
    pub skill: Skill,
    /// Radius of the circle (around the origin) that contains the footprint.
    pub footprint_radius: f64,
    pub parts: Vec<Part>,
    pub grasp: GraspSpec,
    /// Objects whose yaw the placement must aim (the hand's fingers point at the robot).
    pub faces_robot: bool,
}

const SILVER: [f32; 3] = [0.72, 0.73, 0.76];

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, y, z)
}

fn cyl(r: f64, h: f64) -> ShapeKind {
    ShapeKind::Cylinder {
        rx: r,
        ry: r,
        half_len: h / 2.0,
    }
}

fn cuboid(x: f64, y: f64, z: f64) -> ShapeKind {
    ShapeKind::Box {
        half: Vector3::new(x / 2.0, y / 2.0, z / 2.0),
    }
}

fn part(kind: ShapeKind, pose: Isometry3<f64>, material: Material) -> Part {
    Part {
        shape: Shape::new(kind, pose),
        material,
    }
}

/// Radius of the tissue's central tuft (the part a top pinch holds), metres.
pub const TISSUE_TUFT_RADIUS: f64 = 0.009;

/// Standard 330 ml can: radius 33 mm, height 122 mm.
pub const CAN_RADIUS: f64 = 0.033;
pub const CAN_HEIGHT: f64 = 0.122;

fn side(point: Point3<f64>, approach: Approach, opening: f64) -> GraspSpec {
    GraspSpec {
        skill: Skill::SideGrasp,
        point,
        approach,
        close_across: None,
        opening,
    }
}

fn can(
    name: &'static str,
    body: [f32; 3],
    band: [f32; 3],
    accent: [f32; 3],
    wave: bool,
) -> CatalogEntry {
    let mat = Material {
        color: body,
        pattern: Pattern::Can {
            band,
            lo: -0.35,
            hi: 0.45,
            accent,
            wave,
        },
        specular: 0.55,
    };
    CatalogEntry {
        name,
        skill: Skill::SideGrasp,
        footprint_radius: CAN_RADIUS,
        parts: vec![part(
            cyl(CAN_RADIUS, CAN_HEIGHT),
            at(0.0, 0.0, CAN_HEIGHT / 2.0),
            mat,
        )],
        grasp: side(
            Point3::new(0.0, 0.0, CAN_HEIGHT / 2.0),
            Approach::Radial,
            0.09,
        ),
        faces_robot: false,
    }
}

/// The catalog entry for `name`, or `None` for an unknown name.
pub fn entry(name: &str) -> Option<CatalogEntry> {
    Some(match name {
        "fanta" => can(
            "fanta",
            [0.98, 0.42, 0.02],
            [0.05, 0.22, 0.62],
            [0.2, 0.62, 0.15],
            false,
        ),
        "sprite" => can(
            "sprite",
            [0.05, 0.52, 0.22],
            [0.92, 0.86, 0.25],
            [0.08, 0.25, 0.65],
            false,
        ),
        "coke" => can(
            "coke",
            [0.78, 0.03, 0.04],
            [0.78, 0.03, 0.04],
            [0.95, 0.95, 0.95],
            true,
        ),
        "squashed_coke" => {
            // A crushed can lying on its side: an elliptic cylinder along x, 84 mm wide, 34 mm tall.
            let (rx, ry, len) = (0.042, 0.017, 0.11);
            let lying =
                UnitQuaternion::from_basis_unchecked(&[Vector3::y(), Vector3::z(), Vector3::x()]);
            let pose = Isometry3::from_parts(Translation3::new(0.0, 0.0, ry), lying);
            CatalogEntry {
                name: "squashed_coke",
                skill: Skill::LiftUp,
                footprint_radius: ((len / 2.0f64).powi(2) + rx * rx).sqrt(),
                parts: vec![part(
                    ShapeKind::Cylinder {
                        rx,
                        ry,
                        half_len: len / 2.0,
                    },
                    pose,
                    Material {
                        color: [0.78, 0.03, 0.04],
                        pattern: Pattern::Crumpled {
                            accent: [0.95, 0.95, 0.95],
                        },
                        specular: 0.45,
                    },
                )],
                grasp: GraspSpec {
                    skill: Skill::LiftUp,
                    point: Point3::new(0.0, 0.0, ry),
                    approach: Approach::Down,
                    close_across: Some(Vector3::x()),
                    opening: 0.098,
                },
                faces_robot: false,
            }
        }
        "tissue" => CatalogEntry {
            name: "tissue",
            skill: Skill::TopPinch,
            footprint_radius: (0.075f64.powi(2) + 0.065f64.powi(2)).sqrt(),
            // A tissue lying as it does when pulled from its box: a 4 mm folded sheet whose
            // centre is puffed up into a soft tuft (18 mm across, 9 mm above the table), which
            // is what the fingertips pinch (see `physics`). The whole stays under GSS's 12 mm
            // sheet height.
            parts: vec![
                part(
                    cuboid(0.15, 0.13, 0.004),
                    at(0.0, 0.0, 0.002),
                    Material {
                        color: [0.95, 0.95, 0.93],
                        pattern: Pattern::Quilted,
                        specular: 0.0,
                    },
                ),
                part(
                    cyl(TISSUE_TUFT_RADIUS, 0.006),
                    at(0.0, 0.0, 0.006),
                    Material {
                        color: [0.95, 0.95, 0.93],
                        pattern: Pattern::Quilted,
                        specular: 0.0,
                    },
                ),
            ],
            grasp: GraspSpec {
                skill: Skill::TopPinch,
                point: Point3::new(0.0, 0.0, 0.02),
                approach: Approach::Down,
                close_across: None,
                opening: 0.03,
            },
            faces_robot: false,
        },
        "spray" => {
            let white = Material {
                color: [0.92, 0.93, 0.95],
                pattern: Pattern::Band {
                    band: [0.1, 0.35, 0.85],
                    lo: -0.55,
                    hi: 0.25,
                },
                specular: 0.3,
            };
            let blue = Material::plain([0.08, 0.28, 0.78], 0.3);
            CatalogEntry {
                name: "spray",
                skill: Skill::SideGrasp,
                footprint_radius: 0.048,
                parts: vec![
                    part(cyl(0.03, 0.15), at(0.0, 0.0, 0.075), white),
                    part(
                        cyl(0.014, 0.03),
                        at(0.0, 0.0, 0.165),
                        Material::plain([0.92, 0.93, 0.95], 0.3),
                    ),
                    part(cuboid(0.06, 0.03, 0.035), at(0.012, 0.0, 0.195), blue),
                    part(cuboid(0.012, 0.016, 0.035), at(0.036, 0.0, 0.165), blue),
                ],
                // Above the centre of mass (about 9 cm up, the head included): held there the
                // bottle hangs from the contact line; held below it, it tips over in the hold.
                grasp: side(Point3::new(0.0, 0.0, 0.11), Approach::Radial, 0.09),
                faces_robot: false,
            }
        }
        "hand" => {
            // A hand resting on its little-finger edge, palm sideways, fingers along +x
            // (placement turns +x towards the robot), thumb on top, a short wrist.
            let skin = Material {
                color: [0.86, 0.62, 0.5],
                pattern: Pattern::Skin,
                specular: 0.1,
            };
            let along_x =
                UnitQuaternion::from_basis_unchecked(&[Vector3::y(), Vector3::z(), Vector3::x()]);
            CatalogEntry {
                name: "hand",
                skill: Skill::SideGrasp,
                footprint_radius: 0.13,
                parts: vec![
                    part(cuboid(0.09, 0.026, 0.084), at(0.0, 0.0, 0.043), skin),
                    part(cuboid(0.08, 0.022, 0.076), at(0.085, 0.0, 0.04), skin),
                    part(cuboid(0.06, 0.022, 0.02), at(0.03, 0.0, 0.093), skin),
                    part(
                        ShapeKind::Cylinder {
                            rx: 0.022,
                            ry: 0.03,
                            half_len: 0.035,
                        },
                        Isometry3::from_parts(Translation3::new(-0.08, 0.0, 0.032), along_x),
                        skin,
                    ),
                ],
                // The fingers' outer half (they span x 0.045–0.125): grasped at their middle,
                // the gripper base stood about 1 mm off the fingertips and touched the hand
                // as it settled in the hold.
                grasp: side(
                    Point3::new(0.093, 0.0, 0.04),
                    Approach::Fixed(-Vector3::x()),
                    0.09,
                ),
                faces_robot: true,
            }
        }
        "cup" => CatalogEntry {
            name: "cup",
            skill: Skill::SideGrasp,
            footprint_radius: 0.058,
            parts: vec![
                part(
                    cyl(0.038, 0.095),
                    at(0.0, 0.0, 0.0475),
                    Material {
                        color: [0.93, 0.92, 0.88],
                        pattern: Pattern::Band {
                            band: [0.55, 0.2, 0.55],
                            lo: 0.2,
                            hi: 0.5,
                        },
                        specular: 0.4,
                    },
                ),
                part(
                    cyl(0.034, 0.002),
                    at(0.0, 0.0, 0.0955),
                    Material {
                        color: [0.3, 0.2, 0.15],
                        pattern: Pattern::Hollow,
                        specular: 0.0,
                    },
                ),
                part(
                    cuboid(0.02, 0.01, 0.055),
                    at(0.046, 0.0, 0.05),
                    Material::plain([0.93, 0.92, 0.88], 0.4),
                ),
            ],
            grasp: side(Point3::new(0.0, 0.0, 0.05), Approach::Radial, 0.095),
            faces_robot: false,
        },
        "box" => CatalogEntry {
            name: "box",
            skill: Skill::SideGrasp,
            footprint_radius: (2.0f64).sqrt() * 0.03,
            parts: vec![part(
                cuboid(0.06, 0.06, 0.07),
                at(0.0, 0.0, 0.035),
                Material {
                    color: [0.62, 0.45, 0.28],
                    pattern: Pattern::Cardboard,
                    specular: 0.0,
                },
            )],
            grasp: side(Point3::new(0.0, 0.0, 0.035), Approach::Faces, 0.09),
            faces_robot: false,
        },
        _ => return None,
    })
}

/// The rim colour of cans.
pub fn silver() -> [f32; 3] {
    SILVER
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_has_an_entry_with_the_right_skill() {
        for name in OBJECT_NAMES {
            let e = entry(name).unwrap();
            assert_eq!(e.name, name);
            let expected = match name {
                "squashed_coke" => Skill::LiftUp,
                "tissue" => Skill::TopPinch,
                _ => Skill::SideGrasp,
            };
            assert_eq!(e.skill, expected, "{name}");
            assert_eq!(e.grasp.skill, e.skill);
            // every part rests on or above the table and inside the footprint
            for p in &e.parts {
                assert!(p.shape.min_z() > -1e-9, "{name} below the table");
                for c in p.shape.corners() {
                    let r = (c.x * c.x + c.y * c.y).sqrt();
                    assert!(
                        r <= e.footprint_radius * 1.45 + 1e-9,
                        "{name}: corner at {r}"
                    );
                }
            }
        }
        assert!(entry("pepsi").is_none());
    }
}
