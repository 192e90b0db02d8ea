//! The geometric explainer of a trial: *why* a joint target would or would not perform the
//! skill. It never decides: [`crate::physics::execute`] does (Acc_t). The explainer is fast and
//! names the cause (position, approach, roll, depth, collision), and where the two disagree the
//! physics is right. Its checks:
//!
//! | check | `side_grasp` | `lift_up` | `top_pinch` |
//! |---|---|---|---|
//! | TCP to the grasp point | ≤ 20 mm | ≤ 15 mm | ≤ 15 mm across, ≤ 3.5 mm in height |
//! | tool axis | level to 45° down, ± 15° | vertical (down) ± 15° | vertical (down) ± 15° |
//! | approach yaw from nominal | ± 40° | – | – |
//! | closing axis | horizontal ± 20° | across the body ± 20° (mod 180°) | – |
//!
//! plus: no link in collision with the table, another object or the arm itself (contact up to
//! 2 mm deep is not a collision); the fingers, which may touch the target, not more than 3 mm
//! inside it; every joint within its limits; and the skill is the object's ground-truth skill.
//! The grasp point, nominal approach and closing axis are those the scripted expert uses
//! ([`crate::expert`]); 20 mm is what a 90 mm opening leaves around a 66 mm can; ± 15° keeps
//! the fingers' 70 mm length clear of the table for low grasps (the expert pitches a side grasp
//! down only where a level one has no clear route); a pinch holds the tissue's tuft
//! (3–9 mm above the table) only with the fingertips within a few millimetres of the expert's
//! height.

pub mod protocol;

pub use protocol::{
    evaluate, wilson, EvalReport, ObjectScore, PhysicsOutcome, Protocol, ProtocolError, Rate,
    TrialResult,
};

use crate::expert::{grasp_spec, nominal_approach};
use crate::robot::{Collision, CollisionWorld, Robot};
use crate::scene::{Approach, Scene};
use crate::types::{JointTarget, Skill};
use k::nalgebra::Vector3;
use serde::Serialize;

/// Tolerances of one skill.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tolerances {
    pub position_m: f64,
    pub tool_axis_deg: f64,
    pub yaw_deg: f64,
    pub closing_axis_deg: f64,
    /// Height error of the TCP (pinch only), metres.
    pub height_m: Option<f64>,
}

/// How far a finger may be inside the target, metres.
pub const MAX_FINGER_PENETRATION_M: f64 = 0.003;

/// The documented tolerances (see the module docs).
pub fn tolerances(skill: Skill) -> Tolerances {
    match skill {
        Skill::SideGrasp => Tolerances {
            position_m: 0.020,
            tool_axis_deg: 15.0,
            yaw_deg: 40.0,
            closing_axis_deg: 20.0,
            height_m: None,
        },
        Skill::LiftUp => Tolerances {
            position_m: 0.015,
            tool_axis_deg: 15.0,
            yaw_deg: 180.0,
            closing_axis_deg: 20.0,
            height_m: None,
        },
        Skill::TopPinch => Tolerances {
            position_m: 0.015,
            tool_axis_deg: 15.0,
            yaw_deg: 180.0,
            closing_axis_deg: 180.0,
            height_m: Some(0.0035),
        },
    }
}

/// What the explainer measured, and the reasons the grasp looks wrong (empty when it looks
/// right).
#[derive(Debug, Clone, Serialize)]
pub struct Explanation {
    /// Every geometric check passes (an explanation, not the verdict: see [`crate::physics`]).
    pub looks_right: bool,
    pub position_error_m: f64,
    /// TCP height above the grasp point (pinch), metres.
    pub height_error_m: Option<f64>,
    pub tool_axis_error_deg: f64,
    pub yaw_error_deg: Option<f64>,
    pub closing_axis_error_deg: Option<f64>,
    /// Deepest a finger is inside the target (0 when outside), metres.
    pub finger_penetration_m: f64,
    pub collisions: Vec<String>,
    pub limit_violations: Vec<String>,
    /// Human-readable reasons for failure (empty on success).
    pub reasons: Vec<String>,
}

