//! The probit head: the probability of occupancy with the latent logit's uncertainty
//! marginalised out, eq. (analytic_approx) of the paper (section III-E):
//!
//! `p(y = 1 | x) = ∫ sigmoid(z) N(z | mu, gamma^2) dz ≈ sigmoid(mu / s)`,
//! `s = (1 + (gamma sqrt(pi / 8))^2)^(1/2)`.
//!
//! Beside the analytic head this module owns the two references that show how good it is: a
//! seeded Monte-Carlo estimate (the reparameterisation the loss uses) and an accurate quadrature
//! of the true integral.

use crate::error::{Error, Result};
use burn::tensor::{Tensor, activation::sigmoid};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// `pi / 8`, the probit-to-sigmoid matching constant (Bishop, PRML 4.5.2).
pub const PI_OVER_8: f64 = std::f64::consts::PI / 8.0;

/// Numerically stable logistic function.
pub fn sigmoid_f64(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + libm::exp(-x))
    } else {
        let e = libm::exp(x);
        e / (1.0 + e)
    }
}

/// The log-odds `ln(p / (1 - p))` of a probability, the inverse of the sigmoid: what the binary
/// Bayes filter of [`crate::mapping`] adds up.
pub fn logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

/// The analytic probit head for one cell. `gamma = 0` gives `sigmoid(mu)`; finite inputs of any
/// magnitude stay finite (computed in f64).
pub fn analytic(mu: f64, gamma: f64) -> f64 {
    // sqrt(1 + pi gamma^2 / 8) as a hypotenuse: gamma^2 overflows from ~1e154.
    let s = libm::hypot(1.0, PI_OVER_8.sqrt() * gamma);
    sigmoid_f64(mu / s)
}

fn check_inputs(mu: &[f32], gamma: &[f32]) -> Result<()> {
    crate::error::ensure_len("gamma", gamma.len(), mu.len(), "one gamma per mu")?;
    crate::error::ensure_finite("mu", mu)?;
    if let Some(i) = gamma.iter().position(|g| !(g.is_finite() && *g >= 0.0)) {
        return Err(Error::data(format!(
            "gamma[{i}] is {}, expected a finite standard deviation >= 0",
            gamma[i]
        )));
    }
    Ok(())
}

/// The analytic probit head over slices (one `p` per cell), rejecting mismatched lengths, NaN or
/// infinite `mu`, and NaN, infinite or negative `gamma`.
pub fn analytic_slice(mu: &[f32], gamma: &[f32]) -> Result<Vec<f32>> {
    check_inputs(mu, gamma)?;
    Ok(mu.iter().zip(gamma).map(|(&m, &g)| analytic(m as f64, g as f64) as f32).collect())
}

/// The analytic probit head on tensors of any rank (the model's output head).
///
/// # Shapes
/// - `mu`, `gamma`: `[...]`, the same shape; returns `p` of that shape.
pub fn analytic_tensor<const D: usize>(mu: Tensor<D>, gamma: Tensor<D>) -> Tensor<D> {
    let s = (gamma.powi_scalar(2).mul_scalar(PI_OVER_8 as f32).add_scalar(1.0)).sqrt();
    sigmoid(mu.div(s))
}

/// Monte-Carlo estimate `1/L sum_l sigmoid(mu + gamma eps_l)`, `eps_l ~ N(0, 1)` from a seeded
/// generator (the same seed gives the same estimate natively and in wasm).
pub fn monte_carlo(mu: f64, gamma: f64, samples: usize, seed: u64) -> Result<f64> {
    if samples == 0 || samples > 100_000_000 {
        return Err(Error::param("samples", "an integer in [1, 1e8]", samples));
    }
    check_scalar(mu, gamma)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut sum = 0.0;
    for _ in 0..samples {
        let eps: f64 = StandardNormal.sample(&mut rng);
        sum += sigmoid_f64(mu + gamma * eps);
    }
    Ok(sum / samples as f64)
}

