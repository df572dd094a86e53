//! wasm tests of the JS API that need no browser: they run under `wasm-pack test --node` (and
//! natively as no-ops). Each checks real values and that bad input is an error, not a trap.
//!
//! Built without the `wgpu` feature only: `make test-wasm-browser` builds the crate with it,
//! and this file, linked for wasm with thin LTO and burn-wgpu, cost 12 minutes of CPU there to
//! be skipped (node tests do not run in a browser).
#![cfg(all(target_arch = "wasm32", not(feature = "wgpu")))]

use radar_ism::wasm;

mod mapper_drive;
mod wasm_common;
use wasm_bindgen_test::*;
use wasm_common::{f32a, num, obj, u8a};

#[wasm_bindgen_test]
fn probit_head_matches_the_quadrature() {
    let mu = [-6.0f32, -1.0, 0.0, 0.3, 1.0, 6.0];
    let gamma = [0.0f32, 2.0, 5.0, 0.5, 20.0, 1.0];
    let p = wasm::probit_analytic(f32a(&mu), f32a(&gamma)).unwrap();
    for k in 0..mu.len() {
        let q = wasm::probit_quadrature(num(mu[k] as f64), num(gamma[k] as f64)).unwrap();
        assert!((p[k] as f64 - q).abs() < 0.015, "{k}: {} vs {q}", p[k]);
    }
    let mc = wasm::probit_monte_carlo(num(1.0), num(2.0), num(200_000.0), num(3.0)).unwrap();
    assert!((mc - wasm::probit_quadrature(num(1.0), num(2.0)).unwrap()).abs() < 5e-3);
}

#[wasm_bindgen_test]
fn bad_inputs_are_errors_not_traps() {
    assert!(wasm::probit_analytic(f32a(&[0.0, 1.0]), f32a(&[1.0])).is_err());
    assert!(wasm::probit_analytic(f32a(&[f32::NAN]), f32a(&[1.0])).is_err());
    assert!(wasm::probit_analytic(f32a(&[0.0]), f32a(&[-1.0])).is_err());
    assert!(wasm::probit_monte_carlo(num(0.0), num(1.0), num(0.0), num(1.0)).is_err());
    assert!(
        wasm::polar_to_cartesian(
            f32a(&[0.0; 10]),
            num(400.0),
            num(300.0),
            num(0.3),
            num(600.0),
            num(0.3)
        )
        .is_err()
    );
    assert!(
        wasm::polar_to_cartesian(
            f32a(&[0.0; 0]),
            num(0.0),
            num(300.0),
            num(0.3),
            num(600.0),
            num(0.3)
        )
        .is_err()
    );
}

#[wasm_bindgen_test]
fn polar_to_cartesian_puts_a_bright_azimuth_on_the_right() {
    let (a, r) = (400usize, 300usize);
    let mut scan = vec![0.0f32; a * r];
    for j in 0..r {
        scan[100 * r + j] = 1.0;
    }
    let cart = wasm::polar_to_cartesian(
        f32a(&scan),
        num(a as f64),
        num(r as f64),
        num(0.3),
        num(600.0),
        num(0.3),
    )
    .unwrap();
    assert_eq!(cart.len(), 600 * 600);
    assert!(cart[300 * 600 + 450] > 0.5);
    assert!(cart[300 * 600 + 150] < 1e-6);
}

