//! Physics execution (Acc_t) with teeth: the scripted expert's targets lift their objects in
//! many new scenes; the same targets shifted sideways, rolled about the tool or pushed too deep
//! fail; a finger inside a can fails (and the geometric explainer says why); runs are
//! deterministic; bad input is an error naming the field.

use k::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rgmp::eval;
use rgmp::expert;
use rgmp::physics::{self, Failure, PhysicsError, PhysicsOptions};
use rgmp::robot::{IkOptions, Robot};
use rgmp::scene::{Scene, SceneConfig};
use rgmp::{JointTarget, Skill};

const OBJECTS: [&str; 6] = ["fanta", "coke", "spray", "hand", "squashed_coke", "tissue"];
/// Index of the tissue in [`OBJECTS`] (its perturbations are the pinch's own test).
const TISSUE: usize = 5;
const DISTRACTORS: [&str; 5] = ["cup", "box", "sprite", "tissue", "fanta"];

/// Scene `k` of object number `oi`: the object with 0–2 distractors (never itself, never
/// confusable with it), seeds far from the demonstrations' and the evaluation's.
fn scene(robot: &Robot, oi: usize, k: u64) -> Scene {
    let target = OBJECTS[oi];
    let mut names = vec![target];
    for d in 0..(k % 3) as usize {
        let n = DISTRACTORS[(k as usize + d) % DISTRACTORS.len()];
        if n != target && !names.contains(&n) && !rgmp::collect::confusable(n, target) {
            names.push(n);
        }
    }
    Scene::generate(
        &SceneConfig::new(7_000_000 + 10_000 * oi as u64 + k, &names),
        robot,
    )
    .expect("scene")
}

/// Executes the expert's target in `scenes` new scenes of each object; fails when fewer than
/// `floor` of an object's targets lift it. Returns the worst rate.
fn expert_lifts_in(objects: &[usize], scenes: u64, floor: f64) -> f64 {
    let robot = Robot::default_arm().unwrap();
    let opts = PhysicsOptions::default();
    let mut worst_ms = 0.0f64;
    let mut worst_rate = 1.0f64;
    for &oi in objects {
        let mut lifted = 0;
        let mut failures = Vec::new();
        for k in 0..scenes {
            let sc = scene(&robot, oi, k);
            let skill = sc.objects[0].skill;
            let plan = expert::plan(&sc, &robot, 0, skill).unwrap();
            let t = std::time::Instant::now();
            let run = physics::execute(&sc, &robot, 0, skill, &plan.joints, &opts).unwrap();
            worst_ms = worst_ms.max(t.elapsed().as_secs_f64() * 1e3);
            if run.success {
                assert!(run.lift_m >= 0.03 && run.held);
                lifted += 1;
            } else {
                failures.push(format!("seed {}: {}", sc.seed, run.reasons().join("; ")));
            }
        }
        let rate = lifted as f64 / scenes as f64;
        worst_rate = worst_rate.min(rate);
        eprintln!("{}: {lifted}/{scenes} lifted; {failures:#?}", OBJECTS[oi]);
        assert!(
            rate >= floor,
            "{}: the expert's target lifted {lifted}/{scenes} (floor {floor}): {failures:#?}",
            OBJECTS[oi]
        );
    }
    eprintln!("worst physics run {worst_ms:.1} ms");
    worst_rate
}

/// CI size: 10 new scenes per object, the tissue included. The expert prefers grasps whose
/// planned route ([`rgmp::motion`]) is clear; where none is, physics shows the sweep. Floor 8
/// of 10 per object, below the worst measured (9 of 10, the coke and the hand; every run is
/// deterministic, so the rates move only when the expert or the physics does).
#[test]
fn expert_targets_lift_their_objects() {
    expert_lifts_in(&[0, 1, 2, 3, 4, TISSUE], 10, 0.8);
}

/// The full check: 200 new scenes per object (the measured rates are in the README; the
/// worst, the hand, is 183 of 200). About 3 minutes.
#[test]
#[ignore]
fn expert_targets_lift_their_objects_in_200_scenes_each() {
    expert_lifts_in(&[0, 1, 2, 3, 4, TISSUE], 200, 0.85);
}

/// The expert's TCP moved by `f(tcp)`, solved by IK from the expert's joints.
fn moved(
    robot: &Robot,
    plan: &expert::ExpertPlan,
    f: impl Fn(&Isometry3<f64>) -> Isometry3<f64>,
) -> JointTarget {
    let goal = f(&plan.world_from_tcp);
    robot
        .ik(&goal, &plan.joints, &IkOptions::default())
        .expect("the perturbed pose is reachable")
        .joints
}

