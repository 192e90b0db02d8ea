//! The panels. Each is a function `show(&AppState, &mut UiCache, &mut Ui) -> Vec<Action>`: it
//! reads the state, draws, and returns what the user asked for; it never changes the state.
//! [`UiCache`] holds what is only a picture of the state (textures, the 3-D mesh), keyed by the
//! state's version counters.

pub mod argn;
pub mod camera;
pub mod gmm;
pub mod gss;
pub mod instruction;
pub mod record;
pub mod rerun;
pub mod teleop;
pub mod timeline;
pub mod view3d;

use crate::view3d::mesh::SceneMesh;
use egui::{Color32, ColorImage, TextureHandle, TextureOptions};
use std::sync::Arc;

/// Pictures of the state, rebuilt when their key changes.
#[derive(Default)]
pub struct UiCache {
    textures: std::collections::HashMap<&'static str, (u64, TextureHandle)>,
    pub mesh: Option<(u64, Arc<SceneMesh>)>,
    /// The 3-D view's offscreen texture (None without the wgpu renderer).
    pub view3d_texture: Option<egui::TextureId>,
}

impl UiCache {
    /// The texture `name` for `key`, made by `make` when the key changed.
    pub fn texture(
        &mut self,
        ctx: &egui::Context,
        name: &'static str,
        key: u64,
        make: impl FnOnce() -> ColorImage,
    ) -> TextureHandle {
        if let Some((k, t)) = self.textures.get(name) {
            if *k == key {
                return t.clone();
            }
        }
        let t = ctx.load_texture(name, make(), TextureOptions::LINEAR);
        self.textures.insert(name, (key, t.clone()));
        t
    }
}

/// An RGB image as an egui image.
pub fn rgb_image(img: &image::RgbImage) -> ColorImage {
    ColorImage::from_rgb([img.width() as usize, img.height() as usize], img.as_raw())
}

/// An RGBA image as an egui image.
pub fn rgba_image(img: &image::RgbaImage) -> ColorImage {
    ColorImage::from_rgba_unmultiplied([img.width() as usize, img.height() as usize], img.as_raw())
}

/// The three configurations' colours, shared by every panel.
pub const A_IN: Color32 = Color32::from_rgb(255, 160, 40);
pub const A_STAR: Color32 = Color32::from_rgb(40, 205, 90);
pub const EXPERT: Color32 = Color32::from_rgb(140, 140, 230);
pub const BAD: Color32 = Color32::from_rgb(235, 70, 60);

/// Degrees with one decimal.
pub fn deg(v: f64) -> String {
    format!("{:.1}°", v.to_degrees())
}

/// A value that may be missing.
pub fn opt(v: Option<f64>, unit: &str, scale: f64) -> String {
    match v {
        Some(x) => format!("{:.1} {unit}", x * scale),
        None => "—".into(),
    }
}
