//! The eframe app: the layout (instruction bar on top; camera and 3-D view in the middle; a
//! tab strip of GSS / ARGN / GMM / Teleop / Record / Timeline / Rerun on the right; notices at
//! the bottom), the key map, and the per-frame loop: drain the workers, read the keys, tick the
//! arm, draw the panels and apply what they asked for.

use crate::panels::{self, UiCache};
use crate::state::{
    Action, AppState, GoTarget, RecordAction, Settings, Tab, TeleopAction, TimelineAction,
};
use crate::teleop::Jog;
use crate::view3d::gpu;
use egui::{Key, Ui};
use std::path::PathBuf;

/// What the command line asks for.
#[derive(Debug, Clone, Default)]
pub struct AppOptions {
    /// Skill library folder (default `rgmp-demo/skills` when it exists).
    pub skills: Option<PathBuf>,
    /// Recordings to open in the timeline.
    pub demos: Vec<PathBuf>,
    /// An `rgmp eval --traces` file to open in the timeline.
    pub eval: Option<PathBuf>,
    pub seed: u64,
    /// Where "build a quick library" writes (default `rgmp-demo`).
    pub quick_out: Option<PathBuf>,
    /// Sizes of the quick build, if not `rgmp demo --quick`'s.
    pub quick_demos: Option<usize>,
    pub quick_epochs: Option<usize>,
}

impl AppOptions {
    fn settings(&self) -> Settings {
        let default_skills = PathBuf::from("rgmp-demo/skills");
        let skills = self
            .skills
            .clone()
            .or_else(|| default_skills.is_dir().then_some(default_skills));
        Settings {
            skills_dir: skills.map(|p| p.display().to_string()).unwrap_or_default(),
            seed: self.seed,
            selector: crate::state::Selector::Rules,
            vlm_url: "http://127.0.0.1:8000".into(),
            vlm_model: "qwen2.5-vl-7b-instruct".into(),
            quick_out: self.quick_out.clone().unwrap_or_else(|| "rgmp-demo".into()),
            quick_demos: self.quick_demos.unwrap_or(20),
            quick_epochs: self.quick_epochs.unwrap_or(20),
        }
    }
}

/// The app: its state and the pictures of it.
pub struct RgmpApp {
    pub state: AppState,
    pub cache: UiCache,
}

impl RgmpApp {
    /// The app for an eframe window or an egui_kittest harness.
    pub fn new(cc: &eframe::CreationContext<'_>, opts: &AppOptions) -> anyhow::Result<Self> {
        let mut app = RgmpApp::headless(opts)?;
        app.state.workers.set_waker(cc.egui_ctx.clone());
        // Instructions, file names and VLM replies can hold any character: draw a box for a
        // glyph the fonts lack instead of panicking (egui_kittest's default).
        cc.egui_ctx
            .set_missing_glyph_policy(egui::MissingGlyphPolicy::Tofu);
        app.cache.view3d_texture = cc.wgpu_render_state.as_ref().map(gpu::init);
        app.start(opts);
        Ok(app)
    }

    /// The app without a renderer (benches, state tests); call [`start`](Self::start).
    pub fn headless(opts: &AppOptions) -> anyhow::Result<Self> {
        Ok(RgmpApp {
            state: AppState::new(opts.settings())?,
            cache: UiCache::default(),
        })
    }

    /// The command line's requests: load the skills, open the files.
    pub fn start(&mut self, opts: &AppOptions) {
        let s = &mut self.state;
        if s.settings.skills_dir.is_empty() {
            s.library = crate::state::Library::Missing(
                "no skill library (rgmp-demo/skills does not exist; pass --skills DIR)".into(),
            );
        } else {
            s.apply(Action::LoadSkills);
        }
        for p in opts.eval.iter().chain(&opts.demos) {
            s.apply(Action::Timeline(TimelineAction::Open(p.clone())));
        }
        if opts.eval.is_some() || !opts.demos.is_empty() {
            s.apply(Action::Tab(Tab::Timeline));
        }
    }

    /// One frame: workers, keys, tick, panels.
    pub fn frame(&mut self, ui: &mut Ui) {
        self.state.poll();
        let (mut actions, jog, dt) = keys(&self.state, ui.ctx());
        for a in actions.drain(..) {
            self.state.apply(a);
        }
        self.state.apply(Action::Tick { dt, jog });
        self.draw(ui);
    }

