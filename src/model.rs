//! The deep inverse sensor model (section III and Fig. 4 of the paper): a polar encoder, polar
//! transformer units carrying each encoder level to the Cartesian grid at that level's scale
//! (the skip connections), and a Cartesian decoder ending in two heads, the logit `mu` and the
//! standard deviation `gamma`, combined by the probit head (eq. analytic_approx) into `p`.
//!
//! Choices, and why:
//! - 3x3 kernels instead of the paper's 4x4: an odd kernel pads symmetrically (no half-cell
//!   shift between polar and Cartesian features) and costs 9/16 of the FLOPs; two stacked 3x3
//!   convolutions per level see 5x5, more than one 4x4.
//! - **Circular padding in azimuth**: the scan wraps at 360 degrees, so the row before row 0 is
//!   the last row; zero padding would draw a seam. Range is zero padded.
//! - The Cartesian decoder is narrower than the encoder: the full-resolution 600 x 600 levels
//!   dominate the cost (see BENCHMARKS.md), so channels there are few.
//! - `gamma = softplus(.) + gamma_floor` keeps the standard deviation positive and its
//!   gradient alive.
//!
//! One code path for training (autodiff device), native inference, Node and the browser: the
//! module never names a backend, the caller's `Device` picks it.

// `crate::Result` spelt out: burn's `Config` derive expands to code that means std's `Result`.
use crate::error::Error;
use crate::geometry::{PolarScan, PolarToCartesian};
use burn::module::Module;
use burn::nn::conv::Conv2d;
use burn::tensor::activation::{relu, softplus};
use burn::tensor::{Device, Tensor, TensorData};
use layers::pool2;

mod config;
mod cpu;
#[cfg(not(target_arch = "wasm32"))]
pub mod grad;
pub mod input;
mod layers;
mod output;
pub mod plan;
mod weights;

pub use config::{InputMode, IsmConfig};
pub use layers::{Sampler, circular_pad_azimuth, conv, upsample2};
pub use output::{IsmMap, IsmOutput};
pub use weights::{check_weights_digest, weights_sha256};

/// The most polar cells a model may read (e.g. 1024 azimuths x 2048 range bins).
pub const MAX_MODEL_POLAR_CELLS: usize = 1024 * 2048;

/// The most values one activation of a model may hold (channels x cells of a level: 512 MiB
/// of f32), checked level by level: the cell limits alone would let 1024 channels ask for 8 GiB.
pub const MAX_MODEL_ACTIVATION: usize = 1 << 27;

/// The most Cartesian cells a model may write (1024 x 1024; the paper's map is 600 x 600).
pub const MAX_MODEL_MAP_CELLS: usize = 1024 * 1024;

/// The deep ISM.
#[derive(Module, Debug)]
pub struct Ism {
    encoder: Vec<Conv2d>,
    decoder: Vec<Conv2d>,
    head: Conv2d,
    #[module(skip)]
    samplers: Vec<Sampler>,
    #[module(skip)]
    config: IsmConfig,
    #[module(skip)]
    plan: plan::Plan,
}

impl Ism {
    /// The architecture.
    pub fn config(&self) -> &IsmConfig {
        &self.config
    }

    /// Runs the network.
    ///
    /// # Shapes
    /// - `scan`: `[batch, 1, azimuths, range_bins]`, as [`scans_to_tensor`] makes it (normalised against the noise floor)
    /// - returns `mu`, `gamma`: `[batch, 1, height, width]`
    ///
    /// Without gradients on a CPU device with a vector kernel (AVX2 + FMA, wasm SIMD128) the
    /// whole pass runs as plain loops (`model::cpu`: 3x faster than burn's ops natively and in
    /// wasm at this network's few channels, the same maps within float rounding, tested);
    /// otherwise as burn tensor ops ([`Ism::forward_tensor`]), which autodiff and WebGPU need.
    pub fn forward(&self, scan: Tensor<4>) -> IsmOutput {
        let device = scan.device();
        if !device.is_autodiff()
            && crate::device::host_readable(&device)
            && cpu::has_vector_kernel()
            && let Some(out) = self.forward_cpu(&scan)
        {
            return out;
        }
        self.forward_tensor(scan)
    }

