//! ARGN learns a side-grasp target from 40 demonstrations (tiny preset, CI-sized).
//!
//! The demonstrations come from [`demonstrations`]. Until `rgmp::scene` and `rgmp::expert` land
//! on this branch, it is a synthetic stand-in: a textured table with an orange can seen from
//! above-front at a random position, labelled by a smooth nonlinear map of the can position
//! into six joint angles (what an IK expert produces: continuous in the target position).
//! Swapping in the simulated world only changes that one function:
//!
//! ```text
//! let scene = Scene::generate(&SceneConfig::new(seed, &["fanta"]), &robot)?;
//! let image = scene.render(&robot, &RenderOptions::default()).rgb;      // 640×480
//! let target = rgmp::expert::plan(&scene, &robot, 0, Skill::SideGrasp)?.joints;
//! ```

use image::{Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rgmp::argn::{train, ArgnConfig, Augment, Preset, Sample, TrainConfig};
use rgmp::JointTarget;

/// `count` demonstrations of grasping the fanta can from the side, from `seed`.
fn demonstrations(count: usize, seed: u64) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let u: f64 = rng.gen_range(-1.0..1.0); // lateral position of the can
            let v: f64 = rng.gen_range(-1.0..1.0); // depth position of the can
            Sample {
                image: render(u, v, &mut rng),
                mask: None,
                target: side_grasp_joints(u, v),
            }
        })
        .collect()
}

/// A 320×240 view: wood-like striped table with noise, an orange disc (the can's top and body
/// seen obliquely) whose image position and size follow the can position.
fn render(u: f64, v: f64, rng: &mut ChaCha8Rng) -> RgbImage {
    let (w, h) = (320u32, 240u32);
    let cx = 160.0 + 110.0 * u;
    let cy = 150.0 + 60.0 * v;
    let r = 22.0 + 6.0 * v; // nearer (v > 0) = larger
    let phase: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
    RgbImage::from_fn(w, h, |x, y| {
        let (xf, yf) = (x as f64, y as f64);
        let d = ((xf - cx).powi(2) + (yf - cy).powi(2)).sqrt();
        let n: f64 = rng.gen_range(-12.0..12.0);
        if d < r {
            let shade = 1.0 - 0.25 * (xf - cx + r) / (2.0 * r);
            Rgb([
                (240.0 * shade + n).clamp(0.0, 255.0) as u8,
                (120.0 * shade + n).clamp(0.0, 255.0) as u8,
                (20.0 + n).clamp(0.0, 255.0) as u8,
            ])
        } else {
            let stripe = 0.5 + 0.5 * (0.09 * xf + 0.02 * yf + phase).sin();
            Rgb([
                (120.0 + 40.0 * stripe + n).clamp(0.0, 255.0) as u8,
                (95.0 + 30.0 * stripe + n).clamp(0.0, 255.0) as u8,
                (70.0 + 20.0 * stripe + n).clamp(0.0, 255.0) as u8,
            ])
        }
    })
}

/// A smooth nonlinear map from can position to six joint angles (radians).
fn side_grasp_joints(u: f64, v: f64) -> JointTarget {
    JointTarget([
        0.9 * (0.8 * u).atan(),
        -0.4 + 0.35 * v + 0.1 * u * u,
        0.8 - 0.5 * v + 0.15 * (1.5 * u).sin(),
        0.2 * u * v,
        1.2 - 0.3 * v - 0.1 * u * u,
        -0.6 * u + 0.1 * v,
    ])
}

#[test]
fn argn_tiny_learns_side_grasp_targets_from_40_demonstrations() {
    let data = demonstrations(40, 2026);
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

/// The default (`paper`) preset on 40 demonstrations, scored on 100 new positions: the share of
/// positions whose six predicted joints are all within 0.1 rad of the expert's, a stand-in for
/// the execution check (Acc_t) until the simulated world and its checker land on this branch.
/// Slow (minutes): `cargo test --release -p rgmp --test argn_learning -- --ignored --nocapture`.
#[test]
#[ignore]
fn argn_paper_preset_on_100_new_positions() {
    let data = demonstrations(40, 11);
    let fresh = demonstrations(100, 12);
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
    let norm = argn.normalization().clone();
    let (mut hits, mut se, mut se_mean) = (0, 0.0, 0.0);
    for s in &fresh {
        let p = argn.predict(&s.image).unwrap().joints;
        if p.max_abs_diff(&s.target) <= 0.1 {
            hits += 1;
        }
        let (z, zt) = (norm.standardize(&p), norm.standardize(&s.target));
        se += z.iter().zip(&zt).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
        se_mean += zt.iter().map(|b| b * b).sum::<f64>();
    }
    let accuracy = hits as f64 / fresh.len() as f64;
    eprintln!(
        "paper preset: trained {:.0} s ({} epochs, best {}), val MSE {:.4} (mean {:.4}); \
         100 new positions: MSE {:.4} vs {:.4} for the mean, within 0.1 rad: {accuracy:.2}",
        train_seconds,
        report.history.len(),
        report.best_epoch,
        report.best_val_mse.unwrap(),
        report.mean_baseline_val_mse.unwrap(),
        se / 600.0,
        se_mean / 600.0,
    );
    assert!(
        se <= 0.25 * se_mean,
        "new positions: MSE {} vs mean {}",
        se / 600.0,
        se_mean / 600.0
    );
}
