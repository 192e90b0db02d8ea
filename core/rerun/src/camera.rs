//! 2-D logging in image pixels: the camera image, labelled boxes and the target mask.

use rerun::components::ImageFormat;
use rerun::{AnnotationContext, Boxes2D, ChannelDatatype, Color, Image, RecordingStream};
use rgmp::scene::BoxPx;

use crate::error::{log_at, log_static_at};
use crate::RerunError;

/// Colours of labelled instances, in order (cycled).
const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
];

/// Colour of a target box and mask.
pub const TARGET_COLOUR: [u8; 4] = [255, 40, 40, 255];

/// Logs an RGB image.
pub fn log_image(
    rec: &RecordingStream,
    entity: &str,
    image: &image::RgbImage,
) -> Result<(), RerunError> {
    let (w, h) = image.dimensions();
    if w == 0 || h == 0 {
        return Err(RerunError::data(entity, "empty image"));
    }
    log_at(
        rec,
        entity,
        &Image::from_rgb24(image.as_raw().clone(), [w, h]),
    )
}

/// Logs one box `[x1, y1, x2, y2]` (pixels) with its label, in the target colour.
pub fn log_box(
    rec: &RecordingStream,
    entity: &str,
    bbox: BoxPx,
    label: &str,
) -> Result<(), RerunError> {
    let (min, size) = min_size(entity, &bbox)?;
    let [r, g, b, a] = TARGET_COLOUR;
    log_at(
        rec,
        entity,
        &Boxes2D::from_mins_and_sizes([min], [size])
            .with_labels([label])
            .with_colors([Color::from_unmultiplied_rgba(r, g, b, a)]),
    )
}

/// Logs labelled boxes (e.g. every detected instance), each in its own palette colour. An
/// empty list clears the entity.
pub fn log_boxes<L: AsRef<str>>(
    rec: &RecordingStream,
    entity: &str,
    boxes: &[(BoxPx, L)],
) -> Result<(), RerunError> {
    let mut mins = Vec::with_capacity(boxes.len());
    let mut sizes = Vec::with_capacity(boxes.len());
    for (bbox, _) in boxes {
        let (min, size) = min_size(entity, bbox)?;
        mins.push(min);
        sizes.push(size);
    }
    let colours = (0..boxes.len()).map(|i| {
        let [r, g, b] = PALETTE[i % PALETTE.len()];
        Color::from_rgb(r, g, b)
    });
    log_at(
        rec,
        entity,
        &Boxes2D::from_mins_and_sizes(mins, sizes)
            .with_labels(boxes.iter().map(|(_, l)| l.as_ref()))
            .with_colors(colours),
    )
}

/// Logs a mask of `width × height` luma bytes (row-major; non-zero means inside) as a
/// segmentation image whose class 1 is `label`, drawn in the target colour at half opacity.
pub fn log_mask(
    rec: &RecordingStream,
    entity: &str,
    width: u32,
    height: u32,
    luma: &[u8],
    label: &str,
) -> Result<(), RerunError> {
    let expected = width as usize * height as usize;
    if expected == 0 {
        return Err(RerunError::data(entity, "empty mask"));
    }
    if luma.len() != expected {
        return Err(RerunError::data(
            entity,
            format!(
                "mask of {width}x{height} needs {expected} bytes, got {}",
                luma.len()
            ),
        ));
    }
    let classes: Vec<u8> = luma.iter().map(|&v| u8::from(v != 0)).collect();
    let [r, g, b, _] = TARGET_COLOUR;
    log_static_at(
        rec,
        entity,
        &AnnotationContext::new([(1, label, rerun::Rgba32::from_rgb(r, g, b))]),
    )?;
    log_at(
        rec,
        entity,
        &rerun::SegmentationImage::new(
            classes,
            ImageFormat::segmentation([width, height], ChannelDatatype::U8),
        )
        .with_opacity(0.5),
    )
}

/// Checks a box and returns its min corner and size.
fn min_size(entity: &str, b: &BoxPx) -> Result<([f32; 2], [f32; 2]), RerunError> {
    let [x1, y1, x2, y2] = *b;
    if !b.iter().all(|v| v.is_finite()) || x2 < x1 || y2 < y1 {
        return Err(RerunError::data(
            entity,
            format!("box {b:?} is not [x1, y1, x2, y2] with x1 <= x2, y1 <= y2"),
        ));
    }
    Ok(([x1 as f32, y1 as f32], [(x2 - x1) as f32, (y2 - y1) as f32]))
}
