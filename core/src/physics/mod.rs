//! Physics execution of a grasp: the one place that decides whether a trial succeeds (Acc_t).
//!
//! [`execute`] builds a rapier3d world from the scene (a fixed table, the objects as dynamic
//! bodies with their catalog shapes, mass and friction), poses the arm's links kinematically by
//! forward kinematics along the motion, drives the two fingers with force-limited prismatic
//! motors, and runs the skill:
//!
//! home → over the clutter → the pre-grasp (8 cm back along the tool axis) → the joint target
//! → close → lift 5 cm (in 0.5 s) → hold 1 s, along the route [`crate::motion::plan_route`]
//! plans (the first of a few candidate routes that the collision model finds clear).
//!
//! Everything runs at the control rate (240 Hz) but two stretches where nothing can happen:
//! a clear route's free samples (the approach and the reach until the open fingers come within
//! 1 cm of the target: the collision model keeps 1 cm from everything at each of them,
//! [`crate::motion::Route::free_samples`]) are stepped six samples at a time, and the close
//! ends once both fingers have stalled, as a gripper's grasp command returns when its fingers
//! stop (at most 1 s).
//!
//! The trial succeeds when the target ends at least 3 cm above where it stood, held between
//! both fingers; when nothing but the fingers touched it on the way, and they did not shove it
//! more than 1 cm before closing; when no link touched the table or another object; and when
//! no other object moved more than 1 cm.
//!
//! **Gripper values** ([`PhysicsOptions::default`]), as a real parallel gripper has them:
//! - grip force 20 N per finger for the side grasp and the lift: the lowest force setting of a
//!   Robotiq 2F-85 (its range is 20–235 N); the Franka Hand holds 70 N continuous, so 20 N is
//!   the cautious end;
//! - 5 N for the top pinch: a tissue is pinched gently, as a real program commands it (the
//!   Franka Hand's grasp action takes the force per grasp). A lower force never makes a grasp
//!   easier to hold; it keeps the 4 g tissue from being squeezed out between rigid fingertips,
//!   which the solver does at 20 N (8 iterations at 240 Hz; 32 iterations or 1 kHz hold it at
//!   20 N too, at 3–4× the cost);
//! - closing speed 50 mm/s per finger (the 2F-85 closes at 20–150 mm/s);
//! - pad friction: rubber/silicone pads; each object's [`Surface::friction`] is its coefficient
//!   against such a pad, taken in the dry rubber-on-material ranges of friction tables (≈ 0.5
//!   for lacquered aluminium, 0.4 for HDPE, 0.8 for silicone skin), at the low end so the
//!   gripper is not sticky. Rapier combines coefficients with `Min`, so a pair's friction is
//!   the lower of the two, and the table (varnished wood, 0.4) is never grippier than the pads;
//! - 50 g per finger (the URDF's inertial mass).
//!
//! - the gripper closes as its speed and force settings say: the servo tracks a setpoint that
//!   moves closed at the closing speed, and the skill's force is the motor's limit (until
//!   2026-12-20 the servo aimed at fully closed from the start, so the fingers struck at about
//!   0.6 m/s, and every skill, the pinch included, squeezed with up to 20 N).
//!
//! At 20 N and μ = 0.5, two fingers hold up to 2 · 0.5 · 20 N / g ≈ 2 kg: a full 350 g can
//! lifts when both pads press on it, and nothing lifts that is touched by one finger only.
//!
//! **The tissue** is a 4 mm folded sheet with a soft tuft at its centre (18 mm across, up to
//! 9 mm above the table; see the catalog), modelled as one rigid 4 g body: a top pinch holds
//! it when both fingertips close on the tuft's sides, and fails when they close beside it or
//! above it.
//!
//! nalgebra (`k`'s) and glam (rapier's) meet in one place, the `convert` module.

mod convert;
mod world;

pub use world::{LINK_FRICTION, TABLE_FRICTION};

