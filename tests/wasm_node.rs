//! wasm tests of the JS API that need no browser: they run under `wasm-pack test --node` (and
//! natively as no-ops). Each checks real values and that bad input is an error, not a trap.
#![cfg(target_arch = "wasm32")]

use radar_ism::wasm;
use wasm_bindgen_test::*;

#[wasm_bindgen_test]
fn probit_head_matches_the_quadrature() {
    let mu = [-6.0f32, -1.0, 0.0, 0.3, 1.0, 6.0];
    let gamma = [0.0f32, 2.0, 5.0, 0.5, 20.0, 1.0];
    let p = wasm::probit_analytic(&mu, &gamma).unwrap();
    for k in 0..mu.len() {
        let q = wasm::probit_quadrature(mu[k] as f64, gamma[k] as f64).unwrap();
        assert!((p[k] as f64 - q).abs() < 0.015, "{k}: {} vs {q}", p[k]);
    }
    let mc = wasm::probit_monte_carlo(1.0, 2.0, 200_000, 3).unwrap();
    assert!((mc - wasm::probit_quadrature(1.0, 2.0).unwrap()).abs() < 5e-3);
}

#[wasm_bindgen_test]
fn bad_inputs_are_errors_not_traps() {
    assert!(wasm::probit_analytic(&[0.0, 1.0], &[1.0]).is_err());
    assert!(wasm::probit_analytic(&[f32::NAN], &[1.0]).is_err());
    assert!(wasm::probit_analytic(&[0.0], &[-1.0]).is_err());
    assert!(wasm::probit_monte_carlo(0.0, 1.0, 0, 1).is_err());
    assert!(wasm::polar_to_cartesian(&[0.0; 10], 400, 300, 0.3, 600, 0.3).is_err());
    assert!(wasm::polar_to_cartesian(&[0.0; 0], 0, 300, 0.3, 600, 0.3).is_err());
}

#[wasm_bindgen_test]
fn polar_to_cartesian_puts_a_bright_azimuth_on_the_right() {
    let (a, r) = (400usize, 300usize);
    let mut scan = vec![0.0f32; a * r];
    for j in 0..r {
        scan[100 * r + j] = 1.0;
    }
    let cart = wasm::polar_to_cartesian(&scan, a, r, 0.3, 600, 0.3).unwrap();
    assert_eq!(cart.len(), 600 * 600);
    assert!(cart[300 * 600 + 450] > 0.5);
    assert!(cart[300 * 600 + 150] < 1e-6);
}

#[wasm_bindgen_test]
fn the_simulator_gives_the_native_frame_bit_for_bit() {
    use radar_ism::sim::{SimConfig, Simulator};
    let f = Simulator::new(SimConfig::default(), 2024).unwrap().frame(3);
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for b in f.scan_bytes.iter().chain(&f.labels).chain(&f.observability).chain(&f.truth) {
        h = (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    assert_eq!(format!("{h:016x}"), include_str!("fixtures/frame_hash.txt").trim());
}
