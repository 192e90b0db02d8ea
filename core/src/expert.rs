//! The scripted expert: for a scene, a target object and a skill, the 6-DoF joint target that
//! performs the skill. The grasp pose comes from the object's geometry (side approach at
//! mid-height for `side_grasp`, overhead for `lift_up` and `top_pinch`); IK gives the joints,
//! which must be within limits and collision-free against the table and the other objects,
//! and preferably reachable along a clear route ([`crate::motion`]).

use crate::motion;
use crate::robot::{IkOptions, Robot};
use crate::scene::{Approach, GraspSpec, Scene};
use crate::types::{JointTarget, Skill};
use k::nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Distance from the wrist-pitch joint to the TCP along the tool axis (the default arm).
const WRIST_TO_TCP: f64 = 0.165;
const UPPER_ARM: f64 = 0.30;
const FOREARM: f64 = 0.28;

/// A planned grasp.
#[derive(Debug, Clone)]
pub struct ExpertPlan {
    pub object: usize,
    pub skill: Skill,
    /// The joint target (the demonstration's label).
    pub joints: JointTarget,
    /// The TCP pose the joints reach.
    pub world_from_tcp: Isometry3<f64>,
    /// Gripper opening for the skill, metres.
    pub opening: f64,
    /// How far the approach was turned from the nominal direction to avoid a collision, degrees.
    pub yaw_offset_deg: f64,
}

/// Why the expert could not plan.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ExpertError {
    #[error("object index {index} out of range (the scene has {count} objects)")]
    NoSuchObject { index: usize, count: usize },
    #[error("cannot {skill} the {object}: {reason}")]
    Infeasible {
        object: String,
        skill: Skill,
        reason: String,
    },
}

/// The grasp spec a skill uses on an object: the object's own when the skill is its
/// ground-truth skill, a generic one otherwise (side grasp at half height; overhead at the top).
pub fn grasp_spec(scene: &Scene, object: usize, skill: Skill) -> GraspSpec {
    let o = &scene.objects[object];
    if o.grasp.skill == skill {
        return o.grasp;
    }
    let top = o.top();
    match skill {
        Skill::SideGrasp => GraspSpec {
            skill,
            point: Point3::new(0.0, 0.0, top / 2.0),
            approach: Approach::Radial,
            close_across: None,
            opening: skill_opening(skill),
        },
        Skill::LiftUp | Skill::TopPinch => GraspSpec {
            skill,
            point: Point3::new(0.0, 0.0, (top - 0.01).max(0.02)),
            approach: Approach::Down,
            close_across: None,
            opening: skill_opening(skill),
        },
    }
}

/// The gripper opening a skill uses when the object does not say otherwise, metres.
pub fn skill_opening(skill: Skill) -> f64 {
    match skill {
        Skill::SideGrasp => 0.09,
        Skill::LiftUp => 0.098,
        Skill::TopPinch => 0.03,
    }
}

/// Nominal horizontal approach direction of a side grasp (world frame).
pub fn nominal_approach(scene: &Scene, object: usize, spec: &GraspSpec) -> Vector3<f64> {
    let o = &scene.objects[object];
    let p = o.position();
    let radial = Vector3::new(p.x, p.y, 0.0).normalize();
    match spec.approach {
        Approach::Radial | Approach::Down => radial,
        Approach::Fixed(dir) => {
            let d = o.world_from_object.rotation * dir;
            Vector3::new(d.x, d.y, 0.0).normalize()
        }
        Approach::Faces => {
            let r = o.world_from_object.rotation;
            [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()]
                .into_iter()
                .map(|a| r * a)
                .max_by(|a, b| a.dot(&radial).total_cmp(&b.dot(&radial)))
                .expect("four faces")
        }
    }
}

