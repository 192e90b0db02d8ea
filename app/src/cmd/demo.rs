//! `rgmp demo`: the main job on the embedded default in one command — collect scripted
//! demonstrations per skill, train each skill (ARGN + GMM), evaluate the paper's protocol, and
//! write `DIR/demo.rrd`, `DIR/report.md` (+ its PNGs), `DIR/eval.json` (the evaluation, as
//! `rgmp eval --json` prints it) and `DIR/skills/`.

use crate::report;
use anyhow::{Context, Result};
use rgmp::argn::Head;
use rgmp::eval::{evaluate, Protocol};
use rgmp::gmm::RefineMode;
use rgmp::gss::Gss;
use rgmp::library::{
    build_library, resume_state, train_from_recorded, write_atomically, BuildProgress,
    LibraryBuild, SkillProgress,
};
use rgmp::pipeline::{Rgmp, Trace};
use rgmp::robot::Robot;
use rgmp::skills::{Method, SkillLibrary};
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
    /// Demonstrations per skill (default 40, quick 20: `LibraryBuild::default_demo` and
    /// `LibraryBuild::quick`).
    #[arg(long)]
    pub demos: Option<usize>,
    /// Maximum training epochs per skill (default 30: `rgmp::library::DEFAULT_EPOCHS`; quick 20).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Network preset (default small, quick tiny).
    #[arg(long)]
    pub preset: Option<String>,
    /// ARGN's joint readout: keypoints, spatial (the paper's Eq. 7) or pooled.
    #[arg(long, default_value = "keypoints")]
    pub head: Head,
    /// ARGN's readout also reads GSS's measured geometry beside the network's features (and
    /// an overhead skill's labels are in the world frame): `--quick`'s, and the default before
    /// 2026-12-25. By default it reads the network's own features only.
    #[arg(long)]
    pub gss_readout: bool,
    /// Train ARGN from fresh weights, not from the shipped backbone (`rgmp pretrain`).
    #[arg(long)]
    pub no_backbone: bool,
    /// Evaluation trials per object (default 20, quick 3).
    #[arg(long)]
    pub trials: Option<usize>,
    /// GMM refinement: none (the default, from measurements: see
    /// `rgmp::pipeline::DEFAULT_REFINE`), project or snap.
    #[arg(long, default_value_t = rgmp::pipeline::DEFAULT_REFINE)]
    pub refine: RefineMode,
    /// Objects evaluated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "fanta,coke,spray,hand,squashed_coke,tissue"
    )]
    pub objects: Vec<String>,
    /// Continue an interrupted run in --out (same settings): keep the skills it trained and
    /// the demonstrations it recorded, redo the rest. A finished run is left as it is.
    #[arg(long)]
    pub resume: bool,
    #[command(flatten)]
    pub images: super::common::RrdImageArgs,
}

