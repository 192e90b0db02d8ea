//! The simulated tabletop world: a table, objects from the [`catalog`] placed at random
//! non-overlapping, graspable positions from a seed, the calibrated head [`Camera`], and the CPU
//! [`render`]er.
//!
//! World frame: origin at the robot base on the table top, x forward, y left, z up; metres.

pub mod camera;
pub mod catalog;
pub mod render;

pub use camera::{Camera, Intrinsics};
pub use catalog::{Approach, CatalogEntry, GraspSpec, Material, Part, Pattern, OBJECT_NAMES};
pub use render::{Frame, RenderOptions, ROBOT_ID};

use crate::expert;
use crate::geometry::Shape;
use crate::robot::{CollisionWorld, Obstacle, Robot};
use crate::types::Skill;
use k::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// A box in pixels of the image it came with: `[x1, y1, x2, y2]`, x2/y2 exclusive edges
/// (pixel `i` spans `[i, i + 1)`).
pub type BoxPx = [f64; 4];

/// Why a scene could not be made.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SceneError {
    #[error("unknown object {name:?}; known objects: {}", OBJECT_NAMES.join(", "))]
    UnknownObject { name: String },
    #[error("no objects requested")]
    Empty,
    #[error(
        "cannot place {objects:?} (seed {seed}): no non-overlapping, graspable, fully visible \
         arrangement found in {attempts} attempts"
    )]
    Impossible {
        objects: Vec<String>,
        seed: u64,
        attempts: usize,
    },
    #[error("image size {width}x{height} is not usable (each side must be 16..=8192)")]
    BadSize { width: u32, height: u32 },
}

/// Appearance jitter drawn from the seed. All off: exact, reproducible test images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jitter {
    /// Light direction (± degrees) and intensity (± fraction).
    pub light: bool,
    /// Per-object brightness and tint.
    pub color: bool,
    /// Small camera shake (± 0.6° and ± 5 mm).
    pub camera_shake: bool,
}

impl Jitter {
    pub const NONE: Jitter = Jitter {
        light: false,
        color: false,
        camera_shake: false,
    };
    pub const ALL: Jitter = Jitter {
        light: true,
        color: true,
        camera_shake: true,
    };
}

/// What scene to make.
#[derive(Debug, Clone)]
pub struct SceneConfig {
    pub seed: u64,
    pub objects: Vec<String>,
    pub width: u32,
    pub height: u32,
    pub jitter: Jitter,
    /// Require that the scripted expert can perform every object's skill (collision-free).
    pub require_graspable: bool,
    /// Placement attempts before giving up.
    pub max_attempts: usize,
}

impl SceneConfig {
    /// 640×480, all jitter on, every object graspable.
    pub fn new(seed: u64, objects: &[&str]) -> Self {
        SceneConfig {
            seed,
            objects: objects.iter().map(|s| s.to_string()).collect(),
            width: 640,
            height: 480,
            jitter: Jitter::ALL,
            require_graspable: true,
            max_attempts: 300,
        }
    }

    /// The same scene without appearance jitter.
    pub fn exact(mut self) -> Self {
        self.jitter = Jitter::NONE;
        self
    }

    pub fn with_size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }
}

/// The table: a wooden top at z = 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Table {
    pub x: [f64; 2],
    pub y: [f64; 2],
    /// Thickness below the top (for drawing the edge).
    pub thickness: f64,
}

impl Table {
    /// The simulated world's table: 1.4 m × 1.5 m, the arm's base 0.35 m from its near edge.
    pub const SIMULATED: Table = Table {
        x: [-0.35, 1.05],
        y: [-0.75, 0.75],
        thickness: 0.04,
    };
}

/// Where objects may be placed: an annulus sector in front of the robot.
///
/// The inner radius is where the default arm still side-grasps a can with the nominal (radial)
/// approach: nearer than about 0.335 m the elbow folds past 2.5 rad, the wrist link meets the
/// upper arm, and the only side grasps left turn the approach by 10–30° and roll the forearm,
/// so the expert's joint targets would jump there instead of varying smoothly with position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Workspace {
    /// Distance of an object's centre from the base axis, metres.
    pub radius: [f64; 2],
    /// Bearing from the x axis, degrees.
    pub bearing_deg: [f64; 2],
    /// Free gap between footprints (room for the fingers), metres.
    pub gap: f64,
}