#[wasm_bindgen_test]
fn the_simulator_gives_the_native_frame_bit_for_bit() {
    use radar_ism::sim::{SimConfig, Simulator};
    let f = Simulator::new(SimConfig::default(), 2024).unwrap().frame(3);
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let native = f.native.as_ref().map(|n| n.power.clone()).unwrap_or_default();
    for b in
        native.iter().chain(&f.scan_bytes).chain(&f.labels).chain(&f.observability).chain(&f.truth)
    {
        h = (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    assert_eq!(format!("{h:016x}"), include_str!("fixtures/frame_hash.txt").trim());
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn tiny_options(backend: &str) -> wasm_bindgen::JsValue {
    let cfg: serde_json::Value = serde_json::from_str(include_str!("fixtures/tiny.json")).unwrap();
    obj(serde_json::json!({ "backend": backend, "config": cfg }))
}

#[wasm_bindgen_test]
async fn cpu_inference_equals_the_native_result() {
    let ism = wasm::Ism::create(u8a(include_bytes!("fixtures/tiny.bpk")), tiny_options("cpu"))
        .await
        .unwrap();
    assert_eq!(ism.backend(), "cpu");
    let scan = f32s(include_bytes!("fixtures/tiny_scan.f32"));
    let map = ism
        .infer(js_sys::Float32Array::from(scan.as_slice()).into(), num(32.0), num(24.0))
        .await
        .unwrap();
    let want = f32s(include_bytes!("fixtures/tiny_p.f32"));
    let p = map.probability();
    assert_eq!((map.width(), map.height()), (40, 40));
    let worst = p.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "wasm vs native {worst}");
    assert!(map.gamma().iter().all(|g| *g > 0.0));
    let seg = map.segment(num(0.5)).unwrap();
    assert!(seg.iter().all(|c| *c <= 2));
    assert!(map.segment(num(f64::NAN)).is_err());
}

/// This build has no WebGPU support compiled in (the `pkg/` the demo loads first): `auto` lands
/// on the CPU and says why, and asking for `webgpu` explicitly is an error.
#[wasm_bindgen_test]
async fn auto_falls_back_to_the_cpu_and_says_why() {
    let ism = wasm::Ism::create(u8a(include_bytes!("fixtures/tiny.bpk")), tiny_options("auto"))
        .await
        .unwrap();
    assert_eq!(ism.backend(), "cpu");
    assert!(ism.fallback_reason().unwrap().contains("wgpu"));
    assert!(
        wasm::Ism::create(u8a(include_bytes!("fixtures/tiny.bpk")), tiny_options("webgpu"))
            .await
            .is_err()
    );
}

#[wasm_bindgen_test]
async fn bad_model_inputs_are_errors() {
    let w = include_bytes!("fixtures/tiny.bpk").to_vec();
    // Unknown backend, unknown option, truncated weights, wrong architecture, wrong scan.
    assert!(wasm::Ism::create(u8a(&w), tiny_options("tpu")).await.is_err());
    let bogus = obj(serde_json::json!({ "backend": "cpu", "speed": 3 }));
    assert!(wasm::Ism::create(u8a(&w), bogus).await.is_err());
    assert!(wasm::Ism::create(u8a(&w[..w.len() / 2]), tiny_options("cpu")).await.is_err());
    let fast = obj(serde_json::json!({ "backend": "cpu", "variant": "fast" }));
    assert!(wasm::Ism::create(u8a(&w), fast).await.is_err());
    let ism = wasm::Ism::create(u8a(&w), tiny_options("cpu")).await.unwrap();
    assert!(
        ism.infer(js_sys::Float32Array::new_with_length(10).into(), num(32.0), num(24.0))
            .await
            .is_err()
    );
    assert!(
        ism.infer(js_sys::Float32Array::new_with_length(32 * 24).into(), num(30.0), num(24.0))
            .await
            .is_err()
    );
    let mut nan = vec![0.1f32; 32 * 24];
    nan[5] = f32::NAN;
    assert!(
        ism.infer(js_sys::Float32Array::from(nan.as_slice()).into(), num(32.0), num(24.0))
            .await
            .is_err()
    );
    assert!(
        ism.infer(wasm_bindgen::JsValue::from_str("scan"), num(32.0), num(24.0)).await.is_err()
    );
}

#[wasm_bindgen_test]
fn detectors_and_drives_run_in_wasm() {
    let drive = wasm::Drive::new(num(7.0), wasm_bindgen::JsValue::UNDEFINED).unwrap();
    let f = drive.frame(num(2.0)).unwrap();
    assert_eq!(f.scan().len(), 400 * 300);
    let opts =
        obj(serde_json::json!({ "method": "cfar-1d-polar", "guard": 1, "train": 32, "pfa": 1e-3 }));
    let map = wasm::detect(f32a(&f.scan()), opts).unwrap();
    assert_eq!(map.len(), 600 * 600);
    let iou =
        wasm::frame_iou(u8a(&map), u8a(&f.labels()), u8a(&f.observability()), u8a(&f.truth()))
            .unwrap();
    assert!(iou[1] > 0.5, "free IoU {}", iou[1]);
    let bad = obj(
        serde_json::json!({ "method": "cfar-1d-polar", "guard": 1, "train": 500, "pfa": 1e-3 }),
    );
    assert!(wasm::detect(f32a(&f.scan()), bad).is_err());
    let bogus = obj(serde_json::json!({ "speckel": false }));
    assert!(wasm::Drive::new(num(7.0), bogus).is_err());
    let png = f.navtech_png().unwrap();
    let back = wasm::decode_navtech_png(u8a(&png), num(0.3)).unwrap();
    // The model-grid PNG holds the scan rounded to 8 bits (the scan itself is the native bins'
    // average); azimuth interpolation from the encoder values may leave round-off of ~1e-16.
    assert_eq!(back.len(), f.scan().len());
    assert!(back.iter().zip(f.scan_bytes()).all(|(a, b)| (a - b as f32 / 255.0).abs() < 1e-5));
    assert!(back.iter().zip(f.scan()).all(|(a, b)| (a - b).abs() <= 0.5 / 255.0 + 1e-6));
    // The native scan, as the drive's sensor wrote it, decodes at its own bin size.
    let native = f.native_png().unwrap().expect("a drive draws a real sensor");
    assert_eq!(
        wasm::decode_navtech_png(u8a(&native), num(f.native_range_resolution())).unwrap(),
        f.scan()
    );
    assert!(wasm::decode_navtech_png(u8a(&png[..100]), num(0.3)).is_err());
}

#[wasm_bindgen_test]
fn the_page_asks_the_library_for_grids_and_pictures() {
    let g = wasm::model_grids();
    assert_eq!((g.azimuths(), g.range_bins(), g.height(), g.width()), (400, 300, 600, 600));
    assert!((g.cell_size_m() - 0.3).abs() < 1e-12 && (g.max_range_m() - 90.0).abs() < 1e-9);
    let n = g.height() * g.width();
    // A map of 0.75 everywhere: grey inside the radar's reach, the panel colour in a corner.
    let img = wasm::map_image(f32a(&vec![0.75; n]), "greys".into(), num(0.0), num(1.0)).unwrap();
    assert_eq!(img.len(), 4 * n);
    let centre = 4 * (300 * 600 + 300);
    assert!(img[centre] > 150 && img[centre] < 220, "centre {:?}", &img[centre..centre + 4]);
    assert_eq!(&img[0..4], &radar_ism::figures::OUTSIDE_RGBA);
    // The segmentation rule: unknown above the threshold, else occupied where p > 0.5.
    let (mut p, mut gamma) = (vec![0.9f32; n], vec![0.1f32; n]);
    p[centre / 4 + 1] = 0.2;
    gamma[centre / 4 + 2] = 3.0;
    let seg = wasm::segmentation_image(f32a(&p), f32a(&gamma), num(1.0)).unwrap();
    let rgb = |c: usize| seg[4 * c];
    assert_eq!((rgb(centre / 4), rgb(centre / 4 + 1)), (255, 0));
    assert!(rgb(centre / 4 + 2) > 0 && rgb(centre / 4 + 2) < 255, "unknown is grey");
    assert_eq!(&seg[0..4], &radar_ism::figures::OUTSIDE_RGBA);
    // Wrong sizes, NaN thresholds and unknown colour maps are errors.
    assert!(wasm::map_image(f32a(&[0.5; 10]), "greys".into(), num(0.0), num(1.0)).is_err());
    assert!(wasm::map_image(f32a(&vec![0.5; n]), "rainbow".into(), num(0.0), num(1.0)).is_err());
    assert!(wasm::segmentation_image(f32a(&p), f32a(&gamma[1..]), num(1.0)).is_err());
    assert!(wasm::segmentation_image(f32a(&p), f32a(&gamma), num(f64::NAN)).is_err());
}

#[wasm_bindgen_test]
fn the_mapper_fuses_a_drive_as_natively_and_refuses_bad_input() {
    let options = obj(serde_json::json!({
        "cellSizeM": 0.5, "width": 120, "height": 100, "originM": [-30.0, -25.0], "maxRangeM": 20.0
    }));
    let mut m = wasm::Mapper::new(options).unwrap();
    for (k, (x, y, yaw)) in mapper_drive::POSES.into_iter().enumerate() {
        m.update(f32a(&mapper_drive::p(k)), obj(serde_json::json!({ "x": x, "y": y, "yaw": yaw })))
            .unwrap();
    }
    assert_eq!(m.frames(), 3);
    let want = f32s(include_bytes!("fixtures/mapper_log_odds.f32"));
    let got = m.log_odds();
    assert_eq!(got.len(), want.len());
    let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "wasm vs native {worst}");
    assert_eq!(m.rgba().unwrap().len(), 120 * 100 * 4);
    assert!(m.to_occupancy_grid(wasm_bindgen::JsValue::UNDEFINED).is_ok());
    // Bad options, poses and maps are errors; the mapper stays usable after them.
    assert!(wasm::Mapper::new(obj(serde_json::json!({ "prior": 1.5 }))).is_err());
    assert!(wasm::Mapper::new(obj(serde_json::json!({ "cell": 0.3 }))).is_err());
    assert!(wasm::Mapper::new(obj(serde_json::json!({ "pBounds": [0.4, 0.7] }))).is_ok());
    assert!(wasm::Mapper::new(obj(serde_json::json!({ "pBounds": [0.6, 0.7] }))).is_err());
    assert!(wasm::Mapper::new(obj(serde_json::json!({ "pBounds": [0.4] }))).is_err());
    assert!(wasm::Mapper::new(obj(serde_json::json!({ "hitP": 0.65 }))).is_ok());
    assert!(wasm::Mapper::new(obj(serde_json::json!({ "hitP": 0.4 }))).is_err());
    // A free margin needs hits; a model's fusion is checked as the flags are.
    let margin = |o: serde_json::Value| wasm::Mapper::new(obj(o)).map(|_| ());
    assert!(margin(serde_json::json!({ "hitP": 0.65, "freeMarginM": 0.6 })).is_ok());
    assert!(margin(serde_json::json!({ "freeMarginM": 0.6 })).is_err());
    assert!(margin(serde_json::json!({ "hitP": 0.65, "freeMarginM": -1.0 })).is_err());
    assert!(
        margin(serde_json::json!({ "fusion": { "hit_p": 0.65, "free_margin_m": 0.6 } })).is_ok()
    );
    assert!(margin(serde_json::json!({ "fusion": { "free_margin_m": 0.6 } })).is_err());
    assert!(margin(serde_json::json!({ "fusion": { "hitP": 0.65 } })).is_err(), "snake_case");
    assert!(
        margin(serde_json::json!({ "fusion": { "free_margin_m": 0.6 }, "hitP": 0.65 })).is_ok(),
        "a flag completes the model's fusion"
    );
    let pose = || obj(serde_json::json!({ "x": 0.0, "y": 0.0, "yaw": 0.0 }));
    assert!(m.update(f32a(&[0.5; 10]), pose()).is_err());
    assert!(m.update(f32a(&mapper_drive::p(0)), obj(serde_json::json!({ "x": 0.0 }))).is_err());
    assert!(m.update(wasm_bindgen::JsValue::from_str("p"), pose()).is_err());
    let mut nan = mapper_drive::p(0);
    nan[7] = f32::NAN;
    assert!(m.update(f32a(&nan), pose()).is_err());
    assert_eq!(m.frames(), 3);
    // The rolling window: as natively (src/mapping.rs tests), whole cells, a bad centre refused.
    let before = m.log_odds();
    assert_eq!(m.recentre(num(1.0), num(-0.5)).unwrap(), [2.0, -1.0]);
    assert_eq!(m.origin_m(), [-29.0, -25.5]);
    let after = m.log_odds();
    // New row r, column c is old row r + 1 (0.5 m further south), column c + 2 (1 m east).
    let mut kept = 0;
    for r in 0..99 {
        for c in 0..118 {
            assert_eq!(after[r * 120 + c], before[(r + 1) * 120 + c + 2], "row {r}, column {c}");
            kept += (after[r * 120 + c] != 0.0) as usize;
        }
    }
    assert!(kept > 1000, "{kept} known cells kept");
    assert!(after[99 * 120..].iter().all(|&l| l == 0.0), "the row that entered is at the prior");
    assert!(m.recentre(num(f64::NAN), num(0.0)).is_err());
    m.reset();
    assert_eq!(m.frames(), 0);
    assert!(m.log_odds().iter().all(|&l| l == 0.0));
}

#[wasm_bindgen_test]
fn the_mapper_cuts_by_gamma_and_lets_hits_win_as_natively() {
    // An OccupancyMap-shaped object (what `Ism.infer` returns): the fixture of
    // tests/cross_platform.rs `native_fused_map_with_the_gamma_cut_and_hits_winning_is_stable`.
    let grid = radar_ism::geometry::CartesianGrid::paper();
    let ism = |frame: usize| {
        let (mu, gamma, p) = mapper_drive::mu_gamma_p(frame);
        let o = js_sys::Object::new();
        let set = |k: &str, v: &wasm_bindgen::JsValue| {
            js_sys::Reflect::set(&o, &k.into(), v).unwrap();
        };
        set("width", &(grid.width as f64).into());
        set("height", &(grid.height as f64).into());
        set("resolution", &grid.cell_size_m.into());
        set("probability", &f32a(&p));
        set("mu", &f32a(&mu));
        set("gamma", &f32a(&gamma));
        wasm_bindgen::JsValue::from(o)
    };
    let options = obj(serde_json::json!({
        "cellSizeM": 0.5, "width": 120, "height": 100, "originM": [-30.0, -25.0],
        "maxRangeM": 20.0, "gammaMax": 0.9, "hitP": 0.65
    }));
    let mut m = wasm::Mapper::new(options).unwrap();
    for (k, (x, y, yaw)) in mapper_drive::POSES.into_iter().enumerate() {
        m.update(ism(k), obj(serde_json::json!({ "x": x, "y": y, "yaw": yaw }))).unwrap();
    }
    let want = f32s(include_bytes!("fixtures/mapper_gamma_hits_log_odds.f32"));
    let got = m.log_odds();
    assert_eq!(got.len(), want.len());
    let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "wasm vs native {worst}");
    // The same fusion as a model's `map_fusion` (index.json's snake_case), passed as it stands.
    let options = obj(serde_json::json!({
        "cellSizeM": 0.5, "width": 120, "height": 100, "originM": [-30.0, -25.0],
        "maxRangeM": 20.0, "fusion": { "gamma_max": 0.9, "hit_p": 0.65 }
    }));
    let mut m = wasm::Mapper::new(options).unwrap();
    for (k, (x, y, yaw)) in mapper_drive::POSES.into_iter().enumerate() {
        m.update(ism(k), obj(serde_json::json!({ "x": x, "y": y, "yaw": yaw }))).unwrap();
    }
    assert_eq!(m.log_odds(), got, "fusion {{ gamma_max, hit_p }} is gammaMax + hitP");
}

