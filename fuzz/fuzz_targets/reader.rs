//! Fuzzes the recording reader: any bytes must give episodes or errors, never a panic, a hang
//! or an unbounded allocation. Seeds: `fuzz/corpus/reader/` (small valid recordings).
#![no_main]

use libfuzzer_sys::fuzz_target;
use rgmp::record::{inspect_bytes, EpisodeReader};

fuzz_target!(|data: &[u8]| {
    let info = inspect_bytes("fuzz.mcap", data);
    if let Ok(reader) = EpisodeReader::from_bytes("fuzz.mcap", data) {
        let decoded = reader.filter(Result::is_ok).count();
        // The decoding reader never finds more episodes than the listing.
        assert!(decoded <= info.episodes.len());
    }
});