use crate::geometry::Shape;
use crate::motion::{plan_route, RouteKind, RouteOptions};
use crate::robot::Robot;
use crate::scene::Scene;
use crate::types::{JointTarget, Skill};
use k::nalgebra::{Isometry3, Point3};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use world::{Owner, TrialWorld};

/// Mass and friction (against a rubber gripper pad) of one object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Surface {
    pub mass_kg: f64,
    pub friction: f64,
}

/// The catalog objects' masses and friction coefficients (see the module docs for the sources).
///
/// ```
/// let can = rgmp::physics::surface("coke");
/// assert!(can.mass_kg > 0.3 && can.friction <= 0.6);
/// ```
pub fn surface(name: &str) -> Surface {
    let (mass_kg, friction) = match name {
        // 330 ml of drink + a 13 g aluminium can; lacquered aluminium
        "fanta" | "sprite" | "coke" => (0.345, 0.5),
        // an empty, crushed can
        "squashed_coke" => (0.015, 0.5),
        // a folded paper tissue
        "tissue" => (0.004, 0.5),
        // a 400 ml HDPE spray bottle, half full
        "spray" => (0.25, 0.4),
        // a silicone hand model
        "hand" => (0.3, 0.8),
        // a glazed ceramic mug
        "cup" => (0.3, 0.5),
        // a small cardboard box
        "box" => (0.08, 0.5),
        _ => (0.2, 0.5),
    };
    Surface { mass_kg, friction }
}

/// How a trial is executed and judged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PhysicsOptions {
    /// Simulation rate, Hz.
    pub rate_hz: f64,
    /// Solver substeps per step: 8 keeps a can squeezed by 20 N from squirting out of flat
    /// pads (4 let it slide 25 mm).
    pub solver_iterations: usize,
    /// Force limit of each finger's motor, newtons, for the side grasp and the lift.
    pub grip_force_n: f64,
    /// The same for the top pinch (see the module docs).
    pub pinch_force_n: f64,
    /// Closing speed of each finger, m/s.
    pub close_speed_m_s: f64,
    /// Friction of the finger pads.
    pub pad_friction: f64,
    pub finger_mass_kg: f64,
    /// How far the pre-grasp backs off along the tool axis, metres.
    pub pre_grasp_m: f64,
    /// Time the fingers get to close, seconds.
    pub close_s: f64,
    /// How far the TCP lifts, metres, and how long it then holds, seconds.
    pub lift_m: f64,
    pub hold_s: f64,
    /// Success: the target ends at least this much above its start, metres.
    pub success_lift_m: f64,
    /// Failure: another object moved more than this, metres.
    pub max_disturbance_m: f64,
    /// Record poses for replay at this rate (`None`: no timeline).
    pub timeline_hz: Option<f64>,
}

impl Default for PhysicsOptions {
    fn default() -> Self {
        PhysicsOptions {
            rate_hz: 240.0,
            solver_iterations: 8,
            grip_force_n: 20.0,
            pinch_force_n: 5.0,
            close_speed_m_s: 0.05,
            pad_friction: 1.0,
            finger_mass_kg: 0.05,
            pre_grasp_m: 0.08,
            close_s: 1.0,
            lift_m: 0.05,
            hold_s: 1.0,
            success_lift_m: 0.03,
            max_disturbance_m: 0.01,
            timeline_hz: None,
        }
    }
}

impl PhysicsOptions {
    /// The route the motion follows is sampled at the simulation rate, with this pre-grasp
    /// and lift.
    pub fn route_options(&self) -> RouteOptions {
        RouteOptions {
            rate_hz: self.rate_hz,
            pre_grasp_m: self.pre_grasp_m,
            lift_m: self.lift_m,
        }
    }

    /// The force each finger closes with for `skill`, newtons.
    pub fn grip_force(&self, skill: Skill) -> f64 {
        match skill {
            Skill::TopPinch => self.pinch_force_n,
            Skill::SideGrasp | Skill::LiftUp => self.grip_force_n,
        }
    }

