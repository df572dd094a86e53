//! The same API checks in headless Chromium (`wasm-pack test --headless --chrome`).
#![cfg(target_arch = "wasm32")]

use radar_ism::wasm;
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

#[wasm_bindgen_test]
fn probit_head_runs_in_the_browser() {
    let p = wasm::probit_analytic(&[0.0, 2.0], &[0.0, 1e6]).unwrap();
    assert_eq!(p[0], 0.5);
    assert!((p[1] - 0.5).abs() < 1e-3);
    assert!(wasm::probit_analytic(&[0.0], &[f32::INFINITY]).is_err());
}

#[wasm_bindgen_test]
fn resampling_runs_in_the_browser() {
    let cart = wasm::polar_to_cartesian(&vec![0.5f32; 32 * 24], 32, 24, 1.0, 40, 1.0).unwrap();
    assert!((cart[20 * 40 + 20] - 0.5).abs() < 1e-6);
}
