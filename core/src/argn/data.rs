//! Training samples, input preprocessing (resize, normalisation), target standardisation and
//! augmentation.
//!
//! The augmentations are photometric (brightness, contrast, hue, noise) plus one geometric,
//! off by default: a shift of the whole view by a fraction of a pixel to a few pixels, which is
//! what a small rotation of the camera about its centre does to the image. The joint label is
//! the same under it (the world did not move), so it teaches the network to place the target
//! relative to fixed parts of the scene rather than to the image frame: use it when the camera
//! is not rigidly mounted. Other geometric changes (flips, crops, large shifts) would move the
//! target without a matching change of the world and stay out.

use super::ArgnError;
use crate::types::{JointTarget, DOF};
use image::{GrayImage, RgbImage};
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One demonstration frame: an RGB image of any size, an optional target mask (same size,
/// non-zero = target), optionally GSS's measured geometry of the target, and the joint target
/// to regress.
#[derive(Debug, Clone)]
pub struct Sample {
    pub image: RgbImage,
    pub mask: Option<GrayImage>,
    /// The readout reads it beside the network's features when every sample has one.
    pub geometry: Option<super::geometry::TargetGeometry>,
    pub target: JointTarget,
}

/// Input and target normalisation, fitted on the training split and saved beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalization {
    /// Per RGB channel mean of the resized training images, values in [0, 1].
    pub pixel_mean: [f32; 3],
    /// Per RGB channel standard deviation.
    pub pixel_std: [f32; 3],
    /// Per joint mean of the training targets, radians.
    pub joint_mean: [f64; DOF],
    /// Per joint standard deviation, floored at [`MIN_JOINT_STD`] (0.05 rad).
    pub joint_std: [f64; DOF],
}

impl Default for Normalization {
    /// The identity on targets and ImageNet-like pixel statistics.
    fn default() -> Self {
        Normalization {
            pixel_mean: [0.485, 0.456, 0.406],
            pixel_std: [0.229, 0.224, 0.225],
            joint_mean: [0.0; DOF],
            joint_std: [1.0; DOF],
        }
    }
}

/// Smallest joint standard deviation used for standardising, radians. A joint the expert
/// almost never moves for a skill (the wrist roll of most side grasps: 0 except for a few
/// objects) would otherwise get a tiny scale, and its rare non-zero values would dominate the
/// MSE (standardised errors of 100+) while meaning a few degrees.
pub const MIN_JOINT_STD: f64 = 0.05;

impl Normalization {
    /// Fits the statistics on preprocessed images (`[C, S, S]` planes in [0, 1], RGB first)
    /// and their targets.
    pub(crate) fn fit(images: &[Vec<f32>], plane: usize, targets: &[JointTarget]) -> Self {
        let mut pixel_mean = [0f32; 3];
        let mut pixel_std = [0f32; 3];
        for ch in 0..3 {
            let (mut s, mut s2, mut n) = (0f64, 0f64, 0f64);
            for img in images {
                for &v in &img[ch * plane..(ch + 1) * plane] {
                    s += v as f64;
                    s2 += (v as f64) * (v as f64);
                    n += 1.0;
                }
            }
            let mean = s / n.max(1.0);
            pixel_mean[ch] = mean as f32;
            pixel_std[ch] = ((s2 / n.max(1.0) - mean * mean).max(0.0).sqrt() as f32).max(1e-3);
        }
        let n = targets.len().max(1) as f64;
        let mut joint_mean = [0f64; DOF];
        let mut joint_std = [0f64; DOF];
        for j in 0..DOF {
            let mean = targets.iter().map(|t| t.0[j]).sum::<f64>() / n;
            let var = targets.iter().map(|t| (t.0[j] - mean).powi(2)).sum::<f64>() / n;
            joint_mean[j] = mean;
            joint_std[j] = var.sqrt().max(MIN_JOINT_STD);
        }
        Normalization {
            pixel_mean,
            pixel_std,
            joint_mean,
            joint_std,
        }
    }

