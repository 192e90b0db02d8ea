//! Writes the `skill` target's seeds (`fuzz/corpus/skill/seed-*`) from a tiny skill trained on
//! eight flat images: each file alone (mode bytes 0-3) and the whole folder (mode 4). Not a
//! fuzz target: `cd fuzz && cargo +nightly fuzz run make_skill_seeds` would fuzz nothing; run
//! `cargo +nightly fuzz build make_skill_seeds && target/x86_64-unknown-linux-gnu/release/make_skill_seeds`.

use rgmp::argn::{ArgnConfig, Preset, Sample, TrainConfig};
use rgmp::skills::{train_skill, Method, SkillTraining};
use rgmp::{JointTarget, Skill};
use std::path::Path;

const SEP: &[u8] = b"\n%%rgmp-fuzz-next-file%%\n";

fn main() {
    let mut argn = ArgnConfig::preset(Preset::Tiny);
    argn.input_size = 32;
    let samples: Vec<Sample> = (0..8)
        .map(|i| Sample {
            image: image::RgbImage::from_pixel(40, 30, image::Rgb([30 * i as u8, 90, 200])),
            mask: None,
            geometry: None,
            target: JointTarget([0.1 * i as f64, 0.2, -0.1 * i as f64, 0.0, 1.0, 0.0]),
        })
        .collect();
    let training = SkillTraining {
        method: Method::Argn,
        argn,
        train: TrainConfig {
            epochs: 1,
            batch_size: 4,
            progress: false,
            ..Default::default()
        },
        gmm_k: 2,
        gmm_seed: 0,
        tool_space: true,
        stabilize: None,
    };
    let model = train_skill(&rgmp::robot::Robot::default_arm().unwrap(), Skill::LiftUp, &samples, &[], &[], &training).unwrap();
    let dir = std::env::temp_dir().join(format!("rgmp-skill-seed-{}", std::process::id()));
    model.save(&dir).unwrap();
    let read = |f: &str| std::fs::read(dir.join(f)).unwrap();
    let files = [
        "skill.json",
        "config.json",
        "normalization.json",
        "gmm.json",
        "model.safetensors",
    ];
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus/skill");
    std::fs::create_dir_all(&out).unwrap();
    for (mode, f) in files[..4].iter().enumerate() {
        let mut seed = vec![mode as u8];
        seed.extend(read(f));
        std::fs::write(out.join(format!("seed-{f}")), seed).unwrap();
    }
    let mut folder = vec![4u8];
    for (i, f) in files.iter().enumerate() {
        if i > 0 {
            folder.extend(SEP);
        }
        folder.extend(read(f));
    }
    std::fs::write(out.join("seed-folder.bin"), &folder).unwrap();
    println!(
        "wrote {} ({} bytes of safetensors)",
        out.display(),
        read("model.safetensors").len()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
