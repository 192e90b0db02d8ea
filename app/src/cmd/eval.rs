//! `rgmp eval`: the paper's protocol in the simulated world with a skill library — per object
//! Acc_s, Acc_t (physics) and Acc with 95 % Wilson intervals, a_in beside a*, failure counts,
//! as a table (or JSON with every trial's physics outcome), every trial optionally logged to
//! Rerun.

use super::common::{PipelineArgs, RerunArgs};
use anyhow::{bail, Context, Result};
use rgmp::eval::{evaluate, EvalReport, Protocol};
use rgmp::skills::Method;
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// The method the skill library must have been trained by (`rgmp train --method`):
    /// argn, mask-poly, cnn, transformer or diffusion. Checked against every skill's
    /// `skill.json`; without it, whichever
    /// the library has (printed with the report).
    #[arg(long)]
    pub method: Option<Method>,
    /// Target objects (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "fanta,coke,spray,hand")]
    pub objects: Vec<String>,
    /// Trials per object.
    #[arg(long, default_value_t = 20)]
    pub trials: usize,
    #[arg(long, default_value_t = 3)]
    pub seed: u64,
    /// At most this many distractors per scene.
    #[arg(long, default_value_t = 2)]
    pub distractors: usize,
    #[command(flatten)]
    pub rerun: RerunArgs,
    /// Print the report as JSON, with every trial (kept in memory until the end).
    #[arg(long)]
    pub json: bool,
    /// Do not print per-trial progress.
    #[arg(long)]
    pub quiet: bool,
    /// Write every trial and its trace as JSON lines here (`rgmp app --eval FILE` opens it).
    #[arg(long)]
    pub traces: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let rgmp = args.pipeline.build()?;
    let method = rgmp.skills.method().context("loading the skill library")?;
    if let Some(want) = args.method.filter(|w| *w != method) {
        bail!(
            "{}: its skills were trained by {method}, not {want} (train them with `rgmp train \
             --method {want}`)",
            args.pipeline.skills.display()
        );
    }
    let names: Vec<&str> = args.objects.iter().map(|s| s.trim()).collect();
    let mut protocol = Protocol::new(&names, args.trials, args.seed);
    protocol.max_distractors = args.distractors;
    // Only the JSON report lists every trial; otherwise the trials are printed (and written to
    // `--traces`) as they run and not kept, so a long evaluation's memory stays flat.
    protocol.keep_trials = args.json;
    let logger = args.rerun.logger(&rgmp)?;
    let quiet = args.quiet || args.json;
    let mut n = 0usize;
    let mut traces = match &args.traces {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let mut write_error: Option<std::io::Error> = None;
    let report = evaluate(&rgmp, &protocol, |trial, trace| {
        if let Some(w) = traces.as_mut() {
            let line =
                rgmp_gui::timeline::trace_line(trial, trace, [protocol.width, protocol.height]);
            if let Err(e) = writeln!(w, "{line}") {
                write_error.get_or_insert(e);
            }
        }
        if let (Some(l), Some(t)) = (&logger, trace) {
            l.log_trace(n as i64, Arc::new(t.clone()));
            l.log_trial(n as i64, trial);
        }
        n += 1;
        if !quiet {
            eprintln!("{}", trial_line(trial));
        }
    })
    .context("evaluating")?;
    if let (Some(p), Some(mut w)) = (&args.traces, traces) {
        if let Some(e) = write_error {
            return Err(e).with_context(|| format!("writing {}", p.display()));
        }
        w.flush()
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(l) = logger {
        l.finish().context("writing the Rerun recording")?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("method: {method}");
        print_report(&report);
    }
    Ok(())
}

/// One line per trial.
pub fn trial_line(t: &rgmp::eval::TrialResult) -> String {
    format!(
        "{:<14} trial {:>2}  {:<28} skill {:<10} {}  lift {:>5}  {}",
        t.object,
        t.trial,
        format!("{:?}", t.instruction),
        t.chosen_skill.map_or("-".to_string(), |s| s.to_string()),
        if t.skill_ok && t.executed {
            "ok  "
        } else {
            "FAIL"
        },
        t.physics.as_ref().map_or("-".to_string(), |p| {
            if rgmp::physics::fell_off_table(p.lift_m) {
                "fell".to_string()
            } else {
                format!("{:.0}mm", p.lift_m * 1e3)
            }
        }),
        t.failure.as_deref().unwrap_or("")
    )
}

pub fn print_report(r: &EvalReport) {
    print!("{}", r.table());
    println!("median step {:.1} ms", r.median_step_ms);
}
