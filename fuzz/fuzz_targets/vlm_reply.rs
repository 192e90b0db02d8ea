//! Fuzzes the VLM reply parsers: the chat-completions body, the box reply (Qwen2.5 absolute,
//! Qwen3 0-1000, JSON in markdown fences, prose) mapped onto an image under every box
//! convention, and the skill reply. Any text must give boxes or an error, never a panic; a
//! mapped box lies inside the image and is at least a pixel wide and tall.
//! Seeds: `fuzz/corpus/vlm_reply/` (replies in each format, truncated and oversized ones).
#![no_main]

use libfuzzer_sys::fuzz_target;
use rgmp::gss::vlm::{extract_content, map_box, parse_boxes, parse_skill_reply, BoxConvention};

fn check(reply: &str, width: u32, height: u32) {
    let _ = parse_skill_reply(reply);
    let Ok(boxes) = parse_boxes(reply) else {
        return;
    };
    assert!(!boxes.is_empty(), "parse_boxes returned Ok with no box");
    for conv in [
        BoxConvention::Absolute,
        BoxConvention::QWEN25_DEFAULT,
        BoxConvention::Relative1000,
    ] {
        for b in &boxes {
            if let Ok(m) = map_box(b.coords, conv, width, height) {
                let (w, h) = (width as f64, height as f64);
                assert!(m.iter().all(|v| v.is_finite()), "{m:?}");
                assert!(0.0 <= m[0] && m[0] < m[2] && m[2] <= w, "{m:?} in {w}x{h}");
                assert!(0.0 <= m[1] && m[1] < m[3] && m[3] <= h, "{m:?} in {w}x{h}");
                assert!(m[2] - m[0] >= 1.0 && m[3] - m[1] >= 1.0, "{m:?}");
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    // The first two bytes pick the image size (1..=4096 a side, from a small table plus the
    // raw value), the rest is the reply.
    let (size, text) = data.split_at(data.len().min(2));
    let side = |b: Option<&u8>| match b {
        None => 640,
        Some(&v) if v < 8 => [1, 2, 27, 28, 29, 480, 640, 4096][v as usize],
        Some(&v) => v as u32 * 16,
    };
    let (width, height) = (side(size.first()), side(size.get(1)));
    let Ok(text) = std::str::from_utf8(text) else {
        return;
    };
    check(text, width, height);
    // The same text as the content of a chat-completions response body.
    if let Ok(content) = extract_content(text) {
        check(&content, width, height);
    }
});
