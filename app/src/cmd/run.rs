//! `rgmp run`: one pipeline step (GSS → ARGN → GMM) on a user's image with a skill library;
//! prints the decision, a_in, a*, the component and timings, optionally as JSON and to Rerun.

use super::gss::{load_camera, load_depth};
use anyhow::{Context, Result};
use rgmp::gmm::RefineMode;
use rgmp::gss::{Gss, RuleSelector, RuleSet};
use rgmp::pipeline::{Observation, Rgmp, Trace};
use rgmp::robot::Robot;
use rgmp::scene::Camera;
use rgmp::skills::SkillLibrary;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// What the user asked for, e.g. "I want Fanta".
    #[arg(long)]
    pub instruction: String,
    /// RGB image (PNG or JPEG).
    #[arg(long)]
    pub image: PathBuf,
    /// Skill library folder (`rgmp train --out` or `rgmp demo`'s `skills/`).
    #[arg(long)]
    pub skills: PathBuf,
    /// Camera calibration JSON (a camera, or a scene JSON with a "camera" field). Default: the
    /// simulated head camera.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Depth as a 16-bit PNG in millimetres.
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// GSS rules file (TOML) replacing the shipped rules.
    #[arg(long)]
    pub rules: Option<PathBuf>,
    /// GMM refinement: project (onto the nearest component's 95 % ellipsoid), snap (the
    /// paper's: to the nearest mean) or none.
    #[arg(long, default_value = "project")]
    pub refine: RefineMode,
    /// Save the step to a Rerun recording.
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Stream the step to a running Rerun viewer (default address when no value is given).
    #[arg(long, num_args = 0..=1, default_missing_value = "")]
    pub connect: Option<String>,
    /// Print the trace as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The pipeline with the offline GSS (and optional rules file) over a skill library.
pub fn build_rgmp(skills: &Path, rules: Option<&Path>, refine: RefineMode) -> Result<Rgmp> {
    let library = SkillLibrary::load(skills).context("loading the skill library")?;
    let mut gss = Gss::offline();
    if let Some(p) = rules {
        gss = gss.with_selector(RuleSelector {
            rules: RuleSet::load(p)?,
        });
    }
    let robot = Robot::default_arm().context("loading the embedded robot")?;
    let mut rgmp = Rgmp::new(gss, library, robot);
    rgmp.config.refine = refine;
    Ok(rgmp)
}

pub fn run(args: Args) -> Result<()> {
    let rgmp = build_rgmp(&args.skills, args.rules.as_deref(), args.refine)?;
    let rgb = image::open(&args.image)
        .with_context(|| format!("reading image {}", args.image.display()))?
        .into_rgb8();
    let camera = match &args.camera {
        Some(p) => load_camera(p)?,
        None => Camera::head(rgb.width(), rgb.height()),
    };
    let depth = match &args.depth {
        Some(p) => Some(load_depth(p, rgb.width(), rgb.height())?),
        None => None,
    };
    let obs = Observation { rgb, depth, camera };
    let trace = rgmp
        .step(&args.instruction, &obs)
        .with_context(|| format!("running the pipeline on {}", args.image.display()))?;
    if args.rrd.is_some() || args.connect.is_some() {
        let sink = rgmp_rerun::sink(args.rrd.as_deref(), args.connect.as_deref());
        let logger = rgmp_rerun::TraceLogger::new(sink, &rgmp.skills, &rgmp.robot)?;
        logger.log_trace(0, std::sync::Arc::new(trace.clone()));
        logger.finish().context("writing the Rerun recording")?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&trace)?);
    } else {
        print_trace(&trace);
    }
    Ok(())
}

fn joints(q: &rgmp::JointTarget) -> String {
    q.0.iter()
        .map(|v| format!("{v:+.3}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The human-readable summary of a step.
pub fn print_trace(t: &Trace) {
    let g = &t.gss;
    let b = g.target.bbox_px;
    println!("instruction  {:?}", t.instruction);
    println!(
        "target       {} at [{:.0}, {:.0}, {:.0}, {:.0}] (score {:.2}, grounder {})",
        g.target.label, b[0], b[1], b[2], b[3], g.target.score, g.grounder
    );
    println!(
        "skill        {} — rule {} ({})",
        t.skill,
        g.fired_rule.as_deref().unwrap_or("-"),
        g.reason
    );
    println!(
        "a_in         [{}] rad (ARGN{})",
        joints(&t.a_in),
        if t.used_mask {
            ", with the target mask"
        } else {
            ""
        }
    );
    let r = &t.refinement;
    let d = r.distances.get(r.component).copied().unwrap_or(f64::NAN);
    println!(
        "a*           [{}] rad (GMM {}: component {} at Mahalanobis {d:.2}{})",
        joints(&t.a_star),
        r.mode,
        r.component,
        if r.moved { "" } else { ", unchanged" }
    );
    println!(
        "TCP          a_in ({:.3}, {:.3}, {:.3}) m → a* ({:.3}, {:.3}, {:.3}) m",
        t.tcp_a_in[0],
        t.tcp_a_in[1],
        t.tcp_a_in[2],
        t.tcp_a_star[0],
        t.tcp_a_star[1],
        t.tcp_a_star[2]
    );
    let m = &t.timings;
    println!(
        "timings      GSS {:.1} ms, ARGN {:.1} ms, GMM {:.3} ms, FK {:.2} ms, total {:.1} ms",
        m.gss_ms, m.argn_ms, m.gmm_ms, m.fk_ms, m.total_ms
    );
}
