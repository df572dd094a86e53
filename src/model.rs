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
use crate::geometry::{CartesianGrid, PolarGrid, PolarScan, PolarToCartesian};
use burn::config::Config;
use burn::module::Module;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::tensor::activation::{relu, softplus};
use burn::tensor::module::{interpolate, max_pool2d};
use burn::tensor::ops::{InterpolateMode, InterpolateOptions, MaxPoolOptions};
use burn::tensor::{Device, Int, Tensor, TensorData};

mod cpu;
#[cfg(not(target_arch = "wasm32"))]
pub mod grad;
pub mod input;
pub mod plan;

/// The most polar cells a model may read (e.g. 1024 azimuths x 2048 range bins).
pub const MAX_MODEL_POLAR_CELLS: usize = 1024 * 2048;
/// The most values one activation of a model may hold (channels x cells of a level: 512 MiB
/// of f32), checked level by level: the cell limits alone would let 1024 channels ask for 8 GiB.
pub const MAX_MODEL_ACTIVATION: usize = 1 << 27;
/// The most Cartesian cells a model may write (1024 x 1024; the paper's map is 600 x 600).
pub const MAX_MODEL_MAP_CELLS: usize = 1024 * 1024;

/// Architecture of the deep ISM.
#[derive(Config, Debug, PartialEq)]
pub struct IsmConfig {
    /// Name of the variant (`fast`, `large`, ...).
    #[config(default = "String::from(\"fast\")")]
    pub name: String,
    /// Channels of the polar encoder, one entry per level (level 0 at full resolution).
    pub encoder_channels: Vec<usize>,
    /// Channels of the Cartesian decoder, per level (same count as the encoder).
    pub decoder_channels: Vec<usize>,
    /// Convolutions per Cartesian decoder level, per level (level 0 at full resolution).
    pub decoder_convs: Vec<usize>,
    /// Kernel size of the decoder's convolutions, per level (odd; 1 at the finest levels
    /// keeps the full-resolution cost low).
    pub decoder_kernels: Vec<usize>,
    /// Convolution kernel size of the polar encoder (odd).
    #[config(default = 3)]
    pub kernel: usize,
    /// Floor added to the softplus of gamma.
    #[config(default = 1e-3)]
    pub gamma_floor: f64,
    /// The radar's polar grid the model reads.
    pub polar: PolarGrid,
    /// The Cartesian map the model writes.
    pub cartesian: CartesianGrid,
    /// What the network sees of a scan (required in a config file: weights trained on one input
    /// are meaningless on the other). The shipped variants read the noise-floor input; the
    /// first model (`fast-v1`) and the test fixture read raw values.
    #[config(default = "InputMode::Raw")]
    pub input: InputMode,
}

/// The representation of a scan the network reads (see [`input`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InputMode {
    /// The 8-bit value / 255, as the sensor wrote it: tied to one sensor's gain and compression.
    Raw,
    /// The power above the local noise floor in units of the noise spread
    /// ([`input::normalise`]): the same for any gain, floor or compression.
    NoiseFloor,
}

impl IsmConfig {
    /// The fast variant for the CPU fallback (about 1 GFLOP per 600 x 600 frame): spatial
    /// reasoning in the polar encoder (occlusion runs along rays) and the coarse Cartesian
    /// levels, 1x1 mixing at the two finest.
    pub fn fast() -> Self {
        Self::new(
            vec![8, 16, 24, 32],
            vec![8, 8, 12, 16],
            vec![1, 1, 1, 1],
            vec![1, 1, 3, 3],
            PolarGrid::paper(),
            CartesianGrid::paper(),
        )
        .with_input(InputMode::NoiseFloor)
    }

    /// A larger variant (for a GPU or patient CPUs).
    pub fn large() -> Self {
        Self::new(
            vec![16, 32, 64, 128],
            vec![16, 24, 48, 64],
            vec![2, 2, 2, 2],
            vec![3, 3, 3, 3],
            PolarGrid::paper(),
            CartesianGrid::paper(),
        )
        .with_name("large".into())
        .with_input(InputMode::NoiseFloor)
    }

