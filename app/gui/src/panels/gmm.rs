//! The GMM panel: the skill's components in end-effector space as XY and XZ projections with
//! 2σ ellipses, the demonstration points, a_in and a*; the Mahalanobis distance to every
//! component as bars; and the none / snap / project switch, which re-runs only the refinement
//! (through core's API) on the trace's a_in.

use super::{UiCache, A_IN, A_STAR, EXPERT};
use crate::state::{Action, AppState};
use egui::{Color32, Ui};
use egui_plot::{Bar, BarChart, Legend, Line, Plot, PlotPoints, Points};
use rgmp::gmm::RefineMode;

/// The 2σ ellipse of a 2×2 covariance around `c`.
fn ellipse(c: [f64; 2], cov: [[f64; 2]; 2]) -> Vec<[f64; 2]> {
    let (a, b, d) = (cov[0][0], cov[0][1], cov[1][1]);
    let tr = a + d;
    let det = a * d - b * b;
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    let (l1, l2) = (tr / 2.0 + disc, (tr / 2.0 - disc).max(0.0));
    let angle = if b.abs() > 1e-15 {
        (l1 - a).atan2(b)
    } else if a >= d {
        0.0
    } else {
        std::f64::consts::FRAC_PI_2
    };
    let (r1, r2) = (2.0 * l1.sqrt(), 2.0 * l2.sqrt());
    (0..=48)
        .map(|k| {
            let t = k as f64 / 48.0 * std::f64::consts::TAU;
            let (x, y) = (r1 * t.cos(), r2 * t.sin());
            [
                c[0] + x * angle.cos() - y * angle.sin(),
                c[1] + x * angle.sin() + y * angle.cos(),
            ]
        })
        .collect()
}

pub fn show(state: &AppState, _cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let mut actions = Vec::new();
    let Some(t) = &state.trace else {
        ui.label("No trace yet: type an instruction and press Enter.");
        return actions;
    };
    // The switch shows the refinement on display: the trace's own (for example an evaluation's,
    // run with another mode) until a mode is picked here.
    let shown = state.refinement().map_or(state.refine_mode, |r| r.mode);
    ui.horizontal(|ui| {
        ui.label("refinement:");
        for (mode, name) in [
            (RefineMode::None, "none"),
            (RefineMode::Snap, "snap"),
            (RefineMode::PROJECT, "project"),
        ] {
            if ui.selectable_label(shown.name() == name, name).clicked() && shown.name() != name {
                actions.push(Action::Refine(mode));
            }
        }
    });
    let Some(r) = state.refinement() else {
        return actions;
    };
    ui.label(format!(
        "mode {} · nearest component {} (most responsible {}) · moved {}{}",
        r.mode,
        r.component,
        r.most_responsible,
        r.moved,
        r.radius
            .map_or(String::new(), |x| format!(" · radius {x:.2}"))
    ));
    let Some(view) = state.gmm_views.get(&t.skill) else {
        ui.label(format!("no mixture view for {}", t.skill));
        return actions;
    };
    let a_star_tcp: [f64; 3] = state
        .a_star_poses()
        .map(|p| p.world_from_tcp.translation.vector.into())
        .unwrap_or(t.tcp_a_star);
    let expert_tcp: Option<[f64; 3]> = t
        .poses
        .expert
        .as_ref()
        .map(|p| p.world_from_tcp.translation.vector.into());
    let h = ((ui.available_height() - 200.0) / 1.0).clamp(150.0, 320.0);
    let w = (ui.available_width() / 2.0 - 8.0).max(120.0);
    ui.horizontal(|ui| {
        for (name, (i, j)) in [
            ("XY (top view)", (0usize, 1usize)),
            ("XZ (side view)", (0, 2)),
        ] {
            ui.vertical(|ui| {
                ui.label(format!("{name}, metres"));
                Plot::new(format!("gmm-{name}"))
                    .width(w)
                    .height(h)
                    .data_aspect(1.0)
                    .legend(Legend::default())
                    .x_axis_label(["x", "y", "z"][i])
                    .y_axis_label(["x", "y", "z"][j])
                    .show(ui, |p| {
                        let pts: PlotPoints = view.points.iter().map(|q| [q[i], q[j]]).collect();
                        p.points(
                            Points::new("demonstrations", pts)
                                .radius(2.0)
                                .color(Color32::GRAY),
                        );
                        for (k, c) in view.components.iter().enumerate() {
                            let cov = [
                                [c.covariance[i][i], c.covariance[i][j]],
                                [c.covariance[j][i], c.covariance[j][j]],
                            ];
                            let (colour, name) = if k == r.component {
                                (
                                    Color32::from_rgb(240, 60, 200),
                                    format!("nearest: component {k} (2σ)"),
                                )
                            } else {
                                (
                                    Color32::from_rgb(110, 110, 240),
                                    "components (2σ)".to_string(),
                                )
                            };
                            p.line(
                                Line::new(
                                    name,
                                    PlotPoints::from(ellipse([c.centre[i], c.centre[j]], cov)),
                                )
                                .color(colour),
                            );
                        }
                        p.points(
                            Points::new("a_in", vec![[t.tcp_a_in[i], t.tcp_a_in[j]]])
                                .radius(5.0)
                                .color(A_IN),
                        );
                        p.points(
                            Points::new("a*", vec![[a_star_tcp[i], a_star_tcp[j]]])
                                .radius(5.0)
                                .color(A_STAR),
                        );
                        if let Some(e) = expert_tcp {
                            p.points(
                                Points::new("expert", vec![[e[i], e[j]]])
                                    .radius(5.0)
                                    .color(EXPERT),
                            );
                        }
                    });
            });
        }
    });
    ui.label("Mahalanobis distance of a_in to each component");
    Plot::new("gmm-distances")
        .height(140.0)
        .x_axis_label("component")
        .y_axis_label("distance")
        .show(ui, |p| {
            let bars = r
                .distances
                .iter()
                .enumerate()
                .map(|(k, d)| {
                    Bar::new(k as f64, *d).fill(if k == r.component {
                        Color32::from_rgb(240, 60, 200)
                    } else {
                        Color32::from_rgb(110, 110, 240)
                    })
                })
                .collect();
            p.bar_chart(BarChart::new("distance", bars));
        });
    actions
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_diagonal_ellipse_spans_two_sigma() {
        let e = super::ellipse([1.0, 2.0], [[4.0, 0.0], [0.0, 1.0]]);
        let max_x = e.iter().map(|p| p[0]).fold(f64::MIN, f64::max);
        let max_y = e.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
        assert!((max_x - 5.0).abs() < 1e-9, "{max_x}");
        assert!((max_y - 4.0).abs() < 0.01, "{max_y}");
    }
}
