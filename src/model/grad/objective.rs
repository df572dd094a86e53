//! The paper's loss (eq. final_loss) and its gradient with respect to `mu` and `gamma`, fused
//! into one loop over a frame's map, with the reparameterisation noise drawn per row.

use super::HostTargets;
use crate::loss::LossConfig;
use crate::sim::rng::SimRng;
use rayon::prelude::*;

/// The reparameterisation noise `eps` the fused loss draws for frame `frame` of a step seeded
/// `seed`, as `[samples][height][width]`: each row of the map has its own stream, each cell
/// its `samples` values in turn (so a row's noise does not depend on which thread draws it).
fn draw_row_noise(seed: u64, frame: usize, row: usize, width: usize, samples: usize) -> Vec<f32> {
    let mut rng = SimRng::stream(seed, (frame as u64) << 32 | row as u64);
    (0..width * samples).map(|_| rng.normal() as f32).collect()
}

/// The noise of a whole batch as burn's loss reads it, `[samples][batch][height][width]`
/// flattened: what [`Ism::train_step_cpu`](crate::model::Ism::train_step_cpu) draws for `seed`, for checking one against the other.
pub fn loss_noise(
    seed: u64,
    batch: usize,
    height: usize,
    width: usize,
    samples: usize,
) -> Vec<f32> {
    let mut eps = vec![0f32; samples * batch * height * width];
    for frame in 0..batch {
        for row in 0..height {
            let noise = draw_row_noise(seed, frame, row, width, samples);
            for x in 0..width {
                for l in 0..samples {
                    eps[((l * batch + frame) * height + row) * width + x] = noise[x * samples + l];
                }
            }
        }
    }
    eps
}

/// One frame's share of the batch loss and its gradient with respect to `mu` and `gamma`.
pub(super) struct FrameLoss {
    pub(super) likelihood: f64,
    pub(super) kl: f64,
    pub(super) d_mu: Vec<f32>,
    pub(super) d_gamma: Vec<f32>,
}

/// Eq. (final_loss) for frame `frame` of a batch of `batch`, and its gradient: per observed
/// cell the weighted cross-entropy of `L` reparameterised samples `z = mu + gamma eps`
/// (`d/dmu = mean dH/dz`, `d/dgamma = mean dH/dz eps`, `dH/dz = alpha y (s - 1) + (1 - alpha)
/// (1 - y) s` with `s = sigmoid(z)`), scaled by `omega / #observed`; per unobserved cell the KL
/// to N(0, 1) (`d/dmu = mu`, `d/dgamma = gamma - 1 / gamma`) over `H W`; both over the batch.
#[allow(clippy::too_many_arguments)]
pub(super) fn frame_loss(
    mu: &[f32],
    gamma: &[f32],
    targets: &HostTargets,
    frame: usize,
    width: usize,
    cfg: &LossConfig,
    seed: u64,
) -> FrameLoss {
    let n = mu.len();
    let cells = frame * n..(frame + 1) * n;
    let (y, observed, unobserved) = (
        &targets.occupied[cells.clone()],
        &targets.observed[cells.clone()],
        &targets.unobserved[cells],
    );
    let observed_count: f64 = observed.iter().map(|&v| v as f64).sum();
    let batch = targets.batch as f64;
    let lik_weight = cfg.omega / observed_count.max(1.0) / batch;
    let kl_weight = 1.0 / (n as f64 * batch);
    let (alpha, samples) = (cfg.alpha as f32, cfg.samples);
    let mut d_mu = vec![0f32; n];
    let mut d_gamma = vec![0f32; n];
    let rows: Vec<(f64, f64)> = d_mu
        .par_chunks_mut(width)
        .zip(d_gamma.par_chunks_mut(width))
        .enumerate()
        .map(|(row, (d_mu, d_gamma))| {
            let noise = draw_row_noise(seed, frame, row, width, samples);
            let (mut lik, mut kl) = (0f64, 0f64);
            for x in 0..width {
                let c = row * width + x;
                let (m, g) = (mu[c], gamma[c]);
                let (mut dm, mut dg) = (0f64, 0f64);
                if observed[c] != 0.0 {
                    let (pos, neg) = (alpha * y[c], (1.0 - alpha) * (1.0 - y[c]));
                    let (mut h, mut dz_sum, mut dz_eps) = (0f32, 0f32, 0f32);
                    for &eps in &noise[x * samples..(x + 1) * samples] {
                        let z = m + g * eps;
                        let e = (-z.abs()).exp();
                        let softplus = z.max(0.0) + e.ln_1p();
                        let s = if z >= 0.0 { 1.0 / (1.0 + e) } else { e / (1.0 + e) };
                        h += pos * (softplus - z) + neg * softplus;
                        let dz = pos * (s - 1.0) + neg * s;
                        dz_sum += dz;
                        dz_eps += dz * eps;
                    }
                    let scale = observed[c] as f64 * lik_weight / samples as f64;
                    lik += h as f64 * scale;
                    dm += dz_sum as f64 * scale;
                    dg += dz_eps as f64 * scale;
                }
                if unobserved[c] != 0.0 {
                    let (m, g) = (m as f64, g as f64);
                    let scale = unobserved[c] as f64 * kl_weight;
                    kl += ((g * g + m * m - 1.0) / 2.0 - g.ln()) * scale;
                    dm += m * scale;
                    dg += (g - 1.0 / g) * scale;
                }
                d_mu[x] = dm as f32;
                d_gamma[x] = dg as f32;
            }
            (lik, kl)
        })
        .collect();
    let (likelihood, kl) = rows.iter().fold((0.0, 0.0), |(a, b), (l, k)| (a + l, b + k));
    FrameLoss { likelihood, kl, d_mu, d_gamma }
}
