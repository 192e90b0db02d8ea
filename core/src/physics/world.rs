//! Building the rapier world of one trial from a scene and the robot: the fixed table, the
//! objects as dynamic bodies with their catalog shapes and [`Surface`]s, the arm's links as
//! kinematic bodies, and the two fingers as dynamic bodies on force-limited prismatic motors.

use super::convert::{to_iso, to_pose, to_vector};
use super::{PhysicsOptions, Surface};
use crate::geometry::{Shape, ShapeKind};
use crate::robot::Robot;
use crate::scene::Scene;
use crate::types::JointTarget;
use k::nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// Friction of the table top (varnished wood) against the objects; with the `Min` rule the
/// lower of this and an object's own coefficient applies.
pub const TABLE_FRICTION: f64 = 0.4;
/// Friction of the arm's bare links (anodised aluminium, plastic covers).
pub const LINK_FRICTION: f64 = 0.3;
/// Stiffness and damping of the finger position servo while the gripper holds its opening
/// (N/m, N·s/m; force-based, capped at the grip force).
const FINGER_STIFFNESS: f32 = 2000.0;
const FINGER_DAMPING: f32 = 40.0;
/// The closing servo tracks a setpoint that moves closed at the closing speed and stops
/// [`CLOSE_TARGET`] past fully closed (so anything between the fingers stays squeezed). Its
/// stiffness (N/m) makes a finger blocked 2 mm short of the setpoint push the 20 N force limit
/// (0.5 mm for 5 N). Damping (N·s/m): 45 (about critical for a 50 g finger) lets the hand
/// pivot into the gripper base in the hold; 400 squeezes cans out upwards; 150 is between.
const CLOSE_TARGET: f64 = -0.01;
const CLOSE_STIFFNESS: f32 = 10_000.0;
const CLOSE_DAMPING: f32 = 150.0;

/// Who owns a collider (stored in its `user_data`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Owner {
    Table,
    Object(usize),
    Link(usize),
}

impl Owner {
    fn encode(self) -> u128 {
        match self {
            Owner::Table => 0,
            Owner::Object(i) => 1 + i as u128,
            Owner::Link(l) => 1_000_000 + l as u128,
        }
    }

    pub(super) fn decode(v: u128) -> Owner {
        match v {
            0 => Owner::Table,
            v if v >= 1_000_000 => Owner::Link((v - 1_000_000) as usize),
            v => Owner::Object((v - 1) as usize),
        }
    }
}

const G_TABLE: Group = Group::GROUP_1;
const G_OBJECT: Group = Group::GROUP_2;
const G_ARM: Group = Group::GROUP_3;

/// One finger: its body, its joint on the palm and the link it is.
pub(super) struct Finger {
    pub link: usize,
    pub body: RigidBodyHandle,
    pub joint: ImpulseJointHandle,
}

/// The rapier world of one trial and the handles to drive and read it.
pub(super) struct TrialWorld {
    pub world: PhysicsWorld,
    /// Kinematic body of every non-finger link (`None` for the fingers), indexed like
    /// [`Robot::links`].
    pub links: Vec<Option<RigidBodyHandle>>,
    pub fingers: Vec<Finger>,
    pub objects: Vec<RigidBodyHandle>,
    /// Colliders of the arm (links and fingers), with their link index.
    pub arm_colliders: Vec<(ColliderHandle, usize)>,
}