    /// Standardised target: `(q − mean) / std` per joint.
    pub fn standardize(&self, q: &JointTarget) -> [f64; DOF] {
        std::array::from_fn(|j| (q.0[j] - self.joint_mean[j]) / self.joint_std[j])
    }

    /// Joint angles from a standardised network output.
    pub fn destandardize(&self, z: &[f64; DOF]) -> JointTarget {
        JointTarget(std::array::from_fn(|j| {
            z[j] * self.joint_std[j] + self.joint_mean[j]
        }))
    }

    /// Checks every statistic is finite and every deviation positive; names the bad field.
    pub fn validate(&self) -> Result<(), ArgnError> {
        let bad = |field: &str| {
            Err(ArgnError::Config {
                field: format!("normalization.{field}"),
                problem: "must be finite (and positive for a deviation)".into(),
            })
        };
        if !self.pixel_mean.iter().all(|v| v.is_finite()) {
            return bad("pixel_mean");
        }
        if !self.pixel_std.iter().all(|v| v.is_finite() && *v > 0.0) {
            return bad("pixel_std");
        }
        if !self.joint_mean.iter().all(|v| v.is_finite()) {
            return bad("joint_mean");
        }
        if !self.joint_std.iter().all(|v| v.is_finite() && *v > 0.0) {
            return bad("joint_std");
        }
        Ok(())
    }

    /// Reads and validates a `normalization.json`.
    pub fn from_json_file(path: &Path) -> Result<Self, ArgnError> {
        let text = std::fs::read_to_string(path).map_err(|source| ArgnError::Io {
            path: path.to_owned(),
            source,
        })?;
        Normalization::from_json_str(&text, path)
    }

    /// Parses and validates the text of a `normalization.json`; `path` names it in errors.
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self, ArgnError> {
        let n: Normalization = serde_json::from_str(text).map_err(|source| ArgnError::Json {
            path: path.to_owned(),
            source,
        })?;
        n.validate()?;
        Ok(n)
    }

    /// Normalises the RGB planes of an image in place; a mask plane (if any) maps {0, 1} to
    /// {−1, 1}.
    pub(crate) fn apply(&self, x: &mut [f32], plane: usize) {
        for (ch, p) in x.chunks_mut(plane).enumerate() {
            let (m, s) = if ch < 3 {
                (self.pixel_mean[ch], self.pixel_std[ch])
            } else {
                (0.5, 0.5)
            };
            let inv = 1.0 / s;
            p.iter_mut().for_each(|v| *v = (*v - m) * inv);
        }
    }
}

/// Checks that an input has a target mask exactly when the network takes one; the error says
/// which way it is wrong.
pub(crate) fn check_mask(target_channel: bool, has_mask: bool) -> Result<(), ArgnError> {
    match (target_channel, has_mask) {
        (true, false) => Err(ArgnError::Data(
            "this network has a target-mask channel: a mask is required".into(),
        )),
        (false, true) => Err(ArgnError::Data(
            "this network is RGB-only: it takes no mask".into(),
        )),
        _ => Ok(()),
    }
}

/// Resizes an image (and mask) to `size × size` and returns its planes in [0, 1]: R, G, B and,
/// when `mask` is given, the mask as 0/1 ([`ResizedImage`]).
pub(crate) fn to_planes(
    image: &RgbImage,
    mask: Option<&GrayImage>,
    size: u32,
) -> Result<Vec<f32>, ArgnError> {
    ResizedImage::new(image, size)?.planes(mask)
}

