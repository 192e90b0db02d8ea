//! The instruction bar: the instruction, the selector (rules / names / VLM with URL and
//! model), Step (or Enter), the skill library's state (and the offer to build a quick one), and
//! each stage's time once the trace arrives.

use super::{UiCache, BAD};
use crate::state::{Action, AppState, Library, Selector};
use egui::Ui;

/// Id of the instruction field (tests and the headless script focus it).
pub const INSTRUCTION_ID: &str = "instruction";

pub fn show(state: &AppState, _cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let mut actions = Vec::new();
    ui.horizontal(|ui| {
        let label = ui.label("Instruction");
        let mut text = state.instruction.clone();
        let r = ui
            .add(
                egui::TextEdit::singleline(&mut text)
                    .id_salt(INSTRUCTION_ID)
                    .hint_text("I want Fanta")
                    .desired_width(320.0),
            )
            .labelled_by(label.id);
        if text != state.instruction {
            actions.push(Action::Instruction(text));
        }
        let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        let running = state.step_running.is_some();
        let step = ui.add_enabled(
            state.pipeline.is_some() && !running,
            egui::Button::new("Step (Enter)"),
        );
        if step.clicked() || (enter && !running) {
            actions.push(Action::Step);
        }
        let mut sel = state.settings.selector;
        egui::ComboBox::from_label("selector")
            .selected_text(sel.label())
            .show_ui(ui, |ui| {
                for s in Selector::ALL {
                    ui.selectable_value(&mut sel, s, s.label());
                }
            });
        if sel != state.settings.selector {
            actions.push(Action::Selector(sel));
        }
        if sel == Selector::Vlm {
            let l = ui.label("URL");
            let mut url = state.settings.vlm_url.clone();
            ui.add(egui::TextEdit::singleline(&mut url).desired_width(180.0))
                .labelled_by(l.id);
            if url != state.settings.vlm_url {
                actions.push(Action::VlmUrl(url));
            }
            let l = ui.label("model");
            let mut model = state.settings.vlm_model.clone();
            ui.add(egui::TextEdit::singleline(&mut model).desired_width(120.0))
                .labelled_by(l.id);
            if model != state.settings.vlm_model {
                actions.push(Action::VlmModel(model));
            }
            if ui.button("Apply VLM").clicked() {
                actions.push(Action::LoadSkills);
            }
        }
        if ui.button("New scene").clicked() {
            actions.push(Action::NewScene);
        }
    });
    ui.horizontal(|ui| {
        match &state.library {
            Library::Ready { root, skills } => {
                ui.label(format!(
                    "skills: {} from {}",
                    skills
                        .iter()
                        .map(|s| s.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                    root.display()
                ));
            }
            Library::Loading(p) => {
                ui.spinner();
                ui.label(format!("loading {}", p.display()));
            }
            Library::Building { fraction, what } => {
                ui.add(
                    egui::ProgressBar::new(*fraction)
                        .desired_width(240.0)
                        .show_percentage(),
                );
                ui.label(format!("building a quick skill library: {what}"));
            }
            Library::Missing(m) | Library::Failed(m) => {
                ui.colored_label(BAD, m);
                let l = ui.label("skills folder");
                let mut dir = state.settings.skills_dir.clone();
                ui.add(egui::TextEdit::singleline(&mut dir).desired_width(200.0))
                    .labelled_by(l.id);
                if dir != state.settings.skills_dir {
                    actions.push(Action::SkillsPath(dir));
                }
                if ui.button("Load").clicked() {
                    actions.push(Action::LoadSkills);
                }
                if ui
                    .button("Build a quick library")
                    .on_hover_text("the same code as `rgmp demo --quick`, on a background thread")
                    .clicked()
                {
                    actions.push(Action::BuildQuickLibrary);
                }
            }
        }
        ui.separator();
        if let Some(started) = state.step_running {
            ui.spinner();
            ui.label(format!("step running… {:.1} s", started.elapsed().as_secs_f64()));
        } else if let Some(e) = &state.step_error {
            ui.colored_label(BAD, format!("step failed: {e}"));
        } else if let Some(t) = &state.trace {
            let s = &t.timings;
            ui.label(format!(
                "GSS {:.0} ms · ARGN {:.0} ms · GMM {:.2} ms · FK {:.2} ms · check {:.1} ms · total {:.0} ms",
                s.gss_ms, s.argn_ms, s.gmm_ms, s.fk_ms, s.check_ms, s.total_ms
            ));
        }
    });
    actions
}
