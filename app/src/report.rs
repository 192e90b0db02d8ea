//! `report.md` of `rgmp demo`: the evaluation table, training curves (PNG per skill), stage
//! timings and a decay-map overlay. Reads traces and the skill library; computes nothing of the
//! pipeline.

use crate::plot::{self, LineChart, Series};
use anyhow::{Context, Result};
use image::RgbImage;
use rgmp::argn::EpochStats;
use rgmp::eval::EvalReport;
use rgmp::pipeline::Trace;
use rgmp::skills::{backbone_summary, readout_summary, Method, SkillLibrary};
use rgmp::Skill;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// How the demo ran.
#[derive(Debug, Clone)]
pub struct DemoSettings {
    pub quick: bool,
    pub seed: u64,
    pub demos_per_skill: usize,
    pub epochs: usize,
    pub preset: String,
    pub trials: usize,
    pub refine: String,
    pub collect_s: f64,
    pub train_s: f64,
    pub eval_s: f64,
    pub total_s: f64,
}

/// A baseline evaluated beside ARGN on the same protocol (the same scenes).
pub struct BaselineRun<'a> {
    pub method: Method,
    pub skills: &'a SkillLibrary,
    pub eval: &'a EvalReport,
    /// Training and evaluation, seconds.
    pub train_s: f64,
    pub eval_s: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Writes `report.md` and its pictures into `dir`; returns the report's path.