/// Explain `joints` for `skill` on object `object` of `scene`.
///
/// ```
/// use rgmp::{eval, expert, robot::Robot, scene::{Scene, SceneConfig}, Skill};
/// let robot = Robot::default_arm().unwrap();
/// let scene = Scene::generate(&SceneConfig::new(5, &["coke"]), &robot).unwrap();
/// let plan = expert::plan(&scene, &robot, 0, Skill::SideGrasp).unwrap();
/// assert!(eval::explain(&scene, &robot, 0, Skill::SideGrasp, &plan.joints).looks_right);
/// let home = eval::explain(&scene, &robot, 0, Skill::SideGrasp, &robot.home());
/// assert!(!home.looks_right && home.reasons[0].starts_with("position"));
/// ```
pub fn explain(
    scene: &Scene,
    robot: &Robot,
    object: usize,
    skill: Skill,
    joints: &JointTarget,
) -> Explanation {
    let mut reasons = Vec::new();
    let o = &scene.objects[object];
    if !joints.is_finite() {
        return Explanation {
            looks_right: false,
            position_error_m: f64::INFINITY,
            height_error_m: None,
            tool_axis_error_deg: 180.0,
            yaw_error_deg: None,
            closing_axis_error_deg: None,
            finger_penetration_m: 0.0,
            collisions: vec![],
            limit_violations: vec![],
            reasons: vec!["joint target is not finite".into()],
        };
    }
    if skill != o.skill {
        reasons.push(format!(
            "wrong skill: {} needs {}, got {skill}",
            o.name, o.skill
        ));
    }
    let truth = o.skill;
    let spec = grasp_spec(scene, object, truth);
    let tol = tolerances(truth);
    let poses = robot.fk(joints, spec.opening);
    let tcp = poses.world_from_tcp;
    let goal = o.world_from_object * spec.point;
    let offset = tcp.translation.vector - goal.coords;
    let position_error_m = offset.norm();
    let height_error_m = tol.height_m.map(|_| offset.z);
    // A pinch's height is judged on its own: across the table the usual tolerance applies.
    let judged = if tol.height_m.is_some() {
        offset.xy().norm()
    } else {
        position_error_m
    };
    if judged > tol.position_m {
        reasons.push(format!(
            "position: TCP is {:.1} mm from the grasp point (tolerance {:.0} mm)",
            judged * 1e3,
            tol.position_m * 1e3
        ));
    }
    if let (Some(h), Some(max)) = (height_error_m, tol.height_m) {
        if h.abs() > max {
            reasons.push(format!(
                "pinch height: fingertips {:.1} mm {} the expert's (tolerance {:.1} mm)",
                h.abs() * 1e3,
                if h > 0.0 { "above" } else { "below" },
                max * 1e3
            ));
        }
    }
    let z = tcp.rotation * Vector3::z();
    let y = tcp.rotation * Vector3::y();
    let (tool_axis_error_deg, yaw_error_deg) = if matches!(spec.approach, Approach::Down) {
        (z.angle(&-Vector3::z()).to_degrees(), None)
    } else {
        // Level up to the expert's steepest pitch down counts as on the axis.
        let down = (-z.z).clamp(-1.0, 1.0).asin().to_degrees();
        let steepest = crate::expert::SIDE_PITCHES_DEG
            .iter()
            .copied()
            .fold(0.0, f64::max);
        let tilt = if down < 0.0 {
            -down
        } else {
            (down - steepest).max(0.0)
        };
        let horiz = Vector3::new(z.x, z.y, 0.0);
        let nominal = nominal_approach(scene, object, &spec);
        let yaw = if horiz.norm() > 1e-9 {
            horiz.angle(&nominal).to_degrees()
        } else {
            180.0
        };
        (tilt, Some(yaw))
    };
    if tool_axis_error_deg > tol.tool_axis_deg {
        reasons.push(format!(
            "approach: tool axis is {tool_axis_error_deg:.1}° off (tolerance {:.0}°)",
            tol.tool_axis_deg
        ));
    }
    if let Some(yaw) = yaw_error_deg {
        if yaw > tol.yaw_deg {
            reasons.push(format!(
                "approach: yaw is {yaw:.1}° from the nominal approach (tolerance {:.0}°)",
                tol.yaw_deg
            ));
        }
    }
    let closing_axis_error_deg = match (spec.close_across, spec.approach) {
        (Some(axis), _) => {
            let a = o.world_from_object.rotation * axis;
            let want = Vector3::z().cross(&a).normalize();
            let c = y.dot(&want).abs().clamp(0.0, 1.0);
            Some((c.acos().to_degrees(), "from across the body"))
        }
        // A side grasp closes horizontally: fingers closing vertically pinch nothing.
        (None, Approach::Radial | Approach::Fixed(_) | Approach::Faces) => Some((
            y.z.clamp(-1.0, 1.0).asin().abs().to_degrees(),
            "from horizontal",
        )),
        (None, Approach::Down) => None,
    };
    if let Some((e, what)) = closing_axis_error_deg {
        if e > tol.closing_axis_deg {
            reasons.push(format!(
                "closing axis: {e:.1}° {what} (tolerance {:.0}°)",
                tol.closing_axis_deg
            ));
        }
    }
    let closing_axis_error_deg = closing_axis_error_deg.map(|(e, _)| e);
    let world = scene.collision_world();
    let collisions: Vec<String> = robot
        .collisions(&poses, &world, Some(object))
        .iter()
        .map(|c| c.to_string())
        .collect();
    reasons.extend(collisions.iter().cloned());
    // The fingers may touch the target, not enter it.
    let target_only = CollisionWorld {
        obstacles: world
            .obstacles
            .iter()
            .filter(|ob| ob.object == object)
            .cloned()
            .collect(),
        contact_tolerance: 0.0,
        ..world
    };
    let finger_penetration_m = robot
        .collisions(&poses, &target_only, None)
        .iter()
        .filter_map(|c| match c {
            Collision::Object { link, depth, .. }
                if robot.links().iter().any(|l| l.is_finger && &l.name == link) =>
            {
                Some(*depth)
            }
            _ => None,
        })
        .fold(0.0, f64::max);
    if finger_penetration_m > MAX_FINGER_PENETRATION_M {
        reasons.push(format!(
            "finger inside the {}: {:.1} mm deep (tolerance {:.0} mm)",
            o.name,
            finger_penetration_m * 1e3,
            MAX_FINGER_PENETRATION_M * 1e3
        ));
    }
    let names = robot.joint_names();
    let limit_violations: Vec<String> = robot
        .limit_violations(joints, 1e-9)
        .into_iter()
        .map(|(i, v, lo, hi)| {
            format!(
                "joint limit: {} at {:.1}° outside [{:.1}°, {:.1}°]",
                names[i],
                v.to_degrees(),
                lo.to_degrees(),
                hi.to_degrees()
            )
        })
        .collect();
    reasons.extend(limit_violations.iter().cloned());
    Explanation {
        looks_right: reasons.is_empty(),
        position_error_m,
        height_error_m,
        tool_axis_error_deg,
        yaw_error_deg,
        closing_axis_error_deg,
        finger_penetration_m,
        collisions,
        limit_violations,
        reasons,
    }
}