/// The primitive as a rapier shape, and where rapier's shape frame sits in the primitive's
/// (rapier's cylinders run along y, rgmp's along z; elliptic cylinders become convex hulls).
fn collider_for(kind: &ShapeKind) -> Option<(ColliderBuilder, Isometry3<f64>)> {
    let id = Isometry3::identity();
    Some(match *kind {
        ShapeKind::Box { half } => (
            ColliderBuilder::cuboid(half.x as f32, half.y as f32, half.z as f32),
            id,
        ),
        ShapeKind::Sphere { r } => (ColliderBuilder::ball(r as f32), id),
        ShapeKind::Cylinder { rx, ry, half_len } if (rx - ry).abs() < 1e-9 => (
            ColliderBuilder::cylinder(half_len as f32, rx as f32),
            Isometry3::from_parts(
                Default::default(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            ),
        ),
        ShapeKind::Cylinder { rx, ry, half_len } => {
            let n = 24;
            let points: Vec<_> = (0..n)
                .flat_map(|i| {
                    let a = i as f64 / n as f64 * std::f64::consts::TAU;
                    [-half_len, half_len]
                        .map(|z| to_vector(&Vector3::new(rx * a.cos(), ry * a.sin(), z)))
                })
                .collect();
            (ColliderBuilder::convex_hull(&points)?, id)
        }
    })
}

fn volume(kind: &ShapeKind) -> f64 {
    match *kind {
        ShapeKind::Box { half } => 8.0 * half.x * half.y * half.z,
        ShapeKind::Sphere { r } => 4.0 / 3.0 * std::f64::consts::PI * r.powi(3),
        ShapeKind::Cylinder { rx, ry, half_len } => std::f64::consts::PI * rx * ry * 2.0 * half_len,
    }
}

/// Attach `shape` (in `body_from_shape` coordinates) to `body`.
#[allow(clippy::too_many_arguments)]
fn attach(
    world: &mut PhysicsWorld,
    body: RigidBodyHandle,
    shape: &Shape,
    owner: Owner,
    groups: InteractionGroups,
    friction: f64,
    mass: Option<f64>,
    active: ActiveCollisionTypes,
) -> Option<ColliderHandle> {
    let (builder, shape_from_rapier) = collider_for(&shape.kind)?;
    let mut b = builder
        .position(to_pose(&(shape.frame_from_shape * shape_from_rapier)))
        .friction(friction as f32)
        .friction_combine_rule(CoefficientCombineRule::Min)
        .restitution(0.0)
        .collision_groups(groups)
        .active_collision_types(active)
        .user_data(owner.encode());
    if let Some(m) = mass {
        b = b.mass(m as f32);
    }
    Some(world.insert_collider(b, Some(body)))
}

/// Objects lighter than this get [`LIGHT_EXTRA_ITERATIONS`] more solver iterations, kg.
const LIGHT_KG: f64 = 0.05;
const LIGHT_EXTRA_ITERATIONS: usize = 8;

/// Builds the world with the arm at `q0` and the gripper open by `opening`.
pub(super) fn build(
    scene: &Scene,
    robot: &Robot,
    q0: &JointTarget,
    opening: f64,
    surfaces: &[Surface],
    opts: &PhysicsOptions,
) -> TrialWorld {
    // rgmp's world is z-up (rapier's default gravity is along -y).
    let mut world = PhysicsWorld {
        gravity: to_vector(&Vector3::new(0.0, 0.0, -9.81)),
        ..Default::default()
    };
    world.integration_parameters.dt = (1.0 / opts.rate_hz) as f32;
    world.integration_parameters.num_solver_iterations = opts.solver_iterations;
    // Recycling reuses a pair's contacts until it moved 5 cm: far too coarse for fingers that
    // close 12 mm onto a can (their stale contacts hold them open).
    world.integration_parameters.contact_recycling = false;
    // Rapier's default contacts (30 Hz) are mass-scaled springs: a 50 g finger pushing 20 N
    // sinks 13 mm into a can. 300 Hz keeps it under 0.2 mm.
    world.integration_parameters.contact_softness = SpringCoefficients::new(300.0, 5.0);

    // The table: a slab with its top at z = 0.
    let t = &scene.table;
    let half = Vector3::new(
        (t.x[1] - t.x[0]) / 2.0,
        (t.y[1] - t.y[0]) / 2.0,
        t.thickness / 2.0,
    );
    let centre = Vector3::new(
        (t.x[0] + t.x[1]) / 2.0,
        (t.y[0] + t.y[1]) / 2.0,
        -t.thickness / 2.0,
    );
    let table = world.insert_body(RigidBodyBuilder::fixed().translation(to_vector(&centre)));
    attach(
        &mut world,
        table,
        &Shape::new(ShapeKind::Box { half }, Isometry3::identity()),
        Owner::Table,
        InteractionGroups::new(G_TABLE, G_OBJECT | G_ARM, InteractionTestMode::And),
        TABLE_FRICTION,
        None,
        ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED,
    );

    // The objects: dynamic bodies at their object frames; mass shared by part volume.
    let mut objects = Vec::with_capacity(scene.objects.len());
    for (i, o) in scene.objects.iter().enumerate() {
        // A body much lighter than the 50 g fingers squeezing it (the 4 g tissue, the 15 g
        // squashed can) needs more solver iterations to stay between them: without them the
        // rigid tuft squirts out of a pinch at some forces and not at others.
        let extra = if surfaces[i].mass_kg < LIGHT_KG {
            LIGHT_EXTRA_ITERATIONS
        } else {
            0
        };
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_pose(&o.world_from_object))
                .additional_solver_iterations(extra)
                .can_sleep(false),
        );
        let total: f64 = o.parts.iter().map(|p| volume(&p.shape.kind)).sum();
        let object_from_world = o.world_from_object.inverse();
        for p in &o.parts {
            let local = Shape::new(p.shape.kind, object_from_world * p.shape.frame_from_shape);
            attach(
                &mut world,
                body,
                &local,
                Owner::Object(i),
                InteractionGroups::new(G_OBJECT, Group::ALL, InteractionTestMode::And),
                surfaces[i].friction,
                Some(surfaces[i].mass_kg * volume(&p.shape.kind) / total),
                ActiveCollisionTypes::default(),
            );
        }
        objects.push(body);
    }

    // The arm: kinematic links at q0; dynamic fingers jointed to the palm.
    let poses = robot.fk(q0, opening);
    let closed = robot.fk(q0, 0.0);
    let palm = robot.palm_link();
    let arm_groups = InteractionGroups::new(G_ARM, G_TABLE | G_OBJECT, InteractionTestMode::And);
    let mut links = vec![None; robot.links().len()];
    let mut fingers = Vec::new();
    let mut arm_colliders = Vec::new();
    let mut finger_links = Vec::new();
    for (l, geom) in robot.links().iter().enumerate() {
        if geom.is_finger && palm.is_some() {
            finger_links.push(l);
            continue;
        }
        let body = world.insert_body(
            RigidBodyBuilder::kinematic_position_based().pose(to_pose(&poses.world_from_link[l])),
        );
        // The base stands on the table: only links the arm moves are watched against it.
        let (active, groups) = if geom.moves_with_arm {
            (
                ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED,
                arm_groups,
            )
        } else {
            (
                ActiveCollisionTypes::default(),
                InteractionGroups::new(G_ARM, G_OBJECT, InteractionTestMode::And),
            )
        };
        for s in &geom.shapes {
            if let Some(c) = attach(
                &mut world,
                body,
                s,
                Owner::Link(l),
                groups,
                LINK_FRICTION,
                None,
                active,
            ) {
                arm_colliders.push((c, l));
            }
        }
        links[l] = Some(body);
    }
    if let Some(palm) = palm {
        let palm_body = links[palm].expect("the palm is a kinematic link");
        let world_from_palm = poses.world_from_link[palm];
        for &l in &finger_links {
            let geom = &robot.links()[l];
            let body = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(to_pose(&poses.world_from_link[l]))
                    .can_sleep(false),
            );
            let mass_each = opts.finger_mass_kg / geom.shapes.len().max(1) as f64;
            for s in &geom.shapes {
                if let Some(c) = attach(
                    &mut world,
                    body,
                    s,
                    Owner::Link(l),
                    arm_groups,
                    opts.pad_friction,
                    Some(mass_each),
                    ActiveCollisionTypes::default(),
                ) {
                    arm_colliders.push((c, l));
                }
            }
            // The joint: at the closed pose in the palm frame, sliding along the direction the
            // finger moves as the gripper opens; its position is half the opening.
            let palm_from_closed = world_from_palm.inverse() * closed.world_from_link[l];
            let palm_from_open = world_from_palm.inverse() * poses.world_from_link[l];
            let travel = palm_from_open.translation.vector - palm_from_closed.translation.vector;
            let axis_palm = if travel.norm() > 1e-6 {
                travel.normalize()
            } else {
                let probe = robot.fk(q0, robot.gripper_max_opening());
                let p = world_from_palm.inverse() * probe.world_from_link[l];
                (p.translation.vector - palm_from_closed.translation.vector).normalize()
            };
            let axis_finger = palm_from_closed.rotation.inverse() * axis_palm;
            let max_half = (robot.gripper_max_opening() / 2.0) as f32;
            let joint = PrismaticJointBuilder::new(to_vector(&axis_palm))
                .local_anchor1(to_vector(&palm_from_closed.translation.vector))
                .local_axis2(to_vector(&axis_finger))
                .local_anchor2(Default::default())
                .limits([0.0, max_half])
                .motor_model(MotorModel::ForceBased)
                .motor_position((opening / 2.0) as f32, FINGER_STIFFNESS, FINGER_DAMPING)
                .motor_max_force(opts.grip_force_n as f32)
                .contacts_enabled(false);
            let joint = world.impulse_joints.insert(palm_body, body, joint, true);
            fingers.push(Finger {
                link: l,
                body,
                joint,
            });
        }
    }
    TrialWorld {
        world,
        links,
        fingers,
        objects,
        arm_colliders,
    }
}