#[wasm_bindgen_test]
fn drives_are_mapped_by_rusts_rules_for_their_files_and_extent() {
    // The file rule: plain names only, `<name>.png` for timestamps, only what the folder holds.
    let posed = obj(serde_json::json!([
        { "name": "1547131046353776", "x": 0.0, "y": 0.0, "yaw": 0.0 },
        { "name": "../escape.png", "x": 1.0, "y": 0.0, "yaw": 0.0 },
        { "name": "000002.png", "x": 30.0, "y": -12.0, "yaw": 0.5 },
        { "name": "missing", "x": 2.0, "y": 0.0, "yaw": 0.0 },
    ]));
    let names =
        obj(serde_json::json!(["1547131046353776.png", "000002.png", "escape.png", "x.txt"]));
    let found: Vec<serde_json::Value> = serde_json::from_str(
        &js_sys::JSON::stringify(&wasm::scans_in(posed, names).unwrap())
            .unwrap()
            .as_string()
            .unwrap(),
    )
    .unwrap();
    let files: Vec<&str> = found.iter().map(|f| f["file"].as_str().unwrap()).collect();
    assert_eq!(files, ["1547131046353776.png", "000002.png"]);
    // The extent: as natively.
    let poses = obj(
        serde_json::json!([{ "x": 0.0, "y": 0.0, "yaw": 0.0 }, { "x": 30.0, "y": -12.0, "yaw": 0.5 }]),
    );
    let m = wasm::Mapper::covering(
        poses,
        num(90.0),
        num(0.5),
        obj(serde_json::json!({ "gammaMax": 0.9 })),
    )
    .unwrap();
    let trail = [
        radar_ism::sim::Pose { x_m: 0.0, y_m: 0.0, heading_rad: 0.0 },
        radar_ism::sim::Pose { x_m: 30.0, y_m: -12.0, heading_rad: 0.5 },
    ];
    let native = radar_ism::mapping::MapperConfig::covering(&trail, 90.0, 0.5).unwrap();
    assert_eq!((m.width(), m.height()), (native.width, native.height));
    let none = obj(serde_json::json!([]));
    assert!(
        wasm::Mapper::covering(none, num(90.0), num(0.5), wasm_bindgen::JsValue::UNDEFINED)
            .is_err()
    );
    let poses = obj(serde_json::json!([{ "x": 0.0, "y": 0.0, "yaw": 0.0 }]));
    assert!(
        wasm::Mapper::covering(poses, num(90.0), num(0.5), obj(serde_json::json!({ "width": 10 })))
            .is_err()
    );
}

