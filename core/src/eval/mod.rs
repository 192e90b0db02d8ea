//! The execution check (the paper's Acc_t for one trial): does a predicted joint target perform
//! the skill on the target object? Success needs all of:
//!
//! | check | `side_grasp` | `lift_up` | `top_pinch` |
//! |---|---|---|---|
//! | TCP to the grasp point | ≤ 20 mm | ≤ 15 mm | ≤ 15 mm |
//! | tool axis | horizontal ± 15° | vertical (down) ± 15° | vertical (down) ± 15° |
//! | approach yaw from nominal | ± 40° | – | – |
//! | closing axis across the body | – | ± 20° (mod 180°) | – |
//!
//! plus: no link in collision with the table, another object or the arm itself (the fingers may
//! touch the target; contact up to 2 mm deep is not a collision), every joint within its limits,
//! and the skill is the object's ground-truth skill. The grasp point, nominal approach and
//! closing axis are those the scripted expert uses ([`crate::expert`]); 20 mm is what a 90 mm
//! opening leaves around a 66 mm can, and ± 15° keeps the fingers' 70 mm length clear of the
//! table for low grasps.

pub mod protocol;

pub use protocol::{evaluate, EvalReport, ObjectScore, Protocol, ProtocolError, TrialResult};

use crate::expert::{grasp_spec, nominal_approach};
use crate::robot::Robot;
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
}

/// The documented tolerances (see the module docs).
pub fn tolerances(skill: Skill) -> Tolerances {
    match skill {
        Skill::SideGrasp => Tolerances {
            position_m: 0.020,
            tool_axis_deg: 15.0,
            yaw_deg: 40.0,
            closing_axis_deg: 180.0,
        },
        Skill::LiftUp => Tolerances {
            position_m: 0.015,
            tool_axis_deg: 15.0,
            yaw_deg: 180.0,
            closing_axis_deg: 20.0,
        },
        Skill::TopPinch => Tolerances {
            position_m: 0.015,
            tool_axis_deg: 15.0,
            yaw_deg: 180.0,
            closing_axis_deg: 180.0,
        },
    }
}

/// The outcome of one execution check, with every measured error and the reasons it failed.
#[derive(Debug, Clone, Serialize)]
pub struct ExecutionCheck {
    pub success: bool,
    pub position_error_m: f64,
    pub tool_axis_error_deg: f64,
    pub yaw_error_deg: Option<f64>,
    pub closing_axis_error_deg: Option<f64>,
    pub collisions: Vec<String>,
    pub limit_violations: Vec<String>,
    /// Human-readable reasons for failure (empty on success).
    pub reasons: Vec<String>,
}

/// Check `joints` for `skill` on object `object` of `scene`.
///
/// ```
/// use rgmp::{eval, expert, robot::Robot, scene::{Scene, SceneConfig}, Skill};
/// let robot = Robot::default_arm().unwrap();
/// let scene = Scene::generate(&SceneConfig::new(5, &["coke"]), &robot).unwrap();
/// let plan = expert::plan(&scene, &robot, 0, Skill::SideGrasp).unwrap();
/// assert!(eval::check(&scene, &robot, 0, Skill::SideGrasp, &plan.joints).success);
/// assert!(!eval::check(&scene, &robot, 0, Skill::SideGrasp, &robot.home()).success);
/// ```
pub fn check(
    scene: &Scene,
    robot: &Robot,
    object: usize,
    skill: Skill,
    joints: &JointTarget,
) -> ExecutionCheck {
    let mut reasons = Vec::new();
    let o = &scene.objects[object];
    if !joints.is_finite() {
        return ExecutionCheck {
            success: false,
            position_error_m: f64::INFINITY,
            tool_axis_error_deg: 180.0,
            yaw_error_deg: None,
            closing_axis_error_deg: None,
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
    let position_error_m = (tcp.translation.vector - goal.coords).norm();
    if position_error_m > tol.position_m {
        reasons.push(format!(
            "position: TCP is {:.1} mm from the grasp point (tolerance {:.0} mm)",
            position_error_m * 1e3,
            tol.position_m * 1e3
        ));
    }
    let z = tcp.rotation * Vector3::z();
    let y = tcp.rotation * Vector3::y();
    let (tool_axis_error_deg, yaw_error_deg) = if matches!(spec.approach, Approach::Down) {
        (z.angle(&-Vector3::z()).to_degrees(), None)
    } else {
        let tilt = z.z.clamp(-1.0, 1.0).asin().abs().to_degrees();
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
    let closing_axis_error_deg = spec.close_across.map(|axis| {
        let a = o.world_from_object.rotation * axis;
        let want = Vector3::z().cross(&a).normalize();
        let c = y.dot(&want).abs().clamp(0.0, 1.0);
        c.acos().to_degrees()
    });
    if let Some(e) = closing_axis_error_deg {
        if e > tol.closing_axis_deg {
            reasons.push(format!(
                "closing axis: {e:.1}° from across the body (tolerance {:.0}°)",
                tol.closing_axis_deg
            ));
        }
    }
    let collisions: Vec<String> = robot
        .collisions(&poses, &scene.collision_world(), Some(object))
        .iter()
        .map(|c| c.to_string())
        .collect();
    reasons.extend(collisions.iter().cloned());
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
    ExecutionCheck {
        success: reasons.is_empty(),
        position_error_m,
        tool_axis_error_deg,
        yaw_error_deg,
        closing_axis_error_deg,
        collisions,
        limit_violations,
        reasons,
    }
}