    /// [`Ism::forward`] on the host (CPU devices only). `None` when the tensors do not hold
    /// f32.
    pub fn forward_cpu(&self, scan: &Tensor<4>) -> Option<IsmOutput> {
        self.cpu_pass(scan, false)
    }

    /// [`Ism::forward_cpu`], with the plain-loop convolution kernel when `portable` (the
    /// vector kernels are picked by the build and the CPU; this tests the fallback too).
    fn cpu_pass(&self, scan: &Tensor<4>, portable: bool) -> Option<IsmOutput> {
        let [b, _, a, r] = scan.dims();
        let layers = |convs: &[Conv2d]| {
            convs.iter().map(|l| cpu::Layer::new(l, portable)).collect::<Option<Vec<_>>>()
        };
        let net = cpu::CpuIsm {
            encoder: layers(&self.encoder)?,
            decoder: layers(&self.decoder)?,
            head: cpu::Layer::new(&self.head, portable)?,
        };
        let samplers: Vec<&PolarToCartesian> =
            self.samplers.iter().map(|s| s.host.as_ref()).collect();
        let data = scan.clone().into_data();
        let scans = data.as_slice::<f32>().ok()?;
        let (h, w) = (self.config.cartesian.height, self.config.cartesian.width);
        let (mut mu, mut gamma) = (Vec::with_capacity(b * h * w), Vec::with_capacity(b * h * w));
        for s in scans.chunks_exact(a * r) {
            let maps = net.forward(&self.plan, &samplers, s, None);
            mu.extend_from_slice(&maps.mu);
            gamma.extend_from_slice(&maps.gamma);
        }
        let device = scan.device();
        Some(IsmOutput {
            mu: Tensor::from_data(TensorData::new(mu, [b, 1, h, w]), &device),
            gamma: Tensor::from_data(TensorData::new(gamma, [b, 1, h, w]), &device),
        })
    }

    /// [`Ism::forward`] as burn tensor ops, on any device: the plan's steps in order.
    pub fn forward_tensor(&self, scan: Tensor<4>) -> IsmOutput {
        let plan = &self.plan;
        let apply = |layer: &Conv2d, c: &plan::Conv, x: Tensor<4>| {
            let y = conv(layer, circular_pad_azimuth(x, c.circular_rows), c.zero_rows, c.zero_cols);
            if c.relu { relu(y) } else { y }
        };
        let mut x = scan.sub_scalar(plan.input_offset).mul_scalar(plan.input_scale);
        let mut layers = self.encoder.iter();
        let mut skips = Vec::with_capacity(plan.encoder.len());
        for (level, sampler) in plan.encoder.iter().zip(&self.samplers) {
            if level.pooled {
                x = pool2(x);
            }
            for c in &level.convs {
                x = apply(layers.next().expect("encoder layer"), c, x);
            }
            skips.push(Some(sampler.forward(x.clone()))); // [b, c_l, H / 2^l, W / 2^l]
        }
        let mut layers = self.decoder.iter();
        let mut y: Option<Tensor<4>> = None;
        for level in &plan.decoder {
            let skip = skips[level.level].take().expect("each skip read once");
            let mut z = match y.take() {
                Some(below) => Tensor::cat(vec![upsample2(below), skip], 1),
                None => skip,
            };
            for c in &level.convs {
                z = apply(layers.next().expect("decoder layer"), c, z);
            }
            y = Some(z);
        }
        let out = apply(&self.head, &plan.head, y.expect("decoder output")); // [b, 2, H, W]
        let [b, _, h, w] = out.dims();
        let mu = out.clone().narrow(1, 0, 1).reshape([b, 1, h, w]);
        let gamma = softplus(out.narrow(1, 1, 1), 1.0).add_scalar(plan.gamma_floor);
        IsmOutput { mu, gamma }
    }
}

