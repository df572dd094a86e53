//! Fixtures that tie the wasm build to the native one: a tiny model's weights, a scan and the
//! native output. `tests/wasm_node.rs` runs the same weights on the same scan in wasm and must
//! agree within 1e-5. Refresh with `RADAR_ISM_BLESS=1 cargo test --test cross_platform`.

#![cfg(not(target_arch = "wasm32"))]

mod mapper_drive;

use burn::tensor::Device;
use radar_ism::geometry::CartesianGrid;
use radar_ism::mapping::{Mapper, MapperConfig};
use radar_ism::model::{Ism, IsmConfig, IsmMap, scans_to_tensor};

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

#[test]
fn native_output_of_the_tiny_fixture_model_is_stable() {
    let cfg = IsmConfig::variant("tiny").unwrap();
    let device = Device::flex();
    if std::env::var("RADAR_ISM_BLESS").is_ok() {
        let model = cfg.init(&device).unwrap();
        std::fs::write(fixture("tiny.bpk"), model.to_bytes().unwrap()).unwrap();
        let scan: Vec<f32> =
            (0..cfg.polar.len()).map(|i| ((i * 7919) % 1000) as f32 / 1000.0).collect();
        std::fs::write(
            fixture("tiny_scan.f32"),
            scan.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(),
        )
        .unwrap();
    }
    let model =
        Ism::from_bytes(&cfg, &std::fs::read(fixture("tiny.bpk")).unwrap(), &device).unwrap();
    let scan = radar_ism::geometry::PolarScan::new(
        cfg.polar,
        f32s(&std::fs::read(fixture("tiny_scan.f32")).unwrap()),
    )
    .unwrap();
    let out = model.forward(scans_to_tensor(&[&scan], &cfg, &device).unwrap());
    let p = out.probability().into_data().try_into_vec::<f32>().unwrap();
    if std::env::var("RADAR_ISM_BLESS").is_ok() {
        std::fs::write(
            fixture("tiny_p.f32"),
            p.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(),
        )
        .unwrap();
        std::fs::write(fixture("tiny.json"), serde_json::to_string_pretty(&cfg).unwrap()).unwrap();
    }
    let want = f32s(&std::fs::read(fixture("tiny_p.f32")).unwrap());
    assert_eq!(p.len(), want.len());
    let worst = p.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "native output moved by {worst}");
    // A random model is not constant: the comparison has something to compare.
    let spread = p.iter().fold(0.0f32, |m, v| m.max(*v)) - p.iter().fold(1.0f32, |m, v| m.min(*v));
    assert!(spread > 1e-3, "spread {spread}");
}

/// The log-odds of [`mapper_drive`] fused under `options` (the deep ISM's mu and gamma, or p
/// alone).
fn fuse_drive(options: impl Fn(MapperConfig) -> MapperConfig, deep: bool) -> Vec<f32> {
    let mut m = Mapper::new(options(MapperConfig {
        cell_size_m: 0.5,
        width: 120,
        height: 100,
        origin_m: [-30.0, -25.0],
        max_range_m: 20.0,
        ..MapperConfig::default()
    }))
    .unwrap();
    for (k, (x_m, y_m, heading_rad)) in mapper_drive::POSES.into_iter().enumerate() {
        let ism = if deep {
            let (mu, gamma, p) = mapper_drive::mu_gamma_p(k);
            IsmMap::new(CartesianGrid::paper(), mu, gamma, p).unwrap()
        } else {
            IsmMap::from_probability(CartesianGrid::paper(), mapper_drive::p(k)).unwrap()
        };
        m.update(&ism, radar_ism::sim::Pose { x_m, y_m, heading_rad }).unwrap();
    }
    m.log_odds().to_vec()
}

/// `l` against (or, with `RADAR_ISM_BLESS`, into) the fixture `name`.
fn check_fixture(name: &str, l: &[f32]) {
    if std::env::var("RADAR_ISM_BLESS").is_ok() {
        std::fs::write(fixture(name), l.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())
            .unwrap();
    }
    let want = f32s(&std::fs::read(fixture(name)).unwrap());
    assert_eq!(l.len(), want.len());
    let worst = l.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "{name}: the fused map moved by {worst}");
}

#[test]
fn native_fused_map_of_the_synthetic_drive_is_stable() {
    let l = fuse_drive(|c| c, false);
    check_fixture("mapper_log_odds.f32", &l);
    assert!(l.iter().filter(|v| v.abs() > 0.1).count() > 1000, "the drive updates the map");
}

#[test]
fn native_fused_map_with_the_gamma_cut_and_hits_winning_is_stable() {
    let l = fuse_drive(|c| MapperConfig { gamma_max: Some(0.9), hit_p: Some(0.65), ..c }, true);
    check_fixture("mapper_gamma_hits_log_odds.f32", &l);
    // The options change the map: cells the cut leaves alone, others where hits win.
    let plain = fuse_drive(|c| c, true);
    let changed = l.iter().zip(&plain).filter(|(a, b)| (*a - *b).abs() > 0.1).count();
    assert!(changed > 1000, "{changed} cells differ from the plain fusion");
}

/// `make test` builds for wasm32 only `tests/wasm_node.rs` and `tests/wasm_browser.rs` (each
/// other target, linked for wasm with thin LTO, cost minutes to run nothing), so a wasm test
/// written anywhere else would never run: this keeps them in those two files.
#[test]
fn wasm_tests_live_in_two_files() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    // Spelt in two halves so that this file does not match itself.
    let attribute = concat!("#[wasm_bindgen", "_test]");
    let mut stray = Vec::new();
    let mut stack = vec![root.join("src"), root.join("tests")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let text = std::fs::read_to_string(&path).unwrap();
                let rel = path.strip_prefix(root).unwrap().to_string_lossy().replace('\\', "/");
                let allowed = rel == "tests/wasm_node.rs" || rel == "tests/wasm_browser.rs";
                if !allowed && text.contains(attribute) {
                    stray.push(rel);
                }
            }
        }
    }
    assert!(
        stray.is_empty(),
        "wasm tests outside tests/wasm_node.rs and tests/wasm_browser.rs, which `make test` never builds for wasm: {stray:?}"
    );
}
