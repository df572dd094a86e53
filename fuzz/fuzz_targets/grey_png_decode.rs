//! Coverage-guided fuzzing of the greyscale PNG reader (label, observability and truth maps):
//! any input must give an image or an error, never a panic, a hang or an unbounded allocation.
//! `cargo +nightly fuzz run grey_png_decode fuzz/corpus/grey_png_decode -- -max_total_time=600`.
#![no_main]

use libfuzzer_sys::fuzz_target;

include!("../bodies.rs");

fuzz_target!(|data: &[u8]| grey_png(data));
