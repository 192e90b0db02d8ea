//! `rgmp train`: train one skill (ARGN + GMM) from recorded demonstrations into a skill folder.

use anyhow::{bail, Context, Result};
use rgmp::argn::{ArgnConfig, Augment, Head, Preset, TrainConfig};
use rgmp::calib::TableEdges;
use rgmp::gss::Gss;
use rgmp::record::{read_episodes, EpisodeFilter};
use rgmp::robot::Robot;
use rgmp::skills::{demo_samples, train_skill, Method, SkillTraining};
use rgmp::Skill;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Demonstration recordings (MCAP); only episodes of --skill are used.
    #[arg(long, num_args = 1.., required = true)]
    pub demos: Vec<PathBuf>,
    /// The skill to train.
    #[arg(long)]
    pub skill: Skill,
    /// Skill library folder; the skill is written to OUT/<skill>/.
    #[arg(long)]
    pub out: PathBuf,
    /// How a_in is predicted: argn (the method), or a baseline: mask-poly (a ridge-fitted
    /// cubic in the GSS target mask's centroid, size and spread, with GSS's measured target
    /// geometry unless --no-geometry; no network, implies
    /// --target-channel), cnn (ResNet-18-style), transformer (a small ViT) or diffusion (a
    /// Diffusion Policy-style denoiser, DDIM in 10 steps). The baselines train in ARGN's
    /// harness: the same split, image size (--size), input channels, augmentation, epochs.
    #[arg(long, default_value = "argn")]
    pub method: Method,
    /// Network size: paper (64/128/256), small (32/64/128) or tiny.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Maximum epochs (early stopping on validation MSE may stop sooner).
    #[arg(long, default_value_t = 60)]
    pub epochs: usize,
    /// Joint readout: keypoints (spatial soft-argmax + MLP, refit in closed form; the
    /// default), spatial (the paper's Eq. 7: a linear layer over the flattened map) or pooled.
    #[arg(long, default_value = "keypoints")]
    pub head: Head,
    /// Network input size (square, multiple of 16).
    #[arg(long)]
    pub size: Option<usize>,
    /// Give the network the GSS target mask as a fourth channel (GSS runs on each
    /// demonstration with its instruction, as it will at run time).
    #[arg(long)]
    pub target_channel: bool,
    #[arg(long, default_value_t = 8)]
    pub batch_size: usize,
    /// Augment by shifting the whole view up to this many network-input pixels (a small camera
    /// rotation: the same world, so the same label). For a camera that is not rigidly mounted;
    /// 0 (the default) for a fixed one.
    #[arg(long, default_value_t = 0.0)]
    pub view_shift_px: f32,
    /// Regress the six joint angles directly (the paper's output) instead of the grasp's tool
    /// pose, which IK turns into joints (the default).
    #[arg(long)]
    pub joint_space: bool,
    /// Train on the images as recorded. By default each is first warped to the nominal
    /// camera's view by the simulated table's edges (`rgmp::calib`), as the pipeline then does
    /// at run time: the camera's mounting error is measured in every image and undone.
    #[arg(long)]
    pub no_stabilize: bool,
    /// Fit the readout on the network's features (and the mask's) only, without GSS's measured
    /// geometry of the target (footprint centre, height, axis), which it reads by default.
    #[arg(long)]
    pub no_geometry: bool,
    /// Fit ARGN's readout on the network's own features only: the target mask's features and
    /// GSS's geometry reach the prediction only through the network (its input channel and
    /// head), not beside it in the readout.
    #[arg(long)]
    pub network_readout: bool,
    /// Label a side grasp's tool position in the world frame, not from GSS's grasp anchor (the
    /// near face of the target at mid-height, measured in each image: the default when every
    /// demonstration has one).
    #[arg(long)]
    pub no_anchor: bool,
    /// Label an overhead grasp's tool position from GSS's top of the target (its footprint
    /// centre at its height, measured in each image) in that point's bearing frame, instead
    /// of in the world frame.
    #[arg(long)]
    pub top_anchor: bool,
    /// Start ARGN from a backbone's weights instead of fresh ones: `shipped` (the one in the
    /// binary, `small` with the target channel) or a checkpoint folder made by `rgmp
    /// pretrain`; the network is then its architecture (--preset, --size, --head and
    /// --target-channel must match it).
    #[arg(long, value_name = "shipped|DIR")]
    pub init: Option<rgmp::argn::pretrain::Backbone>,
    /// Mixture components of the GMM.
    #[arg(long, default_value_t = 6)]
    pub gmm_k: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn parse_preset(name: &str) -> Result<Preset> {
    Preset::ALL
        .into_iter()
        .find(|p| p.as_str() == name)
        .with_context(|| format!("unknown preset {name:?} (paper, small, tiny)"))
}