impl TrialWorld {
    /// Moves the kinematic links to their poses at `q` for the next step.
    pub fn pose_arm(&mut self, robot: &Robot, q: &JointTarget, opening: f64) {
        let poses = robot.fk(q, opening);
        for (l, body) in self.links.iter().enumerate() {
            if let Some(h) = body {
                if let Some(b) = self.world.bodies.get_mut(*h) {
                    b.set_next_kinematic_position(to_pose(&poses.world_from_link[l]));
                }
            }
        }
    }

    /// Switches the finger motors to closing with at most `force` newtons each (the grasp
    /// command's force setting); [`TrialWorld::move_close_setpoint`] then moves them.
    pub fn close_fingers(&mut self, force: f64) {
        for f in &self.fingers {
            if let Some(j) = self.world.impulse_joints.get_mut(f.joint, true) {
                j.data.set_motor_max_force(JointAxis::LinX, force as f32);
            }
        }
    }

    /// Moves the closing servo's setpoint to `half_opening` (each finger's joint position,
    /// metres) as it closes at `speed` m/s, as a real gripper's speed and force settings do:
    /// a free finger follows the setpoint at the closing speed, and a blocked one is pushed
    /// with the force limit. (Until 2026-12-20 the servo aimed at fully closed from the start,
    /// so the force limit, not the speed, set how fast the fingers moved: they struck at about
    /// 0.6 m/s instead of 50 mm/s, and the pinch's 5 N limit was never applied.)
    pub fn move_close_setpoint(&mut self, half_opening: f64, speed: f64) {
        let (target, velocity) = if half_opening > CLOSE_TARGET {
            (half_opening, -speed)
        } else {
            (CLOSE_TARGET, 0.0)
        };
        for f in &self.fingers {
            if let Some(j) = self.world.impulse_joints.get_mut(f.joint, true) {
                j.data.set_motor(
                    JointAxis::LinX,
                    target as f32,
                    velocity as f32,
                    CLOSE_STIFFNESS,
                    CLOSE_DAMPING,
                );
            }
        }
    }

    /// World pose of a body.
    pub fn pose(&self, h: RigidBodyHandle) -> Isometry3<f64> {
        to_iso(self.world.bodies[h].position())
    }

    /// Origin of a body in the world.
    pub fn origin(&self, h: RigidBodyHandle) -> Point3<f64> {
        Point3::from(self.pose(h).translation.vector)
    }
}
