//! Unit tests of loading, FK, Jacobian, IK and collisions.

use super::*;
use crate::types::JointTarget;
use k::nalgebra::{Point3, UnitQuaternion};
use rand::{Rng, SeedableRng};

fn arm() -> Robot {
    Robot::default_arm().expect("embedded arm loads")
}

#[test]
fn loads_six_named_joints_and_links() {
    let r = arm();
    assert_eq!(
        r.joint_names().clone(),
        [
            "shoulder_pan",
            "shoulder_lift",
            "elbow",
            "wrist_roll",
            "wrist_pitch",
            "tool_roll"
        ]
        .map(String::from)
    );
    assert!(r
        .links()
        .iter()
        .any(|l| l.name == "left_finger" && l.is_finger));
    assert!((r.gripper_max_opening() - 0.10).abs() < 1e-12);
    // reach: 0.30 + 0.12 + 0.16 + 0.06 + 0.105
    assert!(
        (r.max_reach() - 0.745).abs() < 1e-9,
        "reach {}",
        r.max_reach()
    );
}

#[test]
fn fk_matches_hand_computed_poses() {
    let r = arm();
    // Zero: straight up. Base 0.08 + 0.06 + 0.30 + 0.12 + 0.16 + 0.06 + 0.105.
    let p = r.tcp(&JointTarget::default()).translation.vector;
    assert!(
        (p - k::nalgebra::Vector3::new(0.0, 0.0, 0.885)).norm() < 1e-9,
        "{p}"
    );
    // Shoulder lift +90°: everything above the shoulder (z = 0.14) points along +x.
    let p = r
        .tcp(&JointTarget([
            0.0,
            std::f64::consts::FRAC_PI_2,
            0.0,
            0.0,
            0.0,
            0.0,
        ]))
        .translation
        .vector;
    assert!(
        (p - k::nalgebra::Vector3::new(0.745, 0.0, 0.14)).norm() < 1e-9,
        "{p}"
    );
    // Pan +90° then lift +90°: along +y.
    let q = JointTarget([
        std::f64::consts::FRAC_PI_2,
        std::f64::consts::FRAC_PI_2,
        0.0,
        0.0,
        0.0,
        0.0,
    ]);
    let p = r.tcp(&q).translation.vector;
    assert!(
        (p - k::nalgebra::Vector3::new(0.0, 0.745, 0.14)).norm() < 1e-9,
        "{p}"
    );
    // Elbow +90°: upper arm up to z = 0.44, forearm and tool along +x.
    let q = JointTarget([0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let p = r.tcp(&q).translation.vector;
    assert!(
        (p - k::nalgebra::Vector3::new(0.445, 0.0, 0.44)).norm() < 1e-9,
        "{p}"
    );
}

#[test]
fn jacobian_matches_finite_differences() {
    let r = arm();
    let q = JointTarget([0.3, 0.4, 0.9, -0.5, 0.7, 0.2]);
    let (t0, j) = r.tcp_and_jacobian(&q);
    let h = 1e-6;
    for c in 0..DOF {
        let mut qp = q;
        qp.0[c] += h;
        let t1 = r.tcp(&qp);
        let e = ik::pose_error(&t0, &t1) / h;
        for row in 0..6 {
            assert!(
                (e[row] - j[(row, c)]).abs() < 1e-4,
                "J[{row},{c}] {} vs {}",
                j[(row, c)],
                e[row]
            );
        }
    }
}

#[test]
fn ik_round_trip_on_1000_random_reachable_poses() {
    let r = arm();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let opts = IkOptions::default();
    let mut ok = 0;
    let n = 1000;
    for _ in 0..n {
        let mut q = JointTarget::default();
        for i in 0..DOF {
            let l = r.limits()[i];
            q.0[i] = rng.gen_range(l.lower..l.upper);
        }
        let target = r.tcp(&q);
        if let Ok(sol) = r.ik(&target, &r.home(), &opts) {
            let got = r.tcp(&sol.joints);
            let e = ik::pose_error(&got, &target);
            assert!(r.within_limits(&sol.joints, 1e-12));
            if e.fixed_rows::<3>(0).norm() < 1e-3
                && e.fixed_rows::<3>(3).norm() < 0.5f64.to_radians()
            {
                ok += 1;
            }
        }
    }
    assert!(ok as f64 >= 0.99 * n as f64, "converged {ok}/{n}");
}

#[test]
fn ik_says_out_of_reach() {
    let r = arm();
    let target = Isometry3::translation(1.5, 0.0, 0.2);
    match r.ik(&target, &r.home(), &IkOptions::default()) {
        Err(e @ IkError::OutOfReach { .. }) => {
            assert!(e.to_string().contains("beyond the arm's reach"))
        }
        other => panic!("expected OutOfReach, got {other:?}"),
    }
    // Reachable distance, impossible orientation near the base: must fail with NotConverged
    // (the TCP cannot sit inside the base pointing up).
    let target = Isometry3::from_parts(
        k::nalgebra::Translation3::new(0.0, 0.0, 0.02),
        UnitQuaternion::identity(),
    );
    let err = r.ik(&target, &r.home(), &IkOptions::default()).unwrap_err();
    assert!(err.to_string().contains("unreachable"), "{err}");
}

#[test]
fn home_pose_is_collision_free_and_within_limits() {
    let r = arm();
    let world = CollisionWorld {
        table_z: 0.0,
        table_extent: ([-0.4, 1.0], [-0.7, 0.7]),
        obstacles: vec![],
        contact_tolerance: 0.002,
    };
    assert!(r.within_limits(&r.home(), 0.0));
    let c = r.collisions(&r.fk(&r.home(), 0.05), &world, None);
    assert!(c.is_empty(), "{c:?}");
    // Arm folded straight down into the table: collides with the table.
    let q = JointTarget([0.0, 2.0, 1.0, 0.0, 0.0, 0.0]);
    let c = r.collisions(&r.fk(&q, 0.05), &world, None);
    assert!(
        c.iter().any(|c| matches!(c, Collision::Table { .. })),
        "{c:?}"
    );
}

#[test]
fn object_collision_is_found() {
    let r = arm();
    let q = JointTarget([0.0, 1.0, 0.8, 0.0, 0.6, 0.0]);
    let fk = r.fk(&q, 0.05);
    let tcp = Point3::from(fk.world_from_tcp.translation.vector);
    let block = crate::geometry::Shape::new(
        crate::geometry::ShapeKind::Sphere { r: 0.02 },
        Isometry3::translation(tcp.x, tcp.y, tcp.z) * Isometry3::translation(0.0, 0.0, 0.0),
    );
    // Put the sphere where the gripper base is (5 cm behind the TCP along the tool axis).
    let behind = fk.world_from_tcp * Point3::new(0.0, 0.0, -0.07);
    let block = crate::geometry::Shape::new(
        block.kind,
        Isometry3::translation(behind.x, behind.y, behind.z),
    );
    let world = CollisionWorld {
        table_z: -1.0,
        table_extent: ([-0.4, 1.0], [-0.7, 0.7]),
        obstacles: vec![Obstacle::new(0, "ball", vec![block])],
        contact_tolerance: 0.002,
    };
    let c = r.collisions(&fk, &world, None);
    assert!(
        c.iter()
            .any(|c| matches!(c, Collision::Object { name, .. } if name == "ball")),
        "{c:?}"
    );
}

#[test]
fn dual_arm_loads_both_sides() {
    let left = Robot::dual_arm("left").unwrap();
    let right = Robot::dual_arm("right").unwrap();
    let pl = left.tcp(&JointTarget::default()).translation.vector;
    let pr = right.tcp(&JointTarget::default()).translation.vector;
    assert!((pl.y - 0.22).abs() < 1e-9 && (pr.y + 0.22).abs() < 1e-9);
    assert!(matches!(
        Robot::dual_arm("middle"),
        Err(RobotError::MissingLink { .. })
    ));
}

#[test]
fn bad_urdfs_are_clear_errors() {
    // A joint removed: the forearm has no parent.
    let broken = ARM6_URDF.replace(
        "<joint name=\"elbow\" type=\"revolute\">",
        "<joint name=\"elbow_removed\" type=\"revolute\"><!-- -->",
    );
    assert!(
        Robot::from_urdf_str(&broken, "t", "tcp").is_ok(),
        "renaming keeps the tree"
    );
    let start = ARM6_URDF.find("<joint name=\"elbow\"").unwrap();
    let end = start + ARM6_URDF[start..].find("</joint>").unwrap() + "</joint>".len();
    let missing = format!("{}{}", &ARM6_URDF[..start], &ARM6_URDF[end..]);
    let err = Robot::from_urdf_str(&missing, "missing.urdf", "tcp").unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("missing.urdf") && msg.contains("forearm_link"),
        "{msg}"
    );
    let err = Robot::from_urdf_str("<robot", "junk.urdf", "tcp").unwrap_err();
    assert!(err.to_string().contains("junk.urdf"));
    let err = Robot::from_urdf_str(ARM6_URDF, "a.urdf", "wrist2_link").unwrap_err();
    assert!(
        matches!(err, RobotError::WrongDof { found: 5, .. }),
        "{err}"
    );
}

#[test]
fn a_huge_or_nan_collision_primitive_is_an_error_not_a_slow_load() {
    // Found by the `urdf` fuzz target (slow units of 50 s under ASan): a cylinder radius of
    // 5.07 m instead of 0.07 m made the collision model sample 5 m surfaces every 8 mm.
    let from = r#"<cylinder radius="0.07" length="0.08"/>"#;
    assert!(ARM6_URDF.contains(from), "the fixture has the cylinder");
    for to in [
        r#"<cylinder radius="5.07" length="0.08"/>"#,
        r#"<cylinder radius="NaN" length="0.08"/>"#,
        r#"<cylinder radius="0.07" length="-1"/>"#,
    ] {
        let bad = ARM6_URDF.replace(from, to);
        let err = Robot::from_urdf_str(&bad, "big.urdf", "tcp").unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(err, RobotError::BadGeometry { .. }) && msg.contains("big.urdf"),
            "{msg}"
        );
    }
}

