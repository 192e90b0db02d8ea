//! The simulated world end to end: placement, rendering, ground truth, expert and execution check.

use k::nalgebra::{Isometry3, Translation3, Vector3};
use rgmp::eval;
use rgmp::expert;
use rgmp::robot::{IkOptions, Robot};
use rgmp::scene::{RenderOptions, Scene, SceneConfig, SceneError, OBJECT_NAMES, ROBOT_ID};
use rgmp::JointTarget;
use rgmp::Skill;

fn robot() -> Robot {
    Robot::default_arm().unwrap()
}

fn png_bytes(img: &image::RgbImage) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

#[test]
fn same_seed_same_bytes_different_seed_different_image() {
    let r = robot();
    let objs = ["fanta", "tissue", "spray"];
    let a = Scene::generate(&SceneConfig::new(21, &objs), &r).unwrap();
    let b = Scene::generate(&SceneConfig::new(21, &objs), &r).unwrap();
    let c = Scene::generate(&SceneConfig::new(22, &objs), &r).unwrap();
    let fa = a.render(&r, &RenderOptions::default());
    let fb = b.render(&r, &RenderOptions::default());
    let fc = c.render(&r, &RenderOptions::default());
    assert_eq!(png_bytes(&fa.rgb), png_bytes(&fb.rgb));
    assert_eq!(fa.ids, fb.ids);
    assert_eq!(fa.depth, fb.depth);
    assert_ne!(fa.rgb.as_raw(), fc.rgb.as_raw());
    // Rendering does not depend on the thread count.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let single = pool.install(|| a.render(&r, &RenderOptions::default()));
    assert_eq!(single.rgb.as_raw(), fa.rgb.as_raw());
}

/// The teleop recorder's layered render (the arm-free layer once, then only the tiles the arm
/// reaches) gives the same frame as a full render, wherever the arm is and whatever is hidden.
#[test]
fn layered_render_is_identical_to_the_full_render() {
    use rgmp::scene::render::Background;
    use std::sync::Arc;
    let r = robot();
    let scene = Arc::new(
        Scene::generate(&SceneConfig::new(31, &["fanta", "tissue", "spray"]), &r).unwrap(),
    );
    let home = r.home();
    let mut poses = vec![(home, 0.06)];
    for k in 1..4 {
        let mut q = home;
        q.0[0] += 0.25 * k as f64;
        q.0[1] -= 0.1 * k as f64;
        q.0[4] += 0.2;
        poses.push((q, 0.01 * k as f64));
    }
    for hidden in [vec![], vec![1]] {
        let bg = Background::new(Arc::clone(&scene), &r, hidden.clone());
        for (q, opening) in &poses {
            let fast = bg.render(&r, *q, *opening);
            let full = scene.render(
                &r,
                &RenderOptions {
                    joints: Some(*q),
                    gripper_opening: *opening,
                    hidden: hidden.clone(),
                    ..RenderOptions::default()
                },
            );
            assert!(
                fast.rgb == full.rgb,
                "rgb differs at {q:?}, hidden {hidden:?}"
            );
            assert_eq!(fast.ids, full.ids);
            assert!(fast
                .depth
                .iter()
                .zip(&full.depth)
                .all(|(a, b)| a == b || (a.is_infinite() && b.is_infinite())));
        }
    }
}

#[test]
fn jitter_changes_appearance_not_placement() {
    let r = robot();
    let exact = Scene::generate(&SceneConfig::new(4, &["coke", "cup"]).exact(), &r).unwrap();
    let jit = Scene::generate(&SceneConfig::new(4, &["coke", "cup"]), &r).unwrap();
    for (a, b) in exact.objects.iter().zip(&jit.objects) {
        assert_eq!(a.position(), b.position());
    }
    let fa = exact.render(&r, &RenderOptions::default());
    let fb = jit.render(&r, &RenderOptions::default());
    assert_ne!(fa.rgb.as_raw(), fb.rgb.as_raw());
}

