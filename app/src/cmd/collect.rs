//! `rgmp collect`: scripted demonstrations in the simulated world, recorded to MCAP.

use anyhow::{Context, Result};
use rgmp::collect::{collect, CollectConfig, Distractors};
use rgmp::record::Recorder;
use rgmp::robot::Robot;
use rgmp::Skill;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The skill to demonstrate.
    #[arg(long)]
    pub skill: Skill,
    /// The target object.
    #[arg(long)]
    pub object: String,
    /// Number of demonstrations.
    #[arg(long, default_value_t = 40)]
    pub episodes: usize,
    /// Seed of the first scene; episode k uses seed + k.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Other objects placed around the target (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub distractors: Vec<String>,
    /// Output MCAP file.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Joint-state rate of the recorded trajectories, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// Do not record depth (smaller files).
    #[arg(long)]
    pub no_depth: bool,
    /// Do not print progress.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> Result<()> {
    let robot = Robot::default_arm().context("loading the embedded robot")?;
    let cfg = CollectConfig {
        skill: args.skill,
        targets: vec![args.object.clone()],
        distractors: Distractors::Fixed(
            args.distractors
                .iter()
                .map(|s| s.trim().to_string())
                .collect(),
        ),
        episodes: args.episodes,
        seed: args.seed,
        width: args.width,
        height: args.height,
        rate_hz: args.rate,
        depth: !args.no_depth,
    };
    cfg.validate()?;
    let mut rec =
        Recorder::create(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let quiet = args.quiet;
    let mut progress = super::common::Progress::new("collect: episodes");
    let collected = collect(&robot, &cfg, &mut rec, |done, total| {
        if !quiet {
            progress.update(done, total);
        }
    });
    // Whatever happened, close the file so every finished episode stays readable.
    let finished = rec
        .finish()
        .with_context(|| format!("finishing {}", args.out.display()));
    collected.with_context(|| format!("collecting into {}", args.out.display()))?;
    let n = finished?;
    println!(
        "wrote {n} {} demonstrations of {} to {}",
        args.skill,
        args.object,
        args.out.display()
    );
    Ok(())
}