/// An RGB image resized to a network's `size × size` input: its colour planes R, G, B in
/// [0, 1]. It needs nothing from GSS, so the pipeline makes it while GSS runs; the target
/// mask joins it when the network's input is assembled ([`crate::argn::Argn::predict_resized`]).
///
/// The image goes through a separable triangle (tent) filter as wide as the downscale, the
/// filter of `image::imageops::resize` with `FilterType::Triangle`, computed straight into
/// the planes without rounding to bytes in between; the mask takes the source pixel under
/// each output pixel's centre (`FilterType::Nearest`). The same as `image`'s resize to half a
/// grey level, in a tenth of its time: a 640×480 frame took 13 ms there, most of ARGN's step
/// on a CPU without AVX-512.
///
/// ```
/// use rgmp::argn::ResizedImage;
/// let image = image::RgbImage::from_pixel(64, 48, image::Rgb([255, 0, 0]));
/// let r = ResizedImage::new(&image, 16).unwrap();
/// assert_eq!((r.size(), r.source_size()), (16, [64, 48]));
/// assert!(ResizedImage::new(&image::RgbImage::new(0, 0), 16).is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ResizedImage {
    size: u32,
    source: [u32; 2],
    /// `3 · size²` values, plane by plane.
    colour: Vec<f32>,
}

impl ResizedImage {
    /// Resizes `image` to `size × size`.
    pub fn new(image: &RgbImage, size: u32) -> Result<Self, ArgnError> {
        if image.width() == 0 || image.height() == 0 || size == 0 {
            return Err(ArgnError::Data("empty image".into()));
        }
        let (w, h) = (image.width() as usize, image.height() as usize);
        let n = size as usize;
        let mut colour = vec![0f32; 3 * n * n];
        let (xs, ys) = (Taps::triangle(w, n), Taps::triangle(h, n));
        // Rows first: every source row to `n` columns, three channels interleaved.
        let src = image.as_raw();
        let mut rows = vec![0f32; h * n * 3];
        rows.par_chunks_exact_mut(n * 3)
            .enumerate()
            .for_each(|(y, row)| {
                let line = &src[y * w * 3..(y + 1) * w * 3];
                for (ox, px) in row.chunks_exact_mut(3).enumerate() {
                    let (start, weights) = xs.of(ox);
                    let mut acc = [0f32; 3];
                    for (k, wt) in weights.iter().enumerate() {
                        let p = &line[(start + k) * 3..(start + k) * 3 + 3];
                        for c in 0..3 {
                            acc[c] += wt * f32::from(p[c]);
                        }
                    }
                    px.copy_from_slice(&acc);
                }
            });
        // Then columns, into the planes: each plane's output rows in parallel.
        colour
            .par_chunks_exact_mut(n)
            .enumerate()
            .for_each(|(r, line)| {
                let (c, oy) = (r / n, r % n);
                let (start, weights) = ys.of(oy);
                for (ox, o) in line.iter_mut().enumerate() {
                    let mut acc = 0f32;
                    for (k, wt) in weights.iter().enumerate() {
                        acc += wt * rows[((start + k) * n + ox) * 3 + c];
                    }
                    *o = (acc / 255.0).clamp(0.0, 1.0);
                }
            });
        Ok(ResizedImage {
            size,
            source: [image.width(), image.height()],
            colour,
        })
    }

    /// The side of the input it was resized to.
    pub fn size(&self) -> u32 {
        self.size
    }

    /// `[width, height]` of the image it was made from.
    pub fn source_size(&self) -> [u32; 2] {
        self.source
    }

    /// The input planes: the colour planes and, when `mask` (of the source image's size) is
    /// given, the mask as 0/1.
    pub(crate) fn planes(&self, mask: Option<&GrayImage>) -> Result<Vec<f32>, ArgnError> {
        let n = self.size as usize;
        let plane = n * n;
        let mut out = Vec::with_capacity(self.colour.len() + plane);
        out.extend_from_slice(&self.colour);
        if let Some(mask) = mask {
            let [w, h] = self.source.map(|v| v as usize);
            if mask.dimensions() != (self.source[0], self.source[1]) {
                return Err(ArgnError::Data(format!(
                    "mask is {:?}, image is {:?}",
                    mask.dimensions(),
                    (self.source[0], self.source[1])
                )));
            }
            let nearest = |o: usize, from: usize| {
                let at = ((o as f32 + 0.5) * (from as f32 / n as f32)).floor() as usize;
                at.min(from - 1)
            };
            let m = mask.as_raw();
            for oy in 0..n {
                let sy = nearest(oy, h);
                out.extend((0..n).map(|ox| {
                    if m[sy * w + nearest(ox, w)] > 0 {
                        1.0
                    } else {
                        0.0
                    }
                }));
            }
        }
        Ok(out)
    }
}

