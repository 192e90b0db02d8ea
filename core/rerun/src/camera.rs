//! 2-D logging in image pixels: the camera image (raw or encoded, see [`ImageCodec`]),
//! labelled boxes and the target mask.

use rerun::components::ImageFormat;
use rerun::{
    AnnotationContext, Boxes2D, ChannelDatatype, Color, EncodedImage, Image, RecordingStream,
};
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

/// How an image goes into a recording.
///
/// A raw 640×480 RGB frame is 0.9 MB before Rerun's LZ4; a JPEG at quality 85 is about
/// 30–60 kB. Keep [`ImageCodec::Raw`] for views that need exact pixel values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageCodec {
    /// Uncompressed pixels (`Image`).
    Raw,
    /// Lossless PNG (`EncodedImage`).
    Png,
    /// JPEG at this quality, 1–100 (`EncodedImage`).
    Jpeg { quality: u8 },
}

impl Default for ImageCodec {
    /// JPEG at quality 85: camera frames stay sharp to the eye at a twentieth of the size.
    fn default() -> Self {
        ImageCodec::Jpeg { quality: 85 }
    }
}

impl ImageCodec {
    /// Checks the setting: a JPEG quality outside 1–100 is an error naming `entity`.
    fn validate(self, entity: &str) -> Result<Self, RerunError> {
        match self {
            ImageCodec::Jpeg { quality } if !(1..=100).contains(&quality) => Err(RerunError::data(
                entity,
                format!("JPEG quality {quality} is not in 1..=100"),
            )),
            c => Ok(c),
        }
    }
}

/// Encodes `bytes` (`w × h`, `colour`) as PNG or JPEG; the error names `entity`.
pub(crate) fn encode(
    entity: &str,
    codec: ImageCodec,
    bytes: &[u8],
    [w, h]: [u32; 2],
    colour: image::ExtendedColorType,
) -> Result<Vec<u8>, RerunError> {
    use image::ImageEncoder as _;
    let mut out = Vec::new();
    let result = match codec.validate(entity)? {
        ImageCodec::Raw => return Ok(bytes.to_vec()),
        ImageCodec::Png => {
            image::codecs::png::PngEncoder::new(&mut out).write_image(bytes, w, h, colour)
        }
        ImageCodec::Jpeg { quality } => {
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
                .write_image(bytes, w, h, colour)
        }
    };
    result.map_err(|e| RerunError::data(entity, format!("encoding the image: {e}")))?;
    Ok(out)
}

/// Logs an RGB image, raw or encoded with `codec`.
pub fn log_image(
    rec: &RecordingStream,
    entity: &str,
    image: &image::RgbImage,
    codec: ImageCodec,
) -> Result<(), RerunError> {
    let (w, h) = image.dimensions();
    if w == 0 || h == 0 {
        return Err(RerunError::data(entity, "empty image"));
    }
    if codec == ImageCodec::Raw {
        return log_at(
            rec,
            entity,
            &Image::from_rgb24(image.as_raw().clone(), [w, h]),
        );
    }
    let bytes = encode(
        entity,
        codec,
        image.as_raw(),
        [w, h],
        image::ExtendedColorType::Rgb8,
    )?;
    log_at(rec, entity, &EncodedImage::from_file_contents(bytes))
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
