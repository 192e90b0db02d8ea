//! The route a grasp is executed along, planned before the motion runs, as a motion planner
//! does on a real arm.
//!
//! A policy predicts only the grasp (a joint target). [`plan_route`] finds how to get there
//! and away: home → a via point above the pre-grasp → the pre-grasp (the target backed off
//! along the tool axis) → the target; after the close, a lift straight up. Each leg is either a
//! minimum-jerk joint path ([`crate::expert::trajectory`]) or a straight line of the TCP with
//! the same timing, solved by IK from sample to sample. The candidate routes, in order:
//!
//! 1. the via 15 cm above the pre-grasp, joint legs;
//! 2. the same via, then straight TCP lines down to the pre-grasp and in to the target;
//! 3. a via 25 cm above the pre-grasp, straight lines;
//! 4. home straight to the pre-grasp in joint space, then a straight line in;
//!
//! each with the pre-grasp 8, 6 and 4 cm back (where the arm cannot fold that far). A route is
//! clear when the arm's collision model (the table and every object, the target included) is
//! clear at samples no more than [`CHECK_STEP_RAD`] apart in every joint, with a margin of
//! [`APPROACH_CLEARANCE_M`] on the way to the pre-grasp; only at the grasp itself, the
//! route's last sample, may the open fingers touch the target. (Letting them
//! touch it all along the way passed routes whose fingers swept through it.)
//! The first clear route is taken. When none is, the first that exists is, with the collision
//! that blocked it ([`Route::blocked`]): physics ([`crate::physics::execute`]) then shows what
//! happens. The expert ([`crate::expert::plan`]) prefers grasps whose route is clear.

use crate::expert;
use crate::robot::{CollisionWorld, IkOptions, Robot};
use crate::types::JointTarget;
use k::nalgebra::{Isometry3, Translation3};

/// Largest joint motion between two collision checks along a route, radians (≈ 1 cm at the
/// TCP for the tabletop arm).
pub const CHECK_STEP_RAD: f64 = 0.02;

/// Clearance the approach (home to the pre-grasp) keeps from the table and every object,
/// metres; the reach in to the grasp may come as close as the collision model allows.
pub const APPROACH_CLEARANCE_M: f64 = 0.01;

/// The lift after the close lasts at least this long, seconds: 5 cm at a peak of 0.19 m/s
/// and 1.2 m/s² (an eighth of g added to what the grip holds).
pub const LIFT_S: f64 = 0.5;

/// What a route is planned for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteOptions {
    /// Control rate the legs are sampled at, Hz.
    pub rate_hz: f64,
    /// How far the pre-grasp backs off along the tool axis at most, metres.
    pub pre_grasp_m: f64,
    /// How far the TCP lifts after the close, metres.
    pub lift_m: f64,
}

/// How a route gets from home to the pre-grasp and in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RouteKind {
    /// Via 15 cm above the pre-grasp, minimum-jerk joint legs.
    ViaJoint,
    /// Via 15 cm above the pre-grasp, straight TCP lines down and in.
    ViaLine,
    /// Via 25 cm above the pre-grasp, straight TCP lines down and in.
    HighViaLine,
    /// Straight to the pre-grasp in joint space, a straight TCP line in.
    Direct,
}

impl RouteKind {
    /// Every kind, in the order [`plan_route`] tries them.
    pub const ALL: [RouteKind; 4] = [
        RouteKind::ViaJoint,
        RouteKind::ViaLine,
        RouteKind::HighViaLine,
        RouteKind::Direct,
    ];

    fn via_height(self) -> Option<f64> {
        match self {
            RouteKind::ViaJoint | RouteKind::ViaLine => Some(0.15),
            RouteKind::HighViaLine => Some(0.25),
            RouteKind::Direct => None,
        }
    }