    /// The defaults, recording a timeline at 30 Hz.
    pub fn with_timeline() -> Self {
        PhysicsOptions {
            timeline_hz: Some(30.0),
            ..Default::default()
        }
    }
}

/// The stage of the motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Home to the pre-grasp.
    Approach,
    /// Pre-grasp to the joint target.
    Reach,
    Close,
    Lift,
    Hold,
}

impl Phase {
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Approach => "approach",
            Phase::Reach => "reach",
            Phase::Close => "close",
            Phase::Lift => "lift",
            Phase::Hold => "hold",
        }
    }
}

/// A link touching something, first seen at `t` during `phase`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Contact {
    pub link: String,
    /// `table` or an object's name.
    pub other: String,
    /// Index of the object touched (`None` for the table).
    pub object: Option<usize>,
    pub phase: Phase,
    pub t: f64,
    /// Whether the rules allow it (a finger on the target).
    pub allowed: bool,
}

/// Why an execution failed.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Failure {
    /// The joint target is outside the arm's limits: the controller refuses to move.
    JointLimits { joints: Vec<String> },
    /// No collision-free IK for the pre-grasp or the lifted pose.
    Unreachable { pose: String, why: String },
    /// A link other than a finger touched the target.
    TouchedTarget { link: String, phase: Phase },
    /// A link touched the table.
    TouchedTable { link: String, phase: Phase },
    /// A link touched an object that is not the target.
    TouchedOther {
        link: String,
        object: String,
        phase: Phase,
    },
    /// Another object was pushed.
    MovedOther {
        object: String,
        /// How far it was pushed while still on the table.
        by_m: f64,
        /// It was knocked off the table.
        off_table: bool,
    },
    /// The target was shoved before the fingers closed (the same 1 cm bound as for the others).
    PushedTarget {
        /// How far it was shoved while still on the table.
        by_m: f64,
        phase: Phase,
        /// It was shoved off the table (and fell) before the close.
        off_table: bool,
    },
    /// The target did not rise far enough.
    NotLifted { lift_m: f64 },
    /// The target is not between both fingers at the end.
    NotHeld,
}

impl Failure {
    /// A short category name, for counting reasons.
    pub fn kind(&self) -> &'static str {
        match self {
            Failure::JointLimits { .. } => "joint_limits",
            Failure::Unreachable { .. } => "unreachable",
            Failure::TouchedTarget { .. } => "touched_target",
            Failure::TouchedTable { .. } => "touched_table",
            Failure::TouchedOther { .. } => "touched_other",
            Failure::MovedOther { .. } => "moved_other",
            Failure::PushedTarget { .. } => "pushed_target",
            Failure::NotLifted { .. } => "not_lifted",
            Failure::NotHeld => "not_held",
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::JointLimits { joints } => {
                write!(f, "joint limits: {} outside", joints.join(", "))
            }
            Failure::Unreachable { pose, why } => write!(f, "unreachable {pose}: {why}"),
            Failure::TouchedTarget { link, phase } => {
                write!(f, "{link} touched the target during {}", phase.as_str())
            }
            Failure::TouchedTable { link, phase } => {
                write!(f, "{link} touched the table during {}", phase.as_str())
            }
            Failure::TouchedOther {
                link,
                object,
                phase,
            } => write!(f, "{link} touched the {object} during {}", phase.as_str()),
            Failure::MovedOther {
                object,
                off_table: true,
                ..
            } => write!(f, "the {object} was knocked off the table"),
            Failure::MovedOther { object, by_m, .. } => {
                write!(f, "the {object} was pushed {:.1} mm", by_m * 1e3)
            }
            Failure::PushedTarget {
                phase,
                off_table: true,
                ..
            } => write!(
                f,
                "the target was pushed off the table during {} (before the fingers closed)",
                phase.as_str()
            ),
            Failure::PushedTarget { by_m, phase, .. } => write!(
                f,
                "the target was pushed {:.1} mm during {} (before the fingers closed)",
                by_m * 1e3,
                phase.as_str()
            ),
            // Below the table top: it left the table and fell with nothing under it, so how
            // far is only how long the run was.
            Failure::NotLifted { lift_m } if fell_off_table(*lift_m) => {
                write!(f, "the target fell off the table")
            }
            Failure::NotLifted { lift_m } => {
                write!(f, "the target rose {:.1} mm (needs 30 mm)", lift_m * 1e3)
            }
            Failure::NotHeld => write!(f, "the target is not held between both fingers"),
        }
    }
}