/// A JS object's field.
fn field(o: &js_sys::Object, key: &str) -> wasm_bindgen::JsValue {
    js_sys::Reflect::get(o, &key.into()).unwrap()
}

fn bytes_of(o: &js_sys::Object, key: &str) -> Vec<u8> {
    js_sys::Uint8Array::new(&field(o, key)).to_vec()
}

/// `framePictures` of a scan without beam model or labels, as for a real scan.
fn pictures_without_labels(
    scan: wasm_bindgen::JsValue,
    detector: wasm_bindgen::JsValue,
) -> Result<js_sys::Object, wasm_bindgen::JsError> {
    use wasm_bindgen::JsValue;
    wasm::frame_pictures(scan, detector, JsValue::NULL, JsValue::NULL, JsValue::NULL, JsValue::NULL)
}

#[wasm_bindgen_test]
async fn one_call_draws_a_frame_as_the_single_calls_do() {
    use wasm_bindgen::JsValue;
    let drive = wasm::Drive::new(num(3.0), JsValue::UNDEFINED).unwrap();
    let f = drive.frame(num(5.0)).unwrap();
    let baselines: serde_json::Value =
        serde_json::from_str(include_str!("../www/models/baselines.json")).unwrap();
    let detector = obj(baselines["detectors"][0].clone());
    let beam_json: serde_json::Value =
        serde_json::from_str(include_str!("../www/models/beam-model.json")).unwrap();
    let beam = obj(beam_json["beam_model"].clone());
    let (scan, labels, obs, truth) =
        (f32a(&f.scan()), u8a(&f.labels()), u8a(&f.observability()), u8a(&f.truth()));
    let out = wasm::frame_pictures(
        scan.clone(),
        detector.clone(),
        beam.clone(),
        labels.clone(),
        obs.clone(),
        truth.clone(),
    )
    .unwrap();
    // The same bytes as the calls the page made one by one before.
    assert_eq!(
        bytes_of(&out, "polar"),
        wasm::colorize(scan.clone(), "greys".into(), num(0.0), num(1.0)).unwrap()
    );
    let cfar = wasm::detect(scan.clone(), detector.clone()).unwrap();
    let cfar_f: Vec<f32> = cfar.iter().map(|&b| b as f32).collect();
    assert_eq!(
        bytes_of(&out, "cfar"),
        wasm::map_image(f32a(&cfar_f), "greys".into(), num(0.0), num(1.0)).unwrap()
    );
    assert_eq!(bytes_of(&out, "labels"), wasm::labels_rgba(labels.clone(), obs.clone()).unwrap());
    let iou = js_sys::Float64Array::new(&field(&out, "iouCfar")).to_vec();
    assert_eq!(
        iou,
        wasm::frame_iou(u8a(&cfar), labels.clone(), obs.clone(), truth.clone()).unwrap()
    );
    let beam_p = js_sys::Float32Array::new(&field(&out, "beamP")).to_vec();
    assert_eq!(beam_p, wasm::beam_ism(scan.clone(), detector.clone(), beam.clone()).unwrap());
    let cart = wasm::polar_to_cartesian(
        scan.clone(),
        num(400.0),
        num(300.0),
        num(0.3),
        num(600.0),
        num(0.3),
    )
    .unwrap();
    assert_eq!(
        bytes_of(&out, "cart"),
        wasm::map_image(f32a(&cart), "greys".into(), num(0.0), num(1.0)).unwrap()
    );
    assert!(field(&field(&out, "timings").into(), "cfar").as_f64().unwrap() >= 0.0);
    // A real scan has no labels: no label pictures, no IoU; no beam model, no beamP.
    let bare = pictures_without_labels(scan.clone(), detector.clone()).unwrap();
    assert!(field(&bare, "labels").is_undefined() && field(&bare, "iouCfar").is_undefined());
    assert!(field(&bare, "beamP").is_undefined());
    // Bad input is an error that names it.
    let mut nan = f.scan();
    nan[7] = f32::NAN;
    assert!(pictures_without_labels(f32a(&nan), detector.clone()).is_err());
    assert!(pictures_without_labels(f32a(&nan[1..]), detector.clone()).is_err());
    assert!(pictures_without_labels(scan.clone(), JsValue::UNDEFINED).is_err());
    assert!(
        wasm::frame_pictures(
            scan.clone(),
            detector.clone(),
            JsValue::NULL,
            labels.clone(),
            JsValue::NULL,
            JsValue::NULL
        )
        .is_err()
    );
    // With the shipped model: its maps as infer gives them, in the same call.
    let ism = wasm::Ism::create(
        u8a(include_bytes!("../www/models/fast.bpk")),
        obj(serde_json::json!({ "backend": "cpu" })),
    )
    .await
    .unwrap();
    let out = ism
        .frame_pictures(
            scan.clone(),
            detector.clone(),
            beam.clone(),
            labels.clone(),
            obs.clone(),
            truth.clone(),
        )
        .await
        .unwrap();
    let map = ism.infer(scan.clone(), num(400.0), num(300.0)).await.unwrap();
    assert_eq!(js_sys::Float32Array::new(&field(&out, "pValues")).to_vec(), map.probability());
    assert_eq!(js_sys::Float32Array::new(&field(&out, "gammaValues")).to_vec(), map.gamma());
    assert_eq!(
        bytes_of(&out, "gamma"),
        wasm::map_image(f32a(&map.gamma()), "inferno".into(), num(0.0), num(2.0)).unwrap()
    );
    let occ: Vec<u8> = map.probability().iter().map(|&p| (p > 0.5) as u8).collect();
    assert_eq!(
        js_sys::Float64Array::new(&field(&out, "iouModel")).to_vec(),
        wasm::frame_iou(u8a(&occ), labels.clone(), obs.clone(), truth.clone()).unwrap()
    );
    assert_eq!(
        bytes_of(&out, "cfar"),
        bytes_of(
            &wasm::frame_pictures(scan, detector.clone(), beam, labels, obs, truth).unwrap(),
            "cfar"
        )
    );
    // A model on other grids cannot draw the shipped pictures: it says so.
    let tiny = wasm::Ism::create(u8a(include_bytes!("fixtures/tiny.bpk")), tiny_options("cpu"))
        .await
        .unwrap();
    let scan = f32a(&f.scan());
    let err = tiny
        .frame_pictures(scan, detector, JsValue::NULL, JsValue::NULL, JsValue::NULL, JsValue::NULL)
        .await;
    assert!(err.is_err());
}

