//! Coverage-guided fuzzing of the JSON configs a user hands in: the model's architecture
//! (`IsmConfig`), the simulator's (`SimConfig`) and a detector's parameters. Any text gives a
//! config or an error; a config that validates builds without a panic (the model only when its
//! grids are small, so that one run stays fast).
//! `cargo +nightly fuzz run config_json fuzz/corpus/config_json -- -max_total_time=600`.
#![no_main]

use libfuzzer_sys::fuzz_target;

include!("../bodies.rs");

fuzz_target!(|data: &[u8]| config_json(data));