pub fn write_demo_report(
    dir: &Path,
    s: &DemoSettings,
    skills: &SkillLibrary,
    eval: &EvalReport,
    traces: &[std::sync::Arc<Trace>],
    shown: Option<&Trace>,
    baselines: &[BaselineRun],
) -> Result<PathBuf> {
    let mut md = String::new();
    let _ = writeln!(md, "# rgmp demo\n");
    let _ = writeln!(
        md,
        "{} run, seed {}: {} scripted demonstrations per skill, `{}` ARGN with the GSS target \
         mask, up to {} epochs, GMM K = 6 with `{}` refinement; {} trials per object in new \
         scenes with up to two distractors.\n",
        if s.quick { "Quick" } else { "Default" },
        s.seed,
        s.demos_per_skill,
        s.preset,
        s.epochs,
        s.refine,
        s.trials
    );
    let _ = writeln!(md, "## Evaluation\n");
    let _ = writeln!(
        md,
        "Acc_s: GSS chose the object's skill. Acc_t: among the trials with the right skill, the \
         grasp lifted the object in physics (rapier3d: the target ends ≥ 3 cm up, held between \
         both fingers, no link touching the table or another object, nothing else moved more \
         than 1 cm). Acc = Acc_s × Acc_t. Brackets: 95 % Wilson intervals. Acc (a_in): the \
         network's target before GMM refinement, executed the same way. Failures: trials per \
         reason.\n"
    );
    let _ = writeln!(md, "Method: `{}`.\n", skills.method()?);
    md.push_str(&eval.table());
    if !baselines.is_empty() {
        let _ = writeln!(md, "\n### Beside the baselines\n");
        let _ = writeln!(
            md,
            "The same scenes, GSS decisions, GMM refinement and physics; only a_in's predictor \
             differs. `mask-poly`: a ridge-fitted cubic in the GSS mask's centroid with its size \
             and spread, and GSS's measured target geometry (footprint centre, height, axis), \
             which ARGN's readout reads too; no network.\n"
        );
        md.push_str(&method_comparison(eval, baselines));
        for b in baselines {
            let _ = writeln!(md, "\n`{}` in full:\n", b.method);
            md.push_str(&b.eval.table());
        }
    }
    let _ = writeln!(md, "\n### Trials\n");
    let _ = writeln!(
        md,
        "| object | trial | scene seed | skill | a* | lift mm | slip mm | contacts | a_in | why |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for t in &eval.trials {
        let (lift, slip, contacts) = match &t.physics {
            Some(p) => (
                if rgmp::physics::fell_off_table(p.lift_m) {
                    "fell off".to_string()
                } else {
                    format!("{:.1}", p.lift_m * 1e3)
                },
                p.slip_m.map_or("–".into(), |v| format!("{:.1}", v * 1e3)),
                if p.contacts.is_empty() {
                    "–".to_string()
                } else {
                    p.contacts
                        .iter()
                        .map(|c| format!("{}–{}", c.link, c.other))
                        .collect::<Vec<_>>()
                        .join(", ")
                },
            ),
            None => ("–".into(), "–".into(), "–".into()),
        };
        let mut why = t.failure.clone().unwrap_or_default();
        if !t.executed && !t.explain.is_empty() {
            why = format!("{why} (explainer: {})", t.explain.join("; "));
        }
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            t.object,
            t.trial,
            t.scene_seed,
            t.chosen_skill.map_or("–".to_string(), |s| s.to_string()),
            if t.executed { "ok" } else { "FAIL" },
            lift,
            slip,
            contacts,
            if t.executed_a_in { "ok" } else { "FAIL" },
            why.replace('|', "/")
        );
    }
    let _ = writeln!(md, "\n## Training\n");
    let _ = writeln!(
        md,
        "| skill | method | demos | objects | starts from | epochs (best) | val MSE | mean predictor | readout | regresses | train s |\n|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let libraries = std::iter::once(skills).chain(baselines.iter().map(|b| b.skills));
    for library in libraries {
        for skill in library.skills() {
            let m = &library.get(skill)?.meta;
            let _ = writeln!(
                md,
                "| {skill} | {} | {} | {} | {} | {} ({}) | {} | {} | {} | {} | {:.0} |",
                m.method,
                match m.anchor_outliers {
                    0 => m.demos.to_string(),
                    n => format!("{} ({n} anchor outliers left out)", m.demos),
                },
                m.objects.join(", "),
                backbone_summary(m.backbone.as_deref()),
                m.epochs,
                m.best_epoch,
                m.val_mse.map_or("-".into(), |v| format!("{v:.3}")),
                m.mean_baseline_val_mse
                    .map_or("-".into(), |v| format!("{v:.3}")),
                readout_summary(m.readout.as_ref()),
                m.target_space.describe(),
                m.train_seconds
            );
        }
    }
    md.push('\n');
    for skill in skills.skills() {
        let m = &skills.get(skill)?.meta;
        let name = format!("curves_{skill}.png");
        curves(skill, &m.history)?
            .save(dir.join(&name))
            .with_context(|| format!("writing {}", dir.join(&name).display()))?;
        let _ = writeln!(
            md,
            "![{skill} training curves: training loss and validation MSE per epoch]({name})\n"
        );
    }
    let _ = writeln!(md, "## Timings\n");
    let _ = writeln!(
        md,
        "Collecting {:.0} s, training {:.0} s, evaluating {:.0} s{}, total {:.0} s.\n",
        s.collect_s,
        s.train_s,
        s.eval_s,
        baselines
            .iter()
            .map(|b| format!(
                ", `{}` training {:.0} s and evaluating {:.0} s",
                b.method, b.train_s, b.eval_s
            ))
            .collect::<String>(),
        s.total_s
    );
    let _ = writeln!(
        md,
        "Median per step over {} steps: camera correction {:.1} ms, GSS {:.1} ms, ARGN {:.1} ms, \
         GMM {:.3} ms, FK {:.2} ms, total {:.1} ms (including the physics execution of a* and \
         a_in).\n",
        traces.len(),
        median(traces.iter().map(|t| t.timings.calib_ms).collect()),
        median(traces.iter().map(|t| t.timings.gss_ms).collect()),
        median(traces.iter().map(|t| t.timings.argn_ms).collect()),
        median(traces.iter().map(|t| t.timings.gmm_ms).collect()),
        median(traces.iter().map(|t| t.timings.fk_ms).collect()),
        median(traces.iter().map(|t| t.timings.total_ms).collect()),
    );
    if let Some(t) = shown {
        let _ = writeln!(md, "## Decay maps\n");
        let _ = writeln!(
            md,
            "ARGN's adaptive decay (Eq. 2, mean over channels; low = long memory) for {:?}, \
             stages 1–3 over the camera image:\n",
            t.instruction
        );
        let pic = decay_strip(t);
        pic.save(dir.join("decay_overlay.png"))
            .with_context(|| format!("writing {}", dir.join("decay_overlay.png").display()))?;
        let _ = writeln!(md, "![decay overlay](decay_overlay.png)\n");
    }
    let _ = writeln!(
        md,
        "## Files\n\n- `demo.rrd`: every trial (open with `rerun demo.rrd`)\n- `skills/`: the \
         skill library (`rgmp run --skills`, `rgmp eval --skills`)\n- `demos/`: the \
         demonstrations (MCAP)"
    );
    let path = dir.join("report.md");
    std::fs::write(&path, md).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Acc and Acc (a_in) per object, ARGN beside each baseline.
pub fn method_comparison<'a>(argn: &EvalReport, baselines: &[BaselineRun<'a>]) -> String {
    let mut s = String::from("| object | argn Acc |");
    for b in baselines {
        let _ = write!(s, " {} Acc |", b.method);
    }
    s.push_str(" argn Acc (a_in) |");
    for b in baselines {
        let _ = write!(s, " {} Acc (a_in) |", b.method);
    }
    s.push('\n');
    // Object, ARGN's Acc, each baseline's, ARGN's Acc (a_in), each baseline's.
    s.push_str(&"|---".repeat(3 + 2 * baselines.len()));
    s.push_str("|\n");
    for o in &argn.objects {
        let find = |r: &'a EvalReport| r.objects.iter().find(|x| x.object == o.object);
        let _ = write!(s, "| {} | {} |", o.object, o.acc);
        for b in baselines {
            let _ = write!(
                s,
                " {} |",
                find(b.eval).map_or("–".into(), |x| x.acc.to_string())
            );
        }
        let _ = write!(s, " {} |", o.acc_a_in);
        for b in baselines {
            let _ = write!(
                s,
                " {} |",
                find(b.eval).map_or("–".into(), |x| x.acc_a_in.to_string())
            );
        }
        s.push('\n');
    }
    s
}

