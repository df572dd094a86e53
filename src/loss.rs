//! The paper's variational loss, eq. (final_loss) of section III-D:
//!
//! `L^n = omega_bar / L sum_{l,u,v} I(o = 1) H_alpha[y, sigmoid(z^l)]
//!      + sum_{u,v} I(o = 0) KL[N(mu, gamma^2) || N(0, 1)]`,
//! `z^l = mu + gamma * eps^l` (reparameterisation, `eps ~ N(0, 1)`),
//! `omega_bar = omega * H * W / #observed`, and no loss where `o = 2`.
//!
//! Reading of `H_alpha` (the paper's wording is ambiguous): occupied cells are weighted by
//! `alpha`, free cells by `1 - alpha`, i.e. `H_alpha = -(alpha y log s + (1 - alpha)(1 - y)
//! log(1 - s))`; `alpha = 0.5` (the paper's best) weights both classes equally.
//!
//! We divide the whole per-frame loss by the constant `H * W`, so its magnitude does not depend
//! on the map's size; Adam's updates are invariant to that constant scale. The batch loss is the
//! mean over frames (the paper's `1/N sum_n`). Binary cross-entropy is computed from logits
//! (`-log sigmoid(z) = softplus(-z)`), which is stable for any `z`.

use crate::error::{Error, Result};
use crate::model::IsmOutput;
use burn::tensor::activation::softplus;
use burn::tensor::{Distribution, Tensor};

/// Loss hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossConfig {
    /// Reparameterised samples `L` per cell.
    pub samples: usize,
    /// Weight `alpha` of the occupied class (free gets `1 - alpha`).
    pub alpha: f64,
    /// Likelihood importance `omega` against the prior.
    pub omega: f64,
}

impl Default for LossConfig {
    fn default() -> Self {
        Self { samples: 25, alpha: 0.5, omega: 1.0 }
    }
}

impl LossConfig {
    /// Validates the hyper-parameters.
    pub fn validate(&self) -> Result<()> {
        if !(1..=1000).contains(&self.samples) {
            return Err(Error::param("loss.samples", "an integer in [1, 1000]", self.samples));
        }
        if !(self.alpha.is_finite() && self.alpha > 0.0 && self.alpha < 1.0) {
            return Err(Error::param("loss.alpha", "a weight in (0, 1)", self.alpha));
        }
        if !(self.omega.is_finite() && self.omega > 0.0 && self.omega <= 1e6) {
            return Err(Error::param("loss.omega", "a positive weight up to 1e6", self.omega));
        }
        Ok(())
    }
}

/// The targets of one batch as tensors.
///
/// # Shapes
/// All `[batch, 1, height, width]`, values 0 or 1.
#[derive(Debug, Clone)]
pub struct Targets {
    /// Lidar label `y` (1 occupied).
    pub occupied: Tensor<4>,
    /// `I(o = 1)`.
    pub observed: Tensor<4>,
    /// `I(o = 0)`.
    pub unobserved: Tensor<4>,
}

/// The loss and its two parts (each already averaged over the batch and divided by `H W`).
#[derive(Debug, Clone)]
pub struct LossParts {
    /// The total, to differentiate.
    pub total: Tensor<1>,
    /// The weighted expected negative log-likelihood over observed cells.
    pub likelihood: Tensor<1>,
    /// The KL term over unobserved cells.
    pub kl: Tensor<1>,
}

/// Analytic `KL[N(mu, gamma^2) || N(0, 1)] = (gamma^2 + mu^2 - 1) / 2 - log gamma`, per cell.
pub fn kl_to_standard_normal<const D: usize>(mu: Tensor<D>, gamma: Tensor<D>) -> Tensor<D> {
    let g2 = gamma.clone().powi_scalar(2);
    g2.add(mu.powi_scalar(2)).sub_scalar(1.0).mul_scalar(0.5).sub(gamma.log())
}