/// A target that ends this far below where it stood has left the table (nothing in the world
/// is lower than the table top but the void beside it), metres.
const FELL_OFF_M: f64 = 0.2;

/// Whether a lift (metres, end height minus start) means the target fell off the table: then
/// its depth is only how long it fell, and views say "fell off" instead of the number.
pub fn fell_off_table(lift_m: f64) -> bool {
    lift_m < -FELL_OFF_M
}

/// What a timeline body is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyKind {
    Link,
    Finger,
    Object,
}

/// One body of a timeline: its primitives in its own frame.
#[derive(Debug, Clone)]
pub struct TimelineBody {
    pub name: String,
    pub kind: BodyKind,
    pub shapes: Vec<Shape>,
    /// Display colour (linear RGB).
    pub color: [f32; 3],
}

/// Poses of every body at one instant.
#[derive(Debug, Clone)]
pub struct TimelineFrame {
    pub t: f64,
    pub phase: Phase,
    /// `world_from_body`, indexed like [`Timeline::bodies`].
    pub poses: Vec<Isometry3<f64>>,
}

/// The motion, for replay (Rerun, the app).
#[derive(Debug, Clone, Default)]
pub struct Timeline {
    pub bodies: Vec<TimelineBody>,
    pub frames: Vec<TimelineFrame>,
}

/// The outcome of executing one joint target.
#[derive(Debug, Clone, Serialize)]
pub struct Execution {
    pub success: bool,
    pub skill: Skill,
    /// How far the target rose (its origin's z at the end minus at the start), metres.
    pub lift_m: f64,
    /// Both fingers touch the target at the end.
    pub held: bool,
    /// How far the target moved in the gripper's frame from the end of closing to the end of
    /// the hold, metres (0 for a firm grasp; `None` when the motion stopped early).
    pub slip_m: Option<f64>,
    /// Every link–thing contact, first touch of each pair.
    pub contacts: Vec<Contact>,
    /// Largest displacement of each other object, metres.
    pub disturbed: BTreeMap<String, f64>,
    /// Empty on success.
    pub failures: Vec<Failure>,
    /// Simulated time, seconds, and physics steps.
    pub sim_s: f64,
    pub steps: usize,
    /// The route the motion took ([`crate::motion`]; `None` when none exists).
    pub route: Option<RouteKind>,
    /// The collision model's first collision along that route, when no route was clear.
    pub route_blocked: Option<String>,
    #[serde(skip)]
    pub timeline: Timeline,
}

impl Execution {
    /// The failure reasons as sentences.
    pub fn reasons(&self) -> Vec<String> {
        self.failures.iter().map(|f| f.to_string()).collect()
    }
}

/// Bad input to [`execute`] (a failing grasp is not an error: it is an [`Execution`]).
#[derive(Debug, Clone, thiserror::Error)]
pub enum PhysicsError {
    #[error("target object index {index} out of range (the scene has {count} objects)")]
    NoSuchObject { index: usize, count: usize },
    #[error("joint {joint} is {value}: every joint must be a finite angle in radians")]
    NotFinite { joint: String, value: f64 },
    #[error("the robot has no gripper fingers to grasp with")]
    NoGripper,
}