/// The three stages' overlays side by side, each at the image's size.
pub fn decay_strip(t: &Trace) -> RgbImage {
    let (w, h) = t.image.dimensions();
    let n = t.decay_maps.len().max(1) as u32;
    let mut out = RgbImage::new(w * n, h);
    if t.decay_maps.is_empty() {
        image::imageops::replace(&mut out, &t.image, 0, 0);
    }
    for (i, m) in t.decay_maps.iter().enumerate() {
        let o = m.overlay(&t.image, 0.6);
        image::imageops::replace(&mut out, &o, (i as u32 * w) as i64, 0);
    }
    out
}

/// The training curves of one skill: training loss and validation MSE per epoch, with axes,
/// ticks, units and a legend (on a log scale when the losses span a decade).
pub fn curves(skill: Skill, history: &[EpochStats]) -> Result<RgbImage> {
    let epochs = |f: &dyn Fn(&EpochStats) -> Option<f64>| -> Vec<(f64, f64)> {
        history
            .iter()
            .filter_map(|e| f(e).map(|v| (e.epoch as f64, v)))
            .collect()
    };
    let values: Vec<f64> = history
        .iter()
        .flat_map(|e| std::iter::once(e.train_loss).chain(e.val_mse))
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let (lo, hi) = values
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
    LineChart {
        title: format!("{skill}: ARGN training"),
        x_label: "epoch".into(),
        y_label: "MSE (normalised joint units²)".into(),
        // A log scale once the losses span a decade.
        log_y: hi > 10.0 * lo,
        series: vec![
            Series::new("training loss", plot::BLUE, epochs(&|e| Some(e.train_loss))),
            Series::new("validation MSE", plot::ORANGE, epochs(&|e| e.val_mse)),
        ],
    }
    .render(640, 360)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_draw_both_series() {
        let history: Vec<EpochStats> = (1..=5)
            .map(|e| EpochStats {
                epoch: e,
                train_loss: 1.0 / e as f64,
                val_mse: Some(1.2 / e as f64),
                learning_rate: 1e-3,
                seconds: 1.0,
            })
            .collect();
        let img = curves(Skill::SideGrasp, &history).unwrap();
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        assert!(count(plot::BLUE) > 50);
        assert!(count(plot::ORANGE) > 50);
    }
}