    /// A named variant.
    pub fn variant(name: &str) -> crate::Result<Self> {
        match name {
            "fast" => Ok(Self::fast()),
            "large" => Ok(Self::large()),
            "tiny" => Ok(Self::new(
                vec![4, 8],
                vec![4, 8],
                vec![1, 1],
                vec![1, 3],
                PolarGrid::new(32, 24, 1.0)?,
                CartesianGrid::new(40, 40, 1.2)?,
            )
            .with_name("tiny".into())),
            _ => Err(Error::param("variant", "fast, large or tiny", name)),
        }
    }

    /// Validates the architecture against its grids. A config read from JSON skips the grids'
    /// constructors, so their rules are asked for again here, with the network's own size
    /// limits ([`MAX_MODEL_POLAR_CELLS`], [`MAX_MODEL_MAP_CELLS`]) that keep every activation
    /// within what a browser's 4 GiB of wasm memory holds.
    pub fn validate(&self) -> crate::Result<()> {
        let p = self.polar;
        PolarGrid::with_offset(p.azimuths, p.range_bins, p.bin_size_m, p.azimuth0_rad)?;
        let c = self.cartesian;
        CartesianGrid::new(c.height, c.width, c.cell_size_m)?;
        if p.len() > MAX_MODEL_POLAR_CELLS {
            return Err(Error::param(
                "polar",
                format!("at most {MAX_MODEL_POLAR_CELLS} cells (azimuths x range_bins)"),
                format!("{} x {}", p.azimuths, p.range_bins),
            ));
        }
        if c.len() > MAX_MODEL_MAP_CELLS {
            return Err(Error::param(
                "cartesian",
                format!("at most {MAX_MODEL_MAP_CELLS} cells (height x width)"),
                format!("{} x {}", c.height, c.width),
            ));
        }
        let levels = self.encoder_channels.len();
        if levels == 0 || levels > 6 {
            return Err(Error::param("encoder_channels", "1 to 6 levels", levels));
        }
        if self.decoder_kernels.len() != levels
            || self.decoder_kernels.iter().any(|k| k % 2 == 0 || *k > 7)
        {
            return Err(Error::param(
                "decoder_kernels",
                format!("{levels} odd sizes up to 7"),
                format!("{:?}", self.decoder_kernels),
            ));
        }
        if self.decoder_channels.len() != levels || self.decoder_convs.len() != levels {
            return Err(Error::param(
                "decoder_channels / decoder_convs",
                format!("{levels} entries, one per encoder level"),
                format!("{} / {}", self.decoder_channels.len(), self.decoder_convs.len()),
            ));
        }
        if self.encoder_channels.iter().chain(&self.decoder_channels).any(|&c| c == 0 || c > 1024) {
            return Err(Error::param(
                "channels",
                "1 to 1024 per level",
                format!("{:?} / {:?}", self.encoder_channels, self.decoder_channels),
            ));
        }
        if self.decoder_convs.iter().any(|&c| c == 0 || c > 4) {
            return Err(Error::param(
                "decoder_convs",
                "1 to 4 per level",
                format!("{:?}", self.decoder_convs),
            ));
        }
        if self.kernel.is_multiple_of(2) || self.kernel > 7 {
            return Err(Error::param("kernel", "an odd size up to 7", self.kernel));
        }
        if !(self.gamma_floor.is_finite() && self.gamma_floor > 0.0) {
            return Err(Error::param("gamma_floor", "a positive number", self.gamma_floor));
        }
        // The widest activation of each level (its encoder's features on the polar grid, its
        // decoder's input, upsampled and skip channels, on the Cartesian one), so that no
        // configuration, however few its weights, asks for more memory than wasm32 holds.
        for l in 0..levels {
            let f = 1usize << l;
            let (polar, map) = (p.pooled(f)?.len(), c.downsampled(f)?.len());
            let upsampled = self.decoder_channels.get(l + 1).unwrap_or(&self.encoder_channels[l]);
            let widest = (self.encoder_channels[l] * polar)
                .max((self.decoder_channels[l] + upsampled + self.encoder_channels[l]) * map);
            if widest > MAX_MODEL_ACTIVATION {
                return Err(Error::param(
                    "channels x cells",
                    format!("at most {MAX_MODEL_ACTIVATION} values in one activation"),
                    format!("{widest} at level {l}"),
                ));
            }
        }
        PolarToCartesian::pyramid(self.polar, self.cartesian, levels)?;
        Ok(())
    }

