//! Bench (not a test): per method, the time of one training step (forward, backward, AdamW
//! update) at batch 8 and of one inference at batch 1, on the 128² RGB + mask input the shipped
//! skills use, in one run. ARGN is the `rgmp demo` network (small preset, keypoint head);
//! the baselines are the configs `rgmp train --method` trains.
//!
//! `cargo run --release -p rgmp --example method_bench [-- --reps 20]`

use candle::{Device, Tensor};
use candle_nn::{Optimizer, ParamsAdamW};
use rgmp::argn::optim::AdamW;
use rgmp::argn::{Argn, ArgnConfig, Head, Normalization, Preset};
use rgmp::baselines::{Baseline, BaselineConfig, BaselineKind};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    rgmp::argn::ops::tame_candle_workers();
    let args: Vec<String> = std::env::args().collect();
    let reps: usize = args
        .iter()
        .position(|a| a == "--reps")
        .and_then(|i| args.get(i + 1))
        .map_or(15, |s| s.parse().expect("--reps N"));
    let dev = Device::Cpu;
    let x8 = Tensor::randn(0f32, 1.0, (8, 4, 128, 128), &dev).unwrap();
    let y8 = Tensor::randn(0f32, 1.0, (8, 6), &dev).unwrap();
    let x1 = x8.narrow(0, 0, 1).unwrap();
    println!(
        "{reps} repetitions, {} threads; 128² input, RGB + target mask",
        rayon::current_num_threads()
    );
    println!("| method | parameters | train step, batch 8 (ms) | inference, batch 1 (ms) |");
    println!("|---|---|---|---|");
    let time = |f: &mut dyn FnMut()| -> f64 {
        f(); // warm-up
        median(
            (0..reps)
                .map(|_| {
                    let t = Instant::now();
                    f();
                    t.elapsed().as_secs_f64() * 1e3
                })
                .collect(),
        )
    };
    let params = ParamsAdamW {
        lr: 1e-4,
        ..Default::default()
    };
    {
        let mut cfg = ArgnConfig::preset(Preset::Small);
        cfg.head = Head::Keypoints;
        cfg.target_channel = true;
        let argn = Argn::new(&cfg, Normalization::default(), 0).unwrap();
        let mut opt = AdamW::new(argn.trainable_vars(), params.clone()).unwrap();
        let train = time(&mut || {
            let out = argn.forward(&x8, true).unwrap();
            let loss = (out - &y8).unwrap().sqr().unwrap().mean_all().unwrap();
            opt.backward_step(&loss).unwrap();
        });
        let infer = time(&mut || {
            argn.forward(&x1, false).unwrap();
        });
        println!(
            "| argn | {} | {train:.1} | {infer:.2} |",
            argn.parameter_count()
        );
    }
    for kind in BaselineKind::ALL {
        let model =
            Baseline::new(&BaselineConfig::standard(kind), Normalization::default(), 0).unwrap();
        let mut opt = AdamW::new(model.trainable_vars(), params.clone()).unwrap();
        let mut seed = 0;
        let train = time(&mut || {
            seed += 1;
            let loss = model.loss(&x8, &y8, seed).unwrap();
            opt.backward_step(&loss).unwrap();
        });
        let infer = time(&mut || {
            model.forward(&x1).unwrap();
        });
        println!(
            "| {kind} | {} | {train:.1} | {infer:.2} |",
            model.parameter_count()
        );
    }
}