pub fn run(args: Args) -> Result<()> {
    let mut argn = ArgnConfig::preset(parse_preset(&args.preset)?);
    if let Some(s) = args.size {
        argn.input_size = s;
    }
    // The baseline reads only the mask.
    let target_channel = args.target_channel || args.method == Method::MaskPoly;
    argn.target_channel = target_channel;
    argn.head = args.head;
    argn.validate().context("--size / --preset")?;
    let mut episodes = Vec::new();
    for path in &args.demos {
        let found = read_episodes(path, &EpisodeFilter::default().skill(args.skill))
            .with_context(|| format!("reading {}", path.display()))?;
        if found.is_empty() {
            eprintln!("warning: {} has no {} episodes", path.display(), args.skill);
        }
        episodes.extend(found);
    }
    if episodes.len() < 4 {
        bail!(
            "{} {} demonstrations in {}: need at least 4",
            episodes.len(),
            args.skill,
            args.demos
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let gss = Gss::offline();
    let stabilize = (!args.no_stabilize).then_some(TableEdges::SIMULATED);
    let data = demo_samples(
        &episodes,
        target_channel.then_some(&gss),
        stabilize.as_ref(),
    );
    for s in &data.skipped {
        eprintln!("warning: skipped {s}");
    }
    let training = SkillTraining {
        method: args.method,
        argn,
        train: TrainConfig {
            epochs: args.epochs,
            batch_size: args.batch_size,
            seed: args.seed,
            progress: !args.quiet,
            augment: Augment {
                view_shift_px: args.view_shift_px,
                ..Augment::default()
            },
            gss_in_readout: !args.network_readout,
            ..Default::default()
        },
        gmm_k: args.gmm_k,
        gmm_seed: args.seed,
        tool_space: !args.joint_space,
        geometry: !args.no_geometry,
        anchored: !args.no_anchor,
        top_anchored: args.top_anchor,
        stabilize,
        init: args.init.clone(),
    };
    if training.init.is_some() && args.method != Method::Argn {
        bail!(
            "--init starts ARGN's training; --method {} trains no ARGN",
            args.method
        );
    }
    let sources: Vec<String> = args.demos.iter().map(|p| p.display().to_string()).collect();
    let robot = Robot::default_arm().context("loading the embedded robot")?;
    let model = train_skill(
        &robot,
        args.skill,
        &data.samples,
        &data.objects,
        &sources,
        &training,
    )?;
    let dir = args.out.join(args.skill.as_str());
    model
        .save(&dir)
        .with_context(|| format!("saving the skill to {}", dir.display()))?;
    let m = &model.meta;
    println!(
        "trained {} ({}) on {} demonstrations ({} train / {} validation), {} epochs (best {}), \
         validation MSE {} (predicting the mean: {}), readout {}, GMM K = {}; wrote {}",
        args.skill,
        args.method,
        m.demos,
        m.train_samples,
        m.val_samples,
        m.epochs,
        m.best_epoch,
        m.val_mse.map_or("-".into(), |v| format!("{v:.4}")),
        m.mean_baseline_val_mse
            .map_or("-".into(), |v| format!("{v:.4}")),
        rgmp::skills::readout_summary(m.readout.as_ref()),
        model.gmm.k(),
        dir.display()
    );
    Ok(())
}