pub fn run(args: Args, no_window: bool) -> Result<()> {
    let started = Instant::now();
    // The sizes: `LibraryBuild`'s quick or default demo, then what the flags change.
    let mut build = if args.quick {
        LibraryBuild::quick(args.out.clone(), args.seed)
    } else {
        LibraryBuild::default_demo(args.out.clone(), args.seed)
    };
    if let Some(n) = args.demos {
        build.demos_per_skill = n;
    }
    if let Some(n) = args.epochs {
        build.epochs = n;
    }
    if let Some(p) = &args.preset {
        build.preset = super::train::parse_preset(p)?;
    }
    build.head = args.head;
    if args.gss_readout {
        build.network_readout = false;
    }
    if args.no_backbone {
        build.backbone = None;
    }
    build.progress_bars = true;
    build.resume = args.resume;
    let (demos, epochs, preset) = (build.demos_per_skill, build.epochs, build.preset);
    if build.backbone.is_some() && !build.backbone_fits() {
        eprintln!(
            "[demo] the shipped backbone is the small preset's with the keypoint head: \
             --preset {preset} --head {} trains ARGN from fresh weights",
            build.head.as_str()
        );
    }
    let trials = args.trials.unwrap_or(if args.quick { 3 } else { 20 });
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let robot = Robot::default_arm().context("loading the embedded robot")?;
    let gss = Gss::offline();

    // 1-2. Demonstrations recorded and read back, then ARGN + GMM per skill.
    let skills_dir = out.join("skills");
    // `eval.json` is written last (atomically): when it is there, the run finished.
    let json = out.join("eval.json");
    let mut all_kept = false;
    if args.resume {
        let (state, stamped) = resume_state(&build, &skills_dir)
            .with_context(|| format!("--resume: checking {}", out.display()))?;
        if !stamped {
            eprintln!(
                "[demo] --resume: {} has no build.json from an earlier run; starting from the \
                 beginning",
                out.display()
            );
        }
        for (skill, done) in &state {
            match done {
                SkillProgress::Trained => eprintln!(
                    "[demo] {skill}: kept the trained skill {}",
                    skills_dir.join(skill.as_str()).display()
                ),
                SkillProgress::Recorded => eprintln!(
                    "[demo] {skill}: kept the recorded demonstrations {}",
                    out.join("demos").join(format!("{skill}.mcap")).display()
                ),
                SkillProgress::ToDo => {}
            }
        }
        all_kept = state.iter().all(|(_, d)| *d == SkillProgress::Trained);
        if all_kept && json.is_file() {
            println!(
                "{} is complete (its {} is there); nothing to resume",
                out.display(),
                json.display()
            );
            return Ok(());
        }
    }
    if !all_kept && json.exists() {
        // Skills are (re)trained: the old evaluation no longer describes them.
        std::fs::remove_file(&json).with_context(|| format!("removing {}", json.display()))?;
    }
    let baseline_dir = out.join("baselines").join(Method::MaskPoly.as_str());
    if !all_kept && baseline_dir.exists() {
        // Nor does an old baseline describe demonstrations recorded again.
        std::fs::remove_dir_all(&baseline_dir)
            .with_context(|| format!("removing {}", baseline_dir.display()))?;
    }
    let readout = build.argn_summary();
    let mut collecting: Option<(Skill, super::common::Progress)> = None;
    let (library, times) = build_library(&build, &robot, &gss, &skills_dir, |p| match p {
        BuildProgress::Collecting { skill, done, total } => {
            if collecting.as_ref().is_none_or(|(s, _)| *s != skill) {
                let label = format!("[demo] collecting {skill}:");
                collecting = Some((skill, super::common::Progress::new(label)));
            }
            if let Some((_, bar)) = &mut collecting {
                bar.update(done, total);
            }
        }
        BuildProgress::Training { skill, demos } => {
            eprintln!(
                "[demo] training {skill}: {demos} demonstrations, {preset} network, {readout}"
            )
        }
        BuildProgress::Skipped { skill, what } => {
            eprintln!("[demo] {skill}: skipped {what} (GSS found no target)")
        }
    })
    .context("building the skill library")?;
    let (collect_s, train_s) = (times.collect_s, times.train_s);

    // The mask-poly baseline on the same demonstrations, trained before any evaluation so that
    // an interrupted evaluation resumes with it. When every skill was kept, so were the
    // demonstrations it was trained on: keep it too when it loads.
    let kept = all_kept
        .then(|| SkillLibrary::load(&baseline_dir).ok())
        .flatten()
        .filter(|l| {
            l.skills().count() == Skill::ALL.len()
                && l.method().is_ok_and(|m| m == Method::MaskPoly)
        });
    let (baseline_skills, baseline_train_s) = match kept {
        Some(library) => {
            eprintln!("[demo] mask-poly baseline: kept {}", baseline_dir.display());
            (library, 0.0)
        }
        None => {
            let (library, seconds) =
                train_from_recorded(&build, &robot, &gss, &baseline_dir, Method::MaskPoly, |p| {
                    if let BuildProgress::Training { skill, demos } = p {
                        eprintln!(
                            "[demo] mask-poly baseline: fitting {skill} on {demos} \
                             demonstrations"
                        )
                    }
                })
                .context("training the mask-poly baseline")?;
            library
                .save(&baseline_dir)
                .with_context(|| format!("saving {}", baseline_dir.display()))?;
            (library, seconds)
        }
    };
    if all_kept {
        eprintln!("[demo] every skill kept; evaluating");
    }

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
    let mut trace_lines: Vec<String> = Vec::new();
    let report = evaluate(&rgmp, &protocol, |trial, trace| {
        eprintln!("[demo] {}", super::eval::trial_line(trial));
        trace_lines.push(rgmp_gui::timeline::trace_line(
            trial,
            trace,
            [protocol.width, protocol.height],
        ));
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
    let traces_path = out.join("eval-traces.jsonl");
    std::fs::write(&traces_path, trace_lines.join("\n") + "\n")
        .with_context(|| format!("writing {}", traces_path.display()))?;

    // 4. The mask-poly baseline evaluated on the same scenes (not logged to Rerun: the
    //    recording shows the method).
    let baseline = Rgmp {
        skills: baseline_skills,
        gss: Gss::offline(),
        robot: rgmp.robot.clone(),
        config: rgmp.config,
    };
    let t_eval = Instant::now();
    let baseline_report = evaluate(&baseline, &protocol, |trial, _| {
        eprintln!("[demo] mask-poly {}", super::eval::trial_line(trial));
    })
    .context("evaluating the mask-poly baseline")?;
    let baseline_eval_s = t_eval.elapsed().as_secs_f64();
    write_atomically(
        &out.join("eval-mask-poly.json"),
        serde_json::to_string_pretty(&baseline_report)?.as_bytes(),
    )
    .context("writing eval-mask-poly.json")?;

    let baselines = [report::BaselineRun {
        method: Method::MaskPoly,
        skills: &baseline.skills,
        eval: &baseline_report,
        train_s: baseline_train_s,
        eval_s: baseline_eval_s,
    }];

    // 5. The report.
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
        &baselines,
    )?;
    write_atomically(&json, serde_json::to_string_pretty(&report)?.as_bytes())
        .with_context(|| format!("writing {}", json.display()))?;
    print!("{}", report.table());
    println!("beside the mask-poly baseline (Acc, then Acc of a_in):");
    print!("{}", report::method_comparison(&report, &baselines));
    println!(
        "wrote {}, {}, {} and {} in {:.0} s",
        md.display(),
        json.display(),
        rrd.display(),
        skills_dir.display(),
        started.elapsed().as_secs_f64()
    );
    // Where a display exists, open the app on the results.
    if !no_window && rgmp_gui::display_available() {
        eprintln!("[demo] opening the app (pass --no-window to skip)");
        rgmp_gui::run_window(rgmp_gui::AppOptions {
            skills: Some(skills_dir),
            eval: Some(traces_path),
            seed: args.seed,
            ..Default::default()
        })?;
    }
    Ok(())
}
