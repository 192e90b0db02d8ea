//! ARGN's WKV decay maps: one colour-mapped heat map per stage, and all stages upsampled,
//! normalised and blended into one RGBA overlay for the camera image.

use rerun::components::Colormap;
use rerun::{ChannelDatatype, DepthImage, Image, RecordingStream};
use rgmp::argn::DecayMap;

use crate::error::log_at;
use crate::{paths, RerunError};

/// Matplotlib's "inferno" at t = 0, 0.1, ..., 1 (sRGB).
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

/// Opacity of the overlay where the normalised decay is 1 (0 where it is 0).
const OVERLAY_MAX_ALPHA: f32 = 200.0;

/// Logs each map at `argn/decay/stage{n}` (a `DepthImage` coloured with inferno over the map's
/// own value range) and the overlay of all maps at [`paths::CAMERA_DECAY_OVERLAY`], at the
/// camera image's `[width, height]`.
pub fn log_decay_maps(
    rec: &RecordingStream,
    maps: &[DecayMap],
    image_size: [u32; 2],
) -> Result<(), RerunError> {
    for map in maps {
        let entity = paths::argn_decay_stage(map.stage);
        let (lo, hi) = check_map(&entity, map)?;
        let bytes: Vec<u8> = map.mean.iter().flat_map(|v| v.to_le_bytes()).collect();
        let heat = DepthImage::from_data_type_and_bytes(
            bytes,
            [map.width as u32, map.height as u32],
            ChannelDatatype::F32,
        )
        .with_colormap(Colormap::Inferno)
        .with_depth_range([f64::from(lo), f64::from(hi.max(lo + f32::EPSILON))]);
        log_at(rec, &entity, &heat)?;
    }
    let overlay = decay_overlay(maps, image_size)?;
    let (w, h) = overlay.dimensions();
    log_at(
        rec,
        paths::CAMERA_DECAY_OVERLAY,
        &Image::from_rgba32(overlay.into_raw(), [w, h]).with_draw_order(5.0),
    )
}

/// The maps bilinearly upsampled to `[width, height]`, each normalised to its own 0..1 range,
/// averaged, and coloured with inferno; alpha grows with the value so low-decay regions leave
/// the image visible. Also usable for a PNG of the overlay (composite it over the image).
pub fn decay_overlay(
    maps: &[DecayMap],
    image_size: [u32; 2],
) -> Result<image::RgbaImage, RerunError> {
    let entity = paths::CAMERA_DECAY_OVERLAY;
    let [w, h] = image_size;
    if w == 0 || h == 0 {
        return Err(RerunError::data(entity, "image size is zero"));
    }
    if maps.is_empty() {
        return Err(RerunError::data(entity, "no decay maps"));
    }
    let ranges = maps
        .iter()
        .map(|m| check_map(&paths::argn_decay_stage(m.stage), m))
        .collect::<Result<Vec<_>, _>>()?;
    let mut acc = vec![0f32; w as usize * h as usize];
    for (map, &(lo, hi)) in maps.iter().zip(&ranges) {
        let scale = if hi > lo { 1.0 / (hi - lo) } else { 0.0 };
        let sx = map.width as f32 / w as f32;
        let sy = map.height as f32 / h as f32;
        for (y, row) in acc.chunks_exact_mut(w as usize).enumerate() {
            let fy = ((y as f32 + 0.5) * sy - 0.5).clamp(0.0, (map.height - 1) as f32);
            let (y0, ty) = (fy.floor() as usize, fy.fract());
            let y1 = (y0 + 1).min(map.height - 1);
            let (r0, r1) = (
                &map.mean[y0 * map.width..][..map.width],
                &map.mean[y1 * map.width..][..map.width],
            );
            for (x, out) in row.iter_mut().enumerate() {
                let fx = ((x as f32 + 0.5) * sx - 0.5).clamp(0.0, (map.width - 1) as f32);
                let (x0, tx) = (fx.floor() as usize, fx.fract());
                let x1 = (x0 + 1).min(map.width - 1);
                let top = r0[x0] + (r0[x1] - r0[x0]) * tx;
                let bottom = r1[x0] + (r1[x1] - r1[x0]) * tx;
                *out += (top + (bottom - top) * ty - lo) * scale;
            }
        }
    }
    let n = maps.len() as f32;
    let mut rgba = Vec::with_capacity(acc.len() * 4);
    for v in acc {
        let t = (v / n).clamp(0.0, 1.0);
        let [r, g, b] = inferno(t);
        rgba.extend_from_slice(&[r, g, b, (t * OVERLAY_MAX_ALPHA) as u8]);
    }
    Ok(image::RgbaImage::from_raw(w, h, rgba).expect("w * h * 4 bytes"))
}