/// A TCP frame with tool axis `z` and closing axis `y`.
pub(crate) fn frame(p: Point3<f64>, z: Vector3<f64>, y: Vector3<f64>) -> Isometry3<f64> {
    let z = z.normalize();
    let y = (y - z * y.dot(&z)).normalize();
    let x = y.cross(&z);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(p.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// How far a side grasp's tool axis may pitch down from level, in the order tried, degrees.
pub const SIDE_PITCHES_DEG: [f64; 3] = [0.0, 25.0, 45.0];

/// A side grasp point lower than this above the table is tried steepest pitch first
/// ([`side_pitches_deg`]), metres.
pub const LOW_GRASP_M: f64 = 0.05;

/// The pitches a side grasp at grasp-point height `height` (metres above the table) tries, in
/// order: level first, except for a grasp point below [`LOW_GRASP_M`], where a level tool puts
/// the wrist on the table and the steepest pitch goes first.
///
/// The order is what makes the demonstrations one grasp rather than several: the expert takes
/// the first pitch with a clear route. For the hand (fingers 4 cm up) level first, then 25°,
/// gave 25° in 38 of 60 probe scenes, 45° in 14 and a blocked level fallback in 8 (which
/// failed), so a regressor averaged two or three grasps; 45° first gives 45° in 60 of 60, all
/// lifted (`expert_probe`, `OBJ=hand DISTRACT=2`).
///
/// ```
/// use rgmp::expert::side_pitches_deg;
/// assert_eq!(side_pitches_deg(0.06)[0], 0.0);
/// assert_eq!(side_pitches_deg(0.04)[0], 45.0);
/// ```
pub fn side_pitches_deg(height: f64) -> [f64; 3] {
    let mut pitches = SIDE_PITCHES_DEG;
    if height < LOW_GRASP_M {
        pitches.reverse();
    }
    pitches
}

/// Candidate TCP frames for a grasp, best first, each with its yaw offset in degrees.
pub fn candidate_frames(
    scene: &Scene,
    object: usize,
    spec: &GraspSpec,
) -> Vec<(Isometry3<f64>, f64)> {
    let o = &scene.objects[object];
    let p = o.world_from_object * spec.point;
    let mut out = Vec::new();
    match spec.approach {
        Approach::Down => {
            let down = -Vector3::z();
            let closings: Vec<(Vector3<f64>, f64)> = match spec.close_across {
                Some(axis) => {
                    let a = o.world_from_object.rotation * axis;
                    let c = Vector3::z().cross(&a).normalize();
                    // The object looks the same turned by π (a lying can), so its two closing
                    // directions are one to the camera: try first the one nearer the tool's
                    // unrolled closing axis (-sin b, cos b, 0) at this bearing, the wrist roll
                    // in [-90°, 90°]. The label is then a function of what the camera sees.
                    let b = p.y.atan2(p.x);
                    let unrolled = Vector3::new(-b.sin(), b.cos(), 0.0);
                    let c = if c.dot(&unrolled) < 0.0 { -c } else { c };
                    vec![(c, 0.0), (-c, 0.0)]
                }
                None => {
                    let b = p.y.atan2(p.x);
                    [0.0f64, 30.0, -30.0, 60.0, -60.0, 90.0]
                        .iter()
                        .map(|d| {
                            let t = b + std::f64::consts::FRAC_PI_2 + d.to_radians();
                            (Vector3::new(t.cos(), t.sin(), 0.0), *d)
                        })
                        .collect()
                }
            };
            for (c, d) in closings {
                out.push((frame(p, down, c), d));
            }
        }
        _ => {
            let nominal = nominal_approach(scene, object, spec);
            let offsets: &[f64] = match spec.approach {
                Approach::Fixed(_) => &[0.0, 8.0, -8.0],
                _ => &[0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0],
            };
            // Level first; then the tool pitched down, which lifts the wrist off the table for
            // a grasp point low on the object (the hand's fingers, 4 cm up, go steepest
            // first: [`side_pitches_deg`]; the table top is z = 0). The closing axis stays
            // horizontal.
            for pitch in side_pitches_deg(p.z) {
                for &d in offsets {
                    let a = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), d.to_radians())
                        * nominal;
                    let c = Vector3::z().cross(&a).normalize();
                    let tool = UnitQuaternion::from_axis_angle(
                        &k::nalgebra::Unit::new_normalize(c),
                        pitch.to_radians(),
                    ) * a;
                    out.push((frame(p, tool, c), d));
                    out.push((frame(p, tool, -c), d));
                }
            }
        }
    }
    out
}