    /// Draws the full layout and applies what the panels asked for (no keys, no tick).
    pub fn draw(&mut self, ui: &mut Ui) {
        let state = &self.state;
        let cache = &mut self.cache;
        let mut out: Vec<Action> = Vec::new();
        egui::Panel::top("instruction-bar").show(ui, |ui| {
            out.extend(panels::instruction::show(state, cache, ui));
        });
        egui::Panel::bottom("notices").show(ui, |ui| {
            ui.horizontal(|ui| match state.notices.last() {
                Some(n) => {
                    ui.label(format!("{} · {n}", state.notices.len()));
                }
                None => {
                    ui.weak("rgmp: GSS -> ARGN -> GMM. Space is the e-stop.");
                }
            });
        });
        egui::Panel::right("tabs")
            .default_size(560.0)
            .min_size(380.0)
            .resizable(true)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    for t in Tab::ALL {
                        if ui.selectable_label(state.tab == t, t.label()).clicked() {
                            out.push(Action::Tab(t));
                        }
                    }
                });
                ui.separator();
                egui::ScrollArea::vertical()
                    .id_salt("tab-scroll")
                    .show(ui, |ui| {
                        out.extend(match state.tab {
                            Tab::Gss => panels::gss::show(state, cache, ui),
                            Tab::Argn => panels::argn::show(state, cache, ui),
                            Tab::Gmm => panels::gmm::show(state, cache, ui),
                            Tab::Teleop => panels::teleop::show(state, cache, ui),
                            Tab::Record => panels::record::show(state, cache, ui),
                            Tab::Timeline => panels::timeline::show(state, cache, ui),
                            Tab::Rerun => panels::rerun::show(state, cache, ui),
                        });
                    });
            });
        egui::CentralPanel::default().show(ui, |ui| {
            let h = ui.available_height();
            egui::Panel::top("camera")
                .exact_size((h * 0.5).max(120.0))
                .resizable(false)
                .show(ui, |ui| out.extend(panels::camera::show(state, cache, ui)));
            out.extend(panels::view3d::show(state, cache, ui));
        });
        for a in out {
            self.state.apply(a);
        }
        if self.wants_repaint() {
            ui.ctx().request_repaint();
        }
    }

    /// Whether something moves on its own (the arm, a recording, a worker, playback).
    pub fn wants_repaint(&self) -> bool {
        let s = &self.state;
        s.teleop.path.is_some()
            || s.teleop.moving
            || s.record.session.is_some()
            || s.busy()
            || s.step_running.is_some()
            || s.timeline.playing
    }
}

impl eframe::App for RgmpApp {
    fn ui(&mut self, ui: &mut Ui, _frame: &mut eframe::Frame) {
        self.frame(ui);
    }
}

/// The keys of this frame: one-shot actions, what is held (the jog), and the frame time.
pub fn keys(state: &AppState, ctx: &egui::Context) -> (Vec<Action>, Jog, f64) {
    let typing = ctx.egui_wants_keyboard_input();
    ctx.input(|i| {
        let mut actions = Vec::new();
        let dt = i.stable_dt as f64;
        if !i.focused || typing {
            if state.teleop.path.is_some() {
                actions.push(Action::FocusLost(if typing {
                    "a text field has the keyboard"
                } else {
                    "the window lost focus"
                }));
            }
            return (actions, Jog::default(), dt);
        }
        if i.key_pressed(Key::Space) {
            actions.push(Action::Teleop(TeleopAction::EStop));
        }
        let nums = [
            Key::Num1,
            Key::Num2,
            Key::Num3,
            Key::Num4,
            Key::Num5,
            Key::Num6,
        ];
        for (j, k) in nums.into_iter().enumerate() {
            if i.key_pressed(k) {
                actions.push(Action::Teleop(TeleopAction::Select(j)));
            }
        }
        if i.key_pressed(Key::G) {
            actions.push(Action::Teleop(TeleopAction::ToggleGripper));
        }
        if i.key_pressed(Key::H) {
            actions.push(Action::Teleop(TeleopAction::GoTo(GoTarget::Home)));
        }
        if state.record.session.is_some() {
            if i.key_pressed(Key::ArrowRight) {
                actions.push(Action::Record(RecordAction::Next));
            }
            if i.key_pressed(Key::ArrowLeft) {
                actions.push(Action::Record(RecordAction::Redo));
            }
            if i.key_pressed(Key::Escape) {
                actions.push(Action::Record(RecordAction::Stop));
            }
        }
        let axis = |pos: Key, neg: Key| (i.key_down(pos) as i32 - i.key_down(neg) as i32) as f64;
        let plus = i.key_down(Key::Plus) || i.key_down(Key::Equals);
        let jog = Jog {
            joint: (plus as i32 - i.key_down(Key::Minus) as i32) as f64,
            cart: [
                axis(Key::W, Key::S),
                axis(Key::A, Key::D),
                axis(Key::R, Key::F),
            ],
            yaw: axis(Key::Q, Key::E),
        };
        (actions, jog, dt)
    })
}
