//! Training on the CPU without burn's autodiff: the forward pass of `model::cpu` keeping what
//! the backward pass needs (`cpu::Tape`), the paper's loss and its gradient fused into one
//! loop over the map (eq. final_loss, `crate::loss` holds the tensor form), and the backward
//! pass written out for the plan's few layer kinds. The gradients it returns are registered
//! with burn's optimiser ([`Ism::register_gradients`]), so the model, its weights' format, the
//! optimiser and its checkpoints stay burn's; only the arithmetic moves here.
//!
//! The backward pass, layer by layer (each tested against burn's autodiff,
//! `cpu_gradients_equal_burns_autodiff`):
//! - a convolution's input gradient is a convolution (`cpu::Layer::adjoint`): the output's
//!   gradient padded as the input was (circularly in azimuth, zeros elsewhere) through the
//!   kernel turned by 180 degrees, inputs and outputs swapped, on the inference kernel;
//! - its weights' gradient `dW[o][c][i][j] = sum_yx dy[o][y][x] xpad[c][y + i][x + j]` reads
//!   the padded input the forward pass kept, 4 output channels x a kernel row of taps in
//!   vector registers while rows stream past, flushed to `f64` every few rows so that sums over
//!   360,000 cells keep their digits;
//! - ReLU masks by the kept output, 2x2 max pooling routes to the window's first largest
//!   value, nearest upsampling sums its 2x2 copies, the polar transformer unit scatters each
//!   Cartesian cell's gradient back to its four polar neighbours with the bilinear weights,
//!   softplus multiplies by the sigmoid of its input.
//!
//! Frames of a batch run in parallel (rayon) and their gradients are summed in frame order, so
//! a step's result does not depend on the threads' timing.

use super::cpu::{self, CpuIsm, Layer, Padded, Tape};
use super::{Ism, plan};
use crate::error::{Error, Result};
use crate::geometry::PolarToCartesian;
use crate::loss::LossConfig;
use crate::sim::rng::SimRng;
use burn::module::Param;
use burn::nn::conv::Conv2d;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;
use std::time::Instant;

/// Output channels whose weight gradients one task computes together.
const OB: usize = 4;

/// Rows summed in `f32` before a weight-gradient task adds them to its `f64` totals.
const FLUSH_ROWS: usize = 8;

/// A batch's targets on the host, each `[batch][height][width]`, values 0 or 1 (what
/// [`crate::loss::Targets`] holds as tensors).
#[derive(Debug, Clone, PartialEq)]
pub struct HostTargets {
    /// Frames in the batch.
    pub batch: usize,
    /// Lidar label `y` (1 occupied).
    pub occupied: Vec<f32>,
    /// `I(o = 1)`.
    pub observed: Vec<f32>,
    /// `I(o = 0)`.
    pub unobserved: Vec<f32>,
}

impl HostTargets {
    /// The targets as the tensors [`crate::loss::variational_loss`] reads.
    pub fn to_tensors(&self, height: usize, width: usize, device: &Device) -> crate::loss::Targets {
        let t = |v: &[f32]| {
            Tensor::<4>::from_data(
                TensorData::new(v.to_vec(), [self.batch, 1, height, width]),
                device,
            )
        };
        crate::loss::Targets {
            occupied: t(&self.occupied),
            observed: t(&self.observed),
            unobserved: t(&self.unobserved),
        }
    }
}

/// The gradient of one convolution's parameters, in burn's layouts: `weight`
/// `[c_out][c_in][k][k]`, `bias` `[c_out]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvGradient {
    /// d loss / d weight.
    pub weight: Vec<f32>,
    /// d loss / d bias.
    pub bias: Vec<f32>,
}

impl ConvGradient {
    fn zeros(layer: &Layer) -> Self {
        let k = layer.k();
        Self {
            weight: vec![0.0; layer.c_out() * layer.c_in() * k * k],
            bias: vec![0.0; layer.c_out()],
        }
    }

    fn add(&mut self, other: &Self) {
        for (a, b) in self.weight.iter_mut().zip(&other.weight) {
            *a += b;
        }
        for (a, b) in self.bias.iter_mut().zip(&other.bias) {
            *a += b;
        }
    }
}