#[test]
fn bbox_matches_instance_pixels_within_2px() {
    let r = robot();
    let mut checked = 0;
    for seed in 0..12u64 {
        let names: Vec<&str> = (0..3)
            .map(|k| OBJECT_NAMES[((seed as usize) * 3 + k) % OBJECT_NAMES.len()])
            .collect();
        let scene = Scene::generate(
            &SceneConfig::new(seed, &names)
                .with_size(320 + 40 * seed as u32, 240 + 30 * seed as u32),
            &r,
        )
        .unwrap();
        for i in 0..scene.objects.len() {
            // Render the object alone (no arm, no other objects) so nothing occludes it.
            let opts = RenderOptions {
                draw_robot: false,
                hidden: (0..scene.objects.len()).filter(|&j| j != i).collect(),
                ..RenderOptions::default()
            };
            let frame = scene.render(&r, &opts);
            let (px, _) = frame.id_box(i as u16 + 1).expect("object visible");
            let bb = scene.objects[i].bbox_px;
            for k in 0..4 {
                assert!(
                    (px[k] - bb[k]).abs() <= 2.0,
                    "seed {seed} {}: pixels {px:?} vs bbox {bb:?}",
                    scene.objects[i].name
                );
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 36);
}

#[test]
fn depth_is_camera_z_of_the_table() {
    let r = robot();
    let scene = Scene::generate(&SceneConfig::new(1, &["fanta"]).exact(), &r).unwrap();
    let frame = scene.render(
        &r,
        &RenderOptions {
            draw_robot: false,
            ..Default::default()
        },
    );
    // A table pixel: back-project, intersect z = 0 and compare the camera depth.
    let (u, v) = (40u32, 60u32);
    assert_eq!(frame.id_at(u, v), 0);
    let p = scene
        .camera
        .unproject_to_plane(u as f64 + 0.5, v as f64 + 0.5, 0.0)
        .unwrap();
    let want = scene.camera.depth_of(&p);
    assert!(
        (frame.depth_at(u, v) as f64 - want).abs() < 1e-4,
        "{} vs {want}",
        frame.depth_at(u, v)
    );
}

#[test]
fn expert_targets_pass_moved_targets_fail() {
    let r = robot();
    let targets = [
        "fanta",
        "sprite",
        "coke",
        "squashed_coke",
        "tissue",
        "spray",
        "hand",
    ];
    let distractors = ["cup", "box", "coke", "tissue", "fanta"];
    let n = std::env::var("RGMP_SCENES_PER_OBJECT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200u64);
    for (ti, target) in targets.iter().enumerate() {
        let mut moved_failed = 0;
        for k in 0..n {
            let seed = 1000 * ti as u64 + k;
            let mut names = vec![*target];
            for d in 0..(k % 3) as usize {
                names.push(distractors[(k as usize + d) % distractors.len()]);
            }
            let scene = Scene::generate(&SceneConfig::new(seed, &names), &r).unwrap();
            let skill = scene.objects[0].skill;
            // The grasp pose alone: routes are physics' concern (`tests/physics.rs`).
            let plan = expert::plan_pose(&scene, &r, 0, skill).unwrap();
            let chk = eval::explain(&scene, &r, 0, skill, &plan.joints);
            assert!(chk.looks_right, "{target} seed {seed}: {:?}", chk.reasons);
            // 5 cm away in a horizontal direction: must fail.
            let dir = Vector3::new((seed as f64).cos(), (seed as f64).sin(), 0.0);
            let moved = Isometry3::from_parts(
                Translation3::from(plan.world_from_tcp.translation.vector + dir * 0.05),
                plan.world_from_tcp.rotation,
            );
            if let Ok(sol) = r.ik(&moved, &plan.joints, &IkOptions::default()) {
                let chk = eval::explain(&scene, &r, 0, skill, &sol.joints);
                assert!(
                    !chk.looks_right,
                    "{target} seed {seed}: moved target passed"
                );
                assert!(
                    chk.reasons.iter().any(|s| s.starts_with("position")),
                    "{:?}",
                    chk.reasons
                );
                moved_failed += 1;
            }
        }
        assert!(
            moved_failed as f64 >= 0.9 * n as f64,
            "{target}: only {moved_failed} moved targets solvable"
        );
    }
}

#[test]
fn target_inside_another_object_is_a_collision() {
    let r = robot();
    let scene = Scene::generate(&SceneConfig::new(8, &["fanta", "coke"]), &r).unwrap();
    // The coke grasp pushed 4 cm further along the approach: the gripper is inside the can.
    let plan = expert::plan(&scene, &r, 1, Skill::SideGrasp).unwrap();
    let approach = plan.world_from_tcp.rotation * Vector3::z();
    let inside = Isometry3::from_parts(
        Translation3::from(plan.world_from_tcp.translation.vector + approach * 0.04),
        plan.world_from_tcp.rotation,
    );
    let sol = r.ik(&inside, &plan.joints, &IkOptions::default()).unwrap();
    let chk = eval::explain(&scene, &r, 0, Skill::SideGrasp, &sol.joints);
    assert!(!chk.looks_right);
    assert!(
        chk.reasons
            .iter()
            .any(|s| s.starts_with("collision") && s.contains("coke")),
        "{:?}",
        chk.reasons
    );
}

#[test]
fn wrong_skill_and_limits_are_reported() {
    let r = robot();
    let scene = Scene::generate(&SceneConfig::new(2, &["tissue"]), &r).unwrap();
    let plan = expert::plan(&scene, &r, 0, Skill::TopPinch).unwrap();
    let chk = eval::explain(&scene, &r, 0, Skill::SideGrasp, &plan.joints);
    assert!(!chk.looks_right && chk.reasons.iter().any(|s| s.starts_with("wrong skill")));
    let mut q = plan.joints;
    q.0[2] = 3.0; // elbow beyond 150°
    let chk = eval::explain(&scene, &r, 0, Skill::TopPinch, &q);
    assert!(
        chk.limit_violations.iter().any(|s| s.contains("elbow")),
        "{:?}",
        chk.limit_violations
    );
    let mut q = plan.joints;
    q.0[0] = f64::NAN;
    assert!(!eval::explain(&scene, &r, 0, Skill::TopPinch, &q).looks_right);
}

#[test]
fn bad_requests_are_clear_errors() {
    let r = robot();
    match Scene::generate(&SceneConfig::new(1, &["fanta", "pepsi"]), &r) {
        Err(e @ SceneError::UnknownObject { .. }) => assert!(e.to_string().contains("pepsi")),
        other => panic!("{other:?}"),
    }
    let many = ["hand"; 9];
    let mut cfg = SceneConfig::new(1, &many);
    cfg.max_attempts = 5;
    match Scene::generate(&cfg, &r) {
        Err(e @ SceneError::Impossible { .. }) => assert!(e.to_string().contains("cannot place")),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        Scene::generate(&SceneConfig::new(1, &[]), &r),
        Err(SceneError::Empty)
    ));
    assert!(matches!(
        Scene::generate(&SceneConfig::new(1, &["fanta"]).with_size(4, 4), &r),
        Err(SceneError::BadSize { .. })
    ));
}

/// How many of the objects' pixels (all objects together) the arm at `joints` hides (`None`:
/// home).
fn pixels_hidden_by_the_arm(r: &Robot, scene: &Scene, joints: Option<JointTarget>) -> usize {
    let bare = scene.render(
        r,
        &RenderOptions {
            draw_robot: false,
            ..RenderOptions::default()
        },
    );
    let with_arm = scene.render(
        r,
        &RenderOptions {
            joints,
            ..RenderOptions::default()
        },
    );
    bare.ids
        .iter()
        .zip(&with_arm.ids)
        .filter(|&(&a, &b)| a != 0 && a != ROBOT_ID && b == ROBOT_ID)
        .count()
}

#[test]
fn the_arm_at_home_hides_no_object() {
    let r = robot();
    // Targets close to the base, at every bearing: the first object of each scene, with two
    // neighbours, over every catalog object.
    let scenes: Vec<Scene> = (0..36u64)
        .map(|k| {
            let names: Vec<&str> = (0..3)
                .map(|j| OBJECT_NAMES[(k as usize + 4 * j) % OBJECT_NAMES.len()])
                .collect();
            Scene::generate(&SceneConfig::new(7_700 + k, &names), &r).unwrap()
        })
        .collect();
    for (k, s) in scenes.iter().enumerate() {
        let hidden = pixels_hidden_by_the_arm(&r, s, None);
        assert_eq!(
            hidden, 0,
            "scene {k}: the arm at home hides {hidden} object pixels"
        );
    }
    // The check sees occlusion: the earlier home pose (shoulder −0.55 rad, the tool straight
    // down 12 cm in front of the base) hid objects near the base.
    let earlier = JointTarget([0.0, -0.55, 2.3, 0.0, 1.39, 0.0]);
    let hidden: usize = scenes
        .iter()
        .map(|s| pixels_hidden_by_the_arm(&r, s, Some(earlier)))
        .sum();
    assert!(hidden > 500, "the earlier pose hid only {hidden} pixels");
}
