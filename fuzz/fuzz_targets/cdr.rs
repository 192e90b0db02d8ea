//! Fuzzes CDR message decoding (the ROS 2 messages of a recording): any payload must decode
//! or give an error, never panic or allocate without bound; and whatever decodes re-encodes to
//! bytes that decode to the same message (compared as re-encoded bytes, so NaNs compare).
//! Seeds: `fuzz/corpus/cdr/` (one encoded message of each type, made by rgmp's writer).
#![no_main]

use libfuzzer_sys::fuzz_target;
use rgmp::record::cdr::{CameraInfo, CompressedImage, Image, JointState, TfMessage};

macro_rules! round_trip {
    ($ty:ty, $data:expr) => {
        if let Ok(m) = <$ty>::decode($data) {
            let once = m.encode();
            let again = <$ty>::decode(&once).expect("a re-encoded message decodes");
            assert_eq!(again.encode(), once, "{} does not round-trip", <$ty>::NAME);
        }
    };
}

fuzz_target!(|data: &[u8]| {
    round_trip!(CompressedImage, data);
    round_trip!(Image, data);
    round_trip!(JointState, data);
    round_trip!(CameraInfo, data);
    round_trip!(TfMessage, data);
});
