//! The GSS panel: the decision as tables — target, cues (metric size, circularity, aspect,
//! posture, clearance), every rule tested with its inputs and result, the rule that fired, the
//! VLM's raw replies when one was used, and any fallback in red.

use super::{opt, UiCache, BAD};
use crate::state::{Action, AppState};
use egui::{Color32, RichText, Ui};
use rgmp::gss::MetricSource;

pub fn show(state: &AppState, _cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let Some(t) = &state.trace else {
        ui.label("No trace yet: type an instruction and press Enter.");
        return Vec::new();
    };
    let g = &t.gss;
    egui::ScrollArea::vertical()
        .id_salt("gss-scroll")
        .show(ui, |ui| {
            ui.heading(format!("GSS: {:?}", g.instruction));
            egui::Grid::new("gss-target").striped(true).show(ui, |ui| {
                let row = |ui: &mut Ui, k: &str, v: String| {
                    ui.label(k);
                    ui.label(v);
                    ui.end_row();
                };
                row(
                    ui,
                    "target",
                    format!("{} (score {:.2})", g.target.label, g.target.score),
                );
                let b = g.target.bbox_px;
                row(
                    ui,
                    "box (px)",
                    format!("[{:.0}, {:.0}, {:.0}, {:.0}]", b[0], b[1], b[2], b[3]),
                );
                row(
                    ui,
                    "instance",
                    g.target
                        .instance
                        .map_or("—".into(), |i| format!("#{i} of {}", g.instances.len())),
                );
                ui.label("skill");
                ui.label(RichText::new(g.skill.as_str()).strong());
                ui.end_row();
                row(
                    ui,
                    "fired rule",
                    g.fired_rule.clone().unwrap_or_else(|| "—".into()),
                );
                row(ui, "reason", g.reason.clone());
                row(
                    ui,
                    "stages",
                    format!("{} · {} · {}", g.segmenter, g.grounder, g.selector),
                );
                if let Some(truth) = &t.truth {
                    row(
                        ui,
                        "ground truth",
                        format!(
                            "{} needs {} · box IoU {:.2}",
                            truth.object, truth.skill, truth.iou
                        ),
                    );
                }
            });
            // Fallbacks are never silent.
            let c = &g.cues;
            let mut fallbacks = Vec::new();
            match c.metric_source {
                MetricSource::Depth => {}
                MetricSource::TablePlane => fallbacks
                    .push("no depth: metric cues from the table plane (RGB only)".to_string()),
                MetricSource::None => {
                    fallbacks.push("no metric cues (mask too small or off the table)".into())
                }
            }
            if g.fired_rule.is_none() && g.selector.contains("rule") {
                fallbacks.push("no rule fired".into());
            }
            if c.occluded {
                fallbacks.push("the target is occluded: metric cues are less reliable".into());
            }
            if !t.used_mask {
                fallbacks.push("ARGN ran without the target mask".into());
            }
            if t.truth.is_none() {
                fallbacks
                    .push("no ground truth: the instruction names no object on the table".into());
            }
            for f in fallbacks {
                ui.colored_label(BAD, format!("! {f}"));
            }

            ui.separator();
            ui.strong("Cues of the target");
            egui::Grid::new("gss-cues").striped(true).show(ui, |ui| {
                let mut row = |k: &str, v: String| {
                    ui.label(k);
                    ui.label(v);
                    ui.end_row();
                };
                row("metric source", format!("{:?}", c.metric_source));
                row("width", opt(c.width_m, "mm", 1e3));
                row("depth", opt(c.depth_m, "mm", 1e3));
                row("height", opt(c.height_m, "mm", 1e3));
                row("circularity", format!("{:.3}", c.circularity));
                row("aspect", format!("{:.2}", c.aspect_ratio));
                row("solidity", format!("{:.2}", c.solidity));
                row("posture", c.posture.as_str().to_string());
                row("clearance", opt(c.clearance_m, "mm", 1e3));
                row("approach turn", opt(c.approach_turn_deg, "°", 1.0));
                row("approach pitch", opt(c.approach_pitch_deg, "° down", 1.0));
                row(
                    "grasp anchor",
                    c.grasp_anchor_world.map_or("—".into(), |[x, y, z]| {
                        format!("({:.0}, {:.0}, {:.0}) mm", x * 1e3, y * 1e3, z * 1e3)
                    }),
                );
                row("distance", opt(c.distance_m, "mm", 1e3));
                row("area", format!("{:.0} px", c.area_px));
            });

            ui.separator();
            ui.strong(format!("Rules tested ({})", g.rule_trace.len()));
            egui::Grid::new("gss-rules").striped(true).show(ui, |ui| {
                ui.strong("rule");
                ui.strong("when");
                ui.strong("inputs");
                ui.strong("result");
                ui.end_row();
                for r in &g.rule_trace {
                    let fired = g.fired_rule.as_deref() == Some(r.rule.as_str());
                    let name = RichText::new(&r.rule);
                    ui.label(if fired {
                        name.strong().color(Color32::from_rgb(40, 205, 90))
                    } else {
                        name
                    });
                    ui.label(RichText::new(&r.when).monospace().size(11.0));
                    let inputs = r
                        .inputs
                        .iter()
                        .map(|(k, v)| match v.as_f64() {
                            Some(x) if !v.is_i64() && !v.is_u64() => format!("{k}={x:.3}"),
                            _ => format!("{k}={v}"),
                        })
                        .collect::<Vec<_>>()
                        .join(", ");
                    ui.label(RichText::new(inputs).size(11.0));
                    ui.label(if r.result {
                        RichText::new(format!("true -> {}", r.skill))
                            .color(Color32::from_rgb(40, 205, 90))
                    } else {
                        RichText::new("false").weak()
                    });
                    ui.end_row();
                }
            });
            if let Some(reply) = &g.target.raw_reply {
                ui.separator();
                ui.strong("VLM grounder reply");
                ui.label(RichText::new(reply).monospace());
            }
            if let Some(reply) = &g.selector_reply {
                ui.separator();
                ui.strong("VLM selector reply");
                ui.label(RichText::new(reply).monospace());
            }
            ui.separator();
            ui.strong(format!("Instances ({})", g.instances.len()));
            egui::Grid::new("gss-instances")
                .striped(true)
                .show(ui, |ui| {
                    for (i, inst) in g.instances.iter().enumerate() {
                        ui.label(format!("#{i}"));
                        ui.label(format!(
                            "{} ({:.2})",
                            inst.looks_like, inst.looks_like_score
                        ));
                        ui.label(format!(
                            "{} · h {}",
                            inst.cues.posture.as_str(),
                            opt(inst.cues.height_m, "mm", 1e3)
                        ));
                        ui.end_row();
                    }
                });
        });
    Vec::new()
}