#[wasm_bindgen_test]
fn dataset_radar_files_decode_in_wasm_as_label_reads_them() {
    // RADIATE: one azimuth per column, 576 bins of 0.1736 m; a bright return at azimuth 100
    // (90 degrees clockwise of forward) and 40 m lands at the model grid's row 100, bin 133.
    let (azimuths, bins) = (400usize, 576usize);
    let mut image = vec![3u8; azimuths * bins];
    let bin = (40.0 / 0.1736f64) as usize;
    for r in bin - 1..=bin + 1 {
        image[r * azimuths + 100] = 200;
    }
    let png = radar_ism::render::png_grey(azimuths, bins, &image).unwrap();
    let scan = wasm::decode_dataset_scan(u8a(&png), "radiate".into(), num(1.5e15)).unwrap();
    assert_eq!(scan.len(), 400 * 300);
    let row = &scan[100 * 300..101 * 300];
    let brightest = (0..300).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
    assert_eq!(brightest, 133, "{:?}", &row[128..138]);
    assert!(scan[300 * 300 + 133] < 0.05, "another azimuth stays dark");
    // Boreas: the bin size follows the scan's time (0.0596 m before 2021-09-21, 0.04381 m from).
    let drive = wasm::Drive::new(num(7.0), wasm_bindgen::JsValue::UNDEFINED).unwrap();
    let native = drive.frame(num(0.0)).unwrap().native_png().unwrap().unwrap();
    let early = wasm::decode_dataset_scan(u8a(&native), "boreas".into(), num(1.6e15)).unwrap();
    let late = wasm::decode_dataset_scan(u8a(&native), "boreas".into(), num(1.64e15)).unwrap();
    assert_eq!(early, wasm::decode_navtech_png(u8a(&native), num(0.0596)).unwrap());
    assert_eq!(late, wasm::decode_navtech_png(u8a(&native), num(0.04381)).unwrap());
    assert_ne!(early, late);
    // Bad names, times and bytes are errors.
    assert!(wasm::decode_dataset_scan(u8a(&png), "navtech".into(), num(0.0)).is_err());
    assert!(wasm::decode_dataset_scan(u8a(&png), "radiate".into(), num(0.5)).is_err());
    assert!(wasm::decode_dataset_scan(u8a(&png), "radiate".into(), num(f64::NAN)).is_err());
    assert!(wasm::decode_dataset_scan(u8a(&png[..40]), "radiate".into(), num(0.0)).is_err());
}