/// Inferno at `t` in 0..=1, linearly interpolated between the table's stops.
pub fn inferno(t: f32) -> [u8; 3] {
    let x = t.clamp(0.0, 1.0) * (INFERNO.len() - 1) as f32;
    let i = (x.floor() as usize).min(INFERNO.len() - 2);
    let f = x - i as f32;
    let (a, b) = (INFERNO[i], INFERNO[i + 1]);
    std::array::from_fn(|c| (a[c] as f32 + (b[c] as f32 - a[c] as f32) * f).round() as u8)
}

/// Checks a map's stage, size and values; returns its value range.
fn check_map(entity: &str, map: &DecayMap) -> Result<(f32, f32), RerunError> {
    if !(1..=3).contains(&map.stage) {
        return Err(RerunError::data(
            entity,
            format!("stage {} is not 1, 2 or 3", map.stage),
        ));
    }
    if map.width == 0 || map.height == 0 || map.mean.len() != map.width * map.height {
        return Err(RerunError::data(
            entity,
            format!(
                "a {}x{} map needs {} values, got {}",
                map.width,
                map.height,
                map.width * map.height,
                map.mean.len()
            ),
        ));
    }
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for &v in &map.mean {
        if !v.is_finite() {
            return Err(RerunError::data(entity, "the map holds a non-finite value"));
        }
        lo = lo.min(v);
        hi = hi.max(v);
    }
    Ok((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(stage: usize, width: usize, height: usize, hot: (usize, usize)) -> DecayMap {
        let mut mean = vec![0.1; width * height];
        mean[hot.1 * width + hot.0] = 0.9;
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
    fn the_overlay_is_hot_and_opaque_where_the_maps_are_high() {
        // Hot spots in the top-left cell of every stage, at three resolutions.
        let maps = [
            map(1, 8, 6, (0, 0)),
            map(2, 4, 3, (0, 0)),
            map(3, 2, 2, (0, 0)),
        ];
        let overlay = decay_overlay(&maps, [80, 60]).unwrap();
        assert_eq!(overlay.dimensions(), (80, 60));
        let corner = overlay.get_pixel(0, 0).0;
        let far = overlay.get_pixel(79, 59).0;
        assert!(corner[3] > 150, "{corner:?}");
        assert_eq!(far[3], 0, "{far:?}");
        assert_eq!(&far[..3], &inferno(0.0));
        // Alpha falls off monotonically away from the hot spot along the top row.
        let row: Vec<u8> = (0..80).map(|x| overlay.get_pixel(x, 0).0[3]).collect();
        assert!(row.windows(2).all(|w| w[0] >= w[1]), "{row:?}");
    }

    #[test]
    fn a_constant_map_gives_a_transparent_overlay() {
        let flat = DecayMap {
            stage: 1,
            height: 2,
            width: 2,
            channels: 1,
            mean: vec![0.5; 4],
            per_channel: None,
        };
        let overlay = decay_overlay(&[flat], [4, 4]).unwrap();
        assert!(overlay.pixels().all(|p| p.0[3] == 0));
    }

    #[test]
    fn inferno_ends_match_the_table() {
        assert_eq!(inferno(0.0), [0, 0, 4]);
        assert_eq!(inferno(1.0), [252, 255, 164]);
        assert_eq!(inferno(0.5), [188, 55, 84]);
        assert_eq!(inferno(-3.0), inferno(0.0));
    }
}