    fn straight_lines(self) -> bool {
        !matches!(self, RouteKind::ViaJoint)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            RouteKind::ViaJoint => "via 15 cm, joint legs",
            RouteKind::ViaLine => "via 15 cm, straight lines",
            RouteKind::HighViaLine => "via 25 cm, straight lines",
            RouteKind::Direct => "direct, straight line in",
        }
    }
}

/// A planned route: one joint configuration per control step (each leg leaves out its first
/// sample, which is the previous leg's last).
#[derive(Debug, Clone)]
pub struct Route {
    pub kind: RouteKind,
    /// How far back the pre-grasp is, metres.
    pub pre_grasp_m: f64,
    /// Home to the pre-grasp.
    pub approach: Vec<JointTarget>,
    /// The pre-grasp to the target.
    pub reach: Vec<JointTarget>,
    /// The target to the lifted pose.
    pub lift: Vec<JointTarget>,
    /// The first collision of the collision model along the approach and reach (`None`: clear).
    pub blocked: Option<String>,
    /// How many leading samples of the approach followed by the reach keep
    /// [`APPROACH_CLEARANCE_M`] from the table and every object, the target included: no
    /// contact can begin on them. For a clear route, the whole approach and the reach's first
    /// part, until the open fingers come within the margin of the target; none for a blocked
    /// one.
    pub free_samples: usize,
}

impl Route {
    pub fn is_clear(&self) -> bool {
        self.blocked.is_none()
    }
}

/// No route exists: a waypoint has no IK solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unreachable {pose}: {why}")]
pub struct RouteError {
    /// `pre-grasp` or `lift`.
    pub pose: &'static str,
    pub why: String,
}

fn ik_options() -> IkOptions {
    IkOptions {
        restarts: 4,
        ..IkOptions::default()
    }
}

/// Plans the route to `target` (the grasp's joints) for a gripper open by `opening`, around
/// the obstacles of `world` (object number `grasped` may be touched by the fingers).
///
/// ```
/// use rgmp::{expert, motion, robot::Robot, scene::{Scene, SceneConfig}, Skill};
/// let robot = Robot::default_arm().unwrap();
/// let scene = Scene::generate(&SceneConfig::new(5, &["coke"]), &robot).unwrap();
/// let plan = expert::plan(&scene, &robot, 0, Skill::SideGrasp).unwrap();
/// let opts = motion::RouteOptions { rate_hz: 100.0, pre_grasp_m: 0.08, lift_m: 0.05 };
/// let route = motion::plan_route(&robot, &scene.collision_world(), 0, &plan.joints, plan.opening, &opts).unwrap();
/// assert!(route.is_clear(), "{:?}", route.blocked);
/// assert_eq!(route.reach.last(), Some(&plan.joints));
/// ```
pub fn plan_route(
    robot: &Robot,
    world: &CollisionWorld,
    grasped: usize,
    target: &JointTarget,
    opening: f64,
    opts: &RouteOptions,
) -> Result<Route, RouteError> {
    plan_route_among(
        robot,
        world,
        grasped,
        target,
        opening,
        opts,
        &RouteKind::ALL,
    )
}

