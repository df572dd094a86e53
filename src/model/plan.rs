//! The network's structure written once: levels, channels, kernels, paddings, pooling and
//! skips, built from an [`IsmConfig`]. Everything that needs the structure walks this plan
//! instead of re-deriving it: the initialisation ([`IsmConfig::init`]), the FLOP count, the
//! tensor path ([`Ism::forward_tensor`](super::Ism::forward_tensor)), the CPU loops
//! (`model::cpu`) and the ONNX twin (`scripts/onnx_twin.py` reads it as JSON from
//! `radar-ism-lab plan`).

use super::IsmConfig;
use crate::geometry::{CartesianGrid, PolarGrid, PolarToCartesian};

/// The network reads `(input - INPUT_OFFSET) * INPUT_SCALE`: scans sit mostly in `[0.1, 0.5]`,
/// so this centres them roughly.
pub const INPUT_OFFSET: f32 = 0.25;
/// See [`INPUT_OFFSET`].
pub const INPUT_SCALE: f32 = 4.0;

/// One convolution (stride 1, output the size of its input: every padding is `kernel / 2`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Conv {
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
    /// Square kernel size (odd).
    pub kernel: usize,
    /// Rows padded by wrapping around on each side (the polar encoder's azimuth axis: the scan
    /// wraps at 360 degrees, zero padding would draw a seam).
    pub circular_rows: usize,
    /// Rows zero-padded on each side.
    pub zero_rows: usize,
    /// Columns zero-padded on each side.
    pub zero_cols: usize,
    /// Whether a ReLU follows.
    pub relu: bool,
    /// Output `[rows, columns]`.
    pub out: [usize; 2],
}

impl Conv {
    /// A polar convolution: azimuth padded circularly, range with zeros.
    fn polar(c_in: usize, c_out: usize, kernel: usize, grid: &PolarGrid) -> Self {
        let pad = kernel / 2;
        Self {
            c_in,
            c_out,
            kernel,
            circular_rows: pad,
            zero_rows: 0,
            zero_cols: pad,
            relu: true,
            out: [grid.azimuths, grid.range_bins],
        }
    }

    /// A Cartesian convolution, zero padded.
    fn cartesian(
        c_in: usize,
        c_out: usize,
        kernel: usize,
        grid: &CartesianGrid,
        relu: bool,
    ) -> Self {
        let pad = kernel / 2;
        Self {
            c_in,
            c_out,
            kernel,
            circular_rows: 0,
            zero_rows: pad,
            zero_cols: pad,
            relu,
            out: [grid.height, grid.width],
        }
    }

    /// Multiply-accumulates of one frame.
    pub fn macs(&self) -> u64 {
        (self.out[0] * self.out[1] * self.kernel * self.kernel * self.c_in * self.c_out) as u64
    }
}

/// One level of the polar encoder.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EncoderLevel {
    /// Whether the level starts with a 2x2 max pool of the level above.
    pub pooled: bool,
    /// The polar grid of this level.
    pub polar: PolarGrid,
    /// Its convolutions, in order.
    pub convs: Vec<Conv>,
    /// The Cartesian grid its polar transformer unit (the skip) samples onto.
    pub skip: CartesianGrid,
    /// Channels the skip carries.
    pub skip_channels: usize,
}

/// One level of the Cartesian decoder.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DecoderLevel {
    /// The encoder level whose skip it reads.
    pub level: usize,
    /// Channels of the coarser decoder level, upsampled by 2 (nearest) and concatenated before
    /// the skip; 0 at the coarsest level.
    pub upsampled_channels: usize,
    /// Channels of the skip.
    pub skip_channels: usize,
    /// The level's Cartesian grid.
    pub grid: CartesianGrid,
    /// Its convolutions, in order.
    pub convs: Vec<Conv>,
}

/// The whole network.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Plan {
    /// The variant's name.
    pub name: String,
    /// The network reads `(x - input_offset) * input_scale`.
    pub input_offset: f32,
    /// See `input_offset`.
    pub input_scale: f32,
    /// Polar encoder levels, finest first.
    pub encoder: Vec<EncoderLevel>,
    /// Cartesian decoder levels, coarsest first (the order they run in).
    pub decoder: Vec<DecoderLevel>,
    /// The 1x1 head: channel 0 is `mu`, channel 1 the pre-softplus `gamma`.
    pub head: Conv,
    /// `gamma = softplus(head[1]) + gamma_floor`.
    pub gamma_floor: f64,
    /// Multiply-accumulate FLOPs (2 per MAC) of one frame, convolutions and samplers.
    pub flops: u64,
}

