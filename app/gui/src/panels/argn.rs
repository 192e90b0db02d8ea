//! The ARGN panel: each stage's decay map as a heat map with a colour bar and the value under
//! the cursor, a_in beside a* and the expert's target joint by joint, and the skill's readout.

use super::{deg, rgb_image, UiCache, A_IN, A_STAR, EXPERT};
use crate::state::{Action, AppState};
use egui::{pos2, Color32, Rect, Sense, Ui, Vec2};
use rgmp::argn::colormap;

pub fn show(state: &AppState, cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let Some(t) = &state.trace else {
        ui.label("No trace yet: type an instruction and press Enter.");
        return Vec::new();
    };
    if let Some(p) = &state.pipeline {
        if let Ok(m) = p.skills.get(t.skill) {
            let head = m.predictor.argn().map_or("no ARGN".to_string(), |a| {
                format!("{:?} head", a.config().head)
            });
            ui.label(format!(
                "skill {} · method {} · {head} · target mask channel {} · {} parameters · val \
                 MSE {}",
                t.skill,
                m.meta.method,
                if m.meta.target_channel { "on" } else { "off" },
                m.predictor.parameter_count(),
                m.meta.val_mse.map_or("—".into(), |v| format!(
                    "{v:.3} (mean baseline {:.3})",
                    m.meta.mean_baseline_val_mse.unwrap_or(f64::NAN)
                ))
            ));
            ui.label(format!(
                "readout: {} · regresses {} · started from {}",
                rgmp::skills::readout_summary(m.meta.readout.as_ref()),
                m.meta.target_space.describe(),
                rgmp::skills::backbone_summary(m.meta.backbone.as_deref())
            ));
        }
    }
    ui.strong("Decay maps (mean over channels; small = long memory)");
    if t.decay_maps.is_empty() {
        ui.label("this network has no spatial mixing (or is a baseline): no decay maps");
    }
    ui.horizontal_wrapped(|ui| {
        for (k, m) in t.decay_maps.iter().enumerate() {
            ui.vertical(|ui| {
                let names = [
                    "argn-decay-1",
                    "argn-decay-2",
                    "argn-decay-3",
                    "argn-decay-4",
                ];
                let tex = cache.texture(ui.ctx(), names[k.min(3)], state.trace_version, || {
                    rgb_image(&m.heat_image())
                });
                let side = 150.0;
                let aspect = m.height as f32 / m.width.max(1) as f32;
                let r = ui.add(
                    egui::Image::new((tex.id(), Vec2::new(side, side * aspect)))
                        .sense(Sense::hover()),
                );
                let (lo, hi) = m.range();
                // Colour bar.
                let (bar, _) = ui.allocate_exact_size(Vec2::new(side, 10.0), Sense::hover());
                let p = ui.painter();
                let n = 32;
                for i in 0..n {
                    let c = colormap(i as f32 / (n - 1) as f32);
                    let x0 = bar.min.x + bar.width() * i as f32 / n as f32;
                    let x1 = bar.min.x + bar.width() * (i + 1) as f32 / n as f32;
                    p.rect_filled(
                        Rect::from_min_max(pos2(x0, bar.min.y), pos2(x1, bar.max.y)),
                        0.0,
                        Color32::from_rgb(c[0], c[1], c[2]),
                    );
                }
                ui.label(format!(
                    "stage {} ({}×{}) {lo:.3} … {hi:.3}",
                    m.stage, m.width, m.height
                ));
                if let Some(h) = r.hover_pos() {
                    let u = (h.x - r.rect.min.x) / r.rect.width();
                    let v = (h.y - r.rect.min.y) / r.rect.height();
                    ui.label(format!("value {:.4}", m.sample(u, v)));
                }
            });
        }
    });
    ui.separator();
    ui.strong("Joint targets");
    let a_star = state.a_star().unwrap_or(t.a_star);
    let expert = state.expert();
    egui::Grid::new("argn-joints").striped(true).show(ui, |ui| {
        ui.strong("joint");
        ui.colored_label(A_IN, "a_in (ARGN)");
        ui.colored_label(A_STAR, "a* (GMM)");
        ui.colored_label(EXPERT, "expert");
        ui.strong("a_in − expert");
        ui.end_row();
        let names = state.robot.joint_names();
        for (i, name) in names.iter().enumerate() {
            ui.label(format!("{} {}", i + 1, name));
            ui.label(deg(t.a_in.0[i]));
            ui.label(deg(a_star.0[i]));
            match expert {
                Some(e) => {
                    ui.label(deg(e.0[i]));
                    ui.label(deg(t.a_in.0[i] - e.0[i]));
                }
                None => {
                    ui.label("—");
                    ui.label("—");
                }
            }
            ui.end_row();
        }
    });
    if let Some(truth) = &t.truth {
        let verdict = |ok: bool| if ok { "holds" } else { "fails" };
        let ex = &truth.execution;
        let lift = if rgmp::physics::fell_off_table(ex.lift_m) {
            "fell off the table".to_string()
        } else {
            format!("lift {:.1} mm", ex.lift_m * 1e3)
        };
        ui.label(format!(
            "physics execution of a*: {} ({lift}); of a_in: {}",
            verdict(ex.success),
            verdict(truth.execution_a_in.success),
        ));
        ui.label(format!(
            "explainer: TCP {:.1} mm from the grasp point",
            truth.explain.position_error_m * 1e3
        ));
        for r in ex.reasons() {
            ui.colored_label(super::BAD, r);
        }
    }
    Vec::new()
}