/// The taps of a 1-D triangle filter from `from` samples to `to`: for output `i`, the first
/// source sample and the normalised weights (as `image::imageops::resize` computes them).
struct Taps {
    starts: Vec<usize>,
    offsets: Vec<usize>,
    weights: Vec<f32>,
}

impl Taps {
    fn triangle(from: usize, to: usize) -> Taps {
        let ratio = from as f32 / to as f32;
        let scale = ratio.max(1.0);
        let mut taps = Taps {
            starts: Vec::with_capacity(to),
            offsets: Vec::with_capacity(to + 1),
            weights: Vec::new(),
        };
        taps.offsets.push(0);
        for o in 0..to {
            let centre = (o as f32 + 0.5) * ratio;
            let left = ((centre - scale).floor().max(0.0) as usize).min(from - 1);
            let right = ((centre + scale).ceil() as usize).clamp(left + 1, from);
            let first = taps.weights.len();
            for i in left..right {
                let x = (i as f32 - (centre - 0.5)) / scale;
                taps.weights.push((1.0 - x.abs()).max(0.0));
            }
            let sum: f32 = taps.weights[first..].iter().sum();
            if sum > 0.0 {
                taps.weights[first..].iter_mut().for_each(|w| *w /= sum);
            }
            taps.starts.push(left);
            taps.offsets.push(taps.weights.len());
        }
        taps
    }

    fn of(&self, o: usize) -> (usize, &[f32]) {
        (
            self.starts[o],
            &self.weights[self.offsets[o]..self.offsets[o + 1]],
        )
    }
}

/// Strengths of the augmentations applied to training images (all zero = none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Augment {
    /// Shift of the whole view (every plane, the mask included) by a uniform offset in
    /// `[−s, s]` input pixels per axis, bilinear, edges repeated: a small camera rotation. 0
    /// (the default) for a rigidly mounted camera.
    #[serde(default)]
    pub view_shift_px: f32,
    /// Uniform brightness shift in `[−b, b]` (image values are in [0, 1]).
    pub brightness: f32,
    /// Contrast factor in `[1 − c, 1 + c]` around the image mean.
    pub contrast: f32,
    /// Hue rotation in `[−h, h]` turns (rotation about the grey axis of RGB space).
    pub hue: f32,
    /// Standard deviation of additive Gaussian pixel noise.
    pub noise: f32,
}

impl Default for Augment {
    fn default() -> Self {
        Augment {
            view_shift_px: 0.0,
            brightness: 0.1,
            contrast: 0.15,
            hue: 0.02,
            noise: 0.02,
        }
    }
}

impl Augment {
    /// No augmentation.
    pub const NONE: Augment = Augment {
        view_shift_px: 0.0,
        brightness: 0.0,
        contrast: 0.0,
        hue: 0.0,
        noise: 0.0,
    };