    /// A variant by name (`fast`, `large`, `tiny`) or a config file (JSON, as `www/models/`
    /// holds them).
    pub fn load(name_or_path: &str) -> crate::Result<Self> {
        if let Ok(cfg) = Self::variant(name_or_path) {
            return Ok(cfg);
        }
        let path = std::path::Path::new(name_or_path);
        let cfg: Self = serde_json::from_slice(&crate::error::read_file(path)?)
            .map_err(|e| Error::data(format!("{}: {e}", path.display())))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The network's structure ([`plan::Plan`]), validated.
    pub fn plan(&self) -> crate::Result<plan::Plan> {
        plan::Plan::of(self)
    }

    /// Builds the model with freshly initialised weights.
    pub fn init(&self, device: &Device) -> crate::Result<Ism> {
        let plan = self.plan()?;
        // Azimuth is padded circularly by hand ([`circular_pad_azimuth`]); the zeros are the
        // layer's own padding.
        let layer = |c: &plan::Conv| {
            Conv2dConfig::new([c.c_in, c.c_out], [c.kernel, c.kernel])
                .with_padding(PaddingConfig2d::Explicit(
                    c.zero_rows,
                    c.zero_cols,
                    c.zero_rows,
                    c.zero_cols,
                ))
                .init(device)
        };
        let encoder = plan.encoder_convs().map(layer).collect();
        let decoder = plan.decoder_convs().map(layer).collect();
        let mut head = layer(&plan.head);
        // Start from the prior of a typical map rather than from noise: mu at the logit of the
        // occupied fraction of observed cells (~5 %), gamma at 0.5. Adam moves a bias by about
        // the learning rate per step, so without this the first thousands of steps only learn
        // these two numbers.
        head.bias = Some(burn::module::Param::from_tensor(Tensor::<1>::from_floats(
            [-3.0f32, -0.433],
            device,
        )));
        let samplers = PolarToCartesian::pyramid(self.polar, self.cartesian, plan.encoder.len())?
            .iter()
            .map(|s| Sampler::new(s, device))
            .collect();
        Ok(Ism { encoder, decoder, head, samplers, config: self.clone(), plan })
    }

    /// Multiply-accumulate FLOPs (2 per MAC) of one frame, counting convolutions and samplers.
    pub fn flops_per_frame(&self) -> crate::Result<u64> {
        Ok(self.plan()?.flops)
    }
}

/// The fixed polar-to-Cartesian bilinear sampler as a tensor op (a polar transformer unit).
#[derive(Debug, Clone)]
pub struct Sampler {
    /// Flat polar indices, four per Cartesian cell: `[4 * H * W]`.
    index: Tensor<1, Int>,
    /// Bilinear weights: `[1, H * W, 4]`.
    weight: Tensor<3>,
    /// The same indices and weights on the host, for the CPU kernel.
    host: std::sync::Arc<PolarToCartesian>,
    polar: PolarGrid,
    cartesian: CartesianGrid,
}

impl Sampler {
    /// Uploads a precomputed sampler to `device`.
    pub fn new(s: &PolarToCartesian, device: &Device) -> Self {
        let n = s.cartesian.len();
        let index = Tensor::<1, Int>::from_data(
            TensorData::new(s.index.iter().map(|&i| i as i64).collect::<Vec<_>>(), [4 * n]),
            device,
        );
        let weight = Tensor::<3>::from_data(TensorData::new(s.weight.clone(), [1, n, 4]), device);
        Self {
            index,
            weight,
            host: std::sync::Arc::new(s.clone()),
            polar: s.polar,
            cartesian: s.cartesian,
        }
    }