/// The gradient of every parameter of the network, in the order of [`plan::Plan::convs`].
#[derive(Debug, Clone, PartialEq)]
pub struct Gradients {
    /// Per encoder convolution.
    pub encoder: Vec<ConvGradient>,
    /// Per decoder convolution.
    pub decoder: Vec<ConvGradient>,
    /// The head's.
    pub head: ConvGradient,
}

impl Gradients {
    fn add(&mut self, other: &Self) {
        for (a, b) in self.encoder.iter_mut().zip(&other.encoder) {
            a.add(b);
        }
        for (a, b) in self.decoder.iter_mut().zip(&other.decoder) {
            a.add(b);
        }
        self.head.add(&other.head);
    }

    /// Every convolution's gradient, in the order of [`plan::Plan::convs`].
    pub fn convs(&self) -> impl Iterator<Item = &ConvGradient> {
        self.encoder.iter().chain(&self.decoder).chain(std::iter::once(&self.head))
    }
}

/// Where a step's time went, in seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StepTimes {
    /// The forward passes of the batch.
    pub forward_s: f64,
    /// The loss and its gradient with respect to `mu` and `gamma`.
    pub loss_s: f64,
    /// The backward passes, down to every parameter.
    pub backward_s: f64,
}

/// One training step's loss (the batch's mean, as [`crate::loss::LossParts`]) and gradients.
#[derive(Debug, Clone)]
pub struct Step {
    /// The total, `likelihood + kl`.
    pub total: f64,
    /// The weighted expected negative log-likelihood over observed cells.
    pub likelihood: f64,
    /// The KL term over unobserved cells.
    pub kl: f64,
    /// d total / d every parameter.
    pub gradients: Gradients,
    /// Where the time went.
    pub times: StepTimes,
}

/// The reparameterisation noise `eps` the fused loss draws for frame `frame` of a step seeded
/// `seed`, as `[samples][height][width]`: each row of the map has its own stream, each cell
/// its `samples` values in turn (so a row's noise does not depend on which thread draws it).
fn draw_row_noise(seed: u64, frame: usize, row: usize, width: usize, samples: usize) -> Vec<f32> {
    let mut rng = SimRng::stream(seed, (frame as u64) << 32 | row as u64);
    (0..width * samples).map(|_| rng.normal() as f32).collect()
}

/// The noise of a whole batch as burn's loss reads it, `[samples][batch][height][width]`
/// flattened: what [`Ism::train_step_cpu`] draws for `seed`, for checking one against the other.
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
struct FrameLoss {
    likelihood: f64,
    kl: f64,
    d_mu: Vec<f32>,
    d_gamma: Vec<f32>,
}

