//! `rgmp run`: one pipeline step (GSS → ARGN → GMM) on a user's image with a skill library;
//! prints the decision, a_in, a*, the component and timings, optionally as JSON and to Rerun.

use super::common::{CameraArgs, PipelineArgs, RerunArgs};
use anyhow::{Context, Result};
use rgmp::pipeline::{Observation, Trace};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// What the user asked for, e.g. "I want Fanta".
    #[arg(long)]
    pub instruction: String,
    /// RGB image (PNG or JPEG).
    #[arg(long)]
    pub image: PathBuf,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub camera: CameraArgs,
    #[command(flatten)]
    pub rerun: RerunArgs,
    /// Print the trace as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let rgmp = args.pipeline.build()?;
    let rgb = rgmp::image_input::read_image(&args.image).context("reading the image")?;
    let (camera, depth) = args.camera.load(rgb.width(), rgb.height())?;
    let obs = Observation { rgb, depth, camera };
    let trace = rgmp
        .step(&args.instruction, &obs)
        .with_context(|| format!("running the pipeline on {}", args.image.display()))?;
    if let Some(logger) = args.rerun.logger(&rgmp)? {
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
    if let Some(s) = &t.stabilization {
        let [rx, ry, rz] = s.rotation_deg;
        let [tx, ty] = s.translation_mm;
        println!(
            "camera       mounting error corrected: {rx:+.2}°, {ry:+.2}°, {rz:+.2}°, \
             {tx:+.1} mm, {ty:+.1} mm ({} table-edge points, {:.2} px RMS)",
            s.points, s.rms_px
        );
    }
    if let Some(why) = &t.stabilization_failed {
        println!("camera       NOT corrected (the image is used as it is): {why}");
    }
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
