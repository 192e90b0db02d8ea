//! Bench (not a test): render time of a 640×480 RGB + depth + id frame on one core, and the
//! cost of scene generation, expert planning and the execution check.
//!
//! `cargo run --release -p rgmp --example world_bench`

use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig};
use rgmp::{eval, expert};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let robot = Robot::default_arm().unwrap();
    let objs = ["fanta", "coke", "tissue", "spray"];
    let scene = Scene::generate(&SceneConfig::new(7, &objs), &robot).unwrap();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let opts = RenderOptions::default();
    let mut t = Vec::new();
    for _ in 0..30 {
        let s = Instant::now();
        let f = one.install(|| scene.render(&robot, &opts));
        t.push(s.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(f);
    }
    println!(
        "render 640x480 rgb+depth+ids, 1 thread: median {:.2} ms",
        median(t)
    );
    let empty = RenderOptions {
        draw_robot: false,
        hidden: (0..scene.objects.len()).collect(),
        ..RenderOptions::default()
    };
    let mut t = Vec::new();
    for _ in 0..30 {
        let s = Instant::now();
        std::hint::black_box(one.install(|| scene.render(&robot, &empty)));
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    println!(
        "render of the bare table (fixed per-pixel cost), 1 thread: median {:.2} ms",
        median(t)
    );
    if std::env::args().any(|a| a == "--render-only") {
        // For `perf stat`: CPU time per render is unaffected by other load on the machine.
        return;
    }
    let mut t = Vec::new();
    for _ in 0..30 {
        let s = Instant::now();
        std::hint::black_box(scene.render(&robot, &opts));
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    println!("render, all threads: median {:.2} ms", median(t));

    let mut gen = Vec::new();
    let mut plan = Vec::new();
    let mut check = Vec::new();
    for seed in 0..40 {
        let s = Instant::now();
        let sc = Scene::generate(&SceneConfig::new(seed, &["fanta", "cup"]), &robot).unwrap();
        gen.push(s.elapsed().as_secs_f64() * 1e3);
        let s = Instant::now();
        let p = expert::plan(&sc, &robot, 0, rgmp::Skill::SideGrasp).unwrap();
        plan.push(s.elapsed().as_secs_f64() * 1e3);
        let s = Instant::now();
        let c = eval::explain(&sc, &robot, 0, rgmp::Skill::SideGrasp, &p.joints);
        check.push(s.elapsed().as_secs_f64() * 1e3);
        assert!(c.looks_right);
    }
    println!(
        "scene generate (2 objects, graspable): median {:.2} ms; expert plan {:.2} ms; geometric explainer {:.2} ms",
        median(gen),
        median(plan),
        median(check)
    );
}
