//! `rgmp pretrain`: an ARGN backbone trained on auxiliary targets from simulated scenes
//! ([`rgmp::argn::pretrain`]), saved as a checkpoint folder for `rgmp train --init`.

use super::train::parse_preset;
use anyhow::{Context, Result};
use rgmp::argn::pretrain::{samples, PretrainData, AUX_NAMES};
use rgmp::argn::{train, ArgnConfig, Augment, Head, TrainConfig};
use rgmp::calib::TableEdges;
use rgmp::gss::Gss;
use rgmp::robot::Robot;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Checkpoint folder to write (model.safetensors, config.json, normalization.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Simulated scenes to train on (every catalogue object in turn as the target).
    #[arg(long, default_value_t = 900)]
    pub scenes: usize,
    /// Network size: paper, small or tiny (the skills trained from it get the same).
    #[arg(long, default_value = "small")]
    pub preset: String,
    /// Joint readout head, as for `rgmp train`.
    #[arg(long, default_value = "keypoints")]
    pub head: Head,
    /// Network input size (square, multiple of 16).
    #[arg(long)]
    pub size: Option<usize>,
    /// Give the network the GSS target mask as a fourth channel (as `rgmp demo`'s skills do).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub target_channel: bool,
    /// Maximum epochs (early stopping on a 10 % validation split may stop sooner).
    #[arg(long, default_value_t = 12)]
    pub epochs: usize,
    #[arg(long, default_value_t = 16)]
    pub batch_size: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> Result<()> {
    let mut argn = ArgnConfig::preset(parse_preset(&args.preset)?);
    if let Some(s) = args.size {
        argn.input_size = s;
    }
    argn.target_channel = args.target_channel;
    argn.head = args.head;
    argn.validate().context("--size / --preset")?;
    let robot = Robot::default_arm().context("loading the embedded robot")?;
    let t = Instant::now();
    let set = samples(
        &robot,
        &Gss::offline(),
        &TableEdges::SIMULATED,
        &PretrainData::new(args.scenes, args.seed),
    )
    .context("making the pretraining scenes")?;
    eprintln!(
        "{} scenes in {:.0} s ({} left out: table edges or target not found)",
        set.samples.len(),
        t.elapsed().as_secs_f64(),
        set.skipped
    );
    let data = set.samples;
    let tc = TrainConfig {
        epochs: args.epochs,
        batch_size: args.batch_size,
        seed: args.seed,
        val_fraction: 0.1,
        patience: args.epochs.max(4) / 2,
        warmup_epochs: 1,
        progress: !args.quiet,
        augment: Augment::default(),
        ..Default::default()
    };
    let t = Instant::now();
    let (net, report) = train(&argn, &tc, &data).context("pretraining")?;
    net.save(&args.out)
        .with_context(|| format!("saving the backbone to {}", args.out.display()))?;
    println!(
        "pretrained {} on {} scenes ({} validation), {} epochs (best {}), validation MSE {} \
         (predicting the mean: {}) over {}, {:.0} s; wrote {}",
        args.preset,
        report.train_samples,
        report.val_samples,
        report.history.len(),
        report.best_epoch,
        report
            .best_val_mse
            .map_or("-".into(), |v| format!("{v:.4}")),
        report
            .mean_baseline_val_mse
            .map_or("-".into(), |v| format!("{v:.4}")),
        AUX_NAMES.join(", "),
        t.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}