/// Turns a batch of scans (each `azimuths * range_bins`, values in `[0, 1]`) into the model's
/// input tensor, checking lengths and values first (burn panics on bad shapes). With
/// [`InputMode::NoiseFloor`] each scan is normalised against its own noise floor
/// ([`input::normalise`]), so the network never sees a sensor's gain or compression; every
/// caller (training, native, Node, the browser) comes here.
pub fn scans_to_tensor(
    scans: &[&PolarScan],
    config: &IsmConfig,
    device: &Device,
) -> crate::Result<Tensor<4>> {
    let polar = &config.polar;
    let data = scans_to_input(scans, config)?;
    Ok(Tensor::from_data(
        TensorData::new(data, [scans.len(), 1, polar.azimuths, polar.range_bins]),
        device,
    ))
}

/// [`scans_to_tensor`]'s values on the host, `batch x azimuths x range_bins` (what the CPU
/// trainer reads, [`Ism::train_step_cpu`]).
pub fn scans_to_input(scans: &[&PolarScan], config: &IsmConfig) -> crate::Result<Vec<f32>> {
    let polar = &config.polar;
    if scans.is_empty() {
        return Err(Error::data("empty batch: expected at least one scan"));
    }
    let mut data = Vec::with_capacity(scans.len() * polar.len());
    for s in scans {
        if s.grid() != polar {
            let g = s.grid();
            return Err(Error::data(format!(
                "scan on a polar grid of {} azimuths x {} bins of {} m, the model reads {} x {} of {} m",
                g.azimuths,
                g.range_bins,
                g.bin_size_m,
                polar.azimuths,
                polar.range_bins,
                polar.bin_size_m
            )));
        }
        match config.input {
            InputMode::Raw => data.extend_from_slice(s.values()),
            InputMode::NoiseFloor => data.extend(input::normalise(s)),
        }
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::layers::{self, pool2_host};
    use super::*;
    use crate::geometry::{CartesianGrid, PolarGrid};

    fn device() -> Device {
        crate::device::cpu()
    }

    #[test]
    fn tiny_model_has_the_documented_shapes() {
        let cfg = IsmConfig::variant("tiny").unwrap();
        let m = cfg.init(&device()).unwrap();
        let x = Tensor::<4>::zeros([2, 1, 32, 24], &device());
        let out = m.forward(x);
        assert_eq!(out.mu.dims(), [2, 1, 40, 40]);
        let g = out.gamma.clone().into_data().try_into_vec::<f32>().unwrap();
        assert!(g.iter().all(|v| *v >= 1e-3));
        let p = out.probability().into_data().try_into_vec::<f32>().unwrap();
        assert!(p.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    fn assert_cpu_equals_tensor_path(cfg: &IsmConfig, batch: usize) {
        let m = cfg.init(&device()).unwrap();
        let (a, r) = (cfg.polar.azimuths, cfg.polar.range_bins);
        // A scan with structure in both axes, including the azimuth seam.
        let scan: Vec<f32> = (0..batch * a * r)
            .map(|i| {
                (((i * 7919) % 1000) as f32 / 1000.0 * ((i % r) as f32 / r as f32)).clamp(0.0, 1.0)
            })
            .collect();
        let x = Tensor::<4>::from_data(TensorData::new(scan, [batch, 1, a, r]), &device());
        let reference = m.forward_tensor(x.clone());
        for portable in [false, true] {
            let host = m.cpu_pass(&x, portable).expect("cpu path applies");
            for (name, got, want) in [
                ("mu", host.mu, reference.mu.clone()),
                ("gamma", host.gamma, reference.gamma.clone()),
            ] {
                assert_eq!(got.dims(), want.dims(), "{name}");
                let (got, want) = (
                    got.into_data().try_to_vec::<f32>().unwrap(),
                    want.into_data().try_to_vec::<f32>().unwrap(),
                );
                let scale = want.iter().fold(0f32, |m, v| m.max(v.abs()));
                let worst = got.iter().zip(&want).map(|(g, w)| (g - w).abs()).fold(0f32, f32::max);
                assert!(
                    worst <= 1e-5 * scale.max(1.0),
                    "{name}, portable kernel {portable}: worst difference {worst} (scale {scale})"
                );
            }
        }
    }

    #[test]
    fn a_config_of_few_weights_but_vast_activations_is_refused() {
        for name in ["tiny", "fast", "large"] {
            IsmConfig::variant(name).unwrap().validate().unwrap();
        }
        // One level of 1024 channels on 1024 x 2048 polar cells: 8 MB of weights, 8 GiB of
        // activation.
        let mut cfg = IsmConfig::fast();
        cfg.polar = PolarGrid::new(1024, 2048, 0.05).unwrap();
        cfg.encoder_channels = vec![1024];
        cfg.decoder_channels = vec![1024];
        cfg.decoder_convs = vec![1];
        cfg.decoder_kernels = vec![1];
        cfg.kernel = 1;
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("channels x cells") && e.contains("level 0"), "{e}");
    }

    #[test]
    fn cpu_forward_equals_the_tensor_ops() {
        assert_cpu_equals_tensor_path(&IsmConfig::variant("tiny").unwrap(), 2);
    }

    #[test]
    fn cpu_forward_equals_the_tensor_ops_at_full_size() {
        // Odd level sizes (400 x 300 pools to 50 x 37) and partial column strips.
        assert_cpu_equals_tensor_path(&IsmConfig::fast(), 1);
    }

    // Autodiff is native-only (training does not ship to wasm).
    #[cfg(not(target_arch = "wasm32"))]
    #[test]
    fn training_kernels_match_burns_convolution() {
        use burn::nn::PaddingConfig2d;
        use burn::nn::conv::Conv2dConfig;
        let train = crate::device::cpu().autodiff();
        for (k, pad_h, pad_w) in [(3usize, 0usize, 1usize), (3, 1, 1), (5, 2, 2), (1, 0, 0)] {
            let layer = Conv2dConfig::new([3, 4], [k, k])
                .with_padding(PaddingConfig2d::Explicit(pad_h, pad_w, pad_h, pad_w))
                .init(&train);
            let x = Tensor::<4>::random([2, 3, 9, 7], burn::tensor::Distribution::Default, &train);
            let ours = conv(&layer, x.clone(), pad_h, pad_w);
            assert_eq!(ours.dims(), layer.forward(x.clone()).dims());
            let diff: f32 = (ours - layer.forward(x.clone())).abs().max().into_scalar();
            assert!(diff < 1e-5, "k {k}: im2col differs from burn by {diff}");
            // Inference takes burn's own kernel for k > 1 and the product for 1x1.
            let plain = layer.valid();
            let diff: f32 = (conv(&plain, x.clone().inner(), pad_h, pad_w)
                - plain.forward(x.inner()))
            .abs()
            .max()
            .into_scalar();
            assert!(diff < 1e-5, "k {k}: inference path differs by {diff}");
        }
    }

    #[test]
    fn circular_padding_wraps_azimuth() {
        let x = Tensor::<4>::from_data(
            TensorData::new((0..8).map(|v| v as f32).collect::<Vec<_>>(), [1, 1, 4, 2]),
            &device(),
        );
        let y = circular_pad_azimuth(x, 1).into_data().try_into_vec::<f32>().unwrap();
        assert_eq!(y, vec![6.0, 7.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 0.0, 1.0]);
    }

    #[test]
    fn sampler_op_matches_the_slice_sampler() {
        let polar = PolarGrid::new(16, 10, 1.0).unwrap();
        let cart = CartesianGrid::new(20, 20, 1.0).unwrap();
        let s = PolarToCartesian::new(polar, cart);
        let scan: Vec<f32> = (0..polar.len()).map(|i| ((i * 37) % 17) as f32 / 17.0).collect();
        let want = s.sample(&scan, 0.0).unwrap();
        let op = Sampler::new(&s, &device());
        let x = Tensor::<4>::from_data(TensorData::new(scan, [1, 1, 16, 10]), &device());
        let host =
            op.forward_host(&x).expect("f32 on the CPU").into_data().try_into_vec::<f32>().unwrap();
        let tensor = op.forward_tensor(x).into_data().try_into_vec::<f32>().unwrap();
        for got in [host, tensor] {
            for (a, b) in got.iter().zip(&want) {
                assert!((a - b).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn host_and_tensor_samplers_agree_on_batches_of_channels() {
        let s = PolarToCartesian::new(
            PolarGrid::new(24, 16, 1.0).unwrap(),
            CartesianGrid::new(30, 30, 1.0).unwrap(),
        );
        let op = Sampler::new(&s, &device());
        let x = Tensor::<4>::random([2, 3, 24, 16], burn::tensor::Distribution::Default, &device());
        let host = op.forward_host(&x).unwrap().into_data().try_into_vec::<f32>().unwrap();
        let tensor = op.forward_tensor(x).into_data().try_into_vec::<f32>().unwrap();
        assert_eq!(host.len(), 2 * 3 * 900);
        for (a, b) in host.iter().zip(&tensor) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn host_pooling_equals_burns_max_pool() {
        let x = Tensor::<4>::random([2, 3, 9, 7], burn::tensor::Distribution::Default, &device());
        let want = layers::pool2_tensor_ops(x.clone());
        let got = pool2_host(&x).unwrap();
        assert_eq!(got.dims(), [2, 3, 4, 3]);
        assert_eq!(
            got.into_data().try_into_vec::<f32>().unwrap(),
            want.into_data().try_into_vec::<f32>().unwrap()
        );
    }

    #[test]
    fn upsample_repeats_cells() {
        let x = Tensor::<4>::from_data(
            TensorData::new(vec![1.0f32, 2.0, 3.0, 4.0], [1, 1, 2, 2]),
            &device(),
        );
        let y = upsample2(x).into_data().try_into_vec::<f32>().unwrap();
        assert_eq!(&y[0..4], &[1.0, 1.0, 2.0, 2.0]);
        assert_eq!(&y[8..12], &[3.0, 3.0, 4.0, 4.0]);
    }

    #[test]
    fn weights_round_trip_and_reject_other_architectures() {
        let cfg = IsmConfig::variant("tiny").unwrap();
        let m = cfg.init(&device()).unwrap();
        let x = Tensor::<4>::ones([1, 1, 32, 24], &device()).mul_scalar(0.3);
        let before = m.forward(x.clone()).mu.into_data().try_into_vec::<f32>().unwrap();
        let bytes = m.to_bytes().unwrap();
        let m2 = Ism::from_bytes(&cfg, &bytes, &device()).unwrap();
        let after = m2.forward(x).mu.into_data().try_into_vec::<f32>().unwrap();
        assert_eq!(before, after);
        let mut other = cfg.clone();
        other.encoder_channels = vec![5, 8];
        assert!(Ism::from_bytes(&other, &bytes, &device()).is_err());
        assert!(Ism::from_bytes(&cfg, &bytes[..bytes.len() / 2], &device()).is_err());
        assert!(Ism::from_bytes(&cfg, &[], &device()).is_err());
    }

    #[test]
    fn weights_holding_nan_or_inf_are_refused_with_the_layer_named() {
        let cfg = IsmConfig::variant("tiny").unwrap();
        let m = cfg.init(&device()).unwrap();
        let head = m.head.weight.val().into_data().try_into_vec::<f32>().unwrap();
        let bytes = m.to_bytes().unwrap();
        // The head's first weight, found by its bytes in the record (random: one match).
        let needle = head[0].to_le_bytes();
        let at: Vec<usize> =
            bytes.windows(4).enumerate().filter(|(_, w)| *w == needle).map(|(i, _)| i).collect();
        assert_eq!(at.len(), 1, "the weight's bytes are not unique in the record");
        for bad in [f32::NAN, f32::INFINITY] {
            let mut corrupt = bytes.clone();
            corrupt[at[0]..at[0] + 4].copy_from_slice(&bad.to_le_bytes());
            let e = Ism::from_bytes(&cfg, &corrupt, &device()).unwrap_err().to_string();
            assert!(e.contains("head weight") && e.contains("not finite"), "{e}");
        }
        assert!(Ism::from_bytes(&cfg, &bytes, &device()).is_ok());
    }

    #[test]
    fn bad_scans_are_rejected_before_burn() {
        let mut cfg = IsmConfig::fast();
        cfg.polar = PolarGrid::new(16, 10, 1.0).unwrap();
        let short = PolarScan::new(cfg.polar, vec![0.0f32; 159]).unwrap_err().to_string();
        assert!(short.contains("159"), "{short}");
        let mut nan = vec![0.0f32; 160];
        nan[3] = f32::NAN;
        assert!(PolarScan::new(cfg.polar, nan).is_err());
        let other = PolarScan::new(PolarGrid::new(16, 11, 1.0).unwrap(), vec![0.0; 176]).unwrap();
        let e = scans_to_tensor(&[&other], &cfg, &device()).unwrap_err().to_string();
        assert!(e.contains("the model reads 16 x 10"), "{e}");
        assert!(scans_to_tensor(&[], &cfg, &device()).is_err());
    }

    #[test]
    fn the_input_mode_decides_what_the_network_reads() {
        let mut cfg = IsmConfig::fast();
        cfg.polar = PolarGrid::new(16, 10, 1.0).unwrap();
        let values: Vec<f32> = (0..160).map(|i| 0.1 + 0.01 * (i % 7) as f32).collect();
        let scan = PolarScan::new(cfg.polar, values.clone()).unwrap();
        let read = |cfg: &IsmConfig| {
            scans_to_tensor(&[&scan], cfg, &device())
                .unwrap()
                .into_data()
                .try_into_vec::<f32>()
                .unwrap()
        };
        assert_eq!(cfg.input, InputMode::NoiseFloor);
        assert_eq!(read(&cfg), input::normalise(&scan));
        cfg.input = InputMode::Raw;
        assert_eq!(read(&cfg), values);
        // A config must say what its weights read: a missing field is an error, not a guess.
        let mut json: serde_json::Value = serde_json::to_value(IsmConfig::fast()).unwrap();
        json.as_object_mut().unwrap().remove("input");
        assert!(
            serde_json::from_value::<IsmConfig>(json).unwrap_err().to_string().contains("input")
        );
    }

    #[test]
    fn an_ism_map_is_checked_once_and_splits_a_batch() {
        let grid = CartesianGrid::new(2, 3, 1.0).unwrap();
        let ok = || (vec![0.0f32; 6], vec![1.0f32; 6], vec![0.5f32; 6]);
        let (mu, gamma, p) = ok();
        assert!(IsmMap::new(grid, mu, gamma, p).is_ok());
        let (mu, gamma, _) = ok();
        let e = IsmMap::new(grid, mu, gamma, vec![0.5; 5]).unwrap_err().to_string();
        assert!(e.contains("p has 5 values, expected 6"), "{e}");
        let (mut mu, gamma, p) = ok();
        mu[2] = f32::NAN;
        assert!(IsmMap::new(grid, mu, gamma, p).unwrap_err().to_string().contains("mu[2]"));
        let (mu, _, p) = ok();
        assert!(IsmMap::new(grid, mu, vec![0.0; 6], p).unwrap_err().to_string().contains("gamma"));
        let (mu, gamma, _) = ok();
        assert!(IsmMap::new(grid, mu, gamma, vec![1.5; 6]).is_err());
        let m = IsmMap::from_probability(grid, vec![0.0, 0.25, 0.5, 0.75, 1.0, 0.5]).unwrap();
        assert!(m.mu()[2].abs() < 1e-6 && m.mu()[0] < -10.0 && m.mu()[4] > 10.0);
        // A model's batch of two comes back as two maps on its grid.
        let cfg = IsmConfig::variant("tiny").unwrap();
        let model = cfg.init(&device()).unwrap();
        let out = model.forward(Tensor::<4>::zeros([2, 1, 32, 24], &device()));
        let maps = out.to_maps(cfg.cartesian).unwrap();
        assert_eq!(maps.len(), 2);
        assert_eq!(maps[1].p().len(), cfg.cartesian.len());
        assert!(out.to_maps(CartesianGrid::new(7, 7, 1.0).unwrap()).is_err());
    }

    #[test]
    fn flops_are_counted() {
        let f = IsmConfig::fast().flops_per_frame().unwrap();
        assert!(f > 500_000_000 && f < 2_000_000_000, "{f}");
    }
}
