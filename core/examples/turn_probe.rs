//! Tuning aid (not a test): how often GSS's approach turn ([`rgmp::gss::Cues::approach_turn_deg`],
//! from the rendered image and depth) is the turn the scripted expert's route check takes, for
//! side grasps among distractors. Env: OBJ (fanta), N (200), SEED0, HW and LEN (the corridor's
//! half width and length, metres; the defaults of `ShapeParams` when unset), SHOW (print each
//! disagreement with where the neighbours stand).
//!
//! `cargo run --release -p rgmp --example turn_probe`

use rayon::prelude::*;
use rgmp::expert;
use rgmp::gss::Gss;
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig};
use std::collections::BTreeMap;

mod probe;
use probe::env;

fn main() {
    let robot = Robot::default_arm().expect("robot");
    let obj: String = env("OBJ", "fanta".to_string());
    let n: u64 = env("N", 200);
    let seed0: u64 = env("SEED0", 9_300_000);
    let mut gss = Gss::offline();
    gss.shape.corridor_half_width_m = env("HW", gss.shape.corridor_half_width_m);
    gss.shape.corridor_length_m = env("LEN", gss.shape.corridor_length_m);
    let pool = ["cup", "box", "sprite", "fanta", "spray", "hand", "coke"];
    let rows: Vec<(i64, i64, bool)> = (0..n)
        .into_par_iter()
        .filter_map(|k| {
            let mut names = vec![obj.as_str()];
            for d in 0..(k % 3) as usize {
                let c = pool[(k as usize * 3 + d) % pool.len()];
                if c != obj && !rgmp::collect::confusable(c, &obj) && !names.contains(&c) {
                    names.push(c);
                }
            }
            let sc = Scene::generate(&SceneConfig::new(seed0 + k, &names), &robot).ok()?;
            let plan = expert::plan(&sc, &robot, 0, sc.objects[0].skill).ok()?;
            let f = sc.render(&robot, &RenderOptions::default());
            let p = gss.perceive(&f.rgb, &sc.camera, Some(&f.depth)).ok()?;
            let i = p.instance_at(&sc.objects[0].bbox_px, 0.5)?;
            let turn = p.cues[i].approach_turn_deg?;
            let t = sc.objects[0].position();
            if std::env::var("SHOW").is_ok() && plan.yaw_offset_deg != turn {
                let near = probe::neighbours(&sc);
                println!(
                    "seed {} expert {} gss {} at ({:.0}, {:.0}) mm, r {:.0}: {near:?}",
                    sc.seed,
                    plan.yaw_offset_deg,
                    turn,
                    t.x * 1e3,
                    t.y * 1e3,
                    t.x.hypot(t.y) * 1e3
                );
            }
            let near_base = t.x.hypot(t.y) < FAR_M;
            Some((
                plan.yaw_offset_deg.round() as i64,
                turn.round() as i64,
                near_base,
            ))
        })
        .collect();
    let mut pairs: BTreeMap<(i64, i64), usize> = BTreeMap::new();
    for (e, g, _) in &rows {
        *pairs.entry((*e, *g)).or_default() += 1;
    }
    let agree = rows.iter().filter(|(e, g, _)| e == g).count();
    let turned = rows.iter().filter(|(e, _, _)| *e != 0).count();
    let turned_agree = rows.iter().filter(|(e, g, _)| *e != 0 && e == g).count();
    let far: Vec<_> = rows.iter().filter(|r| !r.2).collect();
    let far_agree = far.iter().filter(|(e, g, _)| e == g).count();
    println!("(expert, gss) -> scenes: {pairs:?}");
    println!(
        "{obj}: {agree}/{} agree; expert turned in {turned}, gss the same turn in {turned_agree}",
        rows.len()
    );
    // Beyond the reach where the expert turns with no neighbour in the way (the arm folds),
    // a turn is the neighbours' doing: what the corridor models.
    println!(
        "{obj}: {far_agree}/{} agree with the target {:.0} mm or more from the base",
        far.len(),
        FAR_M * 1e3
    );
}

/// Nearer the base than this, the expert turns 10–20° with no neighbour in the way.
const FAR_M: f64 = 0.38;
