//! The teleop panel: the joints against their limits, the selected joint, speeds, gripper,
//! home and "go to a_in / a* / expert", the e-stop, the key map, and the last refusal.

use super::{deg, UiCache, A_IN, A_STAR, BAD, EXPERT};
use crate::state::{Action, AppState, GoTarget, TeleopAction};
use egui::{Color32, RichText, Ui};

/// The key map, shown in the panel and the README.
pub const KEYS: [(&str, &str); 14] = [
    ("1 – 6", "select a joint"),
    ("+ / −", "jog the selected joint"),
    ("W / S", "TCP +x / −x"),
    ("A / D", "TCP +y / −y"),
    ("R / F", "TCP up / down"),
    ("Q / E", "TCP yaw + / −"),
    (
        "G",
        "gripper open / close (closing takes the episode's label)",
    ),
    ("H", "home"),
    ("Space", "e-stop (freezes every motion until reset)"),
    ("Enter", "step (in the instruction field)"),
    (
        "Right arrow",
        "record: save the episode, next on a new scene",
    ),
    ("Left arrow", "record: discard the episode, record it again"),
    ("Esc", "record: stop (saves a labelled episode)"),
    ("drag / scroll", "3-D view: orbit, pan (right drag), zoom"),
];

pub fn show(state: &AppState, _cache: &mut UiCache, ui: &mut Ui) -> Vec<Action> {
    let mut actions = Vec::new();
    let t = &state.teleop;
    ui.horizontal(|ui| {
        let estop = egui::Button::new(
            RichText::new("E-STOP (Space)")
                .strong()
                .color(Color32::WHITE),
        )
        .fill(BAD);
        if ui.add(estop).clicked() {
            actions.push(Action::Teleop(TeleopAction::EStop));
        }
        if t.estop {
            ui.colored_label(BAD, "ENGAGED");
            if ui.button("Reset e-stop").clicked() {
                actions.push(Action::Teleop(TeleopAction::Reset));
            }
        }
    });
    if let Some(m) = &t.message {
        let refused = m.starts_with("refused") || m.contains("E-STOP") || m.contains("limit");
        ui.label(if refused {
            RichText::new(m).color(BAD)
        } else {
            RichText::new(m)
        });
    }
    egui::Grid::new("teleop-joints")
        .striped(true)
        .show(ui, |ui| {
            ui.strong("joint");
            ui.strong("angle");
            ui.strong("limits");
            ui.strong("");
            ui.end_row();
            let names = state.robot.joint_names();
            for (i, name) in names.iter().enumerate() {
                let l = state.robot.limits()[i];
                let sel = i == t.selected;
                if ui
                    .selectable_label(sel, format!("{} {}", i + 1, name))
                    .clicked()
                {
                    actions.push(Action::Teleop(TeleopAction::Select(i)));
                }
                let q = t.joints.0[i];
                let at = t.at_limit == Some(i);
                ui.label(if at {
                    RichText::new(deg(q)).color(BAD)
                } else {
                    RichText::new(deg(q))
                });
                ui.label(format!("{} … {}", deg(l.lower), deg(l.upper)));
                let frac = ((q - l.lower) / (l.upper - l.lower)) as f32;
                ui.add(egui::ProgressBar::new(frac.clamp(0.0, 1.0)).desired_width(120.0));
                ui.end_row();
            }
        });
    let tcp = state.robot.tcp(&t.joints).translation.vector;
    ui.label(format!(
        "TCP ({:.0}, {:.0}, {:.0}) mm · gripper {} · sim clock {:.2} s · refused {} · dropped {:.2} s",
        tcp.x * 1e3,
        tcp.y * 1e3,
        tcp.z * 1e3,
        if t.gripper_closed() { "closed" } else { "open" },
        t.sim_time,
        t.refusals,
        t.dropped_s
    ));
    let mut js = t.joint_speed_deg_s;
    if ui
        .add(egui::Slider::new(&mut js, 1.0..=90.0).text("joint speed (deg/s)"))
        .changed()
    {
        actions.push(Action::Teleop(TeleopAction::JointSpeed(js)));
    }
    let mut cs = t.cart_speed_mm_s;
    if ui
        .add(egui::Slider::new(&mut cs, 5.0..=250.0).text("TCP speed (mm/s)"))
        .changed()
    {
        actions.push(Action::Teleop(TeleopAction::CartSpeed(cs)));
    }
    ui.horizontal(|ui| {
        if ui
            .button(if t.gripper_closed() {
                "Open gripper (G)"
            } else {
                "Close gripper (G)"
            })
            .clicked()
        {
            actions.push(Action::Teleop(TeleopAction::ToggleGripper));
        }
        if ui.button("Home (H)").clicked() {
            actions.push(Action::Teleop(TeleopAction::GoTo(GoTarget::Home)));
        }
    });
    ui.horizontal(|ui| {
        let has = state.trace.is_some();
        for (target, name, c) in [
            (GoTarget::AIn, "Go to a_in", A_IN),
            (GoTarget::AStar, "Go to a*", A_STAR),
            (GoTarget::Expert, "Go to expert", EXPERT),
        ] {
            let enabled = has && (target != GoTarget::Expert || state.expert().is_some());
            if ui
                .add_enabled(enabled, egui::Button::new(RichText::new(name).color(c)))
                .clicked()
            {
                actions.push(Action::Teleop(TeleopAction::GoTo(target)));
            }
        }
    });
    if let Some(p) = &t.path {
        ui.add(
            egui::ProgressBar::new((p.t / p.duration) as f32).text(format!("moving to {}", p.name)),
        );
    }
    ui.separator();
    ui.strong("Keys");
    egui::Grid::new("teleop-keys").striped(true).show(ui, |ui| {
        for (k, what) in KEYS {
            ui.label(RichText::new(k).monospace());
            ui.label(what);
            ui.end_row();
        }
    });
    actions
}