    /// Resamples polar features onto the Cartesian grid, differentiably.
    ///
    /// Without gradients on a CPU device the gather runs as a plain loop over the host copy of
    /// the table ([`Sampler::forward_host`], 4-5x faster than burn's `select` + `mul` + `sum`,
    /// the same sums in the same order); otherwise as tensor ops, which autodiff and WebGPU
    /// need.
    ///
    /// # Shapes
    /// - `x`: `[batch, channels, azimuths, range_bins]`
    /// - returns `[batch, channels, height, width]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let device = x.device();
        if !device.is_autodiff()
            && crate::device::host_readable(&device)
            && let Some(y) = self.forward_host(&x)
        {
            return y;
        }
        self.forward_tensor(x)
    }

    /// [`Sampler::forward`] as burn tensor ops.
    pub fn forward_tensor(&self, x: Tensor<4>) -> Tensor<4> {
        let [b, c, a, r] = x.dims();
        debug_assert_eq!((a, r), (self.polar.azimuths, self.polar.range_bins));
        let n = self.cartesian.len();
        // 2D gathers take burn's bulk path; N-D ones index element by element.
        let flat: Tensor<2> = x.reshape([b * c, a * r]);
        let picked: Tensor<3> = flat.select(1, self.index.clone()).reshape([b * c, n, 4]);
        let mixed = picked.mul(self.weight.clone()).sum_dim(2); // [b * c, n, 1]
        mixed.reshape([b, c, self.cartesian.height, self.cartesian.width])
    }

    /// [`Sampler::forward`] as a loop on the host: reads `x` synchronously, so CPU devices
    /// only. `None` when the tensor does not hold f32.
    pub fn forward_host(&self, x: &Tensor<4>) -> Option<Tensor<4>> {
        let [b, c, a, r] = x.dims();
        debug_assert_eq!((a, r), (self.polar.azimuths, self.polar.range_bins));
        let data = x.clone().into_data();
        let src = data.as_slice::<f32>().ok()?;
        let n = self.cartesian.len();
        let mut out = vec![0f32; b * c * n];
        let host = &self.host;
        let plane = |(src, out): (&[f32], &mut [f32])| {
            for (c, o) in out.iter_mut().enumerate() {
                *o = host.gather(src, c);
            }
        };
        #[cfg(not(target_arch = "wasm32"))]
        {
            use rayon::prelude::*;
            src.par_chunks_exact(a * r).zip(out.par_chunks_exact_mut(n)).for_each(plane);
        }
        #[cfg(target_arch = "wasm32")]
        src.chunks_exact(a * r).zip(out.chunks_exact_mut(n)).for_each(plane);
        Some(Tensor::from_data(
            TensorData::new(out, [b, c, self.cartesian.height, self.cartesian.width]),
            &x.device(),
        ))
    }
}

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

/// The model's outputs.
#[derive(Debug, Clone)]
pub struct IsmOutput {
    /// Logit mean `mu`: `[batch, 1, height, width]`.
    pub mu: Tensor<4>,
    /// Logit standard deviation `gamma > 0`: `[batch, 1, height, width]`.
    pub gamma: Tensor<4>,
}

impl IsmOutput {
    /// The occupancy probability through the probit head, eq. (analytic_approx).
    pub fn probability(&self) -> Tensor<4> {
        crate::probit::analytic_tensor(self.mu.clone(), self.gamma.clone())
    }

    /// The batch's maps on the host, one per scan, on the model's Cartesian `grid`.
    pub fn to_maps(&self, grid: CartesianGrid) -> crate::Result<Vec<IsmMap>> {
        let host = |t: Tensor<4>| {
            t.into_data()
                .try_into_vec::<f32>()
                .map_err(|e| Error::Device(format!("reading the model's output: {e:?}")))
        };
        let (mu, gamma, p) =
            (host(self.mu.clone())?, host(self.gamma.clone())?, host(self.probability())?);
        let n = grid.len();
        if n == 0 || mu.len() % n != 0 {
            return Err(Error::Unsupported(format!(
                "the model's output ({} values) is not a batch of {} x {} maps",
                mu.len(),
                grid.height,
                grid.width
            )));
        }
        (0..mu.len() / n)
            .map(|k| {
                let part = |v: &[f32]| v[k * n..(k + 1) * n].to_vec();
                IsmMap::new(grid, part(&mu), part(&gamma), part(&p))
            })
            .collect()
    }
}

