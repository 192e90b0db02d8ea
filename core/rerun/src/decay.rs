//! ARGN's WKV decay maps in Rerun: one colour-mapped heat map per stage, and the overlay of all
//! stages (computed by `rgmp::argn::view`) on the camera image.

use rerun::components::Colormap;
use rerun::{ChannelDatatype, DepthImage, EncodedImage, RecordingStream};
use rgmp::argn::{stages_overlay, DecayMap};

use crate::camera::encode;
use crate::error::log_at;
use crate::ImageCodec;
use crate::{paths, RerunError};

/// Logs each map at `argn/decay/stage{n}` (a `DepthImage` coloured with inferno over the map's
/// own value range) and the overlay of all maps at [`paths::CAMERA_DECAY_OVERLAY`], at the
/// camera image's `[width, height]`, as a transparent PNG drawn over the camera image.
pub fn log_decay_maps(
    rec: &RecordingStream,
    maps: &[DecayMap],
    image_size: [u32; 2],
) -> Result<(), RerunError> {
    log_stage_maps(rec, maps)?;
    let overlay = decay_overlay(maps, image_size)?;
    let (w, h) = overlay.dimensions();
    // Lossless (JPEG has no alpha).
    let png = encode(
        paths::CAMERA_DECAY_OVERLAY,
        ImageCodec::Png,
        overlay.as_raw(),
        [w, h],
        image::ExtendedColorType::Rgba8,
    )?;
    log_at(
        rec,
        paths::CAMERA_DECAY_OVERLAY,
        &EncodedImage::from_file_contents(png).with_draw_order(5.0),
    )
}

/// Like [`log_decay_maps`], but the overlay is blended over `background` (the camera image it
/// belongs to) once, here, and stored opaque with `codec`: it looks the same in the viewer as
/// the transparent overlay on the image, and a JPEG of it is about a tenth of the RGBA PNG.
pub fn log_decay_maps_over(
    rec: &RecordingStream,
    maps: &[DecayMap],
    background: &image::RgbImage,
    codec: ImageCodec,
) -> Result<(), RerunError> {
    log_stage_maps(rec, maps)?;
    let (w, h) = background.dimensions();
    let overlay = decay_overlay(maps, [w, h])?;
    let mut blended = background.clone();
    for (px, over) in blended.pixels_mut().zip(overlay.pixels()) {
        let a = u16::from(over.0[3]);
        for c in 0..3 {
            let mixed = (u16::from(over.0[c]) * a + u16::from(px.0[c]) * (255 - a) + 127) / 255;
            px.0[c] = mixed as u8;
        }
    }
    // Drawn above the camera image, as the transparent overlay is.
    let entity = paths::CAMERA_DECAY_OVERLAY;
    if codec == ImageCodec::Raw {
        return log_at(
            rec,
            entity,
            &rerun::Image::from_rgb24(blended.into_raw(), [w, h]).with_draw_order(5.0),
        );
    }
    let bytes = encode(
        entity,
        codec,
        blended.as_raw(),
        [w, h],
        image::ExtendedColorType::Rgb8,
    )?;
    log_at(
        rec,
        entity,
        &EncodedImage::from_file_contents(bytes).with_draw_order(5.0),
    )
}

fn log_stage_maps(rec: &RecordingStream, maps: &[DecayMap]) -> Result<(), RerunError> {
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
    Ok(())
}

/// All stages' maps blended into one RGBA overlay at `[width, height]` (see
/// [`rgmp::argn::stages_overlay`], the one implementation every view uses), after
/// checking each map; errors name the entity of the map at fault.
pub fn decay_overlay(
    maps: &[DecayMap],
    image_size: [u32; 2],
) -> Result<image::RgbaImage, RerunError> {
    for m in maps {
        check_map(&paths::argn_decay_stage(m.stage), m)?;
    }
    let [w, h] = image_size;
    stages_overlay(maps, w, h).ok_or_else(|| {
        let problem = if maps.is_empty() {
            "no decay maps"
        } else {
            "image size is zero"
        };
        RerunError::data(paths::CAMERA_DECAY_OVERLAY, problem)
    })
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
    fn a_bad_map_is_named_and_good_maps_blend() {
        let good = map(1, 4, 3, (0, 0));
        let overlay = decay_overlay(std::slice::from_ref(&good), [8, 6]).unwrap();
        assert_eq!(
            overlay,
            stages_overlay(std::slice::from_ref(&good), 8, 6).unwrap()
        );
        let mut bad = map(2, 2, 2, (0, 0));
        bad.mean[1] = f32::NAN;
        let err = decay_overlay(&[good, bad], [8, 6]).unwrap_err().to_string();
        assert!(err.contains("stage2"), "{err}");
        assert!(decay_overlay(&[], [8, 6]).is_err());
    }
}
