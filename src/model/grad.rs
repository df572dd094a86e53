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
//!
//! The fused loss is in `objective`, the backward pass through the layers in `backward` and
//! the weight-gradient kernels in `kernels`; this file owns the step and its public types.

mod backward;
mod kernels;
mod objective;

pub use objective::loss_noise;

use self::backward::backward;
use self::objective::{FrameLoss, frame_loss};
use super::Ism;
use super::cpu::{self, CpuIsm, Layer, Tape};
use crate::error::{Error, Result};
use crate::geometry::PolarToCartesian;
use crate::loss::LossConfig;
use burn::module::Param;
use burn::nn::conv::Conv2d;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;
use std::time::Instant;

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

/// The gradient of every parameter of the network, in the order of [`plan::Plan::convs`](super::plan::Plan::convs).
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

    /// Every convolution's gradient, in the order of [`plan::Plan::convs`](super::plan::Plan::convs).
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{CartesianGrid, PolarGrid};
    use crate::loss::{Targets, variational_loss_with_noise};
    use crate::model::IsmConfig;
    use crate::sim::rng::SimRng;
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