fn fails(sc: &Scene, robot: &Robot, skill: Skill, q: &JointTarget, what: &str) -> Vec<Failure> {
    let run = physics::execute(sc, robot, 0, skill, q, &PhysicsOptions::default()).unwrap();
    assert!(
        !run.success,
        "{what} on the {} (seed {}) lifted it {:.1} mm",
        sc.objects[0].name,
        sc.seed,
        run.lift_m * 1e3
    );
    run.failures
}

#[test]
fn shifted_rolled_or_too_deep_targets_fail() {
    let robot = Robot::default_arm().unwrap();
    for oi in 0..TISSUE {
        for k in 0..3 {
            let sc = scene(&robot, oi, 100 + k);
            let skill = sc.objects[0].skill;
            let plan = expert::plan(&sc, &robot, 0, skill).unwrap();
            let closing = |t: &Isometry3<f64>| t.rotation * Vector3::y();
            let approach = |t: &Isometry3<f64>| t.rotation * Vector3::z();
            // 2 cm sideways: along the closing axis, so one finger lands on a can. (The
            // hand's 22 mm fingers leave 34 mm each side in the 90 mm opening, and the spray
            // bottle's 60 mm body 15 mm: 2 cm off, the fingers still enclose them or graze
            // them, and a close at 50 mm/s slides them between the pads and holds, as a real
            // gripper centres what it closes on.)
            if !["hand", "spray"].contains(&sc.objects[0].name.as_str()) {
                let q = moved(&robot, &plan, |t| Translation3::from(closing(t) * 0.02) * t);
                fails(&sc, &robot, skill, &q, "shifted 2 cm sideways");
            }
            // Rolled 90° about the tool axis: the fingers close across the other way.
            let q = moved(&robot, &plan, |t| {
                t * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2)
            });
            fails(&sc, &robot, skill, &q, "rolled 90°");
            // 1 cm too deep along the approach: overhead skills reach the table. (A side
            // grasp 1 cm deeper still closes around a can with the palm 2 mm short of it, and
            // holds, as on a real gripper: physics decides.)
            if skill != Skill::SideGrasp {
                let q = moved(&robot, &plan, |t| {
                    Translation3::from(approach(t) * 0.01) * t
                });
                fails(&sc, &robot, skill, &q, "pushed 1 cm too deep");
            }
        }
    }
}

#[test]
fn tissue_pinch_too_deep_touches_the_table_and_too_high_is_explained() {
    let robot = Robot::default_arm().unwrap();
    let sc = scene(&robot, TISSUE, 300);
    let plan = expert::plan(&sc, &robot, 0, Skill::TopPinch).unwrap();
    let q = moved(&robot, &plan, |t| Translation3::new(0.0, 0.0, -0.01) * t);
    let f = fails(&sc, &robot, Skill::TopPinch, &q, "pinch 1 cm too deep");
    assert!(f.iter().any(|f| f.kind() == "touched_table"), "{f:?}");
    // 8 mm too high: the fingertips pass above the tuft (what the old check let pass at 16).
    let q = moved(&robot, &plan, |t| Translation3::new(0.0, 0.0, 0.008) * t);
    let why = eval::explain(&sc, &robot, 0, Skill::TopPinch, &q);
    assert!(
        why.reasons.iter().any(|r| r.starts_with("pinch height")),
        "{:?}",
        why.reasons
    );
    assert!(eval::explain(&sc, &robot, 0, Skill::TopPinch, &plan.joints).looks_right);
    // In physics: the expert's pinch lifts it; 1 cm above the tuft, or 2 cm beside it, the
    // fingertips close on nothing.
    let run = physics::execute(
        &sc,
        &robot,
        0,
        Skill::TopPinch,
        &plan.joints,
        &PhysicsOptions::default(),
    )
    .unwrap();
    assert!(run.success, "{:?}", run.failures);
    let q = moved(&robot, &plan, |t| Translation3::new(0.0, 0.0, 0.01) * t);
    fails(&sc, &robot, Skill::TopPinch, &q, "pinch 1 cm too high");
    let q = moved(&robot, &plan, |t| {
        Translation3::from(t.rotation * Vector3::y() * 0.02) * t
    });
    fails(
        &sc,
        &robot,
        Skill::TopPinch,
        &q,
        "pinch 2 cm beside the tuft",
    );
}

