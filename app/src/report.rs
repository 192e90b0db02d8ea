//! `report.md` of `rgmp demo`: the evaluation table, training curves (PNG per skill), stage
//! timings and a decay-map overlay. Reads traces and the skill library; computes nothing of the
//! pipeline.

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use rgmp::argn::EpochStats;
use rgmp::eval::EvalReport;
use rgmp::pipeline::Trace;
use rgmp::skills::SkillLibrary;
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
    md.push_str(&eval.table());
    let _ = writeln!(md, "\n### Trials\n");
    let _ = writeln!(
        md,
        "| object | trial | scene seed | skill | a* | lift mm | slip mm | contacts | a_in | why |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for t in &eval.trials {
        let (lift, slip, contacts) = match &t.physics {
            Some(p) => (
                format!("{:.1}", p.lift_m * 1e3),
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
        "| skill | demos | objects | epochs (best) | val MSE | mean predictor | train s |\n|---|---|---|---|---|---|---|"
    );
    for skill in skills.skills() {
        let m = &skills.get(skill)?.meta;
        let _ = writeln!(
            md,
            "| {skill} | {} | {} | {} ({}) | {} | {} | {:.0} |",
            m.demos,
            m.objects.join(", "),
            m.epochs,
            m.best_epoch,
            m.val_mse.map_or("-".into(), |v| format!("{v:.3}")),
            m.mean_baseline_val_mse
                .map_or("-".into(), |v| format!("{v:.3}")),
            m.train_seconds
        );
    }
    md.push('\n');
    for skill in skills.skills() {
        let m = &skills.get(skill)?.meta;
        let name = format!("curves_{skill}.png");
        curves(&m.history)
            .save(dir.join(&name))
            .with_context(|| format!("writing {}", dir.join(&name).display()))?;
        let _ = writeln!(
            md,
            "![{skill} training curve: training loss (blue), validation MSE (orange)]({name})\n"
        );
    }
    let _ = writeln!(md, "## Timings\n");
    let _ = writeln!(
        md,
        "Collecting {:.0} s, training {:.0} s, evaluating {:.0} s, total {:.0} s.\n",
        s.collect_s, s.train_s, s.eval_s, s.total_s
    );
    let _ = writeln!(
        md,
        "Median per step over {} steps: GSS {:.1} ms, ARGN {:.1} ms, GMM {:.3} ms, FK {:.2} ms, \
         total {:.1} ms (including the physics execution of a* and a_in).\n",
        traces.len(),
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

/// A small line chart of training loss and validation MSE per epoch.
pub fn curves(history: &[EpochStats]) -> RgbImage {
    let (w, h) = (480u32, 240u32);
    let (l, r, t, b) = (40.0f64, 10.0f64, 10.0f64, 25.0f64);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let axis = Rgb([90, 90, 90]);
    line(&mut img, (l, t), (l, h as f64 - b), axis);
    line(
        &mut img,
        (l, h as f64 - b),
        (w as f64 - r, h as f64 - b),
        axis,
    );
    let values: Vec<f64> = history
        .iter()
        .flat_map(|e| std::iter::once(e.train_loss).chain(e.val_mse))
        .filter(|v| v.is_finite())
        .collect();
    let top = values.iter().copied().fold(0.0, f64::max).max(1e-9);
    let n = history.len().max(2) as f64;
    let at = |i: usize, v: f64| {
        (
            l + (w as f64 - l - r) * i as f64 / (n - 1.0),
            (h as f64 - b) - (h as f64 - b - t) * (v / top).clamp(0.0, 1.0),
        )
    };
    // Horizontal grid at quarters of the top value.
    for q in 1..=4 {
        let y = at(0, top * q as f64 / 4.0).1;
        line(&mut img, (l, y), (w as f64 - r, y), Rgb([225, 225, 225]));
    }
    let series = |img: &mut RgbImage, f: &dyn Fn(&EpochStats) -> Option<f64>, c: Rgb<u8>| {
        let pts: Vec<(f64, f64)> = history
            .iter()
            .enumerate()
            .filter_map(|(i, e)| f(e).filter(|v| v.is_finite()).map(|v| at(i, v)))
            .collect();
        for p in pts.windows(2) {
            line(img, p[0], p[1], c);
        }
    };
    series(&mut img, &|e| Some(e.train_loss), Rgb([31, 119, 180]));
    series(&mut img, &|e| e.val_mse, Rgb([255, 127, 14]));
    img
}

fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for s in 0..=steps {
        let f = s as f64 / steps as f64;
        let (x, y) = (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f);
        for (dx, dy) in [(0i64, 0i64), (0, 1)] {
            let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
            if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                img.put_pixel(px as u32, py as u32, c);
            }
        }
    }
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
        let img = curves(&history);
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        assert!(count([31, 119, 180]) > 50);
        assert!(count([255, 127, 14]) > 50);
    }
}
