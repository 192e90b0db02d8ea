//! The 3-D view panel: toggles, orbit (drag) / pan (right or middle drag) / zoom (scroll) /
//! reset, and the offscreen wgpu render shown as an image.

use super::{UiCache, A_IN, A_STAR, EXPERT};
use crate::state::{Action, AppState, View3d};
use crate::view3d::{self, gpu, mesh::SceneMesh};
use egui::{pos2, Rect, Sense, Ui, Vec2};
use std::sync::Arc;

pub fn show(state: &AppState, cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let mut actions = Vec::new();
    let mut v = state.view3d;
    ui.horizontal_wrapped(|ui| {
        ui.strong("3-D");
        ui.checkbox(&mut v.ghost_a_in, egui::RichText::new("a_in").color(A_IN));
        ui.checkbox(&mut v.ghost_a_star, egui::RichText::new("a*").color(A_STAR));
        ui.checkbox(
            &mut v.ghost_expert,
            egui::RichText::new("expert").color(EXPERT),
        );
        ui.checkbox(&mut v.frames, "TCP frames");
        ui.checkbox(&mut v.frustum, "camera");
        ui.checkbox(&mut v.gmm, "GMM 2σ");
        if ui.button("Reset view").clicked() {
            let d = View3d::default();
            v.yaw_deg = d.yaw_deg;
            v.pitch_deg = d.pitch_deg;
            v.distance = d.distance;
            v.target = d.target;
        }
    });
    let size = ui.available_size().max(Vec2::new(64.0, 64.0));
    let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
    let drag = if response.dragged_by(egui::PointerButton::Primary) {
        response.drag_delta()
    } else {
        Vec2::ZERO
    };
    let pan = if response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle)
    {
        response.drag_delta()
    } else {
        Vec2::ZERO
    };
    let zoom = if response.hovered() {
        ui.input(|i| i.smooth_scroll_delta.y)
    } else {
        0.0
    };
    if drag != Vec2::ZERO || pan != Vec2::ZERO || zoom != 0.0 {
        v = view3d::navigate(&v, drag, pan, zoom);
    }
    if v != state.view3d {
        actions.push(Action::View3d(v));
    }
    // The mesh is rebuilt only when what it shows changed.
    let key = state.scene_version * 64 + view_key(&state.view3d);
    let mesh = match &cache.mesh {
        Some((k, m)) if *k == key => Arc::clone(m),
        _ => {
            let m = Arc::new(SceneMesh::build(state));
            cache.mesh = Some((key, Arc::clone(&m)));
            m
        }
    };
    let Some(tex) = cache.view3d_texture else {
        ui.painter().text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            format!(
                "the 3-D view needs the wgpu renderer ({} triangles ready)",
                mesh.triangles()
            ),
            egui::FontId::proportional(14.0),
            ui.visuals().text_color(),
        );
        return actions;
    };
    let ppp = ui.ctx().pixels_per_point();
    let px = [
        ((rect.width() * ppp) as u32).clamp(1, gpu::TEX_W),
        ((rect.height() * ppp) as u32).clamp(1, gpu::TEX_H),
    ];
    let draw = gpu::Draw {
        mesh,
        version: key,
        view_proj: view3d::view_proj(&state.view3d, px[0] as f32 / px[1] as f32),
        light: [0.3, -0.4, 1.0, 0.0],
        size: px,
    };
    ui.painter()
        .add(egui_wgpu::Callback::new_paint_callback(rect, draw));
    let uv = Rect::from_min_max(
        pos2(0.0, 0.0),
        pos2(
            px[0] as f32 / gpu::TEX_W as f32,
            px[1] as f32 / gpu::TEX_H as f32,
        ),
    );
    ui.painter().image(tex, rect, uv, egui::Color32::WHITE);
    actions
}

/// The toggles that change the geometry, as bits.
fn view_key(v: &View3d) -> u64 {
    [
        v.ghost_a_in,
        v.ghost_a_star,
        v.ghost_expert,
        v.frames,
        v.frustum,
        v.gmm,
    ]
    .iter()
    .enumerate()
    .map(|(i, b)| (*b as u64) << i)
    .sum()
}