/// One scan's inverse-sensor-model map on the host: the logit's mean `mu` and standard
/// deviation `gamma` and the probit head's `p`, each one value per cell of `grid` (row-major,
/// row 0 ahead of the sensor). The sizes are checked once, here; past construction they
/// cannot disagree.
#[derive(Debug, Clone, PartialEq)]
pub struct IsmMap {
    grid: CartesianGrid,
    mu: Vec<f32>,
    gamma: Vec<f32>,
    p: Vec<f32>,
}

impl IsmMap {
    /// A map from its three planes, refusing wrong lengths, non-finite values, `gamma <= 0`
    /// and `p` outside `[0, 1]`.
    pub fn new(
        grid: CartesianGrid,
        mu: Vec<f32>,
        gamma: Vec<f32>,
        p: Vec<f32>,
    ) -> crate::Result<Self> {
        let shape = format!("{} x {} cells", grid.height, grid.width);
        for (name, v) in [("mu", &mu), ("gamma", &gamma), ("p", &p)] {
            crate::error::ensure_len(name, v.len(), grid.len(), &shape)?;
            crate::error::ensure_finite(name, v)?;
        }
        if let Some(k) = gamma.iter().position(|&g| g <= 0.0) {
            return Err(Error::data(format!("gamma[{k}] is {}, expected > 0", gamma[k])));
        }
        if let Some(k) = p.iter().position(|&v| !(0.0..=1.0).contains(&v)) {
            return Err(Error::data(format!("p[{k}] is {}, expected a value in [0, 1]", p[k])));
        }
        Ok(Self { grid, mu, gamma, p })
    }

    /// A map of probabilities alone (a classical detector's or the lidar's), `mu` their logit
    /// and `gamma` at the floor: certain wherever it speaks.
    pub fn from_probability(grid: CartesianGrid, p: Vec<f32>) -> crate::Result<Self> {
        let mu = p.iter().map(|&v| crate::probit::logit(v.clamp(1e-6, 1.0 - 1e-6))).collect();
        let gamma = vec![1e-3; p.len()];
        Self::new(grid, mu, gamma, p)
    }

    /// The grid.
    pub fn grid(&self) -> &CartesianGrid {
        &self.grid
    }

    /// `mu`, per cell.
    pub fn mu(&self) -> &[f32] {
        &self.mu
    }

    /// `gamma`, per cell.
    pub fn gamma(&self) -> &[f32] {
        &self.gamma
    }

    /// `p`, per cell.
    pub fn p(&self) -> &[f32] {
        &self.p
    }
}

