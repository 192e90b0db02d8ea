//! Probe: the scripted expert's own target executed in physics on given scenes, beside the
//! approach turn GSS sees there, to tell a policy's miss from a scene the expert misses too.
//!
//! Scenes are `SEED:TARGET,OTHER,…` arguments, or with `EVAL=OBJECT` the evaluation
//! protocol's trials of that object (env `SEED` 3, `INDEX` its place in the protocol's object
//! list, `TRIALS` 20, at most two distractors). `HW` and `LEN` override GSS's corridor.
//!
//! `cargo run -p rgmp --example scene_probe -- 3010020:coke,cup,fanta 3010027:coke,spray`

use rgmp::collect::{distractors_for, Distractors};
use rgmp::eval::protocol::trial_seed;
use rgmp::expert;
use rgmp::gss::Gss;
use rgmp::physics::{self, PhysicsOptions};
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig, OBJECT_NAMES};

mod probe;
use probe::env;

fn main() {
    let robot = Robot::default_arm().expect("robot");
    let opts = PhysicsOptions::default();
    let mut gss = Gss::offline();
    gss.shape.corridor_half_width_m = env("HW", gss.shape.corridor_half_width_m);
    gss.shape.corridor_length_m = env("LEN", gss.shape.corridor_length_m);
    let mut scenes: Vec<(u64, Vec<String>)> = std::env::args()
        .skip(1)
        .map(|arg| {
            let (seed, names) = arg.split_once(':').expect("SEED:NAME,NAME");
            let names = names.split(',').map(str::to_string).collect();
            (seed.parse().expect("seed"), names)
        })
        .collect();
    if let Ok(object) = std::env::var("EVAL") {
        let (seed, index, trials): (u64, usize, usize) =
            (env("SEED", 3), env("INDEX", 0), env("TRIALS", 20));
        let pool = Distractors::Random {
            pool: OBJECT_NAMES.iter().map(|n| n.to_string()).collect(),
            max: 2,
        };
        for trial in 0..trials {
            let s = trial_seed(seed, index, trial);
            let mut names = vec![object.clone()];
            names.extend(distractors_for(&pool, &object, s));
            scenes.push((s, names));
        }
    }
    let (mut agree, mut ok) = (0, 0);
    for (seed, names) in &scenes {
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let sc = Scene::generate(&SceneConfig::new(*seed, &names), &robot).expect("scene");
        let skill = sc.objects[0].grasp.skill;
        let plan = match expert::plan(&sc, &robot, 0, skill) {
            Ok(p) => p,
            Err(e) => {
                println!("{seed} {names:?}: no plan: {e}");
                continue;
            }
        };
        let f = sc.render(&robot, &RenderOptions::default());
        let turn = gss
            .perceive(&f.rgb, &sc.camera, Some(&f.depth))
            .ok()
            .and_then(|p| {
                Some(p.cues[p.instance_at(&sc.objects[0].bbox_px, 0.5)?].approach_turn_deg)
            })
            .flatten();
        agree += usize::from(turn == Some(plan.yaw_offset_deg));
        let run = physics::execute(&sc, &robot, 0, skill, &plan.joints, &opts).expect("run");
        ok += usize::from(run.success);
        let t = sc.objects[0].position();
        let near = probe::neighbours(&sc);
        println!(
            "{seed} {}: expert ok={} turn {:.0}° (GSS {turn:?}) route={:?} r {:.0} mm; neighbours (to robot, left): {}; {}",
            names[0],
            run.success,
            plan.yaw_offset_deg,
            run.route,
            t.xy().coords.norm() * 1e3,
            near.join(", "),
            run.reasons().join("; ")
        );
    }
    println!(
        "{} scenes: the expert lifts {ok}; GSS's turn is the expert's in {agree}",
        scenes.len()
    );
}
