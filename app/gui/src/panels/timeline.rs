//! The timeline panel: open a recording (episode list, scrub and play frames, joint plot) or an
//! evaluation run (trials, failures only, each failure's reason, re-run a trial and compare
//! with its stored trace). A file that does not open shows its error here; the app carries on.

use super::{rgb_image, UiCache, BAD};
use crate::state::{Action, AppState, Comparison, RerunOf, TimelineAction, LABEL_TOLERANCE_DEG};
use crate::timeline::Opened;
use egui::{Color32, RichText, Ui, Vec2};
use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};
use std::path::PathBuf;

pub fn show(state: &AppState, cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let mut actions = Vec::new();
    let tl = &state.timeline;
    ui.horizontal(|ui| {
        let l = ui.label("file");
        let mut path = tl.path.clone();
        ui.add(
            egui::TextEdit::singleline(&mut path)
                .hint_text("recording.mcap or eval traces .jsonl")
                .desired_width(300.0),
        )
        .labelled_by(l.id);
        if path != tl.path {
            actions.push(Action::Timeline(TimelineAction::Path(path.clone())));
        }
        if ui
            .add_enabled(!tl.loading, egui::Button::new("Open"))
            .clicked()
        {
            actions.push(Action::Timeline(TimelineAction::Open(PathBuf::from(
                path.trim(),
            ))));
        }
        if tl.loading {
            ui.spinner();
        }
    });
    if let Some(e) = &tl.error {
        ui.colored_label(BAD, format!("could not open: {e}"));
    }
    match &tl.opened {
        None => {
            ui.label("Open an MCAP recording or an `rgmp eval --traces` file.");
        }
        Some(Opened::Recording { path, episodes }) => {
            ui.label(format!("{}: {} episode(s)", path.display(), episodes.len()));
            egui::ScrollArea::vertical()
                .id_salt("timeline-episodes")
                .max_height(110.0)
                .show(ui, |ui| {
                    for (i, e) in episodes.iter().enumerate() {
                        let m = &e.episode.meta;
                        let text = format!(
                            "#{} {} · {} · {:?} · {} frames · {} joint states",
                            e.index,
                            m.skill,
                            m.object.as_deref().unwrap_or("?"),
                            m.instruction,
                            e.episode.frames.len(),
                            e.episode.joints.len()
                        );
                        if ui.selectable_label(i == tl.episode, text).clicked() {
                            actions.push(Action::Timeline(TimelineAction::Episode(i)));
                        }
                    }
                });
            if let Some(e) = episodes.get(tl.episode) {
                let ep = &e.episode;
                let n = ep.frames.len();
                ui.horizontal(|ui| {
                    if ui
                        .button(if tl.playing { "Pause" } else { "Play" })
                        .clicked()
                    {
                        actions.push(Action::Timeline(TimelineAction::Play(!tl.playing)));
                    }
                    let mut f = tl.frame.min(n.saturating_sub(1));
                    if n > 0
                        && ui
                            .add(egui::Slider::new(&mut f, 0..=n - 1).text("frame"))
                            .changed()
                    {
                        actions.push(Action::Timeline(TimelineAction::Frame(f)));
                    }
                });
                let (img, key) = match ep.frames.get(tl.frame) {
                    Some(fr) => (&fr.rgb, ((tl.episode as u64) << 32) | (tl.frame as u64 + 1)),
                    None => (&ep.rgb, (tl.episode as u64) << 32),
                };
                let tex = cache.texture(ui.ctx(), "timeline-frame", key, || rgb_image(img));
                let w = ui.available_width().min(360.0);
                let h = w * img.height() as f32 / img.width() as f32;
                ui.image((tex.id(), Vec2::new(w, h)));
                let t0 = ep.joints.first().map_or(0, |j| j.stamp.nanos());
                let now = ep
                    .frames
                    .get(tl.frame)
                    .map(|f| (f.stamp.nanos().saturating_sub(t0)) as f64 * 1e-9);
                Plot::new("timeline-joints")
                    .height(170.0)
                    .legend(Legend::default())
                    .x_axis_label("time (s)")
                    .y_axis_label("joint (deg)")
                    .show(ui, |p| {
                        for j in 0..6 {
                            let pts: PlotPoints = ep
                                .joints
                                .iter()
                                .map(|s| {
                                    [
                                        (s.stamp.nanos().saturating_sub(t0)) as f64 * 1e-9,
                                        s.position[j].to_degrees(),
                                    ]
                                })
                                .collect();
                            p.line(Line::new(format!("joint {}", j + 1), pts));
                        }
                        if let Some(t) = now {
                            p.vline(VLine::new("frame", t).color(Color32::WHITE));
                        }
                    });
                ui.label(format!(
                    "label (deg): {}",
                    ep.label
                        .to_degrees()
                        .iter()
                        .map(|v| format!("{v:.1}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
                ui.horizontal(|ui| {
                    let can = state.pipeline.is_some() && !tl.comparing;
                    if ui
                        .add_enabled(can, egui::Button::new("Re-run on the observation"))
                        .on_hover_text(
                            "steps the pipeline on the image taken before the motion (the \
                             network's input) with the recorded instruction, and compares with \
                             the recorded label",
                        )
                        .clicked()
                    {
                        actions.push(Action::Timeline(TimelineAction::RerunFrame(None)));
                    }
                    if n > 0 {
                        let f = tl.frame.min(n - 1);
                        if ui
                            .add_enabled(can, egui::Button::new(format!("Re-run on frame {f}")))
                            .on_hover_text(
                                "steps the pipeline on this motion frame (no depth: the frames \
                                 are RGB only)",
                            )
                            .clicked()
                        {
                            actions.push(Action::Timeline(TimelineAction::RerunFrame(Some(f))));
                        }
                    }
                    if tl.comparing {
                        ui.spinner();
                    }
                });
                let this = |c: &&Comparison| matches!(c.of, RerunOf::Frame { episode, .. } if episode == tl.episode);
                if let Some(c) = tl.comparison.as_ref().filter(this) {
                    comparison(ui, c);
                    ui.weak(format!(
                        "red: differs (joint targets: by more than {LABEL_TOLERANCE_DEG}° on a \
                         joint; box: IoU under 0.5). The camera and the panels show the \
                         re-run; the 3-D view and teleop stay in the app's scene."
                    ));
                }
            }
        }
        Some(Opened::Eval { path, lines }) => {
            let fails = lines.iter().filter(|l| !l.ok()).count();
            ui.horizontal(|ui| {
                ui.label(format!(
                    "{}: {} trial(s), {} failure(s)",
                    path.display(),
                    lines.len(),
                    fails
                ));
                let mut only = tl.failures_only;
                if ui.checkbox(&mut only, "failures only").changed() {
                    actions.push(Action::Timeline(TimelineAction::FailuresOnly(only)));
                }
            });
            egui::ScrollArea::vertical()
                .id_salt("timeline-trials")
                .max_height(220.0)
                .show(ui, |ui| {
                    for (i, l) in lines.iter().enumerate() {
                        if tl.failures_only && l.ok() {
                            continue;
                        }
                        let t = &l.trial;
                        let mark = if l.ok() {
                            RichText::new("ok ").color(Color32::from_rgb(40, 205, 90))
                        } else {
                            RichText::new("FAIL").color(BAD)
                        };
                        ui.horizontal(|ui| {
                            ui.label(mark);
                            let text = format!("{} #{} {:?}", t.object, t.trial, t.instruction);
                            if ui.selectable_label(i == tl.trial, text).clicked() {
                                actions.push(Action::Timeline(TimelineAction::Trial(i)));
                            }
                        });
                    }
                });
            if let Some(l) = lines.get(tl.trial) {
                let t = &l.trial;
                ui.separator();
                ui.label(format!(
                    "{} trial {} · scene seed {} · distractors {} · expected {} · chose {}",
                    t.object,
                    t.trial,
                    t.scene_seed,
                    if t.distractors.is_empty() {
                        "none".into()
                    } else {
                        t.distractors.join(", ")
                    },
                    t.expected_skill,
                    t.chosen_skill.map_or("—".into(), |s| s.to_string())
                ));
                if let Some(e) = t.position_error_m {
                    ui.label(format!(
                        "position error {:.1} mm · IoU {}",
                        e * 1e3,
                        t.iou.map_or("—".into(), |v| format!("{v:.2}"))
                    ));
                }
                if let Some(f) = &t.failure {
                    ui.colored_label(BAD, format!("failure: {f}"));
                }
                ui.horizontal(|ui| {
                    let can = state.pipeline.is_some() && !tl.comparing;
                    if ui
                        .add_enabled(can, egui::Button::new("Re-run this trial"))
                        .on_hover_text("regenerates the trial's scene, steps, and compares with the stored trace")
                        .clicked()
                    {
                        actions.push(Action::Timeline(TimelineAction::Rerun));
                    }
                    if tl.comparing {
                        ui.spinner();
                    }
                });
                if let Some(c) = tl
                    .comparison
                    .as_ref()
                    .filter(|c| c.of == RerunOf::Trial(tl.trial))
                {
                    comparison(ui, c);
                }
            }
        }
    }
    actions
}

/// A re-run against what is stored, one row per quantity; differences in red.
fn comparison(ui: &mut Ui, c: &Comparison) {
    egui::Grid::new("timeline-compare")
        .striped(true)
        .show(ui, |ui| {
            ui.strong("");
            ui.strong("stored");
            ui.strong("re-run");
            ui.end_row();
            for (what, a, b, same) in &c.lines {
                ui.label(what);
                ui.label(a);
                ui.label(if *same {
                    RichText::new(b)
                } else {
                    RichText::new(b).color(BAD)
                });
                ui.end_row();
            }
        });
}
