//! Bench (not a test): one full pipeline step (GSS + ARGN + GMM + FK, no physics check) on a
//! 640×480 observation with depth, with a skill library, per stage. Goal: ≤ 16 ms median
//! (60 Hz). Scenes and instructions are the evaluation protocol's.
//!
//! `cargo run --release -p rgmp --example step_bench -- --skills rgmp-demo/skills [--steps 120]`

use rgmp::eval::protocol::instruction;
use rgmp::gss::Gss;
use rgmp::pipeline::{Observation, Rgmp};
use rgmp::robot::Robot;
use rgmp::scene::{Scene, SceneConfig};
use rgmp::skills::SkillLibrary;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn main() {
    rgmp::argn::ops::tame_candle_workers();
    let skills = arg("--skills").unwrap_or_else(|| "rgmp-demo/skills".into());
    let steps: usize = arg("--steps").map_or(120, |s| s.parse().expect("--steps N"));
    let library = SkillLibrary::load(std::path::Path::new(&skills))
        .unwrap_or_else(|e| panic!("--skills {skills}: {e}"));
    let robot = Robot::default_arm().unwrap();
    let rgmp = Rgmp::new(Gss::offline(), library, robot);
    let objects = ["fanta", "coke", "spray", "hand", "squashed_coke", "tissue"];
    let mut observations = Vec::new();
    for (i, o) in objects.iter().enumerate() {
        for k in 0..4 {
            let others: Vec<&str> = objects
                .iter()
                .filter(|x| *x != o)
                .copied()
                .skip(k % 3)
                .take(k % 3)
                .collect();
            let mut names = vec![*o];
            names.extend(others);
            let scene = Scene::generate(
                &SceneConfig::new(8_800_000 + (i * 10 + k) as u64, &names),
                &rgmp.robot,
            )
            .unwrap();
            observations.push((
                instruction(o, k),
                Observation::of_scene(&scene, &rgmp.robot),
            ));
        }
    }
    // Warm-up, then timed steps cycling through the observations.
    for (text, obs) in observations.iter().take(6) {
        rgmp.step(text, obs).unwrap();
    }
    let (mut calib, mut gss, mut argn, mut network, mut gmm, mut fk, mut total) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    let (mut segment, mut cues, mut ground, mut resize, mut assemble) =
        (vec![], vec![], vec![], vec![], vec![]);
    for i in 0..steps {
        let (text, obs) = &observations[i % observations.len()];
        let t = Instant::now();
        let tr = rgmp.step(text, obs).unwrap();
        total.push(t.elapsed().as_secs_f64() * 1e3);
        calib.push(tr.timings.calib_ms);
        gss.push(tr.timings.gss_ms);
        segment.push(tr.gss.timings.segment_ms);
        cues.push(tr.gss.timings.cues_ms);
        ground.push(tr.gss.timings.ground_ms + tr.gss.timings.select_ms);
        argn.push(tr.timings.argn_ms);
        network.push(tr.timings.argn_network_ms);
        resize.push(tr.timings.resize_ms);
        assemble.push(tr.timings.argn_preprocess_ms);
        gmm.push(tr.timings.gmm_ms);
        fk.push(tr.timings.fk_ms);
    }
    let preset = rgmp
        .skills
        .skills()
        .next()
        .map(|s| match rgmp.skills.get(s).unwrap().predictor.argn() {
            Some(a) => format!("{:?}", a.config().widths),
            None => "(a baseline)".into(),
        })
        .unwrap_or_default();
    println!(
        "{steps} steps on 640x480 with depth ({} threads, ARGN widths {preset}): median total \
         {:.1} ms (goal <= 16 ms): camera correction {:.1} ms, GSS {:.1} ms \
         (segmentation {:.1} ms, shape cues {:.1} ms, grounding and rules {:.1} ms; beside it \
         the image's resize to the network's input {:.1} ms), ARGN {:.1} ms (network {:.1} ms \
         of which assembling its input {:.1} ms, readout and IK {:.1} ms), GMM {:.3} ms, FK \
         {:.3} ms",
        rayon::current_num_threads(),
        median(total),
        median(calib),
        median(gss),
        median(segment),
        median(cues),
        median(ground),
        median(resize),
        median(argn.clone()),
        median(network.clone()),
        median(assemble),
        median(argn.iter().zip(&network).map(|(a, n)| a - n).collect()),
        median(gmm),
        median(fk)
    );
}
