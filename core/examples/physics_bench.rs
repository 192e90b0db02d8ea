//! Physics cost per trial: `rgmp::physics::execute` of the scripted expert's target, 100
//! trials over the six evaluated objects with 0–2 distractors; prints the median and the worst
//! CPU time per trial (the thread's own CPU clock, so a busy neighbour on a shared machine
//! does not count; the wall-clock median beside it), and the median of the route planning
//! inside it (timed on its own, by a second call).
//!
//! `cargo run --release -p rgmp --example physics_bench`

use rgmp::expert;
use rgmp::motion;
use rgmp::physics::{self, PhysicsOptions};
use rgmp::robot::Robot;
use rgmp::scene::{Scene, SceneConfig};
use std::time::Instant;

/// This thread's CPU time, milliseconds.
fn cpu_ms() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec for the call to fill in.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
    t.tv_sec as f64 * 1e3 + t.tv_nsec as f64 * 1e-6
}

fn main() {
    let robot = Robot::default_arm().expect("robot");
    let objects = ["fanta", "coke", "spray", "hand", "squashed_coke", "tissue"];
    let distractors = ["cup", "box", "sprite"];
    let opts = PhysicsOptions::default();
    let mut ms = Vec::new();
    let mut wall_ms = Vec::new();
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
        let t = cpu_ms();
        let _ = motion::plan_route(
            &robot,
            &world,
            0,
            &plan.joints,
            opening,
            &opts.route_options(),
        );
        route_ms.push(cpu_ms() - t);
        let (t, wall) = (cpu_ms(), Instant::now());
        let run = physics::execute(&scene, &robot, 0, skill, &plan.joints, &opts).expect("run");
        ms.push(cpu_ms() - t);
        wall_ms.push(wall.elapsed().as_secs_f64() * 1e3);
        steps += run.steps;
        ok += usize::from(run.success);
    }
    ms.sort_by(f64::total_cmp);
    wall_ms.sort_by(f64::total_cmp);
    route_ms.sort_by(f64::total_cmp);
    println!(
        "physics per trial over {} trials ({} Hz, {} physics steps on average, {} succeeded): CPU median {:.1} ms, worst {:.1} ms (wall-clock median {:.1} ms); of which route planning: median {:.1} ms, worst {:.1} ms",
        ms.len(),
        opts.rate_hz,
        steps / ms.len(),
        ok,
        ms[ms.len() / 2],
        ms[ms.len() - 1],
        wall_ms[wall_ms.len() / 2],
        route_ms[route_ms.len() / 2],
        route_ms[route_ms.len() - 1]
    );
}