/// An analytic elbow-up seed for a TCP frame (exact for the default arm's planar cases).
pub fn seed_for(robot: &Robot, tcp: &Isometry3<f64>) -> JointTarget {
    let z = tcp.rotation * Vector3::z();
    let w = tcp.translation.vector - z * WRIST_TO_TCP;
    let s = robot.shoulder();
    let q1 = w.y.atan2(w.x);
    let r = (w.x * w.x + w.y * w.y).sqrt();
    let h = w.z - s.z;
    let d = ((r * r + h * h - UPPER_ARM * UPPER_ARM - FOREARM * FOREARM)
        / (2.0 * UPPER_ARM * FOREARM))
        .clamp(-1.0, 1.0);
    let q3 = d.acos();
    let q2 = r.atan2(h) - (FOREARM * q3.sin()).atan2(UPPER_ARM + FOREARM * q3.cos());
    // Tool direction angle from vertical in the arm's plane.
    let radial = Vector3::new(q1.cos(), q1.sin(), 0.0);
    let tool_angle = z.dot(&radial).atan2(z.z);
    let q5 = tool_angle - q2 - q3;
    // Tool roll: rotate the default closing axis (-sin q1, cos q1, 0) onto the wanted one.
    let y_default = Vector3::new(-q1.sin(), q1.cos(), 0.0);
    let y_want = tcp.rotation * Vector3::y();
    let q6 = -(y_default.cross(&y_want).dot(&z)).atan2(y_default.dot(&y_want));
    robot.clamp(&JointTarget([q1, q2, q3, 0.0, q5, wrap(q6)]))
}

/// `a` wrapped into [−π, π).
pub(crate) fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

/// Plan the joint target for `skill` on object `object`.
///
/// ```
/// use rgmp::{expert, robot::Robot, scene::{Scene, SceneConfig}, Skill};
/// let robot = Robot::default_arm().unwrap();
/// let scene = Scene::generate(&SceneConfig::new(3, &["fanta"]), &robot).unwrap();
/// let plan = expert::plan(&scene, &robot, 0, Skill::SideGrasp).unwrap();
/// assert!(robot.within_limits(&plan.joints, 0.0));
/// ```
pub fn plan(
    scene: &Scene,
    robot: &Robot,
    object: usize,
    skill: Skill,
) -> Result<ExpertPlan, ExpertError> {
    plan_with(scene, robot, object, skill, true)
}

/// The first collision-free grasp pose, without planning its route: what [`plan`] falls back
/// to, and so `Ok` exactly when [`plan`] is, at a fraction of its cost (scene generation
/// uses it to keep only graspable scenes).
///
/// ```
/// use rgmp::{expert, robot::Robot, scene::{Scene, SceneConfig}, Skill};
/// let robot = Robot::default_arm().unwrap();
/// let scene = Scene::generate(&SceneConfig::new(3, &["fanta"]), &robot).unwrap();
/// assert!(expert::plan_pose(&scene, &robot, 0, Skill::SideGrasp).is_ok());
/// ```
pub fn plan_pose(
    scene: &Scene,
    robot: &Robot,
    object: usize,
    skill: Skill,
) -> Result<ExpertPlan, ExpertError> {
    plan_with(scene, robot, object, skill, false)
}

