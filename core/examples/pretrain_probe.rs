//! How well a pretrained backbone ([`rgmp::argn::pretrain`]) predicts its auxiliary targets on
//! new scenes: the RMS and median error of each output, per target object.
//!
//! `cargo run -p rgmp --example pretrain_probe -- <checkpoint dir> [scenes] [seed]`

use rgmp::argn::pretrain::{samples, PretrainData, AUX_NAMES};
use rgmp::argn::Argn;
use rgmp::calib::TableEdges;
use rgmp::gss::Gss;
use rgmp::robot::Robot;
use rgmp::scene::OBJECT_NAMES;

fn main() {
    rgmp::argn::ops::tame_candle_workers();
    let mut args = std::env::args().skip(1);
    let dir = args.next().expect("a checkpoint folder");
    let scenes: usize = args.next().map_or(180, |s| s.parse().expect("scenes"));
    let seed: u64 = args.next().map_or(1, |s| s.parse().expect("seed"));
    let argn = Argn::load(std::path::Path::new(&dir)).expect("checkpoint");
    let robot = Robot::default_arm().unwrap();
    let set = samples(
        &robot,
        &Gss::offline(),
        &TableEdges::SIMULATED,
        &PretrainData::new(scenes, seed),
    )
    .expect("scenes");
    // Per object (in OBJECT_NAMES order: scene i has target i % 9), per output, the errors.
    let mut errors = vec![vec![Vec::new(); AUX_NAMES.len()]; OBJECT_NAMES.len()];
    for (s, target) in set.samples.iter().zip(&set.targets) {
        let o = OBJECT_NAMES
            .iter()
            .position(|n| n == target)
            .expect("a catalogue object");
        let p = argn
            .predict_with(&s.image, s.mask.as_ref(), Default::default())
            .expect("prediction");
        for (j, e) in errors[o].iter_mut().enumerate() {
            e.push((p.joints.0[j] - s.target.0[j]).abs());
        }
    }
    println!("{:<14} {}", "object", AUX_NAMES.join(" | "));
    for (o, per) in errors.iter().enumerate() {
        let cells: Vec<String> = per
            .iter()
            .map(|e| {
                let mut e = e.clone();
                e.sort_by(f64::total_cmp);
                let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len().max(1) as f64).sqrt();
                format!(
                    "rms {rms:.3} med {:.3}",
                    e.get(e.len() / 2).copied().unwrap_or(f64::NAN)
                )
            })
            .collect();
        println!("{:<14} {}", OBJECT_NAMES[o], cells.join(" | "));
    }
}