/// Control samples per physics step on a route's free samples (see [`execute`]).
const FREE_STRIDE: usize = 6;
/// The fingers have stalled when neither moved more than [`STALL_MOTION_M`] in the palm's
/// frame over the last [`STALL_WINDOW_S`]; the close lasts at least [`MIN_CLOSE_S`].
const STALL_WINDOW_S: f64 = 0.1;
const STALL_MOTION_M: f64 = 5e-5;
const MIN_CLOSE_S: f64 = 0.25;

/// A contact closer than this counts as touching, metres.
const TOUCH_M: f32 = 1e-4;
/// A link counts as touching the table when more than this inside it, metres: the kinematic
/// links meet the fixed table without forces, so this is geometry, judged like the collision
/// model's contact tolerance ([`crate::scene::Scene::collision_world`]).
const TABLE_TOUCH_M: f32 = -0.002;

/// Execute `joints` for `skill` on object `target` of `scene`.
///
/// ```
/// use rgmp::{expert, physics, robot::Robot, scene::{Scene, SceneConfig}, Skill};
/// let robot = Robot::default_arm().unwrap();
/// let scene = Scene::generate(&SceneConfig::new(5, &["coke"]), &robot).unwrap();
/// let plan = expert::plan(&scene, &robot, 0, Skill::SideGrasp).unwrap();
/// let opts = physics::PhysicsOptions::default();
/// let run = physics::execute(&scene, &robot, 0, Skill::SideGrasp, &plan.joints, &opts).unwrap();
/// assert!(run.success, "{:?}", run.failures);
/// let home = physics::execute(&scene, &robot, 0, Skill::SideGrasp, &robot.home(), &opts).unwrap();
/// assert!(!home.success);
/// ```
pub fn execute(
    scene: &Scene,
    robot: &Robot,
    target: usize,
    skill: Skill,
    joints: &JointTarget,
    opts: &PhysicsOptions,
) -> Result<Execution, PhysicsError> {
    let count = scene.objects.len();
    if target >= count {
        return Err(PhysicsError::NoSuchObject {
            index: target,
            count,
        });
    }
    if let Some(i) = joints.0.iter().position(|v| !v.is_finite()) {
        return Err(PhysicsError::NotFinite {
            joint: robot.joint_names()[i].clone(),
            value: joints.0[i],
        });
    }
    if robot.palm_link().is_none() {
        return Err(PhysicsError::NoGripper);
    }
    let mut out = Execution {
        success: false,
        skill,
        lift_m: 0.0,
        held: false,
        slip_m: None,
        contacts: Vec::new(),
        disturbed: BTreeMap::new(),
        failures: Vec::new(),
        sim_s: 0.0,
        steps: 0,
        route: None,
        route_blocked: None,
        timeline: Timeline::default(),
    };
    let violations = robot.limit_violations(joints, 1e-9);
    if !violations.is_empty() {
        out.failures.push(Failure::JointLimits {
            joints: violations
                .iter()
                .map(|&(i, v, lo, hi)| {
                    format!(
                        "{} at {:.1}° (limits {:.1}°..{:.1}°)",
                        robot.joint_names()[i],
                        v.to_degrees(),
                        lo.to_degrees(),
                        hi.to_degrees()
                    )
                })
                .collect(),
        });
        return Ok(out);
    }

    // The route: home over the clutter to the pre-grasp, in to the target, and up.
    let opening = crate::pipeline::skill_opening(robot, skill);
    let route_opts = opts.route_options();
    let route = match plan_route(
        robot,
        &scene.collision_world(),
        target,
        joints,
        opening,
        &route_opts,
    ) {
        Ok(r) => r,
        Err(e) => {
            out.failures.push(Failure::Unreachable {
                pose: e.pose.into(),
                why: e.why,
            });
            return Ok(out);
        }
    };
    out.route = Some(route.kind);
    out.route_blocked = route.blocked.clone();
    let lifted = *route.lift.last().unwrap_or(joints);

    let surfaces: Vec<Surface> = scene.objects.iter().map(|o| surface(&o.name)).collect();
    let home = robot.home();
    let mut w = world::build(scene, robot, &home, opening, &surfaces, opts);
    let rate = opts.rate_hz;
    let dt = 1.0 / rate;

    // The motion as (phase, joint configuration, steps of `dt` it lasts) per physics step. The
    // route's free samples (the approach and the reach's first part) keep
    // `APPROACH_CLEARANCE_M` from everything, so no contact can begin on them: they are stepped
    // `FREE_STRIDE` samples at a time (the resting objects and the open fingers do not need
    // the control rate). Everything from the first sample within the margin on runs at the
    // full rate.
    let mut plan: Vec<(Phase, JointTarget, usize)> = Vec::new();
    let free_approach = route.free_samples.min(route.approach.len());
    let free_reach = route.free_samples - free_approach;
    for (phase, leg, free) in [
        (Phase::Approach, &route.approach, free_approach),
        (Phase::Reach, &route.reach, free_reach),
    ] {
        for chunk in leg[..free].chunks(FREE_STRIDE) {
            plan.push((phase, chunk[chunk.len() - 1], chunk.len()));
        }
        plan.extend(leg[free..].iter().map(|&q| (phase, q, 1)));
    }
    let close_steps = (opts.close_s * rate).ceil() as usize;
    let close_start = plan.len();
    plan.extend(std::iter::repeat_n((Phase::Close, *joints, 1), close_steps));
    let lift_start = plan.len();
    plan.extend(route.lift.iter().map(|&q| (Phase::Lift, q, 1)));
    let hold_steps = (opts.hold_s * rate).ceil() as usize;
    plan.extend(std::iter::repeat_n((Phase::Hold, lifted, 1), hold_steps));

    let names: Vec<String> = scene.objects.iter().map(|o| o.name.clone()).collect();
    let start: Vec<_> = w.objects.iter().map(|&h| w.origin(h)).collect();
    // Each object's largest displacement while on the table, and the phase it left the table
    // in (a fall is not a push).
    let mut max_moved = vec![0.0f64; count];
    let mut fell_in: Vec<Option<Phase>> = vec![None; count];
    // The target's largest displacement before closing while on the table, and when.
    let mut pushed: (f64, Phase) = (0.0, Phase::Approach);
    let mut seen: BTreeSet<(usize, Option<usize>)> = BTreeSet::new();
    if opts.timeline_hz.is_some() {
        out.timeline.bodies = timeline_bodies(scene, robot, &w);
    }
    let palm = robot.palm_link().expect("checked above");
    let palm_body = w.links[palm].expect("palm is kinematic");
    let mut grasp_in_palm: Option<Isometry3<f64>> = None;

    let mut t = 0.0;
    let mut next_frame = 0.0;
    // The close ends when both fingers have stalled (on the target, or fully closed), as a
    // gripper's grasp command returns, or after `close_s`.
    let stall_window = (STALL_WINDOW_S * rate).ceil() as usize;
    let mut finger_track: Vec<Vec<Point3<f64>>> = Vec::new();
    let mut step = 0;
    let mut close_t0: Option<f64> = None;
    while step < plan.len() {
        let (phase, q, samples) = plan[step];
        if step == close_start {
            w.close_fingers(opts.grip_force(skill));
            close_t0 = Some(t);
        }
        if let Some(t0) = close_t0 {
            // Where the setpoint is at the end of this step.
            let travelled = opts.close_speed_m_s * (t + samples as f64 * dt - t0);
            w.move_close_setpoint(opening / 2.0 - travelled, opts.close_speed_m_s);
        }
        if step == lift_start {
            grasp_in_palm = Some(w.pose(palm_body).inverse() * w.pose(w.objects[target]));
        }
        w.pose_arm(robot, &q, opening);
        w.world.integration_parameters.dt = (samples as f64 * dt) as f32;
        w.world.step();
        t += samples as f64 * dt;
        record_contacts(&w, robot, &names, target, phase, t, &mut seen, &mut out);
        for (i, &h) in w.objects.iter().enumerate() {
            let now = w.origin(h);
            let d = (now - start[i]).norm();
            if fell_in[i].is_none() && fell_off_table(now.z - start[i].z) {
                fell_in[i] = Some(phase);
            }
            if fell_in[i].is_some() {
                continue;
            }
            max_moved[i] = max_moved[i].max(d);
            if i == target && phase < Phase::Close && d > pushed.0 {
                pushed = (d, phase);
            }
        }
        if let Some(hz) = opts.timeline_hz {
            if t + 1e-9 >= next_frame || step + 1 == plan.len() {
                out.timeline.frames.push(timeline_frame(&w, t, phase));
                while next_frame <= t + 1e-9 {
                    next_frame += 1.0 / hz;
                }
            }
        }
        out.steps += 1;
        step += 1;
        if phase == Phase::Close && step < lift_start {
            let palm_from_world = w.pose(palm_body).inverse();
            finger_track.push(
                w.fingers
                    .iter()
                    .map(|f| palm_from_world * w.origin(f.body))
                    .collect(),
            );
            let n = finger_track.len();
            let stalled = n > stall_window
                && (n as f64 * dt) >= MIN_CLOSE_S
                && finger_track[n - 1]
                    .iter()
                    .zip(&finger_track[n - 1 - stall_window])
                    .all(|(a, b)| (a - b).norm() < STALL_MOTION_M);
            if stalled {
                step = lift_start;
            }
        }
    }
    out.sim_s = t;

    // Judge.
    let end = w.origin(w.objects[target]);
    out.lift_m = end.z - start[target].z;
    out.held = w
        .fingers
        .iter()
        .all(|f| touching(&w, f.body, w.objects[target]));
    if let Some(g) = grasp_in_palm {
        let now = w.pose(palm_body).inverse() * w.pose(w.objects[target]);
        out.slip_m = Some((now.translation.vector - g.translation.vector).norm());
    }
    for c in &out.contacts {
        if c.allowed {
            continue;
        }
        out.failures.push(match c.object {
            None => Failure::TouchedTable {
                link: c.link.clone(),
                phase: c.phase,
            },
            Some(o) if o == target => Failure::TouchedTarget {
                link: c.link.clone(),
                phase: c.phase,
            },
            Some(_) => Failure::TouchedOther {
                link: c.link.clone(),
                object: c.other.clone(),
                phase: c.phase,
            },
        });
    }
    for (i, &m) in max_moved.iter().enumerate() {
        if i == target {
            continue;
        }
        out.disturbed.insert(names[i].clone(), m);
        let off_table = fell_in[i].is_some();
        if m > opts.max_disturbance_m || off_table {
            out.failures.push(Failure::MovedOther {
                object: names[i].clone(),
                by_m: m,
                off_table,
            });
        }
    }
    // Shoved off before the fingers closed; a target that slips out later is not pushed.
    let pushed_off = fell_in[target].is_some_and(|p| p < Phase::Close);
    if pushed.0 > opts.max_disturbance_m || pushed_off {
        out.failures.push(Failure::PushedTarget {
            by_m: pushed.0,
            phase: pushed.1,
            off_table: pushed_off,
        });
    }
    if out.lift_m < opts.success_lift_m {
        out.failures.push(Failure::NotLifted { lift_m: out.lift_m });
    }
    if !out.held {
        out.failures.push(Failure::NotHeld);
    }
    out.success = out.failures.is_empty();
    Ok(out)
}

