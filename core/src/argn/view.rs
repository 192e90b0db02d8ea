//! Pictures of the decay maps for the views (report, Rerun, app): a colour map, the map as a
//! heat image, and the map upsampled and blended over the camera image. One implementation so
//! every view shows the same colours.

use super::DecayMap;
use image::{Rgb, RgbImage, Rgba, RgbaImage};

/// Matplotlib's "inferno" at t = 0, 0.1, ..., 1 (sRGB): the colour map Rerun applies to the
/// per-stage heat maps, so the overlay uses it too.
const INFERNO: [[u8; 3]; 11] = [
    [0, 0, 4],
    [22, 11, 57],
    [66, 10, 104],
    [106, 23, 110],
    [147, 38, 103],
    [188, 55, 84],
    [221, 81, 58],
    [243, 120, 25],
    [252, 165, 10],
    [246, 215, 70],
    [252, 255, 164],
];

/// Opacity of [`stages_overlay`] where the normalised decay is 1 (0 where it is 0).
const OVERLAY_MAX_ALPHA: f32 = 200.0;

/// Inferno at `t` in [0, 1] (clamped; NaN gives the bottom colour), linearly interpolated.
pub fn colormap(t: f32) -> [u8; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (INFERNO.len() - 1) as f32;
    let i = (x.floor() as usize).min(INFERNO.len() - 2);
    let f = x - i as f32;
    let (a, b) = (INFERNO[i], INFERNO[i + 1]);
    std::array::from_fn(|c| (a[c] as f32 + (b[c] as f32 - a[c] as f32) * f).round() as u8)
}

/// Every stage's map upsampled (bilinear) to `width × height`, each normalised to its own
/// range, averaged, and coloured; alpha grows with the value so low-decay regions leave the
/// camera image visible beneath. `None` when there is no map or the size is zero.
pub fn stages_overlay(maps: &[DecayMap], width: u32, height: u32) -> Option<RgbaImage> {
    if maps.is_empty() || width == 0 || height == 0 {
        return None;
    }
    let scales: Vec<(f32, f32)> = maps
        .iter()
        .map(|m| {
            let (lo, hi) = m.range();
            (lo, if hi > lo { 1.0 / (hi - lo) } else { 0.0 })
        })
        .collect();
    let n = maps.len() as f32;
    Some(RgbaImage::from_fn(width, height, |x, y| {
        let u = (x as f32 + 0.5) / width as f32;
        let v = (y as f32 + 0.5) / height as f32;
        let sum: f32 = maps
            .iter()
            .zip(&scales)
            .map(|(m, &(lo, scale))| (m.sample(u, v) - lo) * scale)
            .sum();
        let t = (sum / n).clamp(0.0, 1.0);
        let [r, g, b] = colormap(t);
        Rgba([r, g, b, (t * OVERLAY_MAX_ALPHA) as u8])
    }))
}

impl DecayMap {
    /// The smallest and largest decay in the map (for a colour scale).
    pub fn range(&self) -> (f32, f32) {
        self.mean
            .iter()
            .filter(|v| v.is_finite())
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }

    /// Mean decay at a fractional position (bilinear; `u`, `v` in [0, 1] across the map).
    pub fn sample(&self, u: f32, v: f32) -> f32 {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 {
            return f32::NAN;
        }
        let x = (u * w as f32 - 0.5).clamp(0.0, (w - 1) as f32);
        let y = (v * h as f32 - 0.5).clamp(0.0, (h - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let at = |xx: usize, yy: usize| self.mean[yy * w + xx];
        let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
        let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// The map as a `width × height` heat image, scaled to its own range.
    pub fn heat_image(&self) -> RgbImage {
        let (lo, hi) = self.range();
        let span = (hi - lo).max(1e-6);
        RgbImage::from_fn(self.width as u32, self.height as u32, |x, y| {
            let v = self.mean[y as usize * self.width + x as usize];
            Rgb(colormap((v - lo) / span))
        })
    }

    /// The map upsampled to `image` (the network saw the whole image resized, so map and image
    /// cover the same field of view) and blended over it with opacity `alpha`.
    pub fn overlay(&self, image: &RgbImage, alpha: f32) -> RgbImage {
        let (lo, hi) = self.range();
        let span = (hi - lo).max(1e-6);
        let (w, h) = image.dimensions();
        let a = alpha.clamp(0.0, 1.0);
        RgbImage::from_fn(w, h, |x, y| {
            let u = (x as f32 + 0.5) / w as f32;
            let v = (y as f32 + 0.5) / h as f32;
            let c = colormap((self.sample(u, v) - lo) / span);
            let p = image.get_pixel(x, y).0;
            Rgb(std::array::from_fn(|i| {
                (p[i] as f32 * (1.0 - a) + c[i] as f32 * a).round() as u8
            }))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> DecayMap {
        DecayMap {
            stage: 1,
            height: 2,
            width: 2,
            channels: 1,
            mean: vec![0.1, 0.2, 0.3, 0.9],
            per_channel: None,
        }
    }

    #[test]
    fn heat_image_spans_the_colour_map() {
        let img = map().heat_image();
        assert_eq!(img.dimensions(), (2, 2));
        assert_eq!(img.get_pixel(0, 0).0, colormap(0.0));
        assert_eq!(img.get_pixel(1, 1).0, colormap(1.0));
    }

    #[test]
    fn overlay_keeps_the_image_size_and_blends() {
        let base = RgbImage::from_pixel(8, 6, Rgb([0, 0, 0]));
        let full = map().overlay(&base, 1.0);
        assert_eq!(full.dimensions(), (8, 6));
        // Top-left pixel sits on the smallest value, bottom-right on the largest.
        assert_eq!(full.get_pixel(0, 0).0, colormap(0.0));
        assert_eq!(full.get_pixel(7, 5).0, colormap(1.0));
        let none = map().overlay(&base, 0.0);
        assert!(none.pixels().all(|p| p.0 == [0, 0, 0]));
    }

    #[test]
    fn colormap_is_inferno_and_clamps() {
        assert_eq!(colormap(0.0), [0, 0, 4]);
        assert_eq!(colormap(1.0), [252, 255, 164]);
        assert_eq!(colormap(0.5), [188, 55, 84]);
        assert_eq!(colormap(-3.0), colormap(0.0));
        assert_eq!(colormap(f32::NAN), colormap(0.0));
    }

    fn hot(stage: usize, width: usize, height: usize) -> DecayMap {
        let mut mean = vec![0.1; width * height];
        mean[0] = 0.9;
        DecayMap {
            stage,
            height,
            width,
            channels: 1,
            mean,
            per_channel: None,
        }
    }

    #[test]
    fn stages_overlay_is_hot_and_opaque_where_every_stage_is_high() {
        let maps = [hot(1, 8, 6), hot(2, 4, 3), hot(3, 2, 2)];
        let overlay = stages_overlay(&maps, 80, 60).unwrap();
        assert_eq!(overlay.dimensions(), (80, 60));
        let corner = overlay.get_pixel(0, 0).0;
        let far = overlay.get_pixel(79, 59).0;
        assert!(corner[3] > 150, "{corner:?}");
        assert_eq!(far[3], 0, "{far:?}");
        assert_eq!(&far[..3], &colormap(0.0));
        // Alpha falls off monotonically away from the hot corner along the top row.
        let row: Vec<u8> = (0..80).map(|x| overlay.get_pixel(x, 0).0[3]).collect();
        assert!(row.windows(2).all(|w| w[0] >= w[1]), "{row:?}");
        assert!(stages_overlay(&[], 8, 8).is_none());
        assert!(stages_overlay(&maps, 0, 8).is_none());
    }

    #[test]
    fn a_constant_map_gives_a_transparent_overlay() {
        let mut flat = hot(1, 2, 2);
        flat.mean = vec![0.5; 4];
        let overlay = stages_overlay(&[flat], 4, 4).unwrap();
        assert!(overlay.pixels().all(|p| p.0[3] == 0));
    }
}