/// Applies `layer` (stride 1, whose own padding is `(pad_h, pad_w)` zeros) choosing the
/// kernel by what is being computed, with identical results (tested):
/// - 1x1 layers are a matrix product over channels, always: burn-flex's direct convolution
///   takes ~30x longer than the product in the backward pass (`cargo bench --bench
///   conv_grad`);
/// - larger kernels use burn's convolution for inference (fastest forward) and, when the
///   weights track gradients (training), im2col + matrix product, whose backward pass is
///   2-3x faster on the CPU than the direct convolution's.
///
/// # Shapes
/// - `x`: `[batch, c_in, h, w]` -> `[batch, c_out, h + 2 pad_h - k + 1, w + 2 pad_w - k + 1]`
pub fn conv(layer: &Conv2d, x: Tensor<4>, pad_h: usize, pad_w: usize) -> Tensor<4> {
    let weight = layer.weight.val();
    let [o, c, kh, kw] = weight.dims();
    if kh * kw > 1 && !weight.is_require_grad() {
        return layer.forward(x);
    }
    let x = if pad_h + pad_w > 0 {
        x.pad((pad_w, pad_w, pad_h, pad_h), burn::tensor::ops::PadMode::Constant(0.0))
    } else {
        x
    };
    let [b, _, h, w] = x.dims();
    let (oh, ow) = (h + 1 - kh, w + 1 - kw);
    let cols: Tensor<3> = if kh * kw == 1 {
        x.reshape([b, c, h * w])
    } else {
        let mut shifts = Vec::with_capacity(kh * kw);
        for i in 0..kh {
            for j in 0..kw {
                shifts.push(x.clone().narrow(2, i, oh).narrow(3, j, ow));
            }
        }
        // [b, c, kh * kw, oh, ow]: the (c, i, j) order of the weight's flattening.
        Tensor::stack::<5>(shifts, 2).reshape([b, c * kh * kw, oh * ow])
    };
    let mut y = weight.reshape([1, o, c * kh * kw]).matmul(cols);
    if let Some(bias) = &layer.bias {
        y = y.add(bias.val().reshape([1, o, 1]));
    }
    y.reshape([b, o, oh, ow])
}

/// Pads the azimuth axis (dim 2) circularly by `p` rows on each side.
///
/// # Shapes
/// - `x`: `[batch, channels, azimuths, range_bins]` -> `[batch, channels, azimuths + 2p, range_bins]`
pub fn circular_pad_azimuth(x: Tensor<4>, p: usize) -> Tensor<4> {
    if p == 0 {
        return x;
    }
    let a = x.dims()[2];
    let top = x.clone().narrow(2, a - p, p);
    let bottom = x.clone().narrow(2, 0, p);
    Tensor::cat(vec![top, x, bottom], 2)
}

fn pool2(x: Tensor<4>) -> Tensor<4> {
    let device = x.device();
    if !device.is_autodiff()
        && crate::device::host_readable(&device)
        && let Some(y) = pool2_host(&x)
    {
        return y;
    }
    max_pool2d(
        x,
        MaxPoolOptions {
            kernel_size: [2, 2],
            stride: [2, 2],
            padding: [(0, 0), (0, 0)],
            dilation: [1, 1],
            ceil_mode: false,
        },
    )
}

/// [`pool2`] as a loop on the host (CPU devices; burn-flex's pooling also computes indices and
/// took 8% of an inference). Odd trailing rows and columns are dropped, as `ceil_mode: false`.
/// `None` when the tensor does not hold f32.
fn pool2_host(x: &Tensor<4>) -> Option<Tensor<4>> {
    let [b, c, h, w] = x.dims();
    let data = x.clone().into_data();
    let out = cpu::pool2(data.as_slice::<f32>().ok()?, h, w);
    Some(Tensor::from_data(TensorData::new(out, [b, c, h / 2, w / 2]), &x.device()))
}

