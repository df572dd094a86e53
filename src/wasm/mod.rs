//! The JavaScript API (wasm-bindgen). Thin bindings: each export checks its inputs, calls the
//! library and returns `Result<_, JsError>` whose message says what was expected and what came.

use crate::geometry::{CartesianGrid, PolarGrid, PolarToCartesian};
use wasm_bindgen::prelude::*;

fn js(e: crate::Error) -> JsError {
    JsError::new(&e.to_string())
}

/// Installs a panic hook that reports the unforeseen on the console (called on module start).
#[wasm_bindgen(start)]
pub fn start() {
    console_error_panic_hook::set_once();
}

/// The analytic probit head `p = sigmoid(mu / sqrt(1 + pi gamma^2 / 8))` per cell.
/// `mu` and `gamma` must have the same length; `gamma >= 0`, all finite.
#[wasm_bindgen(js_name = probitAnalytic)]
pub fn probit_analytic(mu: &[f32], gamma: &[f32]) -> Result<Vec<f32>, JsError> {
    crate::probit::analytic_slice(mu, gamma).map_err(js)
}

/// Monte-Carlo estimate of the occupancy probability with `samples` seeded normal draws.
#[wasm_bindgen(js_name = probitMonteCarlo)]
pub fn probit_monte_carlo(mu: f64, gamma: f64, samples: u32, seed: u32) -> Result<f64, JsError> {
    crate::probit::monte_carlo(mu, gamma, samples as usize, seed as u64).map_err(js)
}

/// Accurate quadrature of the true integral (the reference the analytic head approximates).
#[wasm_bindgen(js_name = probitQuadrature)]
pub fn probit_quadrature(mu: f64, gamma: f64) -> Result<f64, JsError> {
    crate::probit::quadrature(mu, gamma).map_err(js)
}

/// Resamples a polar scan (`azimuths x rangeBins`, row-major) onto a `width x width` Cartesian
/// grid of `cellSizeM` metres with the sensor at the centre (Oxford SDK convention: forward up).
/// Cells beyond the radar's range are 0.
#[wasm_bindgen(js_name = polarToCartesian)]
pub fn polar_to_cartesian(
    scan: &[f32],
    azimuths: usize,
    range_bins: usize,
    bin_size_m: f64,
    width: usize,
    cell_size_m: f64,
) -> Result<Vec<f32>, JsError> {
    let polar = PolarGrid::new(azimuths, range_bins, bin_size_m).map_err(js)?;
    let cart = CartesianGrid::new(width, width, cell_size_m).map_err(js)?;
    crate::error::ensure_finite("scan", scan).map_err(js)?;
    PolarToCartesian::new(polar, cart).sample(scan, 0.0).map_err(js)
}
