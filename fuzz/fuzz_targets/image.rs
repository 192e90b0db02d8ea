//! Fuzzes the images given to `rgmp run` / `rgmp gss`: decoding with the size check, then (for
//! small images, to keep executions fast) the offline GSS on the decoded image as `rgmp gss`
//! runs it. Any bytes must give an image or an error naming the file; GSS on any image must
//! give a decision or an error, never a panic.
//! Seeds: `fuzz/corpus/image/` (small PNGs: RGB, grey, alpha, 16-bit, palette, 1x1).
#![no_main]

use libfuzzer_sys::fuzz_target;
use rgmp::gss::Gss;
use rgmp::image_input::{decode_image, MAX_IMAGE_SIDE};
use rgmp::scene::Camera;

thread_local! {
    static GSS: Gss = Gss::offline();
}

fuzz_target!(|data: &[u8]| {
    match decode_image(data, "fuzz.png") {
        Ok(img) => {
            let (w, h) = img.dimensions();
            assert!(w >= 1 && h >= 1 && w <= MAX_IMAGE_SIDE && h <= MAX_IMAGE_SIDE);
            if (w as u64) * (h as u64) <= 96 * 96 {
                GSS.with(|gss| {
                    let _ = gss.select("I want the Fanta", &img, &Camera::head(w, h));
                });
            }
        }
        Err(e) => assert!(e.to_string().starts_with("fuzz.png: "), "{e}"),
    }
});
