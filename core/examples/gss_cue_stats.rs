//! Tuning aid (not a test): the distribution (2nd/10th/50th/98th percentiles) of the shape
//! cues the posture thresholds in `gss::shape::ShapeParams` read, per catalog object, over
//! rendered scenes — the numbers to look at when changing a threshold.
//!
//! `cargo run --release -p rgmp --example gss_cue_stats -- [SCENES]` (default 300).

use rand::{seq::SliceRandom, Rng, SeedableRng};
use rayon::prelude::*;
use rgmp::gss::{box_iou, Gss};
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig, OBJECT_NAMES};
use std::collections::BTreeMap;
fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p) as usize]
}
fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(300);
    let robot = Robot::default_arm().unwrap();
    let gss = Gss::offline();
    let rows: Vec<(String, Vec<f64>)> = (0..n)
        .into_par_iter()
        .flat_map(|seed| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xA5A5_0000);
            let k = rng.gen_range(2..=4);
            let mut pool = OBJECT_NAMES.to_vec();
            pool.shuffle(&mut rng);
            let Ok(scene) = Scene::generate(&SceneConfig::new(seed, &pool[..k]), &robot) else {
                return vec![];
            };
            let f = scene.render(&robot, &RenderOptions::default());
            let p = gss.perceive(&f.rgb, &scene.camera, None).unwrap();
            let mut out = vec![];
            for o in &scene.objects {
                let best = p
                    .segmentation
                    .instances
                    .iter()
                    .enumerate()
                    .map(|(i, inst)| (i, box_iou(&inst.bbox_px, &o.bbox_px)))
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                let Some((i, iou)) = best else { continue };
                if iou < 0.5 {
                    continue;
                }
                let c = &p.cues[i];
                let e = c.edge_heights_m.unwrap_or([0.0, 0.0]);
                let w = c.width_m.unwrap_or(0.0);
                let far = c.far_height_m.unwrap_or(0.0);
                out.push((
                    o.name.clone(),
                    vec![
                        far * 1000.0,
                        e[0].min(e[1]) * 1000.0,
                        e[0].max(e[1]) * 1000.0,
                        c.shading_variation,
                        w * 1000.0,
                        far / w.max(1e-3),
                        e[0].min(e[1]) / w.max(1e-3),
                        c.aspect_ratio,
                        c.circularity,
                        c.solidity,
                        if c.occluded { 1.0 } else { 0.0 },
                    ],
                ));
            }
            out
        })
        .collect();
    let names = [
        "far", "edge_min", "edge_max", "shading", "width", "far/w", "emin/w", "aspect", "circ",
        "solid", "occl",
    ];
    let mut by: BTreeMap<String, Vec<Vec<f64>>> = BTreeMap::new();
    for (k, v) in rows {
        by.entry(k).or_default().push(v);
    }
    for (k, vs) in &by {
        print!("{k:>14} n={:<4}", vs.len());
        for (j, nm) in names.iter().enumerate() {
            let mut col: Vec<f64> = vs.iter().map(|v| v[j]).collect();
            print!(
                " {nm} {:.2}/{:.2}/{:.2}/{:.2}",
                pct(&mut col, 0.02),
                pct(&mut col, 0.1),
                pct(&mut col, 0.5),
                pct(&mut col, 0.98)
            );
        }
        println!();
    }
}
