//! Coverage-guided fuzzing of the Navtech PNG reader and what runs on a decoded scan (resampling
//! to the model's grid and to the SDK's Cartesian image): any input must give a scan or an
//! error, never a panic, a hang or an unbounded allocation.
//! `cargo +nightly fuzz run navtech_decode fuzz/corpus/navtech_decode -- -max_total_time=300`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use radar_ism::geometry::PolarGrid;
use radar_ism::navtech::NavtechScan;

fuzz_target!(|data: &[u8]| {
    for resolution in [None, Some(0.0438)] {
        if let Ok(scan) = NavtechScan::decode_png(data, resolution) {
            let _ = scan.to_polar_grid(&PolarGrid::paper());
            let _ = scan.to_cartesian(0.5, 101, true);
        }
    }
});
