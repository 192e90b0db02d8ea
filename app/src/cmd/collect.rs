//! `rgmp collect`: scripted demonstrations in the simulated world, recorded to MCAP.

use anyhow::{bail, Context, Result};
use rgmp::record::{EpisodeMeta, JointSample, Provenance, Recorder, Timestamp};
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig, OBJECT_NAMES};
use rgmp::{expert, Skill};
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
    if !OBJECT_NAMES.contains(&args.object.as_str()) {
        bail!(
            "unknown object {:?}; known objects: {}",
            args.object,
            OBJECT_NAMES.join(", ")
        );
    }
    if !(args.rate > 0.0 && args.rate <= 10_000.0) {
        bail!("--rate must be in (0, 10000] Hz, got {}", args.rate);
    }
    let robot = Robot::default_arm().context("loading the embedded robot")?;
    let mut names = vec![args.object.as_str()];
    names.extend(args.distractors.iter().map(|s| s.trim()));
    let mut rec =
        Recorder::create(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let instruction = format!("pick up the {}", args.object.replace('_', " "));
    let started = std::time::Instant::now();
    for k in 0..args.episodes {
        let seed = args.seed + k as u64;
        let cfg = SceneConfig::new(seed, &names).with_size(args.width, args.height);
        let scene = Scene::generate(&cfg, &robot)
            .with_context(|| format!("episode {k}: scene seed {seed}"))?;
        let plan = expert::plan(&scene, &robot, 0, args.skill).with_context(|| {
            format!(
                "episode {k}: the expert cannot {} the {} (seed {seed})",
                args.skill, args.object
            )
        })?;
        let frame = scene.render(&robot, &RenderOptions::default());
        let depth = if args.no_depth {
            None
        } else {
            Some(
                rgmp::record::DepthImage::from_raw(
                    frame.width(),
                    frame.height(),
                    frame.depth.clone(),
                )
                .context("depth image size")?,
            )
        };
        let mut meta = EpisodeMeta::new(args.skill, instruction.clone());
        meta.object = Some(args.object.clone());
        meta.box_px = Some(scene.objects[0].bbox_px);
        meta.scene_seed = Some(seed);
        meta.provenance =
            Provenance::current(Some(scene.camera), Some(robot.urdf_text().as_bytes()));
        // The observation is captured now; the motion follows on the simulated clock.
        let t0 = Timestamp::now();
        rec.begin_episode(meta, t0, &frame.rgb, depth.as_ref())
            .with_context(|| format!("episode {k}: recording the observation"))?;
        for p in expert::trajectory(&robot, &robot.home(), &plan.joints, args.rate) {
            rec.push_joint_state(&JointSample {
                stamp: t0.add_secs(p.t),
                position: p.position.0,
                velocity: p.velocity,
            })?;
        }
        rec.end_episode(plan.joints)
            .with_context(|| format!("episode {k}: writing to {}", args.out.display()))?;
        if !args.quiet {
            let done = k + 1;
            let eta = started.elapsed().as_secs_f64() / done as f64 * (args.episodes - done) as f64;
            eprint!(
                "\rcollect {done}/{} episodes  ({:.1} s left)   ",
                args.episodes, eta
            );
        }
    }
    let n = rec
        .finish()
        .with_context(|| format!("finishing {}", args.out.display()))?;
    if !args.quiet {
        eprintln!();
    }
    println!(
        "wrote {n} {} demonstrations of {} to {}",
        args.skill,
        args.object,
        args.out.display()
    );
    Ok(())
}
