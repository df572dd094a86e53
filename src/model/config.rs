//! The network's definition as configuration: [`IsmConfig`] (its shipped variants, the limits it
//! is checked against, the [`plan`](super::plan) it compiles to) and [`InputMode`], and
//! building an [`Ism`] from it.

use super::{Ism, MAX_MODEL_ACTIVATION, MAX_MODEL_MAP_CELLS, MAX_MODEL_POLAR_CELLS, Sampler, plan};
use crate::error::Error;
use crate::geometry::{CartesianGrid, PolarGrid, PolarToCartesian};
use burn::config::Config;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2dConfig;
use burn::tensor::{Device, Tensor};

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

/// The representation of a scan the network reads (see [`input`](super::input)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InputMode {
    /// The 8-bit value / 255, as the sensor wrote it: tied to one sensor's gain and compression.
    Raw,
    /// The power above the local noise floor in units of the noise spread
    /// ([`input::normalise`](super::input::normalise)): the same for any gain, floor or compression.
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
