//! The synthetic drive the mapper fixtures are made of (`tests/cross_platform.rs` writes them
//! natively, `tests/wasm_node.rs` fuses the same through the JS API and must agree within
//! 1e-5): three ISM maps on the paper's 600 x 600 grid, fused at three poses into a 120 x 100
//! map of 0.5 m cells round the origin.

/// The poses `(x, y, yaw)` of the three frames.
pub const POSES: [(f64, f64, f64); 3] = [(0.0, 0.0, 0.0), (2.0, 1.0, 0.4), (4.0, 3.0, 1.2)];

/// Frame `frame`'s occupancy probability.
#[allow(dead_code)]
pub fn p(frame: usize) -> Vec<f32> {
    (0..600 * 600).map(|k| 0.5 + 0.45 * (k as f32 * 1e-3 + frame as f32).sin()).collect()
}

/// Frame `frame`'s deep-ISM outputs: mu, gamma and the probit p of them (eq. analytic_approx).
#[allow(dead_code)]
pub fn mu_gamma_p(frame: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let n = 600 * 600;
    let mu: Vec<f32> = (0..n).map(|k| 3.0 * (k as f32 * 1e-3 + frame as f32).sin()).collect();
    let gamma: Vec<f32> =
        (0..n).map(|k| 1.0 + 0.8 * (k as f32 * 7e-4 + 2.0 * frame as f32).sin()).collect();
    let p = mu
        .iter()
        .zip(&gamma)
        .map(|(&m, &g)| {
            let z = m / (1.0 + std::f32::consts::PI * g * g / 8.0).sqrt();
            1.0 / (1.0 + (-z).exp())
        })
        .collect();
    (mu, gamma, p)
}
