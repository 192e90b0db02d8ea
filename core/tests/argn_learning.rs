//! ARGN learns a side-grasp target from 40 demonstrations in the simulated world.
//!
//! Each demonstration is a scene with the fanta can at a random reachable position (seeded
//! placement, appearance jitter on), rendered by the head camera, labelled with the scripted
//! expert's side-grasp joint target.

use rgmp::argn::{train, ArgnConfig, Augment, Preset, Sample, TrainConfig};
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig};
use rgmp::{expert, Skill};

/// Render size of the demonstrations (ARGN resizes to its input size anyway).
const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;

/// `count` demonstrations of grasping the fanta can from the side, scene seeds from `seed`.
fn demonstrations(robot: &Robot, count: usize, seed: u64) -> Vec<(Scene, Sample)> {
    (0..count as u64)
        .map(|i| {
            let cfg = SceneConfig::new(seed * 10_000 + i, &["fanta"]).with_size(WIDTH, HEIGHT);
            let scene = Scene::generate(&cfg, robot).expect("scene");
            let image = scene.render(robot, &RenderOptions::default()).rgb;
            let target = expert::plan(&scene, robot, 0, Skill::SideGrasp)
                .expect("expert plan")
                .joints;
            let sample = Sample {
                image,
                mask: None,
                target,
            };
            (scene, sample)
        })
        .collect()
}

#[test]
fn argn_tiny_learns_side_grasp_targets_from_40_demonstrations() {
    let robot = Robot::default_arm().unwrap();
    let data: Vec<Sample> = demonstrations(&robot, 40, 2026)
        .into_iter()
        .map(|(_, s)| s)
        .collect();
    let cfg = ArgnConfig::preset(Preset::Tiny);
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
        "validation MSE {val:.4} vs {baseline:.4} for the mean ({} epochs, best {})",
        report.history.len(),
        report.best_epoch
    );
    assert_eq!((report.train_samples, report.val_samples), (32, 8));
    assert!(
        val <= 0.5 * baseline,
        "validation MSE {val} vs mean predictor {baseline}"
    );
    // The kept model is the one that was scored: its predictions are finite joint angles.
    assert!(argn.predict(&data[0].image).unwrap().joints.is_finite());
}

/// The default (`paper`) preset on 40 demonstrations, scored by the execution check (Acc_t)
/// on 100 new scenes. Goal Acc_t >= 0.9 (the paper reports 0.98).
/// Slow (minutes): `cargo test --release -p rgmp --test argn_learning -- --ignored --nocapture`.
#[test]
#[ignore]
fn argn_paper_preset_execution_check_on_100_new_positions() {
    let robot = Robot::default_arm().unwrap();
    let data: Vec<Sample> = demonstrations(&robot, 40, 11)
        .into_iter()
        .map(|(_, s)| s)
        .collect();
    let fresh = demonstrations(&robot, 100, 12);
    let cfg = ArgnConfig::preset(Preset::Paper);
    let tc = TrainConfig {
        epochs: 60,
        batch_size: 8,
        seed: 3,
        progress: false,
        ..Default::default()
    };
    let started = std::time::Instant::now();
    let (argn, report) = train(&cfg, &tc, &data).unwrap();
    let train_seconds = started.elapsed().as_secs_f64();
    let mut passed = 0;
    let mut position_errors = Vec::new();
    for (scene, s) in &fresh {
        let p = argn.predict(&s.image).unwrap().joints;
        let c = rgmp::eval::check(scene, &robot, 0, Skill::SideGrasp, &p);
        position_errors.push(c.position_error_m);
        if c.success {
            passed += 1;
        }
    }
    position_errors.sort_by(f64::total_cmp);
    let acc_t = passed as f64 / fresh.len() as f64;
    eprintln!(
        "paper preset: trained {:.0} s ({} epochs, best {}), val MSE {:.4} (mean {:.4}); \
         100 new scenes: Acc_t {acc_t:.2}, median position error {:.1} mm",
        train_seconds,
        report.history.len(),
        report.best_epoch,
        report.best_val_mse.unwrap(),
        report.mean_baseline_val_mse.unwrap(),
        position_errors[50] * 1e3,
    );
    assert!(acc_t >= 0.9, "Acc_t {acc_t} on 100 new scenes");
}