#[wasm_bindgen_test]
fn the_batch_contract_is_the_librarys() {
    let back = |v: wasm_bindgen::JsValue| -> serde_json::Value {
        serde_json::from_str(&String::from(js_sys::JSON::stringify(&v).unwrap())).unwrap()
    };
    let names = obj(serde_json::json!(["b.png", "b.scan.npy", "a.npy", "a.labels.png", ".x.png"]));
    let scans = back(wasm::scans_in_folder(names).unwrap());
    assert_eq!(scans[0]["file"], "a.npy");
    assert_eq!(scans[1]["file"], "b.png");
    assert_eq!(scans.as_array().unwrap().len(), 2);
    assert!(wasm::scans_in_folder(num(1.0)).is_err());
    assert!(wasm::check_batch_options(obj(serde_json::json!({ "rangeResolutionM": 20 }))).is_err());
    assert!(wasm::check_batch_options(obj(serde_json::json!({ "hitP": 0.4 }))).is_err());
    assert!(wasm::check_batch_options(obj(serde_json::json!({ "freeMarginM": 0.6 }))).is_err());
    assert!(
        wasm::check_batch_options(obj(serde_json::json!({ "cellM": 0.3, "hitP": 0.65 }))).is_ok()
    );
    assert_eq!(&wasm::occupied_cells(f32a(&[0.5, 0.51])).unwrap()[..], [0, 1]);
    let index = include_str!("../www/models/index.json");
    let text = wasm_bindgen::JsValue::from_str(index);
    let undefined = wasm_bindgen::JsValue::UNDEFINED;
    let v = back(wasm::model_in_index(text.clone(), undefined.clone(), undefined.clone()).unwrap());
    assert_eq!(v["id"], "deep-ism");
    let nope = wasm_bindgen::JsValue::from_str("nope");
    assert!(wasm::model_in_index(text, nope, undefined).is_err());
}
