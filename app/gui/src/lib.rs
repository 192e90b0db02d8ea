//! rgmp-gui: the interactive debugger and teleop station for RGMP, on egui / eframe / wgpu.
//!
//! The model ([`state::AppState`]) is plain data changed only by [`state::AppState::apply`];
//! panels ([`panels`]) read it and return [`state::Action`]s; slow work runs on [`workers`]. The
//! same code runs in a window ([`run_window`]) and offscreen for tests and screenshots
//! ([`headless`]). `core` (the `rgmp` crate) never depends on this crate.

pub mod app;
pub mod headless;
pub mod panels;
pub mod record;
pub mod state;
pub mod teleop;
pub mod timeline;
pub mod view3d;
pub mod workers;

pub use app::{AppOptions, RgmpApp};

/// Whether a display is there to open a window on.
pub fn display_available() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}

/// Opens the app in a window (eframe on wgpu) and returns when it is closed.
pub fn run_window(opts: AppOptions) -> anyhow::Result<()> {
    // Fail before opening a window if the app cannot start.
    RgmpApp::headless(&opts)?;
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("rgmp")
            .with_inner_size([1600.0, 1000.0]),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "rgmp",
        native,
        Box::new(move |cc| {
            let app = RgmpApp::new(cc, &opts)?;
            Ok(Box::new(app) as Box<dyn eframe::App>)
        }),
    )
    .map_err(|e| anyhow::anyhow!("the window failed: {e}"))
}