/// Eq. (final_loss) for frame `frame` of a batch of `batch`, and its gradient: per observed
/// cell the weighted cross-entropy of `L` reparameterised samples `z = mu + gamma eps`
/// (`d/dmu = mean dH/dz`, `d/dgamma = mean dH/dz eps`, `dH/dz = alpha y (s - 1) + (1 - alpha)
/// (1 - y) s` with `s = sigmoid(z)`), scaled by `omega / #observed`; per unobserved cell the KL
/// to N(0, 1) (`d/dmu = mu`, `d/dgamma = gamma - 1 / gamma`) over `H W`; both over the batch.
#[allow(clippy::too_many_arguments)]
fn frame_loss(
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

/// The network's layers for one step, with their adjoints for the input gradients.
struct Net {
    forward: CpuIsm,
    encoder_adjoint: Vec<Layer>,
    decoder_adjoint: Vec<Layer>,
    head_adjoint: Layer,
}

impl Ism {
    /// One training step on the CPU, without autodiff: the batch's forward passes, eq.
    /// (final_loss) with `L` samples drawn from `noise_seed` ([`loss_noise`]), and the
    /// gradient of its total with respect to every parameter.
    ///
    /// `input` holds the batch as [`super::scans_to_input`] makes it (`batch` scans of
    /// `azimuths x range_bins`); the targets are on the model's Cartesian grid. Works on a
    /// model of any device whose weights the host can read (the training device included).
    pub fn train_step_cpu(
        &self,
        input: &[f32],
        targets: &HostTargets,
        loss: &LossConfig,
        noise_seed: u64,
    ) -> Result<Step> {
        self.train_step_with(input, targets, loss, noise_seed, false)
    }

    /// [`Ism::train_step_cpu`], with the plain-loop kernels when `portable`.
    fn train_step_with(
        &self,
        input: &[f32],
        targets: &HostTargets,
        loss: &LossConfig,
        noise_seed: u64,
        portable: bool,
    ) -> Result<Step> {
        loss.validate()?;
        let (polar, map) = (self.config.polar.len(), self.config.cartesian.len());
        let batch = targets.batch;
        for (name, v) in [
            ("occupied", &targets.occupied),
            ("observed", &targets.observed),
            ("unobserved", &targets.unobserved),
        ] {
            crate::error::ensure_len(name, v.len(), batch * map, "batch x map cells")?;
        }
        if batch == 0 || input.len() != batch * polar {
            return Err(Error::data(format!(
                "a training batch of {batch} scans of {polar} cells is {} values, got {}",
                batch * polar,
                input.len()
            )));
        }
        let layers = |convs: &[Conv2d]| {
            convs.iter().map(|l| Layer::new(l, portable)).collect::<Option<Vec<_>>>()
        };
        let unreadable = || Error::Device("the weights are not f32 on the host".into());
        let forward = CpuIsm {
            encoder: layers(&self.encoder).ok_or_else(unreadable)?,
            decoder: layers(&self.decoder).ok_or_else(unreadable)?,
            head: Layer::new(&self.head, portable).ok_or_else(unreadable)?,
        };
        let net = Net {
            encoder_adjoint: forward.encoder.iter().map(Layer::adjoint).collect(),
            decoder_adjoint: forward.decoder.iter().map(Layer::adjoint).collect(),
            head_adjoint: forward.head.adjoint(),
            forward,
        };
        let samplers: Vec<&PolarToCartesian> =
            self.samplers.iter().map(|s| s.host.as_ref()).collect();
        let plan = &self.plan;
        let width = self.config.cartesian.width;

        let clock = Instant::now();
        let passes: Vec<(cpu::Maps, Tape)> = input
            .par_chunks_exact(polar)
            .map(|scan| {
                let mut tape = Tape::default();
                let maps = net.forward.forward(plan, &samplers, scan, Some(&mut tape));
                (maps, tape)
            })
            .collect();
        let forward_s = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let losses: Vec<FrameLoss> = passes
            .par_iter()
            .enumerate()
            .map(|(k, (maps, _))| {
                frame_loss(&maps.mu, &maps.gamma, targets, k, width, loss, noise_seed)
            })
            .collect();
        let loss_s = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let per_frame: Vec<Gradients> = passes
            .into_par_iter()
            .zip(losses.par_iter())
            .map(|((_, tape), l)| backward(&net, plan, &samplers, tape, &l.d_mu, &l.d_gamma))
            .collect();
        let mut frames = per_frame.into_iter();
        let mut gradients = frames.next().expect("a batch has a frame");
        for g in frames {
            gradients.add(&g);
        }
        let backward_s = clock.elapsed().as_secs_f64();

        let likelihood: f64 = losses.iter().map(|l| l.likelihood).sum();
        let kl: f64 = losses.iter().map(|l| l.kl).sum();
        Ok(Step {
            total: likelihood + kl,
            likelihood,
            kl,
            gradients,
            times: StepTimes { forward_s, loss_s, backward_s },
        })
    }

    /// `gradients` as burn's optimiser takes them: each tensor under its parameter's id, on
    /// `device` (the training device's inner, gradient-free device).
    pub fn register_gradients(&self, gradients: &Gradients, device: &Device) -> GradientsParams {
        let mut params = GradientsParams::new();
        let convs = self.encoder.iter().chain(&self.decoder).chain(std::iter::once(&self.head));
        for (conv, g) in convs.zip(gradients.convs()) {
            let dims = conv.weight.val().dims();
            params.register::<4>(
                conv.weight.id,
                Tensor::from_data(TensorData::new(g.weight.clone(), dims), device),
            );
            if let Some(bias) = &conv.bias {
                register_bias(&mut params, bias, &g.bias, device);
            }
        }
        params
    }
}

fn register_bias(
    params: &mut GradientsParams,
    bias: &Param<Tensor<1>>,
    g: &[f32],
    device: &Device,
) {
    params
        .register::<1>(bias.id, Tensor::from_data(TensorData::new(g.to_vec(), [g.len()]), device));
}

/// The backward pass of one frame from `d_mu`, `d_gamma` (map cells) to every parameter.
fn backward(
    net: &Net,
    plan: &plan::Plan,
    samplers: &[&PolarToCartesian],
    mut tape: Tape,
    d_mu: &[f32],
    d_gamma: &[f32],
) -> Gradients {
    let n = d_mu.len();
    let (h, w) = (plan.head.out[0], plan.head.out[1]);
    // The head: mu is its first channel, gamma = softplus(second) + floor.
    let mut d_out = cpu::take(2 * n);
    d_out[..n].copy_from_slice(d_mu);
    for ((d, &g), &raw) in d_out[n..].iter_mut().zip(d_gamma).zip(&tape.head_output[n..]) {
        // The forward pass's linear tail above 20 has slope 1.
        *d = if raw > 20.0 { g } else { g / (1.0 + (-raw).exp()) };
    }
    let head_input = tape.head_input.take().expect("the tape holds the head's input");
    let head = weight_gradient(&net.forward.head, &d_out, &head_input, h, w);
    let mut d_below = Some(input_gradient(&net.head_adjoint, &d_out, h, w, 0, false));
    cpu::give(d_out);
    drop(head_input);

    // The decoder, finest level first, each level's convolutions last first.
    let mut decoder: Vec<Option<ConvGradient>> = vec![None; net.forward.decoder.len()];
    let mut d_skips: Vec<Option<Vec<f32>>> = vec![None; plan.encoder.len()];
    let mut index = net.forward.decoder.len();
    for (d, level) in plan.decoder.iter().enumerate().rev() {
        let (h, w) = (level.grid.height, level.grid.width);
        let mut dz = d_below.take().expect("the finer level's gradient");
        for c in level.convs.iter().rev() {
            index -= 1;
            let recorded = tape.decoder.pop().expect("a recorded decoder layer");
            if c.relu {
                relu_backward(&mut dz, &recorded.output);
            }
            decoder[index] =
                Some(weight_gradient(&net.forward.decoder[index], &dz, &recorded.input, h, w));
            let dx = input_gradient(&net.decoder_adjoint[index], &dz, h, w, c.kernel / 2, false);
            cpu::give(std::mem::replace(&mut dz, dx));
        }
        // dz is now the gradient of the level's input: the upsampled coarser level, then the
        // skip.
        let up = level.upsampled_channels * h * w;
        if up > 0 {
            let coarse = plan.decoder[d - 1].grid;
            d_below = Some(upsample_backward(&dz[..up], coarse.height, coarse.width, h, w));
        }
        d_skips[level.level] = Some(dz[up..].to_vec());
        cpu::give(dz);
    }

    // The encoder, coarsest level first.
    let mut encoder: Vec<Option<ConvGradient>> = vec![None; net.forward.encoder.len()];
    let mut index = net.forward.encoder.len();
    let mut d_pooled: Option<Vec<f32>> = None;
    for (l, level) in plan.encoder.iter().enumerate().rev() {
        let (h, w) = (level.polar.azimuths, level.polar.range_bins);
        let skip = d_skips[l].take().expect("every level's skip has a gradient");
        let mut dz = sampler_backward(samplers[l], &skip, level.skip_channels);
        if let Some(d) = d_pooled.take() {
            let output = &tape.encoder.last().expect("the level's last layer").output;
            pool_backward(&d, output, h, w, &mut dz);
            cpu::give(d);
        }
        for c in level.convs.iter().rev() {
            index -= 1;
            let recorded = tape.encoder.pop().expect("a recorded encoder layer");
            if c.relu {
                relu_backward(&mut dz, &recorded.output);
            }
            encoder[index] =
                Some(weight_gradient(&net.forward.encoder[index], &dz, &recorded.input, h, w));
            if index == 0 {
                break; // the scan itself needs no gradient
            }
            let circular = c.circular_rows > 0;
            let dx = input_gradient(&net.encoder_adjoint[index], &dz, h, w, c.kernel / 2, circular);
            cpu::give(std::mem::replace(&mut dz, dx));
        }
        if index > 0 {
            d_pooled = Some(dz);
        } else {
            cpu::give(dz);
        }
    }
    Gradients {
        encoder: encoder.into_iter().map(|g| g.expect("every encoder layer")).collect(),
        decoder: decoder.into_iter().map(|g| g.expect("every decoder layer")).collect(),
        head,
    }
}

/// `dz *= (output > 0)`: ReLU's slope, from its output.
fn relu_backward(dz: &mut [f32], output: &[f32]) {
    for (d, &y) in dz.iter_mut().zip(output) {
        if y <= 0.0 {
            *d = 0.0;
        }
    }
}

/// The gradient of a layer's input from its output's `dy` (`c_out x h x w`): the adjoint
/// layer's forward pass on `dy` padded as the layer's input was.
fn input_gradient(
    adjoint: &Layer,
    dy: &[f32],
    h: usize,
    w: usize,
    pad: usize,
    circular_rows: bool,
) -> Vec<f32> {
    let mut padded = adjoint.padded_input(h, w);
    padded.fill(0, dy, h, w, pad, circular_rows);
    adjoint.forward(&padded, h, w, false)
}

/// Nearest 2x upsampling's adjoint: each coarse cell collects its copies' gradients (`d_fine`
/// is `channels x fine_h x fine_w`, the copies fill its first `2 coarse_h x 2 coarse_w`).
fn upsample_backward(
    d_fine: &[f32],
    coarse_h: usize,
    coarse_w: usize,
    fine_h: usize,
    fine_w: usize,
) -> Vec<f32> {
    let channels = d_fine.len() / (fine_h * fine_w);
    let mut out = cpu::take(channels * coarse_h * coarse_w);
    for (dst, src) in
        out.chunks_exact_mut(coarse_h * coarse_w).zip(d_fine.chunks_exact(fine_h * fine_w))
    {
        for (y, row) in dst.chunks_exact_mut(coarse_w).enumerate() {
            let (top, bottom) = (&src[2 * y * fine_w..], &src[(2 * y + 1) * fine_w..]);
            for (x, d) in row.iter_mut().enumerate() {
                *d = top[2 * x] + top[2 * x + 1] + bottom[2 * x] + bottom[2 * x + 1];
            }
        }
    }
    out
}

/// 2x2 max pooling's adjoint: each pooled cell's gradient goes to the first largest of its
/// window in `input` (`channels x h x w`), added into `dz`; an odd last row or column gets
/// none, as the forward pass dropped it.
fn pool_backward(d_pooled: &[f32], input: &[f32], h: usize, w: usize, dz: &mut [f32]) {
    let (ph, pw) = (h / 2, w / 2);
    let planes = dz.chunks_exact_mut(h * w).zip(input.chunks_exact(h * w));
    for ((dst, x), d) in planes.zip(d_pooled.chunks_exact(ph * pw)) {
        for i in 0..ph {
            for j in 0..pw {
                let cells = [
                    2 * i * w + 2 * j,
                    2 * i * w + 2 * j + 1,
                    (2 * i + 1) * w + 2 * j,
                    (2 * i + 1) * w + 2 * j + 1,
                ];
                let mut best = cells[0];
                for &c in &cells[1..] {
                    if x[c] > x[best] {
                        best = c;
                    }
                }
                dst[best] += d[i * pw + j];
            }
        }
    }
}

/// The polar transformer unit's adjoint: each Cartesian cell's gradient (`d_map`, `channels x
/// cells`) scattered to its four polar neighbours with its bilinear weights.
fn sampler_backward(s: &PolarToCartesian, d_map: &[f32], channels: usize) -> Vec<f32> {
    let (n, m) = (s.cartesian.len(), s.polar.len());
    let mut out = cpu::take(channels * m);
    out.fill(0.0);
    out.par_chunks_exact_mut(m).zip(d_map.par_chunks_exact(n)).for_each(|(dst, src)| {
        for ((i, wt), &d) in s.index.chunks_exact(4).zip(s.weight.chunks_exact(4)).zip(src) {
            if d != 0.0 {
                for q in 0..4 {
                    dst[i[q] as usize] += wt[q] * d;
                }
            }
        }
    });
    out
}

/// The gradient of `layer`'s weights and bias from its output's `dy` (`c_out x h x w`) and
/// the padded input the forward pass read.
fn weight_gradient(layer: &Layer, dy: &[f32], input: &Padded, h: usize, w: usize) -> ConvGradient {
    let (c_in, c_out, k) = (layer.c_in(), layer.c_out(), layer.k());
    let kk = k * k;
    let blocks = c_out.div_ceil(OB);
    // `dy` on rows of whole 16-column strips (zeros beyond `w`), whole blocks of channels.
    let stride = w.div_ceil(16) * 16;
    let mut strips = cpu::take(blocks * OB * h * stride);
    strips.fill(0.0);
    for (o, plane) in dy.chunks_exact(h * w).enumerate() {
        let dst = &mut strips[o * h * stride..(o + 1) * h * stride];
        for (d, s) in dst.chunks_exact_mut(stride).zip(plane.chunks_exact(w)) {
            d[..w].copy_from_slice(s);
        }
    }
    let mut sums = vec![0f64; blocks * c_in * OB * kk];
    let tasks = sums.chunks_mut(OB * kk).enumerate();
    let portable = layer.portable();
    let strips_ref = &strips;
    cpu::for_each(tasks, |(task, out)| {
        let (b, c) = (task / c_in, task % c_in);
        let job = WeightJob {
            dy: &strips_ref[b * OB * h * stride..(b + 1) * OB * h * stride],
            dy_stride: stride,
            rows: h,
            x: &input.data[c * input.plane_len()..(c + 1) * input.plane_len()],
            x_stride: input.stride,
        };
        run_weight_kernel(&job, k, out, portable);
    });
    cpu::give(strips);
    let mut g = ConvGradient::zeros(layer);
    for b in 0..blocks {
        for c in 0..c_in {
            let task = &sums[(b * c_in + c) * OB * kk..][..OB * kk];
            for lane in 0..OB {
                let o = b * OB + lane;
                if o < c_out {
                    for t in 0..kk {
                        g.weight[(o * c_in + c) * kk + t] = task[lane * kk + t] as f32;
                    }
                }
            }
        }
    }
    for (o, plane) in dy.chunks_exact(h * w).enumerate() {
        g.bias[o] = plane.iter().map(|&v| v as f64).sum::<f64>() as f32;
    }
    g
}

/// What one weight-gradient task reads: a block of [`OB`] output channels' gradients and one
/// input channel's padded plane.
struct WeightJob<'a> {
    /// `OB` planes of `rows x dy_stride`, zeros beyond the output's width.
    dy: &'a [f32],
    dy_stride: usize,
    rows: usize,
    /// The input channel's padded plane (`rows + k - 1` rows of `x_stride`).
    x: &'a [f32],
    x_stride: usize,
}