impl Workspace {
    pub const DEFAULT: Workspace = Workspace {
        radius: [0.35, 0.55],
        bearing_deg: [-42.0, 42.0],
        gap: 0.035,
    };
}

/// Light and surface appearance of one scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Unit vector towards the light.
    pub to_light: Vector3<f64>,
    pub intensity: f32,
    pub ambient: f32,
    /// Offset of the table's wood grain.
    pub grain_offset: f64,
}

/// One placed object.
#[derive(Debug, Clone)]
pub struct Object {
    pub name: String,
    pub skill: Skill,
    /// Object frame (on the table at the object's centre) in the world.
    pub world_from_object: Isometry3<f64>,
    /// Parts in the world frame.
    pub parts: Vec<Part>,
    pub grasp: GraspSpec,
    pub footprint_radius: f64,
    /// Box of the object's silhouette in the scene's image (unoccluded).
    pub bbox_px: BoxPx,
}

impl Object {
    /// Centre on the table, world frame.
    pub fn position(&self) -> Point3<f64> {
        Point3::from(self.world_from_object.translation.vector)
    }

    /// Height of its highest point above the table, metres.
    pub fn top(&self) -> f64 {
        self.parts
            .iter()
            .flat_map(|p| p.shape.corners())
            .map(|c| c.z)
            .fold(0.0, f64::max)
    }

    /// Yaw about world z, radians.
    pub fn yaw(&self) -> f64 {
        self.world_from_object.rotation.euler_angles().2
    }

    /// World-frame primitives.
    pub fn shapes(&self) -> Vec<Shape> {
        self.parts.iter().map(|p| p.shape).collect()
    }
}

/// A generated scene.
#[derive(Debug, Clone)]
pub struct Scene {
    pub seed: u64,
    pub camera: Camera,
    pub table: Table,
    pub workspace: Workspace,
    pub lighting: Lighting,
    pub objects: Vec<Object>,
}

impl Scene {
    /// Place `cfg.objects` at random from `cfg.seed`.
    ///
    /// ```
    /// use rgmp::{robot::Robot, scene::{Scene, SceneConfig}};
    /// let robot = Robot::default_arm().unwrap();
    /// let a = Scene::generate(&SceneConfig::new(7, &["fanta", "tissue"]), &robot).unwrap();
    /// let b = Scene::generate(&SceneConfig::new(7, &["fanta", "tissue"]), &robot).unwrap();
    /// assert_eq!(a.objects[0].position(), b.objects[0].position());
    /// assert!(Scene::generate(&SceneConfig::new(7, &["pepsi"]), &robot).is_err());
    /// ```
    pub fn generate(cfg: &SceneConfig, robot: &Robot) -> Result<Scene, SceneError> {
        if cfg.objects.is_empty() {
            return Err(SceneError::Empty);
        }
        if !(16..=8192).contains(&cfg.width) || !(16..=8192).contains(&cfg.height) {
            return Err(SceneError::BadSize {
                width: cfg.width,
                height: cfg.height,
            });
        }
        let entries = cfg
            .objects
            .iter()
            .map(|n| catalog::entry(n).ok_or_else(|| SceneError::UnknownObject { name: n.clone() }))
            .collect::<Result<Vec<_>, _>>()?;
        // Independent streams: placement does not shift when appearance settings change.
        let mut place_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut look_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x9E37_79B9_7F4A_7C15);

