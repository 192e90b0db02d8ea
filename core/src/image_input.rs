//! Images handed to rgmp from outside (`rgmp run --image`, `rgmp gss --image`): decoded with
//! limits, so a file whose header claims a huge size is refused before anything is allocated,
//! and errors name the file.
//!
//! ```
//! use rgmp::image_input::{decode_image, ImageInputError};
//! let mut png = std::io::Cursor::new(Vec::new());
//! image::RgbImage::new(4, 3).write_to(&mut png, image::ImageFormat::Png).unwrap();
//! assert_eq!(decode_image(png.get_ref(), "a.png").unwrap().dimensions(), (4, 3));
//! let e = decode_image(b"not a png", "b.png").unwrap_err();
//! assert!(matches!(e, ImageInputError::Decode { .. }));
//! assert!(e.to_string().starts_with("b.png: "));
//! ```

use image::{ImageReader, Limits, RgbImage};
use std::io::Cursor;
use std::path::Path;

/// Largest width or height accepted (pixels).
pub const MAX_IMAGE_SIDE: u32 = 8192;
/// Largest decoded size accepted (bytes), whatever the format's own buffers need.
pub const MAX_IMAGE_ALLOC: u64 = 512 * 1024 * 1024;

/// Why an input image is unusable.
#[derive(Debug, thiserror::Error)]
pub enum ImageInputError {
    #[error("{source_name}: {source}")]
    Read {
        source_name: String,
        source: std::io::Error,
    },
    #[error("{source_name}: not a readable image: {message}")]
    Decode {
        source_name: String,
        message: String,
    },
    #[error(
        "{source_name}: the image is {width}x{height}; rgmp takes images of at most \
         {MAX_IMAGE_SIDE} pixels a side"
    )]
    TooLarge {
        source_name: String,
        width: u32,
        height: u32,
    },
}

/// Decodes an input image's bytes to RGB; `source_name` names it in errors. The size is
/// checked from the header before the pixels are decoded.
pub fn decode_image(bytes: &[u8], source_name: &str) -> Result<RgbImage, ImageInputError> {
    let decode = |e: image::ImageError| ImageInputError::Decode {
        source_name: source_name.to_string(),
        message: e.to_string(),
    };
    let reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|source| ImageInputError::Read {
            source_name: source_name.to_string(),
            source,
        })?;
    let (width, height) = reader.into_dimensions().map_err(decode)?;
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(ImageInputError::TooLarge {
            source_name: source_name.to_string(),
            width,
            height,
        });
    }
    let mut reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|source| ImageInputError::Read {
            source_name: source_name.to_string(),
            source,
        })?;
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    limits.max_alloc = Some(MAX_IMAGE_ALLOC);
    reader.limits(limits);
    Ok(reader.decode().map_err(decode)?.into_rgb8())
}

/// Reads and decodes an input image file (see [`decode_image`]).
pub fn read_image(path: &Path) -> Result<RgbImage, ImageInputError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| ImageInputError::Read {
        source_name: name.clone(),
        source,
    })?;
    decode_image(&bytes, &name)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(w: u32, h: u32) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        RgbImage::new(w, h)
            .write_to(&mut out, image::ImageFormat::Png)
            .unwrap();
        out.into_inner()
    }

    #[test]
    fn a_header_claiming_a_huge_image_is_refused_before_decoding() {
        // A valid 1x1 PNG whose IHDR is patched to claim 100000 x 100000 (CRC fixed up).
        let mut bytes = png(1, 1);
        bytes[16..20].copy_from_slice(&100_000u32.to_be_bytes());
        bytes[20..24].copy_from_slice(&100_000u32.to_be_bytes());
        let crc = crc32fast::hash(&bytes[12..29]);
        bytes[29..33].copy_from_slice(&crc.to_be_bytes());
        let e = decode_image(&bytes, "huge.png").unwrap_err();
        assert!(
            matches!(
                e,
                ImageInputError::TooLarge {
                    width: 100_000,
                    height: 100_000,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().starts_with("huge.png: "), "{e}");
    }

    #[test]
    fn missing_and_cut_files_name_the_file() {
        let e = read_image(Path::new("/nonexistent/x.png")).unwrap_err();
        assert!(e.to_string().starts_with("/nonexistent/x.png: "), "{e}");
        let bytes = png(20, 20);
        let e = decode_image(&bytes[..bytes.len() / 2], "cut.png").unwrap_err();
        assert!(e.to_string().starts_with("cut.png: "), "{e}");
    }
}