/// Adds `sum_yx dy[o][y][x] x[y + i][x + j]` into `out[(o * k + i) * k + j]` for the block.
fn run_weight_kernel(job: &WeightJob, k: usize, out: &mut [f64], portable: bool) {
    #[cfg(target_arch = "x86_64")]
    if !portable && cpu::has_avx2_fma() {
        // SAFETY: the CPU has AVX2 and FMA (checked at run time just above).
        unsafe {
            match k {
                1 => weight_kernel_avx2::<1, 2>(job, out),
                3 => weight_kernel_avx2::<3, 1>(job, out),
                5 => weight_kernel_avx2::<5, 1>(job, out),
                7 => weight_kernel_avx2::<7, 1>(job, out),
                _ => unreachable!("IsmConfig::validate allows odd kernels up to 7, got {k}"),
            }
        }
        return;
    }
    let _ = portable;
    weight_kernel_portable(job, k, out);
}

/// [`run_weight_kernel`] in AVX2: for each kernel row `i`, `OB x K x U` accumulators of 8
/// columns (U strips unrolled where a kernel row alone gives too few to hide FMA latency).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
// The indices name registers of a fixed block (output lane, tap, strip); iterators over
// `acc` would hide which loads each FMA pairs.
#[allow(clippy::needless_range_loop)]
unsafe fn weight_kernel_avx2<const K: usize, const U: usize>(job: &WeightJob, out: &mut [f64]) {
    use std::arch::x86_64::*;
    let (dy_stride, x_stride, rows) = (job.dy_stride, job.x_stride, job.rows);
    let plane = rows * dy_stride;
    debug_assert!(dy_stride.is_multiple_of(8 * U));
    debug_assert!(job.x.len() >= (rows + K - 1) * x_stride && x_stride >= dy_stride + K - 1);
    let (dy, x) = (job.dy.as_ptr(), job.x.as_ptr());
    for i in 0..K {
        for y0 in (0..rows).step_by(FLUSH_ROWS) {
            let mut acc = [[[_mm256_setzero_ps(); U]; K]; OB];
            for y in y0..(y0 + FLUSH_ROWS).min(rows) {
                // SAFETY (all loads): rows and strips stay within the planes, as asserted.
                let x_row = unsafe { x.add((y + i) * x_stride) };
                let dy_row = unsafe { dy.add(y * dy_stride) };
                for x0 in (0..dy_stride).step_by(8 * U) {
                    for u in 0..U {
                        let at = x0 + 8 * u;
                        let d: [__m256; OB] = std::array::from_fn(|o| unsafe {
                            _mm256_loadu_ps(dy_row.add(o * plane + at))
                        });
                        for j in 0..K {
                            let xv = unsafe { _mm256_loadu_ps(x_row.add(at + j)) };
                            for o in 0..OB {
                                acc[o][j][u] = _mm256_fmadd_ps(d[o], xv, acc[o][j][u]);
                            }
                        }
                    }
                }
            }
            for o in 0..OB {
                for j in 0..K {
                    let mut lanes = [0f32; 8];
                    let mut v = acc[o][j][0];
                    for u in 1..U {
                        v = _mm256_add_ps(v, acc[o][j][u]);
                    }
                    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), v) };
                    out[(o * K + i) * K + j] += lanes.iter().map(|&l| l as f64).sum::<f64>();
                }
            }
        }
    }
}