/// Whether any collider of body `a` is within [`TOUCH_M`] of one of body `b`.
fn touching(
    w: &TrialWorld,
    a: rapier3d::prelude::RigidBodyHandle,
    b: rapier3d::prelude::RigidBodyHandle,
) -> bool {
    let np = &w.world.narrow_phase;
    w.world.bodies[a].colliders().iter().any(|&ca| {
        w.world.bodies[b].colliders().iter().any(|&cb| {
            np.contact_pair(ca, cb).is_some_and(|p| {
                p.manifolds()
                    .iter()
                    .any(|m| m.points.iter().any(|pt| pt.dist < TOUCH_M))
            })
        })
    })
}

#[allow(clippy::too_many_arguments)]
fn record_contacts(
    w: &TrialWorld,
    robot: &Robot,
    names: &[String],
    target: usize,
    phase: Phase,
    t: f64,
    seen: &mut BTreeSet<(usize, Option<usize>)>,
    out: &mut Execution,
) {
    let np = &w.world.narrow_phase;
    for &(c, link) in &w.arm_colliders {
        for pair in np.contact_pairs_with(c) {
            let other = if pair.collider1 == c {
                pair.collider2
            } else {
                pair.collider1
            };
            let owner = Owner::decode(w.world.colliders[other].user_data);
            let object = match owner {
                Owner::Table => None,
                Owner::Object(i) => Some(i),
                Owner::Link(_) => continue,
            };
            if seen.contains(&(link, object)) {
                continue;
            }
            let limit = if object.is_none() {
                TABLE_TOUCH_M
            } else {
                TOUCH_M
            };
            let touches = pair
                .manifolds()
                .iter()
                .any(|m| m.points.iter().any(|pt| pt.dist < limit));
            if !touches {
                continue;
            }
            seen.insert((link, object));
            let geom = &robot.links()[link];
            out.contacts.push(Contact {
                link: geom.name.clone(),
                other: object.map_or("table".to_string(), |i| names[i].clone()),
                object,
                phase,
                t,
                allowed: geom.is_finger && object == Some(target),
            });
        }
    }
}

