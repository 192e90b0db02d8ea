//! The Rerun panel: stream the current trace to a running viewer (rgmp-rerun's `--connect`
//! path) or save it as an `.rrd`, on a worker thread.

use super::{UiCache, BAD};
use crate::state::{Action, AppState, RerunAction};
use egui::Ui;

pub fn show(state: &AppState, _cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let mut actions = Vec::new();
    let r = &state.rerun;
    ui.label(
        "Sends the current trace (image, boxes, mask, decay maps, arms at a_in / a* / expert, \
         GMM) with the same logger as `rgmp run --connect` / `--rrd`.",
    );
    egui::Grid::new("rerun-settings").show(ui, |ui| {
        let l = ui.label("viewer address");
        let mut addr = r.address.clone();
        ui.add(
            egui::TextEdit::singleline(&mut addr)
                .hint_text("default: rerun+http://127.0.0.1:9876/proxy")
                .desired_width(360.0),
        )
        .labelled_by(l.id);
        if addr != r.address {
            actions.push(Action::Rerun(RerunAction::Address(addr)));
        }
        ui.end_row();
        let l = ui.label(".rrd file");
        let mut rrd = r.rrd.clone();
        ui.add(egui::TextEdit::singleline(&mut rrd).desired_width(360.0))
            .labelled_by(l.id);
        if rrd != r.rrd {
            actions.push(Action::Rerun(RerunAction::RrdPath(rrd)));
        }
        ui.end_row();
    });
    ui.horizontal(|ui| {
        let can = state.trace.is_some() && !r.busy;
        if ui
            .add_enabled(can, egui::Button::new("Send to Rerun"))
            .clicked()
        {
            actions.push(Action::Rerun(RerunAction::Send));
        }
        if ui
            .add_enabled(can, egui::Button::new("Save .rrd"))
            .clicked()
        {
            actions.push(Action::Rerun(RerunAction::Save));
        }
        if r.busy {
            ui.spinner();
        }
    });
    match &r.result {
        Some(Ok(m)) => {
            ui.label(m);
        }
        Some(Err(e)) => {
            ui.colored_label(BAD, e);
        }
        None => {}
    }
    actions
}