#[test]
fn a_finger_inside_the_can_fails_and_the_explainer_says_so() {
    let robot = Robot::default_arm().unwrap();
    let sc = scene(&robot, 1, 400);
    let plan = expert::plan(&sc, &robot, 0, Skill::SideGrasp).unwrap();
    // 25 mm along the closing axis: one open finger ends 13 mm inside the can.
    let q = moved(&robot, &plan, |t| {
        Translation3::from(t.rotation * Vector3::y() * 0.025) * t
    });
    let why = eval::explain(&sc, &robot, 0, Skill::SideGrasp, &q);
    assert!(why.finger_penetration_m > 0.005, "{why:?}");
    assert!(
        why.reasons.iter().any(|r| r.starts_with("finger inside")),
        "{:?}",
        why.reasons
    );
    fails(&sc, &robot, Skill::SideGrasp, &q, "a finger inside the can");
}

#[test]
fn side_grasp_closing_vertically_is_explained() {
    let robot = Robot::default_arm().unwrap();
    let sc = scene(&robot, 0, 500);
    let plan = expert::plan(&sc, &robot, 0, Skill::SideGrasp).unwrap();
    let q = moved(&robot, &plan, |t| {
        t * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2)
    });
    let why = eval::explain(&sc, &robot, 0, Skill::SideGrasp, &q);
    assert!(
        why.reasons.iter().any(|r| r.starts_with("closing axis")),
        "{:?}",
        why.reasons
    );
}

#[test]
fn runs_are_deterministic_and_record_a_timeline() {
    let robot = Robot::default_arm().unwrap();
    let sc = scene(&robot, 2, 600);
    let plan = expert::plan(&sc, &robot, 0, Skill::SideGrasp).unwrap();
    let opts = PhysicsOptions::with_timeline();
    let a = physics::execute(&sc, &robot, 0, Skill::SideGrasp, &plan.joints, &opts).unwrap();
    let b = physics::execute(&sc, &robot, 0, Skill::SideGrasp, &plan.joints, &opts).unwrap();
    assert_eq!(a.lift_m.to_bits(), b.lift_m.to_bits());
    assert_eq!(a.contacts, b.contacts);
    let (fa, fb) = (
        a.timeline.frames.last().unwrap(),
        b.timeline.frames.last().unwrap(),
    );
    assert_eq!(fa.poses, fb.poses);
    // Links, fingers and objects, in every frame; about 30 frames per simulated second.
    let tl = &a.timeline;
    assert_eq!(tl.bodies.len(), fa.poses.len());
    assert!(tl
        .bodies
        .iter()
        .any(|b| b.kind == physics::BodyKind::Finger));
    let expected = (a.sim_s * 30.0) as usize;
    assert!(
        tl.frames.len().abs_diff(expected) <= 2,
        "{} frames",
        tl.frames.len()
    );
    // The target's last pose is lifted.
    let obj = tl
        .bodies
        .iter()
        .position(|b| b.kind == physics::BodyKind::Object)
        .unwrap();
    let z0 = tl.frames[0].poses[obj].translation.z;
    assert!(fa.poses[obj].translation.z - z0 > 0.03);
}

#[test]
fn bad_input_is_an_error_naming_the_field() {
    let robot = Robot::default_arm().unwrap();
    let sc = scene(&robot, 0, 700);
    let opts = PhysicsOptions::default();
    let mut q = robot.home();
    q.0[4] = f64::NAN;
    match physics::execute(&sc, &robot, 0, Skill::SideGrasp, &q, &opts) {
        Err(e @ PhysicsError::NotFinite { .. }) => assert!(e.to_string().contains("wrist_pitch")),
        other => panic!("{other:?}"),
    }
    match physics::execute(&sc, &robot, 5, Skill::SideGrasp, &robot.home(), &opts) {
        Err(e @ PhysicsError::NoSuchObject { .. }) => assert!(e.to_string().contains('5')),
        other => panic!("{other:?}"),
    }
    // Out of the limits: not an error, a failure the controller refuses to run.
    let mut q = robot.home();
    q.0[2] = 3.0;
    let run = physics::execute(&sc, &robot, 0, Skill::SideGrasp, &q, &opts).unwrap();
    assert!(
        !run.success && run.failures[0].kind() == "joint_limits",
        "{:?}",
        run.failures
    );
    assert!(run.reasons()[0].contains("elbow"));
}