fn timeline_bodies(scene: &Scene, robot: &Robot, w: &TrialWorld) -> Vec<TimelineBody> {
    let mut bodies = Vec::new();
    for (l, geom) in robot.links().iter().enumerate() {
        if w.links[l].is_some() || w.fingers.iter().any(|f| f.link == l) {
            bodies.push(TimelineBody {
                name: geom.name.clone(),
                kind: if geom.is_finger {
                    BodyKind::Finger
                } else {
                    BodyKind::Link
                },
                shapes: geom.shapes.clone(),
                color: geom.color,
            });
        }
    }
    for o in &scene.objects {
        let object_from_world = o.world_from_object.inverse();
        bodies.push(TimelineBody {
            name: o.name.clone(),
            kind: BodyKind::Object,
            shapes: o
                .parts
                .iter()
                .map(|p| Shape::new(p.shape.kind, object_from_world * p.shape.frame_from_shape))
                .collect(),
            color: o.parts.first().map_or([0.6; 3], |p| p.material.color),
        });
    }
    bodies
}

fn timeline_frame(w: &TrialWorld, t: f64, phase: Phase) -> TimelineFrame {
    let mut poses = Vec::new();
    for (l, body) in w.links.iter().enumerate() {
        if let Some(h) = body {
            poses.push(w.pose(*h));
        } else if let Some(f) = w.fingers.iter().find(|f| f.link == l) {
            poses.push(w.pose(f.body));
        }
    }
    for &h in &w.objects {
        poses.push(w.pose(h));
    }
    TimelineFrame { t, phase, poses }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_target_that_fell_off_the_table_is_said_so_not_measured() {
        let fell = Failure::NotLifted { lift_m: -42.3 }.to_string();
        assert_eq!(fell, "the target fell off the table");
        let low = Failure::NotLifted { lift_m: 0.012 }.to_string();
        assert_eq!(low, "the target rose 12.0 mm (needs 30 mm)");
        // Knocked over on the table: still a height.
        let tipped = Failure::NotLifted { lift_m: -0.03 }.to_string();
        assert!(tipped.contains("rose -30.0 mm"), "{tipped}");
        // Shoved off before the close: said so, not the length of the fall.
        let off = Failure::PushedTarget {
            by_m: 0.4,
            phase: Phase::Reach,
            off_table: true,
        }
        .to_string();
        assert_eq!(
            off,
            "the target was pushed off the table during reach (before the fingers closed)"
        );
    }
}