/// [`run_weight_kernel`] as plain loops.
fn weight_kernel_portable(job: &WeightJob, k: usize, out: &mut [f64]) {
    let plane = job.rows * job.dy_stride;
    for o in 0..OB {
        let dy = &job.dy[o * plane..(o + 1) * plane];
        for i in 0..k {
            for j in 0..k {
                let mut total = 0f64;
                for y in 0..job.rows {
                    let d = &dy[y * job.dy_stride..][..job.dy_stride];
                    let x = &job.x[(y + i) * job.x_stride + j..][..job.dy_stride];
                    total += d.iter().zip(x).map(|(a, b)| a * b).sum::<f32>() as f64;
                }
                out[(o * k + i) * k + j] += total;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{CartesianGrid, PolarGrid};
    use crate::loss::{Targets, variational_loss_with_noise};
    use crate::model::IsmConfig;
    use burn::tensor::Distribution;

    /// A batch of scans and targets with structure, from `seed`.
    fn batch(cfg: &IsmConfig, b: usize, seed: u64) -> (Vec<f32>, HostTargets) {
        let mut rng = SimRng::new(seed);
        let input: Vec<f32> = (0..b * cfg.polar.len()).map(|_| rng.normal() as f32).collect();
        let n = b * cfg.cartesian.len();
        let (mut occupied, mut observed, mut unobserved) =
            (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
        for c in 0..n {
            let u = rng.uniform();
            if u < 0.6 {
                observed[c] = 1.0;
                occupied[c] = rng.chance(0.2) as u8 as f32;
            } else if u < 0.9 {
                unobserved[c] = 1.0;
            }
        }
        (input, HostTargets { batch: b, occupied, observed, unobserved })
    }

    /// Three levels with odd polar sizes (pooling drops rows and columns), circular padding,
    /// 3x3 and 1x1 decoder layers, two convolutions at one level.
    fn odd_config() -> IsmConfig {
        IsmConfig::new(
            vec![3, 5, 6],
            vec![4, 3, 5],
            vec![2, 1, 1],
            vec![1, 3, 3],
            PolarGrid::new(30, 23, 1.0).unwrap(),
            CartesianGrid::new(40, 40, 1.1).unwrap(),
        )
        .with_name("odd".into())
    }

    fn assert_close(name: &str, got: &[f32], want: &[f32], tolerance: f32) {
        assert_eq!(got.len(), want.len(), "{name}");
        let scale = want.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-12);
        let worst = got.iter().zip(want).map(|(g, w)| (g - w).abs()).fold(0f32, f32::max);
        assert!(worst <= tolerance * scale, "{name}: worst difference {worst}, scale {scale}");
    }

    fn host(t: Tensor<4>) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().unwrap()
    }

    fn assert_equals_autodiff(cfg: &IsmConfig, b: usize, portable: bool) {
        let device = crate::device::cpu().autodiff();
        // Biases away from burn's initialisation (zeros) so that every ReLU has both sides.
        let mut plain = cfg.init(&crate::device::cpu()).unwrap();
        for conv in plain.encoder.iter_mut().chain(plain.decoder.iter_mut()) {
            conv.bias = conv.bias.take().map(|p| {
                p.map(|t| {
                    let jitter =
                        Tensor::random(t.dims(), Distribution::Uniform(-0.1, 0.1), &t.device());
                    t.add(jitter)
                })
            });
        }
        let model = Ism::from_bytes(cfg, &plain.to_bytes().unwrap(), &device).unwrap();
        let (input, targets) = batch(cfg, b, 5);
        let loss = LossConfig { samples: 3, alpha: 0.7, omega: 1.5 };
        let seed = 11;
        let ours = model.train_step_with(&input, &targets, &loss, seed, portable).unwrap();

        let (h, w) = (cfg.cartesian.height, cfg.cartesian.width);
        let x = Tensor::<4>::from_data(
            TensorData::new(input.clone(), [b, 1, cfg.polar.azimuths, cfg.polar.range_bins]),
            &device,
        );
        let t: Targets = targets.to_tensors(h, w, &device);
        let eps = Tensor::<5>::from_data(
            TensorData::new(loss_noise(seed, b, h, w, loss.samples), [loss.samples, b, 1, h, w]),
            &device,
        );
        let out = model.forward_tensor(x);
        let parts = variational_loss_with_noise(&out, &t, &loss, eps);
        let scalar = |t: Tensor<1>| t.into_data().try_into_vec::<f32>().unwrap()[0] as f64;
        let (lik, kl) = (scalar(parts.likelihood.clone()), scalar(parts.kl.clone()));
        assert!(
            (ours.likelihood - lik).abs() <= 1e-5 * lik.abs().max(1e-3),
            "{} vs {lik}",
            ours.likelihood
        );
        assert!((ours.kl - kl).abs() <= 1e-5 * kl.abs().max(1e-3), "{} vs {kl}", ours.kl);
        let grads = parts.total.backward();
        let convs = model.encoder.iter().chain(&model.decoder).chain(std::iter::once(&model.head));
        for (i, (conv, g)) in convs.zip(ours.gradients.convs()).enumerate() {
            let want = conv.weight.val().grad(&grads).expect("weight gradient");
            assert_close(&format!("layer {i} weight"), &g.weight, &host(want), 1e-4);
            let want_bias = conv.bias.as_ref().unwrap().val().grad(&grads).expect("bias gradient");
            let want_bias = want_bias.into_data().try_into_vec::<f32>().unwrap();
            assert_close(&format!("layer {i} bias"), &g.bias, &want_bias, 1e-4);
        }
    }

    #[test]
    fn cpu_gradients_equal_burns_autodiff() {
        assert_equals_autodiff(&IsmConfig::variant("tiny").unwrap(), 2, false);
        assert_equals_autodiff(&odd_config(), 2, false);
    }

    #[test]
    fn portable_kernels_give_the_same_gradients() {
        assert_equals_autodiff(&odd_config(), 1, true);
    }

    #[test]
    fn a_step_does_not_depend_on_thread_timing_and_refuses_bad_batches() {
        let cfg = odd_config();
        let model = cfg.init(&crate::device::cpu()).unwrap();
        let (input, targets) = batch(&cfg, 3, 9);
        let loss = LossConfig { samples: 2, ..LossConfig::default() };
        let a = model.train_step_cpu(&input, &targets, &loss, 4).unwrap();
        let b = model.train_step_cpu(&input, &targets, &loss, 4).unwrap();
        assert_eq!(a.gradients, b.gradients);
        assert_eq!(a.total, b.total);
        let e = model.train_step_cpu(&input[1..], &targets, &loss, 4).unwrap_err().to_string();
        assert!(e.contains("3 scans"), "{e}");
        let short = HostTargets { batch: 3, observed: vec![0.0; 5], ..targets.clone() };
        assert!(model.train_step_cpu(&input, &short, &loss, 4).is_err());
    }
}
