//! Coverage-guided fuzzing of the JSON configs a user hands in: the model's architecture
//! (`IsmConfig`), the simulator's (`SimConfig`) and a detector's parameters. Any text gives a
//! config or an error; a config that validates builds without a panic (the model only when its
//! grids are small, so that one run stays fast).
//! `cargo +nightly fuzz run config_json fuzz/corpus/config_json -- -max_total_time=600`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use radar_ism::cfar::Detector;
use radar_ism::model::IsmConfig;
use radar_ism::sim::SimConfig;

fuzz_target!(|data: &[u8]| {
    if let Ok(c) = serde_json::from_slice::<IsmConfig>(data) {
        if c.validate().is_ok() && c.polar.len() <= 64 * 64 && c.cartesian.len() <= 64 * 64 && c.encoder_channels.iter().chain(&c.decoder_channels).all(|&ch| ch <= 16) {
            let _ = c.init(&burn::tensor::Device::flex());
        }
    }
    if let Ok(c) = serde_json::from_slice::<SimConfig>(data) {
        let _ = c.validate();
    }
    if let Ok(d) = serde_json::from_slice::<Detector>(data) {
        let grid = radar_ism::geometry::PolarGrid::new(8, 16, 1.0).expect("grid");
        let cart = radar_ism::geometry::CartesianGrid::new(12, 12, 1.5).expect("grid");
        let sampler = radar_ism::geometry::PolarToCartesian::new(grid, cart);
        let _ = d.detect(&vec![0.25; grid.len()], &sampler, radar_ism::cfar::DEFAULT_SPAN_DB);
    }
});