#[test]
fn a_joint_whose_lower_limit_is_above_its_upper_is_an_error_not_a_panic() {
    // Found by the `urdf` fuzz target: k panicked ("min must be less than or equal to max")
    // on any joint, even a finger or a fixed one, whose lower limit was above its upper.
    for (from, to) in [
        (
            r#"<limit lower="0.0" upper="0.05" velocity="0.1" effort="40"/>"#,
            r#"<limit lower="5.0" upper="0.05" velocity="0.1" effort="40"/>"#,
        ),
        (
            r#"<limit lower="0.0" upper="0.05" velocity="0.1" effort="40"/>"#,
            r#"<limit lower="NaN" upper="0.05" velocity="0.1" effort="40"/>"#,
        ),
    ] {
        let bad = ARM6_URDF.replacen(from, to, 1);
        assert_ne!(bad, ARM6_URDF);
        let err = Robot::from_urdf_str(&bad, "limits.urdf", "tcp").unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(err, RobotError::BadJoint { .. })
                && msg.contains("limits.urdf")
                && msg.contains("above upper"),
            "{msg}"
        );
    }
}

#[test]
fn a_joint_that_is_its_own_parent_or_a_second_parent_is_an_error() {
    // Found by the `urdf` fuzz target: a joint with the same parent and child link passed the
    // tree checks and k built a node holding itself (a leaked reference cycle).
    let start = ARM6_URDF.find("<joint name=\"elbow\"").unwrap();
    let joint = &ARM6_URDF[start..start + ARM6_URDF[start..].find("</joint>").unwrap() + 8];
    let child = joint.split("<child link=\"").nth(1).unwrap();
    let child = &child[..child.find('"').unwrap()];
    let looped = joint.replacen(
        &format!(
            "<parent link=\"{}",
            joint
                .split("<parent link=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap()
        ),
        &format!("<parent link=\"{child}"),
        1,
    );
    let bad = ARM6_URDF.replacen(joint, &looped, 1);
    let err = Robot::from_urdf_str(&bad, "loop.urdf", "tcp").unwrap_err();
    assert!(err.to_string().contains("loop.urdf"), "{err}");
    let twice = ARM6_URDF.replacen(
        joint,
        &format!(
            "{joint}{}",
            joint.replace("name=\"elbow\"", "name=\"elbow2\"")
        ),
        1,
    );
    let err = Robot::from_urdf_str(&twice, "twice.urdf", "tcp").unwrap_err();
    assert!(err.to_string().contains("second joint"), "{err}");
}

/// The collision model tested the slow way: every sample of each body against every primitive
/// of the other, no spheres. [`Robot::collisions`] must give the same list and depths.
fn collisions_brute_force(
    r: &Robot,
    poses: &LinkPoses,
    world: &CollisionWorld,
    grasped: Option<usize>,
) -> Vec<Collision> {
    let tol = world.contact_tolerance;
    let links = r.links();
    let world_parts = |i: usize| -> Vec<(Shape, Vec<Point3<f64>>)> {
        let pose = &poses.world_from_link[i];
        links[i]
            .parts
            .iter()
            .map(|p| {
                (
                    p.shape.transformed(pose),
                    p.samples.iter().map(|s| pose * s).collect(),
                )
            })
            .collect()
    };
    let depth_between = |a: &[(Shape, Vec<Point3<f64>>)], b: &[(Shape, Vec<Point3<f64>>)]| {
        let into = |pts: &[(Shape, Vec<Point3<f64>>)], shapes: &[(Shape, Vec<Point3<f64>>)]| {
            pts.iter()
                .flat_map(|(_, s)| s.iter())
                .map(|p| {
                    -shapes
                        .iter()
                        .map(|(sh, _)| sh.sdf(p))
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(f64::NEG_INFINITY, f64::max)
        };
        into(a, b).max(into(b, a))
    };
    let mut out = Vec::new();
    let ([x0, x1], [y0, y1]) = world.table_extent;
    for (i, l) in links.iter().enumerate() {
        if !l.moves_with_arm {
            continue;
        }
        let depth = world_parts(i)
            .iter()
            .flat_map(|(_, s)| s.clone())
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
    for ob in &world.obstacles {
        let parts: Vec<_> = ob
            .parts
            .iter()
            .map(|p| (p.shape, p.samples.clone()))
            .collect();
        for (i, l) in links.iter().enumerate() {
            if l.is_finger && grasped == Some(ob.object) {
                continue;
            }
            let depth = depth_between(&world_parts(i), &parts);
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
    for (a, b) in r.self_collision_pairs() {
        let depth = depth_between(&world_parts(a), &world_parts(b));
        if depth > tol.max(0.0) {
            out.push(Collision::SelfCollision {
                link: links[a].name.clone(),
                other: links[b].name.clone(),
                depth,
            });
        }
    }
    out
}

#[test]
fn collisions_equal_the_brute_force_check() {
    let r = arm();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let mut found = [0usize; 3];
    for k in 0..6u64 {
        let scene = crate::scene::Scene::generate(
            &crate::scene::SceneConfig::new(400 + k, &["coke", "hand", "cup", "tissue"]),
            &r,
        )
        .unwrap();
        let world = scene.collision_world();
        let limits = r.limits();
        let grasp = crate::expert::plan(&scene, &r, 0, scene.objects[0].skill)
            .map(|p| p.joints)
            .unwrap_or(r.home());
        for c in 0..30 {
            // Random joints, and joints near the expert's grasp (close to the objects).
            let q = if c % 2 == 0 {
                JointTarget(std::array::from_fn(|j| {
                    rng.gen_range(limits[j].lower..limits[j].upper)
                }))
            } else {
                JointTarget(std::array::from_fn(|j| {
                    grasp.0[j] + rng.gen_range(-0.3..0.3)
                }))
            };
            let poses = r.fk(&q, 0.04);
            for tol in [0.002, -0.01] {
                let w = CollisionWorld {
                    contact_tolerance: tol,
                    ..world.clone()
                };
                for grasped in [None, Some(0)] {
                    // Depths within rounding of the tolerance may fall either way.
                    let clear_of_edge = |c: &Collision| {
                        let (d, t) = match c {
                            Collision::Table { depth, .. } | Collision::Object { depth, .. } => {
                                (*depth, tol)
                            }
                            Collision::SelfCollision { depth, .. } => (*depth, tol.max(0.0)),
                        };
                        (d - t).abs() > 1e-9
                    };
                    let mut fast = r.collisions(&poses, &w, grasped);
                    let mut slow = collisions_brute_force(&r, &poses, &w, grasped);
                    fast.retain(clear_of_edge);
                    slow.retain(clear_of_edge);
                    assert_eq!(fast.len(), slow.len(), "{fast:?}\n{slow:?}");
                    for (a, b) in fast.iter().zip(&slow) {
                        let depth = |c: &Collision| match c {
                            Collision::Table { depth, .. }
                            | Collision::Object { depth, .. }
                            | Collision::SelfCollision { depth, .. } => *depth,
                        };
                        assert!((depth(a) - depth(b)).abs() < 1e-9, "{a:?} {b:?}");
                        assert_eq!(a.to_string(), b.to_string());
                        found[match a {
                            Collision::Table { .. } => 0,
                            Collision::Object { .. } => 1,
                            Collision::SelfCollision { .. } => 2,
                        }] += 1;
                    }
                    let first = r.first_collision(&poses, &w, grasped);
                    if first.as_ref().is_none_or(clear_of_edge) {
                        assert_eq!(
                            first.map(|c| c.to_string()),
                            slow.first().map(|c| c.to_string())
                        );
                    }
                }
            }
        }
    }
    // The configurations exercised every kind of collision.
    assert!(found.iter().all(|&n| n > 0), "{found:?}");
}
