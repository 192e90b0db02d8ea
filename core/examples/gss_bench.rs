//! Bench (not a test): the offline GSS (classical segmentation, cues, grounding, rules) on a
//! 640×480 frame, on one thread. Target: ≤ 10 ms. Also times the same frames with the rendered
//! depth (what the pipeline passes: depth cuts in the segmenter, metric cues from 3D points).
//!
//! `cargo run --release -p rgmp --no-default-features --example gss_bench`

use rgmp::gss::Gss;
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let robot = Robot::default_arm().unwrap();
    let gss = Gss::offline();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut all = Vec::new();
    let mut all_depth = Vec::new();
    for (seed, objs, text) in [
        (
            7,
            &["fanta", "coke", "tissue", "spray"][..],
            "hand me the crushed can",
        ),
        (
            11,
            &["squashed_coke", "cup", "hand", "sprite"][..],
            "pick up the crushed can",
        ),
        (21, &["fanta", "tissue"][..], "I want Fanta"),
    ] {
        let scene = Scene::generate(&SceneConfig::new(seed, objs), &robot).unwrap();
        let frame = scene.render(&robot, &RenderOptions::default());
        let text = if scene.find("squashed_coke").is_some() {
            text
        } else {
            "I want Fanta"
        };
        let mut total = Vec::new();
        let mut seg = Vec::new();
        let mut cues = Vec::new();
        for _ in 0..60 {
            let t = Instant::now();
            let d = one
                .install(|| gss.select(text, &frame.rgb, &scene.camera))
                .unwrap();
            total.push(t.elapsed().as_secs_f64() * 1e3);
            seg.push(d.timings.segment_ms);
            cues.push(d.timings.cues_ms);
            std::hint::black_box(d);
        }
        println!(
            "seed {seed} {objs:?}: offline GSS 640x480, 1 thread: median {:.2} ms (segment {:.2} ms, cues {:.2} ms)",
            median(total.clone()),
            median(seg),
            median(cues)
        );
        all.extend(total);
        for _ in 0..60 {
            let t = Instant::now();
            let d = one
                .install(|| {
                    gss.select_with_depth(text, &frame.rgb, &scene.camera, Some(&frame.depth))
                })
                .unwrap();
            all_depth.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(d);
        }
    }
    println!(
        "all frames: median {:.2} ms, worst {:.2} ms",
        median(all.clone()),
        all.iter().cloned().fold(0.0, f64::max)
    );
    println!(
        "all frames with depth: median {:.2} ms, worst {:.2} ms",
        median(all_depth.clone()),
        all_depth.iter().cloned().fold(0.0, f64::max)
    );
}