/// [`plan_route`] trying only the route kinds in `kinds`, in that order (e.g. the cheap
/// [`RouteKind::ViaJoint`] alone, whose legs need no IK per sample).
pub fn plan_route_among(
    robot: &Robot,
    world: &CollisionWorld,
    grasped: usize,
    target: &JointTarget,
    opening: f64,
    opts: &RouteOptions,
    kinds: &[RouteKind],
) -> Result<Route, RouteError> {
    let ik = ik_options();
    let tcp = robot.tcp(target);
    let lift_pose = Translation3::new(0.0, 0.0, opts.lift_m) * tcp;
    let lifted = robot
        .ik(&lift_pose, target, &ik)
        .map_err(|e| RouteError {
            pose: "lift",
            why: e.to_string(),
        })?
        .joints;
    let lift = joint_leg_lasting(robot, target, &lifted, opts.rate_hz, LIFT_S);
    let home = robot.home();

    // The approach keeps a margin from everything: a sweep that grazes an object in the
    // collision model nudges it in physics.
    let clear_of = CollisionWorld {
        contact_tolerance: -APPROACH_CLEARANCE_M,
        ..world.clone()
    };
    let mut first: Option<Route> = None;
    let mut why = String::new();
    for frac in [1.0, 0.75, 0.5] {
        let back = opts.pre_grasp_m * frac;
        let pre_pose = tcp * Translation3::new(0.0, 0.0, -back);
        let pre = match robot.ik(&pre_pose, target, &ik) {
            Ok(s) => s.joints,
            Err(e) => {
                why = e.to_string();
                continue;
            }
        };
        for &kind in kinds {
            let Some((approach, reach)) =
                legs(robot, kind, &home, &pre, &pre_pose, target, opts.rate_hz)
            else {
                continue;
            };
            let grasp = reach.last().or(approach.last());
            let blocked = first_collision(robot, &clear_of, None, opening, &approach)
                .or_else(|| {
                    let before_grasp = reach.len().saturating_sub(1);
                    first_collision(robot, world, None, opening, &reach[..before_grasp])
                })
                .or_else(|| {
                    let grasp = grasp.map(std::slice::from_ref).unwrap_or_default();
                    first_collision(robot, world, Some(grasped), opening, grasp)
                });
            let route = Route {
                kind,
                pre_grasp_m: back,
                approach,
                reach,
                lift: lift.clone(),
                blocked,
                free_samples: 0,
            };
            if route.is_clear() {
                // The approach kept the margin; the reach keeps it until the fingers near the
                // target.
                let free = clear_prefix(robot, &clear_of, opening, &route.reach);
                return Ok(Route {
                    free_samples: route.approach.len() + free,
                    ..route
                });
            }
            if first.is_none() {
                first = Some(route);
            }
        }
    }
    first.ok_or(RouteError {
        pose: "pre-grasp",
        why,
    })
}

/// How many leading `samples` are clear in `world`, checked as [`first_collision`] checks
/// them: samples between two clear checks count as clear, those after the last clear check
/// before a collision do not.
fn clear_prefix(
    robot: &Robot,
    world: &CollisionWorld,
    opening: f64,
    samples: &[JointTarget],
) -> usize {
    let mut clear = 0;
    for i in checked_indices(samples) {
        if robot
            .first_collision(&robot.fk(&samples[i], opening), world, None)
            .is_some()
        {
            break;
        }
        clear = i + 1;
    }
    clear
}

/// The approach and reach legs of one route kind, or `None` when a waypoint or a straight
/// line has no IK solution within the joint speed limits.
fn legs(
    robot: &Robot,
    kind: RouteKind,
    home: &JointTarget,
    pre: &JointTarget,
    pre_pose: &Isometry3<f64>,
    target: &JointTarget,
    rate: f64,
) -> Option<(Vec<JointTarget>, Vec<JointTarget>)> {
    let line = kind.straight_lines();
    let mut approach = Vec::new();
    match kind.via_height() {
        Some(h) => {
            let via_pose = Translation3::new(0.0, 0.0, h) * pre_pose;
            match robot.ik(&via_pose, pre, &ik_options()) {
                Ok(via) => {
                    approach.extend(joint_leg(robot, home, &via.joints, rate));
                    if line {
                        approach.extend(line_leg(robot, &via.joints, pre, rate)?);
                    } else {
                        approach.extend(joint_leg(robot, &via.joints, pre, rate));
                    }
                }
                // The via is out of reach: only the plain joint route goes without it.
                Err(_) if kind == RouteKind::ViaJoint => {
                    approach.extend(joint_leg(robot, home, pre, rate))
                }
                Err(_) => return None,
            }
        }
        None => approach.extend(joint_leg(robot, home, pre, rate)),
    }
    let reach = if line {
        line_leg(robot, pre, target, rate)?
    } else {
        joint_leg(robot, pre, target, rate)
    };
    Some((approach, reach))
}