fn plan_with(
    scene: &Scene,
    robot: &Robot,
    object: usize,
    skill: Skill,
    routes: bool,
) -> Result<ExpertPlan, ExpertError> {
    let count = scene.objects.len();
    if object >= count {
        return Err(ExpertError::NoSuchObject {
            index: object,
            count,
        });
    }
    let spec = grasp_spec(scene, object, skill);
    let world = scene.collision_world();
    let mut last_reason = String::from("no candidate grasp pose");
    let route_opts = crate::physics::PhysicsOptions::default().route_options();
    let opening = crate::pipeline::skill_opening(robot, skill);
    let mut candidates: Vec<ExpertPlan> = Vec::new();
    for (tcp, yaw_offset_deg) in candidate_frames(scene, object, &spec) {
        let seed = seed_for(robot, &tcp);
        for attempt in 0..2u64 {
            let opts = IkOptions {
                restarts: if attempt == 0 { 0 } else { 8 },
                rng_seed: attempt,
                ..IkOptions::default()
            };
            let sol = match robot.ik(&tcp, &seed, &opts) {
                Ok(s) => s,
                Err(e) => {
                    last_reason = e.to_string();
                    continue;
                }
            };
            let poses = robot.fk(&sol.joints, spec.opening);
            if let Some(c) = robot.first_collision(&poses, &world, Some(object)) {
                last_reason = c.to_string();
                continue;
            }
            let plan = ExpertPlan {
                object,
                skill,
                joints: sol.joints,
                world_from_tcp: poses.world_from_tcp,
                opening: spec.opening,
                yaw_offset_deg,
            };
            if !routes {
                return Ok(plan);
            }
            // A grasp the arm can get to without sweeping anything, as physics will move:
            // first by the cheap joint-space route alone; the routes along straight lines
            // (an IK solve per sample) only once no candidate has a clear joint route.
            let route = motion::plan_route_among(
                robot,
                &world,
                object,
                &sol.joints,
                opening,
                &route_opts,
                &[motion::RouteKind::ViaJoint],
            );
            if route.is_ok_and(|r| r.is_clear()) {
                return Ok(plan);
            }
            candidates.push(plan);
        }
    }
    // The joint route is known blocked for every candidate: only the straight-line kinds.
    use motion::RouteKind::{Direct, HighViaLine, ViaLine};
    for plan in &candidates {
        let route = motion::plan_route_among(
            robot,
            &world,
            object,
            &plan.joints,
            opening,
            &route_opts,
            &[ViaLine, HighViaLine, Direct],
        );
        if route.is_ok_and(|r| r.is_clear()) {
            return Ok(plan.clone());
        }
    }
    let fallback = candidates.into_iter().next();
    // No candidate has a clear route: the first collision-free grasp, for physics to judge.
    fallback.ok_or_else(|| ExpertError::Infeasible {
        object: scene.objects[object].name.clone(),
        skill,
        reason: last_reason,
    })
}

/// One sample of a joint trajectory: time from the start (s), positions (rad), velocities (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    pub t: f64,
    pub position: JointTarget,
    pub velocity: [f64; 6],
}

/// A minimum-jerk joint-space motion from `from` to `to`, sampled at `rate_hz`. Its duration
/// keeps every joint within 60% of its velocity limit (at least 1 s).
///
/// ```
/// use rgmp::{expert, robot::Robot, JointTarget};
/// let robot = Robot::default_arm().unwrap();
/// let to = JointTarget([0.3, 0.8, 1.2, 0.0, 1.0, 0.0]);
/// let traj = expert::trajectory(&robot, &robot.home(), &to, 100.0);
/// assert_eq!(traj.first().unwrap().position, robot.home());
/// assert!(traj.last().unwrap().position.max_abs_diff(&to) < 1e-12);
/// ```
pub fn trajectory(
    robot: &Robot,
    from: &JointTarget,
    to: &JointTarget,
    rate_hz: f64,
) -> Vec<TrajectoryPoint> {
    trajectory_lasting(robot, from, to, rate_hz, 1.0)
}

/// [`trajectory`] lasting at least `min_s` seconds instead of 1 s (a short motion such as the
/// 5 cm lift after a grasp).
pub fn trajectory_lasting(
    robot: &Robot,
    from: &JointTarget,
    to: &JointTarget,
    rate_hz: f64,
    min_s: f64,
) -> Vec<TrajectoryPoint> {
    let limits = robot.limits();
    // Peak speed of a minimum-jerk profile is 1.875 × Δq / T.
    let duration = (0..6)
        .map(|i| 1.875 * (to.0[i] - from.0[i]).abs() / (0.6 * limits[i].velocity))
        .fold(min_s, f64::max);
    let n = (duration * rate_hz).ceil() as usize;
    (0..=n)
        .map(|k| {
            let t = (k as f64 / rate_hz).min(duration);
            let s = t / duration;
            let pos = 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
            let vel = (30.0 * s.powi(2) - 60.0 * s.powi(3) + 30.0 * s.powi(4)) / duration;
            let mut position = JointTarget::default();
            let mut velocity = [0.0; 6];
            for (i, v) in velocity.iter_mut().enumerate() {
                let d = to.0[i] - from.0[i];
                position.0[i] = from.0[i] + d * pos;
                *v = d * vel;
            }
            TrajectoryPoint {
                t,
                position,
                velocity,
            }
        })
        .collect()
}
