//! Pictures of the decay maps for the views (report, Rerun, app): a colour map, the map as a
//! heat image, and the map upsampled and blended over the camera image. One implementation so
//! every view shows the same colours.

use super::DecayMap;
use image::{Rgb, RgbImage};

/// A perceptual-ish dark-blue → teal → yellow colour map (viridis-like) at `t` in [0, 1].
pub fn colormap(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f32;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    std::array::from_fn(|c| (STOPS[i][c] * (1.0 - f) + STOPS[i + 1][c] * f).round() as u8)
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
}
