//! ARGN learns a side-grasp target from 40 demonstrations in the simulated world.
//!
//! Each demonstration is a scene with the fanta can at a random reachable position (seeded
//! placement, appearance jitter on), rendered by the head camera, labelled with the scripted
//! expert's side-grasp joint target. The target mask, where a check uses one, is GSS's (the
//! offline grounder and segmenter with depth, told the nominal camera calibration), exactly
//! what the pipeline gives the network; the scores are physics executions (Acc_t).

use rgmp::argn::{train, ArgnConfig, Augment, Head, Preset, Sample, TrainConfig};
use rgmp::collect::instruction_for;
use rgmp::gss::Gss;
use rgmp::physics::{self, PhysicsOptions};
use rgmp::robot::Robot;
use rgmp::scene::{Camera, Jitter, RenderOptions, Scene, SceneConfig};
use rgmp::skills::{train_skill, SkillTraining};
use rgmp::{expert, Skill};

/// Render size of the demonstrations (ARGN resizes to its input size anyway).
const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;

/// `count` demonstrations of grasping the fanta can from the side, scene seeds from `seed`,
/// with the given appearance jitter; with `mask`, each carries the can's mask as GSS finds it
/// for "pick up the fanta" (with depth and the nominal camera).
fn demonstrations(
    robot: &Robot,
    count: usize,
    seed: u64,
    mask: bool,
    jitter: Jitter,
) -> Vec<(Scene, Sample)> {
    (0..count as u64)
        .map(|i| {
            let mut cfg = SceneConfig::new(seed * 10_000 + i, &["fanta"]).with_size(WIDTH, HEIGHT);
            cfg.jitter = jitter;
            let scene = Scene::generate(&cfg, robot).expect("scene");
            let frame = scene.render(robot, &RenderOptions::default());
            let mask = mask.then(|| {
                Gss::offline()
                    .select_with_depth(
                        &instruction_for("fanta"),
                        &frame.rgb,
                        &Camera::head(WIDTH, HEIGHT),
                        Some(&frame.depth),
                    )
                    .expect("GSS finds the fanta can")
                    .mask
                    .to_image()
            });
            let image = frame.rgb;
            let target = expert::plan(&scene, robot, 0, Skill::SideGrasp)
                .expect("expert plan")
                .joints;
            let sample = Sample {
                image,
                mask,
                geometry: None,
                target,
            };
            (scene, sample)
        })
        .collect()
}

fn tiny_learns_side_grasp_targets(head: Head) {
    let robot = Robot::default_arm().unwrap();
    let data: Vec<Sample> = demonstrations(&robot, 40, 2026, false, Jitter::ALL)
        .into_iter()
        .map(|(_, s)| s)
        .collect();
    let mut cfg = ArgnConfig::preset(Preset::Tiny);
    cfg.head = head;
    let tc = TrainConfig {
        epochs: 40,
        batch_size: 8,
        learning_rate: 2e-3,
        warmup_epochs: 2,
        patience: 12,
        val_fraction: 0.2,
        seed: 7,
        augment: Augment::default(),
        progress: false,
        ..Default::default()
    };
    let (argn, report) = train(&cfg, &tc, &data).unwrap();
    let val = report.best_val_mse.unwrap();
    let baseline = report.mean_baseline_val_mse.unwrap();
    eprintln!(
        "{head} head: validation MSE {val:.4} vs {baseline:.4} for the mean ({} epochs, best {}, \
         readout {:?})",
        report.history.len(),
        report.best_epoch,
        report.readout,
    );
    assert_eq!((report.train_samples, report.val_samples), (32, 8));
    assert!(
        val <= 0.5 * baseline,
        "{head} head: validation MSE {val} vs mean predictor {baseline}"
    );
    // The kept model is the one that was scored: its predictions are finite joint angles.
    assert!(argn.predict(&data[0].image).unwrap().joints.is_finite());
}

#[test]
fn argn_tiny_learns_side_grasp_targets_from_40_demonstrations() {
    tiny_learns_side_grasp_targets(Head::Spatial);
}

#[test]
fn argn_tiny_keypoint_head_learns_side_grasp_targets_from_40_demonstrations() {
    tiny_learns_side_grasp_targets(Head::Keypoints);
}

