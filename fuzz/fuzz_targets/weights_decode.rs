//! Coverage-guided fuzzing of the weights reader: any bytes loaded into the test fixture's
//! architecture give a model or an error, never a panic (a burnpack header that claims huge
//! tensors, shapes of another architecture, truncated data).
//! `cargo +nightly fuzz run weights_decode fuzz/corpus/weights_decode -- -max_total_time=600`.
#![no_main]

use libfuzzer_sys::fuzz_target;

include!("../bodies.rs");

fuzz_target!(|data: &[u8]| weights(data));