    /// Applies the random changes to `x` (`[C, S, S]` planes, `plane` = S², RGB first): the
    /// view shift to every plane, the photometric changes to the RGB planes.
    pub(crate) fn apply(&self, x: &mut [f32], plane: usize, rng: &mut impl Rng) {
        if self.view_shift_px > 0.0 {
            let s = self.view_shift_px;
            let (dx, dy) = (rng.gen_range(-s..s), rng.gen_range(-s..s));
            shift_planes(x, plane, dx, dy);
        }
        let rgb = &mut x[..3 * plane];
        let pick = |rng: &mut dyn rand::RngCore, a: f32| {
            if a > 0.0 {
                rng.gen_range(-a..a)
            } else {
                0.0
            }
        };
        let shift = pick(rng, self.brightness);
        let factor = 1.0 + pick(rng, self.contrast);
        let turn = pick(rng, self.hue);
        if turn != 0.0 {
            let m = hue_matrix(turn * std::f32::consts::TAU);
            let (r, gb) = rgb.split_at_mut(plane);
            let (g, b) = gb.split_at_mut(plane);
            for i in 0..plane {
                let (pr, pg, pb) = (r[i], g[i], b[i]);
                r[i] = m[0][0] * pr + m[0][1] * pg + m[0][2] * pb;
                g[i] = m[1][0] * pr + m[1][1] * pg + m[1][2] * pb;
                b[i] = m[2][0] * pr + m[2][1] * pg + m[2][2] * pb;
            }
        }
        if factor != 1.0 || shift != 0.0 {
            let mean = rgb.iter().sum::<f32>() / rgb.len() as f32;
            for v in rgb.iter_mut() {
                *v = (*v - mean) * factor + mean + shift;
            }
        }
        if self.noise > 0.0 {
            for pair in rgb.chunks_mut(2) {
                // Box–Muller: two normal deviates from two uniforms.
                let u1: f32 = rng.gen_range(f32::EPSILON..1.0);
                let u2: f32 = rng.gen();
                let r = (-2.0 * u1.ln()).sqrt() * self.noise;
                let a = std::f32::consts::TAU * u2;
                pair[0] += r * a.cos();
                if let Some(v) = pair.get_mut(1) {
                    *v += r * a.sin();
                }
            }
        }
        rgb.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
    }
}

/// Moves the content of every square plane of `x` by `(dx, dy)` pixels (positive: right and
/// down), sampling bilinearly and repeating the edge pixels.
fn shift_planes(x: &mut [f32], plane: usize, dx: f32, dy: f32) {
    let side = (plane as f64).sqrt().round() as usize;
    debug_assert_eq!(side * side, plane);
    // Output pixel (c, r) reads input (c − dx, r − dy).
    let axis = |d: f32| {
        let offset = -d;
        let base = offset.floor();
        (base as isize, offset - base)
    };
    let ((bx, fx), (by, fy)) = (axis(dx), axis(dy));
    let clamp = |i: isize| i.clamp(0, side as isize - 1) as usize;
    let mut src = vec![0f32; plane];
    for p in x.chunks_mut(plane) {
        src.copy_from_slice(p);
        for r in 0..side {
            let (r0, r1) = (clamp(r as isize + by), clamp(r as isize + by + 1));
            for c in 0..side {
                let (c0, c1) = (clamp(c as isize + bx), clamp(c as isize + bx + 1));
                let top = src[r0 * side + c0] * (1.0 - fx) + src[r0 * side + c1] * fx;
                let bottom = src[r1 * side + c0] * (1.0 - fx) + src[r1 * side + c1] * fx;
                p[r * side + c] = top * (1.0 - fy) + bottom * fy;
            }
        }
    }
}