        let mut camera = Camera::head(cfg.width, cfg.height);
        let shake = (
            look_rng.gen_range(-1.0..1.0f64),
            look_rng.gen_range(-1.0..1.0f64),
            look_rng.gen_range(-1.0..1.0f64),
            look_rng.gen_range(-1.0..1.0f64),
            look_rng.gen_range(-1.0..1.0f64),
        );
        if cfg.jitter.camera_shake {
            let a = 0.6f64.to_radians();
            let delta = Isometry3::from_parts(
                Translation3::new(shake.3 * 0.005, shake.4 * 0.005, 0.0),
                UnitQuaternion::from_euler_angles(shake.0 * a, shake.1 * a, shake.2 * a),
            );
            camera = camera.perturbed(&delta);
        }
        let l = (
            look_rng.gen_range(-1.0..1.0f64),
            look_rng.gen_range(-1.0..1.0f64),
            look_rng.gen_range(-1.0..1.0f32),
        );
        let base_light = Vector3::new(-0.35, 0.45, 1.0).normalize();
        let lighting = if cfg.jitter.light {
            let rot = UnitQuaternion::from_euler_angles(l.0 * 0.17, l.1 * 0.17, 0.0);
            Lighting {
                to_light: (rot * base_light).normalize(),
                intensity: 1.0 + 0.15 * l.2,
                ambient: 0.34,
                grain_offset: look_rng.gen_range(0.0..100.0),
            }
        } else {
            Lighting {
                to_light: base_light,
                intensity: 1.0,
                ambient: 0.34,
                grain_offset: 0.0,
            }
        };
        let tints: Vec<[f32; 4]> = entries
            .iter()
            .map(|_| {
                let v = [
                    look_rng.gen_range(-1.0..1.0f32),
                    look_rng.gen_range(-1.0..1.0f32),
                    look_rng.gen_range(-1.0..1.0f32),
                    look_rng.gen_range(-1.0..1.0f32),
                ];
                if cfg.jitter.color {
                    [1.0 + 0.08 * v[0], 0.03 * v[1], 0.03 * v[2], 0.03 * v[3]]
                } else {
                    [1.0, 0.0, 0.0, 0.0]
                }
            })
            .collect();

        let table = Table::SIMULATED;
        let workspace = Workspace::DEFAULT;
        let base = Scene {
            seed: cfg.seed,
            camera,
            table,
            workspace,
            lighting,
            objects: Vec::new(),
        };
        for _attempt in 0..cfg.max_attempts {
            let mut scene = base.clone();
            let mut ok = true;
            for (i, e) in entries.iter().enumerate() {
                let mut placed = false;
                for _ in 0..50 {
                    let r = place_rng.gen_range(workspace.radius[0]..workspace.radius[1]);
                    let b = place_rng
                        .gen_range(workspace.bearing_deg[0]..workspace.bearing_deg[1])
                        .to_radians();
                    let yaw_noise = place_rng.gen_range(-1.0..1.0f64);
                    let (x, y) = (r * b.cos(), r * b.sin());
                    let yaw = if e.faces_robot {
                        // +x of the object towards the robot, ± 15°
                        b + std::f64::consts::PI + yaw_noise * 15f64.to_radians()
                    } else {
                        yaw_noise * std::f64::consts::PI
                    };
                    let fits = scene.objects.iter().all(|o| {
                        let d = (o.position().coords.xy() - Vector3::new(x, y, 0.0).xy()).norm();
                        d >= o.footprint_radius + e.footprint_radius + workspace.gap
                    });
                    if !fits {
                        continue;
                    }
                    let obj = place(e, x, y, yaw, &tints[i], &scene.camera);
                    let [x1, y1, x2, y2] = obj.bbox_px;
                    let (w, h) = (cfg.width as f64, cfg.height as f64);
                    if x1 < 1.0 || y1 < 1.0 || x2 > w - 1.0 || y2 > h - 1.0 {
                        continue;
                    }
                    scene.objects.push(obj);
                    placed = true;
                    break;
                }
                if !placed {
                    ok = false;
                    break;
                }
            }
            if !ok {
                continue;
            }
            if cfg.require_graspable
                && !(0..scene.objects.len()).all(|i| {
                    let skill = scene.objects[i].skill;
                    expert::plan_pose(&scene, robot, i, skill).is_ok()
                })
            {
                continue;
            }
            return Ok(scene);
        }
        Err(SceneError::Impossible {
            objects: cfg.objects.clone(),
            seed: cfg.seed,
            attempts: cfg.max_attempts,
        })
    }

    /// Index of the first object with this name.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }

    /// The world the arm must not collide with: the table and every object.
    pub fn collision_world(&self) -> CollisionWorld {
        CollisionWorld {
            table_z: 0.0,
            table_extent: (self.table.x, self.table.y),
            obstacles: self
                .objects
                .iter()
                .enumerate()
                .map(|(i, o)| Obstacle::new(i, &o.name, o.shapes()))
                .collect(),
            contact_tolerance: 0.002,
        }
    }

    /// Render RGB, depth and instance ids.
    pub fn render(&self, robot: &Robot, opts: &RenderOptions) -> Frame {
        render::render(self, robot, opts)
    }
}

