//! The camera panel: the current image with the trace's overlays (GSS target box and label,
//! target mask, every instance outline with its label, a decay map, the TCP at a_in / a* /
//! expert projected into the image) and, under the cursor, the instance, depth and decay value.

use super::{rgb_image, rgba_image, UiCache, A_IN, A_STAR, BAD, EXPERT};
use crate::state::{Action, AppState, DecayLayer};
use egui::{pos2, Color32, ColorImage, Rect, Sense, Stroke, StrokeKind, Ui, Vec2};
use k::nalgebra::Point3;
use rgmp::argn::stages_overlay;

pub fn show(state: &AppState, cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let mut actions = Vec::new();
    let mut l = state.layers;
    ui.horizontal_wrapped(|ui| {
        ui.strong("Camera");
        ui.checkbox(&mut l.target_box, "target box");
        ui.checkbox(&mut l.label, "label");
        ui.checkbox(&mut l.mask, "mask");
        ui.checkbox(&mut l.instances, "instances");
        ui.checkbox(&mut l.tcp_points, "TCP points");
        egui::ComboBox::from_label("decay")
            .selected_text(match l.decay {
                DecayLayer::Off => "off".to_string(),
                DecayLayer::Stage(s) => format!("stage {s}"),
                DecayLayer::Mean => "mean".to_string(),
            })
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut l.decay, DecayLayer::Off, "off");
                for s in 1..=3 {
                    ui.selectable_value(&mut l.decay, DecayLayer::Stage(s), format!("stage {s}"));
                }
                ui.selectable_value(&mut l.decay, DecayLayer::Mean, "mean");
            });
        ui.add(egui::Slider::new(&mut l.decay_opacity, 0.0..=1.0).text("opacity"));
    });
    if l != state.layers {
        actions.push(Action::Layers(l));
    }

    let current = state.trace_is_current();
    let trace = state.trace.as_ref().filter(|_| current);
    let (img, key) = match trace {
        Some(t) => (&t.image, state.trace_version * 2 + 1),
        None => (&state.observation.rgb, state.scene_id * 2),
    };
    let tex = cache.texture(ui.ctx(), "camera", key, || rgb_image(img));
    let (iw, ih) = (img.width() as f32, img.height() as f32);
    let avail = ui.available_size();
    let scale = (avail.x / iw)
        .min((avail.y - 22.0).max(60.0) / ih)
        .max(0.05);
    let size = Vec2::new(iw * scale, ih * scale);
    let response = ui.add(egui::Image::new((tex.id(), size)).sense(Sense::hover()));
    let rect = response.rect;
    let painter = ui.painter_at(rect);
    let to_screen =
        |x: f64, y: f64| pos2(rect.min.x + x as f32 * scale, rect.min.y + y as f32 * scale);

    if let Some(t) = trace {
        let gss = &t.gss;
        if l.decay != DecayLayer::Off && !t.decay_maps.is_empty() {
            let decay_key = state.trace_version * 8
                + match l.decay {
                    DecayLayer::Stage(s) => s as u64,
                    _ => 0,
                };
            let layer = l.decay;
            let maps = &t.decay_maps;
            let tex = cache.texture(ui.ctx(), "camera-decay", decay_key, || match layer {
                DecayLayer::Stage(s) => maps
                    .iter()
                    .find(|m| m.stage == s)
                    .map(|m| rgb_image(&m.heat_image()))
                    .unwrap_or_else(|| ColorImage::filled([1, 1], Color32::TRANSPARENT)),
                _ => stages_overlay(maps, img.width() / 4, img.height() / 4)
                    .map(|o| rgba_image(&o))
                    .unwrap_or_else(|| ColorImage::filled([1, 1], Color32::TRANSPARENT)),
            });
            let a = (l.decay_opacity * 255.0) as u8;
            painter.image(
                tex.id(),
                rect,
                Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
                Color32::from_white_alpha(a),
            );
        }
        if l.mask && !gss.mask.is_empty() {
            let mask = &gss.mask;
            let tex = cache.texture(ui.ctx(), "camera-mask", state.trace_version, || {
                let [w, h] = mask.image_size();
                let mut c = ColorImage::filled([w as usize, h as usize], Color32::TRANSPARENT);
                for (x, y) in mask.pixels() {
                    c.pixels[y as usize * w as usize + x as usize] =
                        Color32::from_rgba_unmultiplied(40, 220, 255, 110);
                }
                c
            });
            painter.image(
                tex.id(),
                rect,
                Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
                Color32::WHITE,
            );
        }
        if l.instances {
            for (i, inst) in gss.instances.iter().enumerate() {
                let contour: Vec<egui::Pos2> = inst
                    .mask
                    .outer_contour()
                    .iter()
                    .map(|p| to_screen(p[0] as f64 + 0.5, p[1] as f64 + 0.5))
                    .collect();
                if contour.len() > 2 {
                    painter.add(egui::Shape::closed_line(
                        contour,
                        Stroke::new(1.5, Color32::from_rgb(250, 250, 120)),
                    ));
                }
                let b = inst.bbox_px;
                painter.text(
                    to_screen(b[0], b[3]) + Vec2::new(0.0, 2.0),
                    egui::Align2::LEFT_TOP,
                    format!("#{i} {} {:.2}", inst.looks_like, inst.looks_like_score),
                    egui::FontId::proportional(11.0),
                    Color32::from_rgb(250, 250, 120),
                );
            }
        }
        if l.target_box {
            let b = gss.target.bbox_px;
            painter.rect_stroke(
                Rect::from_min_max(to_screen(b[0], b[1]), to_screen(b[2], b[3])),
                0.0,
                Stroke::new(2.5, Color32::from_rgb(255, 60, 200)),
                StrokeKind::Outside,
            );
            if l.label {
                let text = format!(
                    "{} -> {} ({:.2})",
                    gss.target.label, gss.skill, gss.target.score
                );
                let at = to_screen(b[0], b[1]) - Vec2::new(0.0, 2.0);
                let galley =
                    painter.layout_no_wrap(text, egui::FontId::proportional(13.0), Color32::WHITE);
                let bg = Rect::from_min_size(at - Vec2::new(0.0, galley.size().y), galley.size())
                    .expand(2.0);
                painter.rect_filled(bg, 2.0, Color32::from_rgba_unmultiplied(255, 60, 200, 200));
                painter.galley(bg.min + Vec2::splat(2.0), galley, Color32::WHITE);
            }
        }
        if l.tcp_points {
            let cam = &t.camera;
            let mut pts = vec![
                ("a_in", t.tcp_a_in, A_IN),
                (
                    "a*",
                    t.poses.a_star.world_from_tcp.translation.vector.into(),
                    A_STAR,
                ),
            ];
            if let Some(p) = state.a_star_poses() {
                pts[1].1 = p.world_from_tcp.translation.vector.into();
            }
            if let Some(e) = &t.poses.expert {
                pts.push(("expert", e.world_from_tcp.translation.vector.into(), EXPERT));
            }
            for (name, p, c) in pts {
                let p: [f64; 3] = p;
                if let Some([u, v]) = cam.project(&Point3::from(p)) {
                    let s = to_screen(u, v);
                    painter.circle(s, 5.0, c, Stroke::new(1.5, Color32::BLACK));
                    painter.text(
                        s + Vec2::new(7.0, -7.0),
                        egui::Align2::LEFT_BOTTOM,
                        name,
                        egui::FontId::proportional(12.0),
                        c,
                    );
                }
            }
        }
    }

    // What is under the cursor.
    let hover = response.hover_pos().map(|p| {
        let x = ((p.x - rect.min.x) / scale).floor().max(0.0) as u32;
        let y = ((p.y - rect.min.y) / scale).floor().max(0.0) as u32;
        (x.min(img.width() - 1), y.min(img.height() - 1))
    });
    ui.horizontal(|ui| match hover {
        Some((x, y)) => {
            let mut parts = vec![format!("pixel ({x}, {y})")];
            if let Some(t) = trace {
                let inst = t.gss.instances.iter().position(|i| i.mask.contains(x, y));
                parts.push(match inst {
                    Some(i) => format!("instance #{i} ({})", t.gss.instances[i].looks_like),
                    None => "background".into(),
                });
                let (u, v) = ((x as f32 + 0.5) / iw, (y as f32 + 0.5) / ih);
                for m in &t.decay_maps {
                    parts.push(format!("decay s{} {:.3}", m.stage, m.sample(u, v)));
                }
            }
            if current || trace.is_none() {
                if let Some(d) = &state.observation.depth {
                    let z = d[(y * img.width() + x) as usize];
                    parts.push(if z.is_finite() {
                        format!("depth {:.3} m", z)
                    } else {
                        "depth —".into()
                    });
                }
            }
            ui.label(parts.join(" · "));
        }
        None => {
            if state.trace.is_some() && !current {
                ui.colored_label(BAD, "the trace was made on another scene: step again");
            } else if let Some(from) = &state.observation_from {
                ui.weak(format!(
                    "recorded image: {from} (New scene returns to the live view)"
                ));
            } else if let Some(s) = trace.and_then(|t| t.stabilization) {
                let [rx, ry, rz] = s.rotation_deg;
                let [tx, ty] = s.translation_mm;
                ui.weak(format!(
                    "view corrected for the camera's mounting error ({rx:+.2}°, {ry:+.2}°, \
                     {rz:+.2}°; {tx:+.1}, {ty:+.1} mm) from {} table-edge points, {:.2} px RMS \
                     · hover for instance, depth and decay",
                    s.points, s.rms_px
                ));
            } else {
                ui.weak("hover the image for instance, depth and decay");
            }
        }
    });
    actions
}