/// Rotation by `angle` radians about the grey axis (1, 1, 1)/√3 of RGB space.
fn hue_matrix(angle: f32) -> [[f32; 3]; 3] {
    let (s, c) = angle.sin_cos();
    let t = (1.0 - c) / 3.0;
    let q = s / 3f32.sqrt();
    [
        [c + t, t - q, t + q],
        [t + q, c + t, t - q],
        [t - q, t + q, c + t],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn planes_are_resized_and_scaled() {
        let img = RgbImage::from_pixel(40, 30, image::Rgb([255, 0, 51]));
        let mut mask = GrayImage::new(40, 30);
        mask.put_pixel(0, 0, image::Luma([255]));
        let p = to_planes(&img, Some(&mask), 16).unwrap();
        assert_eq!(p.len(), 4 * 256);
        assert!((p[0] - 1.0).abs() < 1e-6 && p[256].abs() < 1e-6 && (p[512] - 0.2).abs() < 1e-6);
        assert!(p[768..].iter().all(|&m| m == 0.0 || m == 1.0));
        let small_mask = GrayImage::new(4, 4);
        assert!(to_planes(&img, Some(&small_mask), 16).is_err());
    }

    /// The planes match `image`'s triangle resize (to its rounding to bytes) and its nearest
    /// resize of the mask, down (640×480, 37×23 to 16) and up (10×7 to 16).
    #[test]
    fn planes_match_image_resize() {
        use image::imageops::{resize, FilterType};
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (w, h, n) in [(640, 480, 128), (37, 23, 16), (10, 7, 16)] {
            let img = RgbImage::from_fn(w, h, |_, _| image::Rgb(rng.gen::<[u8; 3]>()));
            let mask = GrayImage::from_fn(w, h, |x, y| {
                image::Luma([if (x * 7 + y * 3) % 5 == 0 { 255 } else { 0 }])
            });
            let p = to_planes(&img, Some(&mask), n).unwrap();
            let plane = (n * n) as usize;
            let want = resize(&img, n, n, FilterType::Triangle);
            let want_mask = resize(&mask, n, n, FilterType::Nearest);
            for (i, (px, m)) in want.pixels().zip(want_mask.pixels()).enumerate() {
                for c in 0..3 {
                    let d = (p[c * plane + i] - f32::from(px.0[c]) / 255.0).abs();
                    assert!(
                        d <= 0.5 / 255.0 + 1e-4,
                        "{w}x{h}: pixel {i} channel {c} off {d}"
                    );
                }
                assert_eq!(
                    p[3 * plane + i],
                    f32::from(u8::from(m.0[0] > 0)),
                    "{w}x{h}: {i}"
                );
            }
        }
    }

    #[test]
    fn hue_rotation_keeps_grey_and_brightness() {
        let m = hue_matrix(1.0);
        for row in m {
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn augmentation_changes_pixels_but_not_a_disabled_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let base: Vec<f32> = (0..3 * 64).map(|i| (i % 7) as f32 / 7.0).collect();
        let mut x = base.clone();
        Augment::NONE.apply(&mut x, 64, &mut rng);
        assert_eq!(x, base);
        Augment::default().apply(&mut x, 64, &mut rng);
        assert_ne!(x, base);
        assert!(x.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn view_shift_moves_every_plane_alike() {
        let side = 8;
        let plane = side * side;
        // A bright pixel at (2, 3) in the RGB planes and the mask plane.
        let mut x = vec![0f32; 4 * plane];
        for c in 0..4 {
            x[c * plane + 3 * side + 2] = 1.0;
        }
        shift_planes(&mut x, plane, 2.0, 1.0);
        for c in 0..4 {
            let p = &x[c * plane..(c + 1) * plane];
            assert_eq!(p[4 * side + 4], 1.0, "plane {c}");
            assert_eq!(p.iter().sum::<f32>(), 1.0, "plane {c}");
        }
        // A half-pixel shift splits the mass between neighbours and keeps its centroid exact.
        let mut y = vec![0f32; plane];
        y[4 * side + 4] = 1.0;
        shift_planes(&mut y, plane, 0.5, 0.0);
        assert_eq!((y[4 * side + 4], y[4 * side + 5]), (0.5, 0.5));
        let augment = Augment {
            view_shift_px: 1.5,
            ..Augment::NONE
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut z = vec![0f32; 3 * plane];
        z[4 * side + 4] = 1.0;
        augment.apply(&mut z, plane, &mut rng);
        assert_ne!(z[4 * side + 4], 1.0);
        assert!((z[..plane].iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn standardisation_round_trips() {
        let targets = [
            JointTarget([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]),
            JointTarget([0.3, 0.2, -0.3, 0.0, 0.1, 0.6]),
        ];
        let n = Normalization::fit(&[vec![0.5; 3 * 4]], 4, &targets);
        n.validate().unwrap();
        let z = n.standardize(&targets[0]);
        assert!(n.destandardize(&z).max_abs_diff(&targets[0]) < 1e-12);
        // Joints 2 and 6 are constant: floored deviation, finite values.
        assert_eq!(n.joint_std[1], MIN_JOINT_STD);
    }
}
