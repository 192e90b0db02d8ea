//! `rgmp demo`: the main job on the embedded default in one command — collect scripted
//! demonstrations per skill, train each skill (ARGN + GMM), evaluate the paper's protocol, and
//! write `DIR/demo.rrd`, `DIR/report.md` (+ its PNGs), `DIR/eval.json` (the evaluation, as
//! `rgmp eval --json` prints it) and `DIR/skills/`.

use crate::report;
use anyhow::{Context, Result};
use rgmp::argn::{ArgnConfig, Augment, Head, Preset, TrainConfig};
use rgmp::collect::{collect, CollectConfig, Distractors};
use rgmp::eval::{evaluate, Protocol};
use rgmp::gmm::RefineMode;
use rgmp::gss::Gss;
use rgmp::pipeline::{Rgmp, Trace};
use rgmp::record::{read_episodes, EpisodeFilter, Recorder};
use rgmp::robot::Robot;
use rgmp::scene::OBJECT_NAMES;
use rgmp::skills::{demo_samples, train_skill, SkillLibrary, SkillModel, SkillTraining};
use rgmp::Skill;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Small sizes (≈ 2 min on 2 cores): fewer demonstrations, the tiny network, few trials.
    #[arg(long)]
    pub quick: bool,
    /// Output folder.
    #[arg(long, default_value = "rgmp-demo")]
    pub out: PathBuf,
    /// Seed of the demonstrations, training and evaluation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Demonstrations per skill (default 40, quick 20).
    #[arg(long)]
    pub demos: Option<usize>,
    /// Maximum training epochs per skill (default 40, quick 20).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Network preset (default small, quick tiny).
    #[arg(long)]
    pub preset: Option<String>,
    /// ARGN's joint readout: keypoints, spatial (the paper's Eq. 7) or pooled.
    #[arg(long, default_value = "keypoints")]
    pub head: Head,
    /// Evaluation trials per object (default 10, quick 3).
    #[arg(long)]
    pub trials: Option<usize>,
    /// GMM refinement: project, snap or none.
    #[arg(long, default_value = "project")]
    pub refine: RefineMode,
    /// Objects evaluated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "fanta,coke,spray,hand,squashed_coke,tissue"
    )]
    pub objects: Vec<String>,
    #[command(flatten)]
    pub images: super::common::RrdImageArgs,
}

/// The demonstrations of each skill: the objects the expert grasps with it.
fn skill_targets(skill: Skill) -> Vec<String> {
    OBJECT_NAMES
        .iter()
        .filter(|n| rgmp::scene::catalog::entry(n).is_some_and(|e| e.skill == skill))
        .filter(|n| !matches!(**n, "cup" | "box"))
        .map(|s| s.to_string())
        .collect()
}

pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    let demos = args.demos.unwrap_or(if args.quick { 20 } else { 40 });
    let epochs = args.epochs.unwrap_or(if args.quick { 20 } else { 40 });
    let trials = args.trials.unwrap_or(if args.quick { 3 } else { 10 });
    let preset = match &args.preset {
        Some(p) => super::train::parse_preset(p)?,
        None if args.quick => Preset::Tiny,
        None => Preset::Small,
    };
    let out = &args.out;
    std::fs::create_dir_all(out.join("demos"))
        .with_context(|| format!("creating {}", out.display()))?;
    let robot = Robot::default_arm().context("loading the embedded robot")?;
    let gss = Gss::offline();

    // 1. Demonstrations, recorded and read back (the same path `rgmp train` takes).
    let mut models: Vec<SkillModel> = Vec::new();
    let mut collect_s = 0.0;
    let mut train_s = 0.0;
    for (i, skill) in Skill::ALL.into_iter().enumerate() {
        let t = Instant::now();
        let path = out.join("demos").join(format!("{skill}.mcap"));
        if path.exists() {
            std::fs::remove_file(&path).with_context(|| format!("replacing {}", path.display()))?;
        }
        let targets = skill_targets(skill);
        let mut cfg = CollectConfig::new(
            skill,
            &targets.iter().map(String::as_str).collect::<Vec<_>>(),
            demos,
            args.seed * 100_000 + i as u64 * 10_000,
        );
        cfg.distractors = Distractors::Random {
            pool: OBJECT_NAMES.iter().map(|s| s.to_string()).collect(),
            max: 2,
        };
        // Depth is recorded so that training masks come from the same GSS path, with the same
        // depth use, as the evaluation's.
        cfg.depth = true;
        let mut rec =
            Recorder::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let mut progress = super::common::Progress::new(format!("[demo] collecting {skill}:"));
        let collected = collect(&robot, &cfg, &mut rec, |done, total| {
            progress.update(done, total);
        });
        let finished = rec.finish();
        collected.with_context(|| format!("collecting {skill} into {}", path.display()))?;
        finished.with_context(|| format!("finishing {}", path.display()))?;
        let episodes = read_episodes(&path, &EpisodeFilter::default().skill(skill))
            .with_context(|| format!("reading back {}", path.display()))?;
        let data = demo_samples(&episodes, Some(&gss));
        for s in &data.skipped {
            eprintln!("[demo] {skill}: skipped {s} (GSS found no target)");
        }
        collect_s += t.elapsed().as_secs_f64();

        // 2. Train ARGN (with the GSS target mask) and fit the GMM.
        let t = Instant::now();
        let mut argn = ArgnConfig::preset(preset);
        argn.target_channel = true;
        argn.head = args.head;
        let training = SkillTraining {
            argn,
            train: TrainConfig {
                epochs,
                batch_size: 8,
                seed: args.seed,
                patience: epochs.max(10) / 2,
                warmup_epochs: 2.min(epochs.saturating_sub(1)),
                progress: true,
                augment: Augment::default(),
                ..Default::default()
            },
            gmm_k: 6,
            gmm_seed: args.seed,
        };
        eprintln!(
            "[demo] training {skill}: {} demonstrations of {}, {preset} network",
            data.samples.len(),
            data.objects.join(", ")
        );
        let model = train_skill(
            skill,
            &data.samples,
            &data.objects,
            &[path.display().to_string()],
            &training,
        )?;
        train_s += t.elapsed().as_secs_f64();
        models.push(model);
    }
    let skills_dir = out.join("skills");
    let library = SkillLibrary::from_models(&skills_dir, models);
    library
        .save(&skills_dir)
        .with_context(|| format!("saving the skills to {}", skills_dir.display()))?;

    // 3. Evaluate, logging every trial to Rerun.
    let t = Instant::now();
    let mut rgmp = Rgmp::new(gss, library, robot);
    rgmp.config.refine = args.refine;
    let names: Vec<&str> = args.objects.iter().map(|s| s.trim()).collect();
    let protocol = Protocol::new(&names, trials, args.seed + 2);
    let rrd = out.join("demo.rrd");
    let logger = rgmp_rerun::TraceLogger::new(
        rgmp_rerun::sink(Some(&rrd), None),
        &rgmp.skills,
        &rgmp.robot,
    )?
    .with_image_codec(args.images.codec()?);
    let mut shown: Option<Arc<Trace>> = None;
    let mut traces: Vec<Arc<Trace>> = Vec::new();
    let mut n = 0i64;
    let report = evaluate(&rgmp, &protocol, |trial, trace| {
        eprintln!("[demo] {}", super::eval::trial_line(trial));
        if let Some(tr) = trace {
            // One copy per trial, shared by the logger and the report.
            let tr = Arc::new(tr.clone());
            logger.log_trace(n, Arc::clone(&tr));
            if shown.is_none() && trial.skill_ok && trial.executed {
                shown = Some(Arc::clone(&tr));
            }
            traces.push(tr);
        }
        logger.log_trial(n, trial);
        n += 1;
    })
    .context("evaluating")?;
    logger
        .finish()
        .with_context(|| format!("writing {}", rrd.display()))?;
    let eval_s = t.elapsed().as_secs_f64();

    // 4. The report.
    let shown = shown.or_else(|| traces.first().cloned());
    let settings = report::DemoSettings {
        quick: args.quick,
        seed: args.seed,
        demos_per_skill: demos,
        epochs,
        preset: preset.as_str().to_string(),
        trials,
        refine: args.refine.to_string(),
        collect_s,
        train_s,
        eval_s,
        total_s: started.elapsed().as_secs_f64(),
    };
    let md = report::write_demo_report(
        out,
        &settings,
        &rgmp.skills,
        &report,
        &traces,
        shown.as_deref(),
    )?;
    let json = out.join("eval.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", json.display()))?;
    print!("{}", report.table());
    println!(
        "wrote {}, {}, {} and {} in {:.0} s",
        md.display(),
        json.display(),
        rrd.display(),
        skills_dir.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