impl Plan {
    /// The plan of `config` (validated).
    pub fn of(config: &IsmConfig) -> crate::Result<Self> {
        config.validate()?;
        let levels = config.encoder_channels.len();
        let pyramid = PolarToCartesian::pyramid(config.polar, config.cartesian, levels)?;
        let mut encoder = Vec::with_capacity(levels);
        let mut c_in = 1;
        for (l, (&c, s)) in config.encoder_channels.iter().zip(&pyramid).enumerate() {
            encoder.push(EncoderLevel {
                pooled: l > 0,
                polar: s.polar,
                convs: vec![
                    Conv::polar(c_in, c, config.kernel, &s.polar),
                    Conv::polar(c, c, config.kernel, &s.polar),
                ],
                skip: s.cartesian,
                skip_channels: c,
            });
            c_in = c;
        }
        let mut decoder = Vec::with_capacity(levels);
        for l in (0..levels).rev() {
            let upsampled_channels =
                if l + 1 < levels { config.decoder_channels[l + 1] } else { 0 };
            let grid = pyramid[l].cartesian;
            let out = config.decoder_channels[l];
            let mut c_in = upsampled_channels + config.encoder_channels[l];
            let mut convs = Vec::with_capacity(config.decoder_convs[l]);
            for _ in 0..config.decoder_convs[l] {
                convs.push(Conv::cartesian(c_in, out, config.decoder_kernels[l], &grid, true));
                c_in = out;
            }
            decoder.push(DecoderLevel {
                level: l,
                upsampled_channels,
                skip_channels: config.encoder_channels[l],
                grid,
                convs,
            });
        }
        let head = Conv::cartesian(config.decoder_channels[0], 2, 1, &config.cartesian, false);
        let mut plan = Self {
            name: config.name.clone(),
            input_offset: INPUT_OFFSET,
            input_scale: INPUT_SCALE,
            encoder,
            decoder,
            head,
            gamma_floor: config.gamma_floor,
            flops: 0,
        };
        plan.flops = plan.count_flops();
        Ok(plan)
    }

    /// Every convolution in the order the weights are stored: the encoder's, the decoder's
    /// (coarsest level first), the head.
    pub fn convs(&self) -> impl Iterator<Item = &Conv> {
        self.encoder_convs().chain(self.decoder_convs()).chain(std::iter::once(&self.head))
    }

    /// The encoder's convolutions, in order.
    pub fn encoder_convs(&self) -> impl Iterator<Item = &Conv> {
        self.encoder.iter().flat_map(|l| &l.convs)
    }

    /// The decoder's convolutions, in order.
    pub fn decoder_convs(&self) -> impl Iterator<Item = &Conv> {
        self.decoder.iter().flat_map(|l| &l.convs)
    }

    /// 2 FLOPs per multiply-accumulate; a bilinear sample is 4 of them per channel.
    fn count_flops(&self) -> u64 {
        let convs: u64 = self.convs().map(|c| 2 * c.macs()).sum();
        let samplers: u64 =
            self.encoder.iter().map(|l| 8 * (l.skip.len() * l.skip_channels) as u64).sum();
        convs + samplers
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_follows_the_config() {
        let cfg = IsmConfig::fast();
        let plan = Plan::of(&cfg).unwrap();
        assert_eq!(plan.encoder.len(), 4);
        assert_eq!(plan.encoder_convs().count(), 8);
        assert_eq!(plan.decoder_convs().count(), cfg.decoder_convs.iter().sum::<usize>());
        // The coarsest decoder level runs first and has nothing to upsample.
        assert_eq!(plan.decoder[0].level, 3);
        assert_eq!(plan.decoder[0].upsampled_channels, 0);
        assert_eq!(plan.decoder[3].upsampled_channels, cfg.decoder_channels[1]);
        // Channels chain from layer to layer, and every output keeps its input's size.
        let mut c = 1;
        for conv in plan.encoder_convs() {
            assert_eq!(conv.c_in, c);
            assert_eq!(conv.circular_rows + conv.zero_rows, conv.kernel / 2);
            c = conv.c_out;
        }
        for level in &plan.decoder {
            assert_eq!(level.convs[0].c_in, level.upsampled_channels + level.skip_channels);
            assert_eq!(level.convs[0].out, [level.grid.height, level.grid.width]);
        }
        assert_eq!((plan.head.c_in, plan.head.c_out, plan.head.relu), (8, 2, false));
        assert!(plan.flops > 500_000_000 && plan.flops < 2_000_000_000, "{}", plan.flops);
    }

    #[test]
    fn a_config_that_does_not_validate_has_no_plan() {
        let cfg = IsmConfig { kernel: 4, ..IsmConfig::fast() };
        assert!(Plan::of(&cfg).unwrap_err().to_string().contains("kernel"));
    }
}