/// Weighted binary cross-entropy `H_alpha[y, sigmoid(z)]` from logits, per cell.
pub fn weighted_bce_logits<const D: usize>(z: Tensor<D>, y: Tensor<D>, alpha: f64) -> Tensor<D> {
    let pos = softplus(z.clone().neg(), 1.0).mul(y.clone()).mul_scalar(alpha);
    let neg = softplus(z, 1.0).mul(y.neg().add_scalar(1.0)).mul_scalar(1.0 - alpha);
    pos.add(neg)
}

/// Eq. (final_loss) for a batch, with `L` fresh reparameterised samples.
pub fn variational_loss(out: &IsmOutput, t: &Targets, cfg: &LossConfig) -> LossParts {
    let [b, _, h, w] = out.mu.dims();
    let eps = Tensor::<5>::random(
        [cfg.samples, b, 1, h, w],
        Distribution::Normal(0.0, 1.0),
        &out.mu.device(),
    );
    variational_loss_with_noise(out, t, cfg, eps)
}

/// [`variational_loss`] with the reparameterisation noise given: `eps` is `[L, batch, 1, H, W]`
/// (the CPU trainer's is [`crate::model::grad::loss_noise`]).
pub fn variational_loss_with_noise(
    out: &IsmOutput,
    t: &Targets,
    cfg: &LossConfig,
    eps: Tensor<5>,
) -> LossParts {
    let [b, _, h, w] = out.mu.dims();
    let hw = (h * w) as f64;
    // Samples: [L, batch, 1, H, W] broadcast against [1, batch, 1, H, W].
    let mu = out.mu.clone().unsqueeze::<5>();
    let gamma = out.gamma.clone().unsqueeze::<5>();
    let z = mu.add(gamma.mul(eps));
    let y = t.occupied.clone().unsqueeze::<5>();
    let bce = weighted_bce_logits(z, y, cfg.alpha).mean_dim(0); // [1, batch, 1, H, W]
    let bce: Tensor<4> = bce.squeeze_dim(0); // [batch, 1, H, W]
    let observed_sum = t.observed.clone().sum_dim(3).sum_dim(2).reshape([b]); // [batch]
    // omega_bar / (H W) = omega / #observed (frames without observed cells contribute nothing).
    let weight = observed_sum.clamp_min(1.0).recip().mul_scalar(cfg.omega);
    let lik_per_frame = bce.mul(t.observed.clone()).sum_dim(3).sum_dim(2).reshape([b]).mul(weight);
    let kl = kl_to_standard_normal(out.mu.clone(), out.gamma.clone()).mul(t.unobserved.clone());
    let kl_per_frame = kl.sum_dim(3).sum_dim(2).reshape([b]).div_scalar(hw);
    let likelihood = lik_per_frame.mean();
    let kl = kl_per_frame.mean();
    LossParts { total: likelihood.clone().add(kl.clone()), likelihood, kl }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    fn t4(v: Vec<f32>, device: &Device) -> Tensor<4> {
        let n = v.len();
        Tensor::from_data(TensorData::new(v, [1, 1, 1, n]), device)
    }

    fn scalar(t: Tensor<1>) -> f64 {
        t.into_data().try_into_vec::<f32>().unwrap()[0] as f64
    }

    #[test]
    fn kl_matches_hand_computed_values() {
        let d = crate::device::cpu();
        let kl = kl_to_standard_normal(t4(vec![0.0, 1.0, 0.0], &d), t4(vec![1.0, 1.0, 2.0], &d))
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        assert!(kl[0].abs() < 1e-6);
        assert!((kl[1] - 0.5).abs() < 1e-6);
        assert!((kl[2] as f64 - (1.5 - 2f64.ln())).abs() < 1e-6);
    }

    #[test]
    fn weighted_bce_weights_each_class() {
        let d = crate::device::cpu();
        let h = weighted_bce_logits(
            t4(vec![0.0, 0.0, 2.0, -30.0], &d),
            t4(vec![1.0, 0.0, 1.0, 1.0], &d),
            0.8,
        )
        .into_data()
        .try_into_vec::<f32>()
        .unwrap();
        let ln2 = 2f64.ln();
        assert!((h[0] as f64 - 0.8 * ln2).abs() < 1e-6);
        assert!((h[1] as f64 - 0.2 * ln2).abs() < 1e-6);
        assert!((h[2] as f64 - 0.8 * (1.0 + (-2f64).exp()).ln()).abs() < 1e-6);
        // Stable far out: -log sigmoid(-30) = 30 + log(1 + e^-30).
        assert!((h[3] as f64 - 0.8 * 30.0).abs() < 1e-4);
    }

    #[test]
    fn masks_omega_bar_and_partial_cells() {
        let d = crate::device::cpu();
        // Four cells: observed occupied, observed free, unobserved, partial. gamma tiny so the
        // samples equal mu and the likelihood is deterministic.
        let out = IsmOutput {
            mu: t4(vec![0.0, 0.0, 1.0, 5.0], &d),
            gamma: t4(vec![1e-6, 1e-6, 1.0, 3.0], &d),
        };
        let targets = Targets {
            occupied: t4(vec![1.0, 0.0, 0.0, 1.0], &d),
            observed: t4(vec![1.0, 1.0, 0.0, 0.0], &d),
            unobserved: t4(vec![0.0, 0.0, 1.0, 0.0], &d),
        };
        let cfg = LossConfig { samples: 4, alpha: 0.5, omega: 2.0 };
        let parts = variational_loss(&out, &targets, &cfg);
        let ln2 = 2f64.ln();
        // omega_bar / HW = omega / #observed = 2 / 2; each observed cell has H = 0.5 ln 2.
        let want_lik = 1.0 * (0.5 * ln2 + 0.5 * ln2);
        // KL of N(1, 1) = 0.5, divided by HW = 4. The partial cell contributes nothing.
        let want_kl = 0.5 / 4.0;
        assert!((scalar(parts.likelihood) - want_lik).abs() < 1e-5);
        assert!((scalar(parts.kl) - want_kl).abs() < 1e-6);
        assert!((scalar(parts.total) - want_lik - want_kl).abs() < 1e-5);
    }

    #[test]
    #[cfg(not(target_arch = "wasm32"))]
    fn gradients_reach_both_heads() {
        let d = crate::device::cpu().autodiff();
        let mu = t4(vec![0.3, -0.2, 0.5, 0.1], &d).require_grad();
        let gamma = t4(vec![0.5, 0.7, 0.9, 1.1], &d).require_grad();
        let out = IsmOutput { mu: mu.clone(), gamma: gamma.clone() };
        let targets = Targets {
            occupied: t4(vec![1.0, 0.0, 0.0, 0.0], &d),
            observed: t4(vec![1.0, 1.0, 0.0, 0.0], &d),
            unobserved: t4(vec![0.0, 0.0, 1.0, 1.0], &d),
        };
        let parts = variational_loss(&out, &targets, &LossConfig::default());
        let grads = parts.total.backward();
        let gm = mu.grad(&grads).unwrap().into_data().try_into_vec::<f32>().unwrap();
        let gg = gamma.grad(&grads).unwrap().into_data().try_into_vec::<f32>().unwrap();
        assert!(gm.iter().all(|g| g.abs() > 1e-6), "{gm:?}");
        assert!(gg.iter().all(|g| g.abs() > 1e-6), "{gg:?}");
        // The KL pulls an unobserved cell's gamma towards 1: gamma 0.9 < 1 has a negative gradient.
        assert!(gg[2] < 0.0 && gg[3] > 0.0);
    }

    #[test]
    fn bad_hyper_parameters_are_rejected() {
        assert!(LossConfig { samples: 0, ..Default::default() }.validate().is_err());
        assert!(LossConfig { alpha: 1.0, ..Default::default() }.validate().is_err());
        assert!(LossConfig { omega: f64::NAN, ..Default::default() }.validate().is_err());
    }
}
