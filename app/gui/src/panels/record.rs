//! The record panel: skill, object, instruction and file; start, -> next, <- redo, Esc stop;
//! the episode count, achieved rates against target, dropped frames and the writer's backlog.

use super::{UiCache, BAD};
use crate::record::{FRAME_HZ, FRAME_QUEUE};
use crate::state::{Action, AppState, RecordAction};
use crate::teleop::TICK_S;
use egui::Ui;
use rgmp::scene::OBJECT_NAMES;
use rgmp::Skill;

pub fn show(state: &AppState, _cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let mut actions = Vec::new();
    let r = &state.record;
    let idle = r.session.is_none();
    ui.add_enabled_ui(idle, |ui| {
        egui::Grid::new("record-settings").show(ui, |ui| {
            let mut skill = r.skill;
            ui.label("skill");
            egui::ComboBox::from_id_salt("record-skill")
                .selected_text(skill.as_str())
                .show_ui(ui, |ui| {
                    for s in Skill::ALL {
                        ui.selectable_value(&mut skill, s, s.as_str());
                    }
                });
            ui.end_row();
            if skill != r.skill {
                actions.push(Action::Record(RecordAction::Skill(skill)));
            }
            let mut object = r.object.clone();
            ui.label("object");
            egui::ComboBox::from_id_salt("record-object")
                .selected_text(&object)
                .show_ui(ui, |ui| {
                    for o in OBJECT_NAMES {
                        ui.selectable_value(&mut object, o.to_string(), o.to_string());
                    }
                });
            ui.end_row();
            if object != r.object {
                actions.push(Action::Record(RecordAction::Object(object)));
            }
            let l = ui.label("instruction");
            let mut text = r.instruction.clone();
            ui.add(egui::TextEdit::singleline(&mut text).desired_width(360.0))
                .labelled_by(l.id);
            ui.end_row();
            if text != r.instruction {
                actions.push(Action::Record(RecordAction::Instruction(text)));
            }
            let l = ui.label("file (MCAP)");
            let mut path = r.path.clone();
            ui.add(egui::TextEdit::singleline(&mut path).desired_width(360.0))
                .labelled_by(l.id);
            ui.end_row();
            if path != r.path {
                actions.push(Action::Record(RecordAction::Path(path)));
            }
        });
    });
    ui.horizontal(|ui| {
        if ui
            .add_enabled(idle, egui::Button::new("Start recording"))
            .clicked()
        {
            actions.push(Action::Record(RecordAction::Start));
        }
        if ui
            .add_enabled(!idle, egui::Button::new("-> save, next"))
            .clicked()
        {
            actions.push(Action::Record(RecordAction::Next));
        }
        if ui
            .add_enabled(!idle, egui::Button::new("<- redo"))
            .clicked()
        {
            actions.push(Action::Record(RecordAction::Redo));
        }
        if ui
            .add_enabled(!idle, egui::Button::new("Esc stop"))
            .clicked()
        {
            actions.push(Action::Record(RecordAction::Stop));
        }
    });
    if let Some(s) = &r.session {
        let (jhz, fhz, dropped) = s.rates(&state.teleop);
        egui::Grid::new("record-status")
            .striped(true)
            .show(ui, |ui| {
                let mut row = |k: &str, v: String| {
                    ui.label(k);
                    ui.label(v);
                    ui.end_row();
                };
                row("file", s.handle.path.display().to_string());
                row(
                    "episodes saved",
                    format!("{} (discarded {})", s.saved, s.discarded),
                );
                row(
                    "episode",
                    if s.in_episode {
                        format!(
                            "{} · {:.1} s · label {}",
                            s.saved,
                            state.teleop.sim_time - s.sim_t0,
                            if s.label.is_some() {
                                "taken"
                            } else {
                                "not yet (close the gripper)"
                            }
                        )
                    } else {
                        "—".into()
                    },
                );
                row(
                    "joint states",
                    format!(
                        "{} · {jhz:.1} Hz (target {:.0})",
                        s.joints_sent,
                        1.0 / TICK_S
                    ),
                );
                row(
                    "frames",
                    format!("{} · {fhz:.1} Hz (target {FRAME_HZ:.0})", s.frames_sent),
                );
                row(
                    "dropped frames",
                    format!(
                        "{dropped} · recorder backlog {} of {FRAME_QUEUE} (max {})",
                        s.handle.backlog(),
                        s.handle
                            .max_backlog
                            .load(std::sync::atomic::Ordering::SeqCst)
                    ),
                );
            });
    }
    if let Some(m) = &r.message {
        if m.starts_with("not saved")
            || m.contains("error")
            || m.contains(": ") && m.contains("dropped")
        {
            ui.colored_label(BAD, m);
        } else {
            ui.label(m);
        }
    }
    if let Some((p, n)) = &r.last_file {
        ui.label(format!(
            "last file: {} ({n} episode(s)); check it with `rgmp demos info {}`",
            p.display(),
            p.display()
        ));
    }
    actions
}