fn check_scalar(mu: f64, gamma: f64) -> Result<()> {
    if !mu.is_finite() {
        return Err(Error::param("mu", "a finite logit", mu));
    }
    if !(gamma.is_finite() && gamma >= 0.0) {
        return Err(Error::param("gamma", "a finite standard deviation >= 0", gamma));
    }
    Ok(())
}

/// 16-point Gauss-Legendre nodes and weights on [-1, 1] (positive half; symmetric).
const GL16_X: [f64; 8] = [
    0.0950125098376374,
    0.2816035507792589,
    0.4580167776572274,
    0.6178762444026438,
    0.755_404_408_355_003,
    0.8656312023878318,
    0.9445750230732326,
    0.9894009349916499,
];
const GL16_W: [f64; 8] = [
    0.1894506104550685,
    0.1826034150449236,
    0.1691565193950025,
    0.1495959888165767,
    0.1246289712555339,
    0.0951585116824928,
    0.0622535239386479,
    0.0271524594117541,
];

/// The true integral `∫ sigmoid(mu + gamma eps) phi(eps) d eps` to about 1e-12.
///
/// Composite 16-point Gauss-Legendre over `eps in [-10, 10]` (the Gaussian tail beyond holds
/// < 1e-22), with panels of 0.25 and extra panels of width `1 / gamma` around the sigmoid's step
/// at `eps = -mu / gamma`. Plain Gauss-Hermite, whose nodes are fixed, cannot resolve that step
/// once gamma is large (its width in eps is ~ 4 / gamma), so the panels follow it instead.
pub fn quadrature(mu: f64, gamma: f64) -> Result<f64> {
    check_scalar(mu, gamma)?;
    if gamma == 0.0 {
        return Ok(sigmoid_f64(mu));
    }
    const LIMIT: f64 = 10.0;
    let mut breaks: Vec<f64> = (0..=80).map(|i| -LIMIT + i as f64 * 0.25).collect();
    let centre = -mu / gamma;
    let width = 1.0 / gamma;
    if centre.abs() < LIMIT + 40.0 * width {
        for k in -40..=40 {
            let b = centre + k as f64 * width;
            if b > -LIMIT && b < LIMIT {
                breaks.push(b);
            }
        }
    }
    breaks.sort_by(f64::total_cmp);
    breaks.dedup();
    let norm = 1.0 / (2.0 * std::f64::consts::PI).sqrt();
    let f = |e: f64| sigmoid_f64(mu + gamma * e) * norm * libm::exp(-0.5 * e * e);
    let mut total = 0.0;
    for pair in breaks.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let (h, m) = (0.5 * (b - a), 0.5 * (a + b));
        if h <= 0.0 {
            continue;
        }
        let mut s = 0.0;
        for (x, w) in GL16_X.iter().zip(GL16_W) {
            s += w * (f(m - h * x) + f(m + h * x));
        }
        total += h * s;
    }
    // The rule's rounding can lift a probability of ~1 a few ulps above it.
    Ok(total.clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadrature_stays_a_probability_at_the_extremes() {
        for (mu, gamma) in [(400.0, 1.0), (-400.0, 1.0), (50.0, 0.01), (1e6, 1e3)] {
            let p = quadrature(mu, gamma).unwrap();
            assert!((0.0..=1.0).contains(&p), "mu {mu}, gamma {gamma}: {p}");
        }
    }

    #[test]
    fn analytic_is_within_0_015_of_the_true_integral() {
        let mut worst: f64 = 0.0;
        for i in 0..=120 {
            let mu = -6.0 + 0.1 * i as f64;
            for j in 0..=200 {
                let gamma = 0.1 * j as f64;
                let d = (analytic(mu, gamma) - quadrature(mu, gamma).unwrap()).abs();
                worst = worst.max(d);
            }
        }
        assert!(worst < 0.015, "worst gap {worst}");
        // The approximation is not exact: a test that could not fail would be no test.
        assert!(worst > 0.005, "suspiciously small gap {worst}");
    }

    #[test]
    fn quadrature_matches_known_values() {
        assert!((quadrature(0.0, 5.0).unwrap() - 0.5).abs() < 1e-12);
        assert!((quadrature(2.0, 0.0).unwrap() - sigmoid_f64(2.0)).abs() < 1e-15);
        // For tiny gamma, a second-order expansion: sigmoid(mu) + gamma^2/2 sigmoid''(mu).
        let (mu, g) = (1.0, 1e-3);
        let s = sigmoid_f64(mu);
        let d2 = s * (1.0 - s) * (1.0 - 2.0 * s);
        assert!((quadrature(mu, g).unwrap() - (s + 0.5 * g * g * d2)).abs() < 1e-10);
        // For huge gamma, the sigmoid becomes a step: P(mu + gamma eps > 0) = Phi(mu / gamma).
        let q = quadrature(3.0, 1e6).unwrap();
        assert!((q - 0.5).abs() < 1e-5, "{q}");
    }

    #[test]
    fn monte_carlo_converges_to_quadrature() {
        for &(mu, g) in &[(1.0, 2.0), (-0.3, 5.0), (0.01, 0.5)] {
            let mc = monte_carlo(mu, g, 1_000_000, 7).unwrap();
            let q = quadrature(mu, g).unwrap();
            assert!((mc - q).abs() < 3e-3, "mu {mu} gamma {g}: mc {mc} quadrature {q}");
        }
        assert_eq!(
            monte_carlo(1.0, 2.0, 1000, 3).unwrap(),
            monte_carlo(1.0, 2.0, 1000, 3).unwrap()
        );
    }

    #[test]
    fn symmetric_monotone_and_uninformative_at_large_gamma() {
        for &g in &[0.0, 0.5, 3.0, 50.0] {
            for &m in &[0.1, 1.0, 4.0] {
                assert!((analytic(-m, g) - (1.0 - analytic(m, g))).abs() < 1e-12);
            }
            let mut last = 0.0;
            for i in 0..100 {
                let p = analytic(-5.0 + 0.1 * i as f64, g);
                assert!(p > last);
                last = p;
            }
        }
        assert!((analytic(3.0, 1e4) - 0.5).abs() < 1e-3);
        // mu / gamma stays finite where gamma^2 would not (the true integral: 0.84).
        assert!((analytic(1e300, 1e300) - sigmoid_f64(1.0 / PI_OVER_8.sqrt())).abs() < 1e-12);
        assert!((analytic(3.0, 0.0) - sigmoid_f64(3.0)).abs() < 1e-15);
    }

    #[test]
    fn extreme_values_stay_finite() {
        let p = analytic_slice(&[1e6, -1e6, 0.0, 1e6], &[0.0, 0.0, 1e6, 1e6]).unwrap();
        assert_eq!(p[0], 1.0);
        assert_eq!(p[1], 0.0);
        assert_eq!(p[2], 0.5);
        assert!(p[3].is_finite() && p[3] > 0.5);
    }

    #[test]
    fn bad_inputs_are_rejected() {
        assert!(analytic_slice(&[0.0], &[-1.0]).unwrap_err().to_string().contains("gamma[0]"));
        assert!(analytic_slice(&[0.0], &[f32::NAN]).is_err());
        assert!(analytic_slice(&[f32::INFINITY], &[1.0]).is_err());
        assert!(
            analytic_slice(&[0.0, 1.0], &[1.0]).unwrap_err().to_string().contains("expected 2")
        );
        assert!(quadrature(0.0, -1.0).is_err());
        assert!(monte_carlo(0.0, 1.0, 0, 1).is_err());
    }

    #[test]
    fn tensor_head_matches_the_slice_head() {
        let device = crate::device::cpu();
        let mu = [-3.0f32, -0.5, 0.0, 0.7, 4.0];
        let gamma = [0.0f32, 0.3, 2.0, 5.0, 20.0];
        let t = analytic_tensor(
            Tensor::<1>::from_floats(mu, &device),
            Tensor::<1>::from_floats(gamma, &device),
        );
        let got = t.into_data().try_into_vec::<f32>().unwrap();
        let want = analytic_slice(&mu, &gamma).unwrap();
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }
}
