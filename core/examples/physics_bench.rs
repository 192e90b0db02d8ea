//! Physics cost per trial: `rgmp::physics::execute` of the scripted expert's target, 100
//! trials over the six evaluated objects with 0–2 distractors; prints the median and the worst
//! CPU time per trial (one thread), and the median of the route planning inside it (timed on
//! its own, by a second call).
//!
//! `cargo run -p rgmp --example physics_bench`

use rgmp::expert;
use rgmp::motion;
use rgmp::physics::{self, PhysicsOptions};
use rgmp::robot::Robot;
use rgmp::scene::{Scene, SceneConfig};
use std::time::Instant;

fn main() {
    let robot = Robot::default_arm().expect("robot");
    let objects = ["fanta", "coke", "spray", "hand", "squashed_coke", "tissue"];
    let distractors = ["cup", "box", "sprite"];
    let opts = PhysicsOptions::default();
    let mut ms = Vec::new();
    let mut route_ms = Vec::new();
    let mut steps = 0;
    let mut ok = 0;
    for k in 0..100u64 {
        let target = objects[k as usize % objects.len()];
        let mut names = vec![target];
        names.extend(distractors.iter().take((k % 3) as usize));
        let scene = Scene::generate(&SceneConfig::new(9_000 + k, &names), &robot).expect("scene");
        let skill = scene.objects[0].skill;
        let plan = expert::plan(&scene, &robot, 0, skill).expect("plan");
        let opening = rgmp::pipeline::skill_opening(&robot, skill);
        let world = scene.collision_world();
        let t = Instant::now();
        let _ = motion::plan_route(
            &robot,
            &world,
            0,
            &plan.joints,
            opening,
            &opts.route_options(),
        );
        route_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let run = physics::execute(&scene, &robot, 0, skill, &plan.joints, &opts).expect("run");
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        steps += run.steps;
        ok += usize::from(run.success);
    }
    ms.sort_by(f64::total_cmp);
    route_ms.sort_by(f64::total_cmp);
    println!(
        "physics per trial over {} trials ({} Hz, {} physics steps on average, {} succeeded): median {:.1} ms, worst {:.1} ms; of which route planning: median {:.1} ms, worst {:.1} ms",
        ms.len(),
        opts.rate_hz,
        steps / ms.len(),
        ok,
        ms[ms.len() / 2],
        ms[ms.len() - 1],
        route_ms[route_ms.len() / 2],
        route_ms[route_ms.len() - 1]
    );
}