/// The `paper` preset with the keypoint head (what `rgmp train` uses) on 40 demonstrations,
/// scored by physics execution (Acc_t) on 100 new scenes; fails below `floor`. `mask` adds
/// the target-mask channel. **The network alone**: trained as a skill is (`train_skill`: the
/// tool pose regressed, IK for the joints) but without GSS's measured geometry in the readout
/// or its anchored label frame, and without the camera correction; so it shows what ARGN
/// reads from the image by itself and, with `mask`, what its keypoint head's readout adds
/// from the mask's centroid features. (Regressing the expert's joints directly, as before
/// 2026-12-22, scored 0.05 with the mask and a fixed camera: most of its error was one wrist
/// joint's, whose angle the expert's pitched and turned grasps spread widely.) What any
/// regressor from the can's position can reach on these scenes: `cargo run --release -p rgmp
/// --no-default-features --example argn_ceiling`.
///
/// Slow (minutes each): `cargo test --release -p rgmp --no-default-features --test
/// argn_learning -- --ignored --nocapture --test-threads 1`.
fn paper_preset_execution_check(mask: bool, jitter: Jitter, floor: f64) {
    let robot = Robot::default_arm().unwrap();
    let data: Vec<Sample> = demonstrations(&robot, 40, 11, mask, jitter)
        .into_iter()
        .map(|(_, s)| s)
        .collect();
    let fresh = demonstrations(&robot, 100, 12, mask, jitter);
    let mut cfg = ArgnConfig::preset(Preset::Paper);
    cfg.head = Head::Keypoints;
    cfg.target_channel = mask;
    // A shaken camera: teach the network that a shifted view is the same world (±1.5 px at
    // 128² is about the ±0.6° of the shake).
    let view_shift_px = if jitter.camera_shake { 1.5 } else { 0.0 };
    let tc = TrainConfig {
        epochs: 60,
        batch_size: 8,
        seed: 3,
        progress: false,
        augment: Augment {
            view_shift_px,
            ..Augment::default()
        },
        ..Default::default()
    };
    let training = SkillTraining {
        argn: cfg,
        train: tc,
        geometry: false,
        anchored: false,
        stabilize: None,
        ..SkillTraining::default()
    };
    let started = std::time::Instant::now();
    let model = train_skill(&robot, Skill::SideGrasp, &data, &[], &[], &training).unwrap();
    let train_seconds = started.elapsed().as_secs_f64();
    let mut passed = 0;
    let mut position_errors = Vec::new();
    for (scene, s) in &fresh {
        let p = model
            .predict(&robot, &s.image, s.mask.as_ref(), None, Default::default())
            .unwrap()
            .joints;
        let c = rgmp::eval::explain(scene, &robot, 0, Skill::SideGrasp, &p);
        position_errors.push(c.position_error_m);
        let run = physics::execute(
            scene,
            &robot,
            0,
            Skill::SideGrasp,
            &p,
            &PhysicsOptions::default(),
        )
        .unwrap();
        if run.success {
            passed += 1;
        }
    }
    position_errors.sort_by(f64::total_cmp);
    let acc_t = passed as f64 / fresh.len() as f64;
    eprintln!(
        "paper preset, keypoint head, mask {mask}, camera shake {}: trained {:.0} s ({} epochs, best {}), val MSE \
         {:.4} (mean {:.4}, readout {:?}); 100 new scenes: Acc_t {acc_t:.2}, median position \
         error {:.1} mm",
        jitter.camera_shake,
        train_seconds,
        model.meta.epochs,
        model.meta.best_epoch,
        model.meta.val_mse.unwrap(),
        model.meta.mean_baseline_val_mse.unwrap(),
        model.meta.readout,
        position_errors[50] * 1e3,
    );
    assert!(
        acc_t >= floor,
        "Acc_t {acc_t} on 100 new scenes (floor {floor})"
    );
}

/// The camera of the paper's setting: fixed (light and colour jitter stay on).
const FIXED_CAMERA: Jitter = Jitter {
    camera_shake: false,
    ..Jitter::ALL
};

/// The goal: Acc_t >= 0.9 (the paper reports 0.98) with the target mask as a fourth channel (as
/// `rgmp demo` trains) and a fixed camera, as in the paper's setting. Measured 1.00
/// (2026-12-22 and 2026-12-24, median position error 1.3 mm; the readout's x and y lean on
/// the mask's centroid features: the network's share of them is under 0.1 %).
#[test]
#[ignore]
fn argn_paper_preset_with_target_mask_fixed_camera_execution_check_on_100_new_positions() {
    paper_preset_execution_check(true, FIXED_CAMERA, 0.9);
}

/// The floors below are regression guards a little under what the network reaches now, not
/// goals. With a camera shaken by ±0.6° and ±5 mm per scene, a regressor from where the target is
/// in the image tops out near 0.81 (`argn_ceiling`); going past it needs fixed landmarks in view.
/// Measured 0.85 (2026-12-22, median position error 11.9 mm; 0.83 with joint labels before)
/// and 0.89 (2026-12-24, 11.8 mm).
#[test]
#[ignore]
fn argn_paper_preset_with_target_mask_execution_check_on_100_new_positions() {
    paper_preset_execution_check(true, Jitter::ALL, 0.8);
}

/// RGB only, fixed camera: the network must find the can itself, and every output is the
/// network's. Measured 0.74 (2026-12-22, median position error 12.8 mm; 0.46 with joint labels
/// before) and 0.93 (2026-12-24, 7.8 mm: the same code trained with another rounding order).
#[test]
#[ignore]
fn argn_paper_preset_fixed_camera_execution_check_on_100_new_positions() {
    paper_preset_execution_check(false, FIXED_CAMERA, 0.65);
}

/// RGB only, shaken camera. Measured 0.64 (2026-12-22, median position error 17.5 mm; 0.37
/// with joint labels before) and 0.70 (2026-12-24, 15.1 mm).
#[test]
#[ignore]
fn argn_paper_preset_execution_check_on_100_new_positions() {
    paper_preset_execution_check(false, Jitter::ALL, 0.55);
}