/// Put a catalog entry on the table at (x, y) with `yaw`, colour-jittered by `tint`.
fn place(e: &CatalogEntry, x: f64, y: f64, yaw: f64, tint: &[f32; 4], camera: &Camera) -> Object {
    let world_from_object = Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
    let jitter = |c: [f32; 3]| -> [f32; 3] {
        [
            (c[0] * (tint[0] + tint[1])).clamp(0.0, 1.0),
            (c[1] * (tint[0] + tint[2])).clamp(0.0, 1.0),
            (c[2] * (tint[0] + tint[3])).clamp(0.0, 1.0),
        ]
    };
    let parts: Vec<Part> = e
        .parts
        .iter()
        .map(|p| Part {
            shape: p.shape.transformed(&world_from_object),
            material: Material {
                color: jitter(p.material.color),
                ..p.material
            },
        })
        .collect();
    let bbox_px = silhouette_box(parts.iter().map(|p| &p.shape), camera);
    Object {
        name: e.name.to_string(),
        skill: e.skill,
        world_from_object,
        parts,
        grasp: e.grasp,
        footprint_radius: e.footprint_radius,
        bbox_px,
    }
}

/// Box of the projected silhouette of some shapes (dense surface samples).
pub fn silhouette_box<'a>(shapes: impl Iterator<Item = &'a Shape>, camera: &Camera) -> BoxPx {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    // Sample spacing scaled to about a third of a pixel at the scene's depth.
    let spacing = (0.9 / camera.intrinsics.fx).clamp(0.0004, 0.004);
    for s in shapes {
        for p in s.surface_points(spacing) {
            if let Some([u, v]) = camera.project(&p) {
                b[0] = b[0].min(u);
                b[1] = b[1].min(v);
                b[2] = b[2].max(u);
                b[3] = b[3].max(v);
            }
        }
    }
    b
}

/// The ground truth of a scene as written next to its image (`rgmp scene --json`).
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct SceneDescription {
    pub seed: u64,
    pub camera: Camera,
    pub objects: Vec<ObjectDescription>,
}

/// One object of a [`SceneDescription`].
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct ObjectDescription {
    pub name: String,
    /// `world_from_object`: on the table at the object's centre.
    #[serde(with = "camera::iso_serde")]
    pub pose: Isometry3<f64>,
    pub bbox_px: BoxPx,
    pub skill: Skill,
    /// The scripted expert's joint target for the object's skill (radians), if it has one.
    pub expert_target: Option<crate::JointTarget>,
}

impl Scene {
    /// The scene's ground truth, with the expert's joint target for each object.
    pub fn describe(&self, robot: &Robot) -> SceneDescription {
        SceneDescription {
            seed: self.seed,
            camera: self.camera,
            objects: self
                .objects
                .iter()
                .enumerate()
                .map(|(i, o)| ObjectDescription {
                    name: o.name.clone(),
                    pose: o.world_from_object,
                    bbox_px: o.bbox_px,
                    skill: o.skill,
                    expert_target: expert::plan(self, robot, i, o.skill).ok().map(|p| p.joints),
                })
                .collect(),
        }
    }
}