/// Nearest-neighbour upsampling by 2 in both spatial axes.
///
/// # Shapes
/// - `x`: `[batch, channels, h, w]` -> `[batch, channels, 2h, 2w]`
pub fn upsample2(x: Tensor<4>) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    let mut options = InterpolateOptions::new(InterpolateMode::Nearest);
    options.align_corners = false;
    options.output_size = Some([2 * h, 2 * w]);
    interpolate(x, options)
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

    /// Serialises the weights (burnpack bytes).
    pub fn to_bytes(self) -> crate::Result<Vec<u8>> {
        let bytes = self
            .into_record()
            .into_bytes()
            .map_err(|e| Error::io_other("the weights record", e))?;
        Ok(bytes.to_vec())
    }

    /// Loads weights saved by [`Ism::to_bytes`] into a model of `config`, rejecting weights of
    /// another architecture or truncated files with an error that says so.
    /// [`Ism::from_bytes`] after checking the weights against the SHA-256 digest (hex) their
    /// index gives: one flipped byte in a tensor would otherwise load and move p silently.
    pub fn from_verified_bytes(
        config: &IsmConfig,
        bytes: &[u8],
        sha256: &str,
        device: &Device,
    ) -> crate::Result<Self> {
        check_weights_digest(bytes, sha256)?;
        Self::from_bytes(config, bytes, device)
    }

    /// Loads weights (a burnpack record) into the architecture of `config`, refusing weights
    /// that hold a NaN or an infinity (they would load and make every output NaN; inference
    /// would then blame the scan). The check reads the parameters back, which only a CPU
    /// device can do synchronously (WebGPU in wasm cannot), so for other devices the weights
    /// are loaded on the CPU first to be checked.
    pub fn from_bytes(config: &IsmConfig, bytes: &[u8], device: &Device) -> crate::Result<Self> {
        if bytes.is_empty() {
            return Err(Error::data("empty weights file"));
        }
        let cpu = crate::device::cpu();
        let on_cpu = crate::device::host_readable(device);
        let checked = Self::load_record(config, bytes, if on_cpu { device } else { &cpu })?;
        if let Some(what) = checked.first_non_finite_parameter() {
            return Err(Error::data(format!(
                "the weights ({} bytes) are not finite: {what} (a corrupt or diverged file)",
                bytes.len()
            )));
        }
        if on_cpu { Ok(checked) } else { Self::load_record(config, bytes, device) }
    }

    /// The burnpack record in `bytes` loaded into a model of `config` on `device`.
    fn load_record(config: &IsmConfig, bytes: &[u8], device: &Device) -> crate::Result<Self> {
        let model = config.init(device)?;
        let record = burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(
            bytes.to_vec(),
        ))
        .map_err(|e| {
            Error::data(format!(
                "weights are not a readable burnpack record ({} bytes): {e}",
                bytes.len()
            ))
        })?;
        model.try_load_record(record).map_err(|e| {
            Error::Unsupported(format!(
                "weights do not fit the {} architecture {:?}/{:?}: {e}",
                config.name, config.encoder_channels, config.decoder_channels
            ))
        })
    }

    /// The first parameter holding a NaN or an infinity, named with its layer and count.
    fn first_non_finite_parameter(&self) -> Option<String> {
        let layers = self
            .encoder
            .iter()
            .enumerate()
            .map(|(i, c)| (format!("encoder layer {i}"), c))
            .chain(self.decoder.iter().enumerate().map(|(i, c)| (format!("decoder layer {i}"), c)))
            .chain(std::iter::once(("head".to_string(), &self.head)));
        for (layer, conv) in layers {
            let weight = conv.weight.val().into_data().try_into_vec::<f32>().ok()?;
            let bias = match &conv.bias {
                Some(b) => b.val().into_data().try_into_vec::<f32>().ok()?,
                None => Vec::new(),
            };
            for (part, values) in [("weight", weight), ("bias", bias)] {
                let bad = values.iter().filter(|v| !v.is_finite()).count();
                if let Some(first) = values.iter().find(|v| !v.is_finite()) {
                    return Some(format!(
                        "the {layer} {part} holds {bad} of {} values that are not finite (first: {first})",
                        values.len()
                    ));
                }
            }
        }
        None
    }
}

/// The SHA-256 digest of a weights file, lower-case hex (what `index.json` records as `sha256`).
pub fn weights_sha256(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Checks weights against the digest their index records.
pub fn check_weights_digest(bytes: &[u8], sha256: &str) -> crate::Result<()> {
    if sha256.len() != 64 || !sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(Error::param("sha256", "64 hexadecimal digits", format!("{sha256:?}")));
    }
    let got = weights_sha256(bytes);
    if got != sha256.to_ascii_lowercase() {
        return Err(Error::data(format!(
            "the weights ({} bytes) have sha256 {got}, expected {} (a corrupt, truncated or different file)",
            bytes.len(),
            sha256.to_ascii_lowercase()
        )));
    }
    Ok(())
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
    use super::*;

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
        let want = max_pool2d(
            x.clone(),
            MaxPoolOptions {
                kernel_size: [2, 2],
                stride: [2, 2],
                padding: [(0, 0), (0, 0)],
                dilation: [1, 1],
                ceil_mode: false,
            },
        );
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
