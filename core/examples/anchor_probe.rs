//! Tuning aid (not a test): where the scripted expert's side-grasp tool stands from GSS's grasp
//! anchor ([`rgmp::gss::Cues::grasp_anchor_world`]), in the approach frame an anchored tool
//! label uses (along the turned approach, across it, up; mm), per object. A label space that
//! carries over between shapes has nearly the same numbers for every object. Beside them, how
//! often GSS's approach pitch ([`rgmp::gss::Cues::approach_pitch_deg`]) is the expert's tool
//! pitch, within 2°. Env: OBJS
//! (fanta,coke,spray,hand), N (60 scenes each), SEED0.
//!
//! `cargo run --release -p rgmp --example anchor_probe`

use rayon::prelude::*;
use rgmp::expert;
use rgmp::gss::Gss;
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig};

mod probe;
use probe::env;

fn main() {
    let robot = Robot::default_arm().expect("robot");
    let objs: String = env("OBJS", "fanta,coke,spray,hand".to_string());
    let n: u64 = env("N", 60);
    let seed0: u64 = env("SEED0", 9_400_000);
    let gss = Gss::offline();
    let pool = ["cup", "box", "tissue", "squashed_coke"];
    for obj in objs.split(',') {
        let rows: Vec<[f64; 4]> = (0..n)
            .into_par_iter()
            .filter_map(|k| {
                let mut names = vec![obj];
                names.extend(pool.iter().skip(k as usize % 4).take((k % 3) as usize));
                let sc = Scene::generate(&SceneConfig::new(seed0 + k, &names), &robot).ok()?;
                let plan = expert::plan(&sc, &robot, 0, sc.objects[0].skill).ok()?;
                let f = sc.render(&robot, &RenderOptions::default());
                let p = gss.perceive(&f.rgb, &sc.camera, Some(&f.depth)).ok()?;
                let i = p.instance_at(&sc.objects[0].bbox_px, 0.5)?;
                let c = &p.cues[i];
                let a = c.grasp_anchor_world?;
                let yaw = a[1].atan2(a[0]) + c.approach_turn_deg?.to_radians();
                let tcp = robot.tcp(&plan.joints);
                let t = tcp.translation.vector;
                let expert_pitch = (-(tcp.rotation * k::nalgebra::Vector3::z()).z)
                    .clamp(-1.0, 1.0)
                    .asin()
                    .to_degrees();
                let same_pitch = (c.approach_pitch_deg? - expert_pitch).abs() < 2.0;
                let d = [t.x - a[0], t.y - a[1], t.z - a[2]];
                let (s, co) = yaw.sin_cos();
                if std::env::var("SHOW").is_ok() {
                    let o = sc.objects[0].position();
                    let oy = sc.objects[0].world_from_object.rotation.euler_angles().2;
                    println!(
                        "{obj} seed {}: yaw {:.0}° object yaw {:.0}° turn {:?} along {:.1}",
                        sc.seed,
                        o.y.atan2(o.x).to_degrees(),
                        oy.to_degrees(),
                        c.approach_turn_deg,
                        (co * d[0] + s * d[1]) * 1e3
                    );
                }
                Some([
                    (co * d[0] + s * d[1]) * 1e3,
                    (-s * d[0] + co * d[1]) * 1e3,
                    d[2] * 1e3,
                    f64::from(u8::from(same_pitch)),
                ])
            })
            .collect();
        let m = rows.len().max(1) as f64;
        let mean: [f64; 4] = std::array::from_fn(|j| rows.iter().map(|r| r[j]).sum::<f64>() / m);
        let sd: [f64; 3] = std::array::from_fn(|j| {
            (rows.iter().map(|r| (r[j] - mean[j]).powi(2)).sum::<f64>() / m).sqrt()
        });
        println!(
            "{obj:>14} ({} scenes): along {:6.1} ± {:4.1}, across {:6.1} ± {:4.1}, up {:6.1} ± {:4.1} mm; \
             the expert's pitch in {:.0} %",
            rows.len(),
            mean[0],
            sd[0],
            mean[1],
            sd[1],
            mean[2],
            sd[2],
            mean[3] * 100.0
        );
    }
}