/// A minimum-jerk joint path, without its first sample; it ends exactly at `to`.
fn joint_leg(robot: &Robot, from: &JointTarget, to: &JointTarget, rate: f64) -> Vec<JointTarget> {
    joint_leg_lasting(robot, from, to, rate, 1.0)
}

/// [`joint_leg`] lasting at least `min_s` seconds.
fn joint_leg_lasting(
    robot: &Robot,
    from: &JointTarget,
    to: &JointTarget,
    rate: f64,
    min_s: f64,
) -> Vec<JointTarget> {
    let mut leg: Vec<JointTarget> = expert::trajectory_lasting(robot, from, to, rate, min_s)
        .into_iter()
        .skip(1)
        .map(|p| p.position)
        .collect();
    if let Some(last) = leg.last_mut() {
        *last = *to;
    }
    leg
}

/// A straight TCP line from `from`'s pose to `to`'s with the timing of the joint path between
/// them, solved by IK from each sample to the next; it ends exactly at `to`. `None` when a
/// sample does not converge or a joint would exceed its speed limit.
fn line_leg(
    robot: &Robot,
    from: &JointTarget,
    to: &JointTarget,
    rate: f64,
) -> Option<Vec<JointTarget>> {
    let timing = expert::trajectory(robot, from, to, rate);
    let n = timing.len().saturating_sub(1);
    if n == 0 {
        return Some(Vec::new());
    }
    let a = robot.tcp(from);
    let b = robot.tcp(to);
    let ik = IkOptions {
        restarts: 0,
        max_iterations: 30,
        position_tolerance: 5e-4,
        ..IkOptions::default()
    };
    let limits = robot.limits();
    let dt = 1.0 / rate;
    let duration = timing[n].t.max(dt);
    let mut out = Vec::with_capacity(n);
    let mut q = *from;
    for (k, sample) in timing.iter().enumerate().take(n + 1).skip(1) {
        let next = if k == n {
            *to
        } else {
            let s = sample.t / duration;
            let s = 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
            let pose = Isometry3::from_parts(
                a.translation.vector.lerp(&b.translation.vector, s).into(),
                a.rotation
                    .try_slerp(&b.rotation, s, 1e-9)
                    .unwrap_or(b.rotation),
            );
            robot.ik(&pose, &q, &ik).ok()?.joints
        };
        let too_fast = (next.0.iter().zip(&q.0))
            .zip(limits.iter())
            .any(|((a, b), l)| (a - b).abs() > l.velocity * dt * 1.5);
        if too_fast {
            return None;
        }
        out.push(next);
        q = next;
    }
    Some(out)
}

/// The indices of `samples` a route check tests: the first, each one after which some joint
/// has moved [`CHECK_STEP_RAD`] since the last tested, and the last.
fn checked_indices(samples: &[JointTarget]) -> impl Iterator<Item = usize> + '_ {
    let mut last: Option<usize> = None;
    (0..samples.len()).filter(move |&i| {
        let due = i + 1 == samples.len()
            || last.is_none_or(|l| samples[l].max_abs_diff(&samples[i]) >= CHECK_STEP_RAD);
        if due {
            last = Some(i);
        }
        due
    })
}

/// The first collision of the arm's collision model along `samples`, checked at
/// [`checked_indices`]. The fingers may touch object `grasped`.
pub fn first_collision(
    robot: &Robot,
    world: &CollisionWorld,
    grasped: Option<usize>,
    opening: f64,
    samples: &[JointTarget],
) -> Option<String> {
    checked_indices(samples).find_map(|i| {
        robot
            .first_collision(&robot.fk(&samples[i], opening), world, grasped)
            .map(|c| c.to_string())
    })
}
