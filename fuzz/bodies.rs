// What each fuzz target does with its input, shared (through `include!`) by the targets in
// fuzz/fuzz_targets/ and by tests/bad_files.rs, which replays seeds and findings on stable.

/// A greyscale PNG (label, observability and truth maps): an image of the size it claims, or an error.
fn grey_png(data: &[u8]) {
    if let Ok((width, height, pixels)) = radar_ism::render::decode_grey_png(data) {
        assert_eq!(pixels.len(), width * height);
    }
}

/// Weights loaded into the test fixture's architecture: a model or an error.
fn weights(data: &[u8]) {
    let config: radar_ism::model::IsmConfig = serde_json::from_str(include_str!("../tests/fixtures/tiny.json")).expect("the fixture config");
    let _ = radar_ism::model::Ism::from_bytes(&config, data, &burn::tensor::Device::flex());
}

/// A JSON config as a user hands it in: the model's architecture (built when it validates and
/// is small, so that one run stays fast), the simulator's, or a detector's (run on a small scan).
fn config_json(data: &[u8]) {
    use radar_ism::geometry::{CartesianGrid, PolarGrid, PolarScan, PolarToCartesian};
    if let Ok(c) = serde_json::from_slice::<radar_ism::model::IsmConfig>(data)
        && c.validate().is_ok() && c.polar.len() <= 64 * 64 && c.cartesian.len() <= 64 * 64 && c.encoder_channels.iter().chain(&c.decoder_channels).all(|&ch| ch <= 16) {
            let _ = c.init(&burn::tensor::Device::flex());
        }
    if let Ok(c) = serde_json::from_slice::<radar_ism::sim::SimConfig>(data) {
        let _ = c.validate();
    }
    if let Ok(d) = serde_json::from_slice::<radar_ism::cfar::Detector>(data) {
        let grid = PolarGrid::new(8, 16, 1.0).expect("grid");
        let sampler = PolarToCartesian::new(grid, CartesianGrid::new(12, 12, 1.5).expect("grid"));
        let scan = PolarScan::new(grid, vec![0.25; grid.len()]).expect("scan");
        let _ = d.detect(&scan, &sampler, radar_ism::cfar::DEFAULT_SPAN_DB);
    }
}

/// The datasets' lidar, pose, time and calibration files: points or an error.
fn dataset_files(data: &[u8]) {
    use radar_ism::datasets::{boreas, oxford, radiate, rigid};
    let _ = boreas::parse_sweep(data, 1_600_000_000_000_000);
    let _ = boreas::parse_poses(data, "fuzz");
    let _ = oxford::parse_binary(data, 0);
    let _ = oxford::parse_raw(data);
    let _ = radiate::parse_sweep(data, 0, "fuzz");
    let text = String::from_utf8_lossy(data);
    let _ = radiate::parse_times(&text, "fuzz");
    let _ = rigid::parse_matrix(&text, "fuzz");
}
