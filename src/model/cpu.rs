//! The deep ISM's forward pass as plain loops over `f32` buffers, for inference on CPU devices
//! (native and wasm). It computes what [`Ism::forward_tensor`](super::Ism::forward_tensor)
//! computes (tested equal), without burn's per-op allocations, copies and index bookkeeping,
//! and with a convolution kernel shaped for this network's few channels:
//!
//! - a block of 4 output channels times a strip of 8 (16 with AVX2) output columns is held in
//!   registers while the input channels and kernel taps stream past, so each input load feeds
//!   4 multiply-adds and no output is stored before it is final;
//! - padding is done once per layer into a scratch buffer (circular in azimuth, zeros in range
//!   for the polar encoder; zeros for the Cartesian decoder), so the kernel has no edge cases;
//!   the decoder's concatenation of the upsampled coarser level with the skip happens while
//!   filling that buffer;
//! - bias and ReLU are applied when a strip is written.
//!
//! Natively the kernel is compiled twice, for baseline x86-64 and for AVX2 + FMA (picked at run
//! time), and layers are split over threads by output-channel block and row band. In wasm it
//! runs on one thread (the demo and the Node CLI run several workers instead) and uses SIMD128
//! when the build enables it.
//!
//! Training, autodiff and WebGPU keep the tensor path: it is the one with gradients.

use crate::geometry::PolarToCartesian;
use burn::nn::conv::Conv2d;

/// Output channels computed together (the weights broadcast per input load).
const OB: usize = 4;

/// A stack of zero-initialised padded planes: `channels x rows x stride`.
struct Padded {
    data: Vec<f32>,
    channels: usize,
    rows: usize,
    stride: usize,
}

impl Padded {
    fn zeros(channels: usize, rows: usize, stride: usize) -> Self {
        Self { data: vec![0.0; channels * rows * stride], channels, rows, stride }
    }

    fn plane_len(&self) -> usize {
        self.rows * self.stride
    }

    /// Copies `src` (`channels x h x w`) into channels `c0..`, offset by `pad` rows and columns;
    /// with `circular_rows` the `pad` rows above and below wrap around (the azimuth axis).
    fn fill(&mut self, c0: usize, src: &[f32], h: usize, w: usize, pad: usize, circular_rows: bool) {
        let plane = self.plane_len();
        let stride = self.stride;
        for (c, s) in src.chunks_exact(h * w).enumerate() {
            let dst = &mut self.data[(c0 + c) * plane..(c0 + c + 1) * plane];
            for y in 0..h {
                dst[(y + pad) * stride + pad..][..w].copy_from_slice(&s[y * w..(y + 1) * w]);
            }
            if circular_rows {
                for p in 0..pad {
                    let (above, below) = (h - pad + p, p);
                    dst[p * stride + pad..][..w].copy_from_slice(&s[above * w..(above + 1) * w]);
                    dst[(h + pad + p) * stride + pad..][..w].copy_from_slice(&s[below * w..(below + 1) * w]);
                }
            }
        }
    }

    /// Copies `src` (`channels x h x w`) upsampled 2x (nearest) into channels `c0..`, offset
    /// by `pad`.
    fn fill_upsampled(&mut self, c0: usize, src: &[f32], h: usize, w: usize, pad: usize) {
        let plane = self.plane_len();
        let stride = self.stride;
        for (c, s) in src.chunks_exact(h * w).enumerate() {
            let dst = &mut self.data[(c0 + c) * plane..(c0 + c + 1) * plane];
            for y in 0..2 * h {
                let row = &mut dst[(y + pad) * stride + pad..][..2 * w];
                for (pair, &v) in row.chunks_exact_mut(2).zip(&s[(y / 2) * w..(y / 2 + 1) * w]) {
                    pair[0] = v;
                    pair[1] = v;
                }
            }
        }
    }
}

/// One convolution layer's weights, laid out for the kernel: per block of [`OB`] output
/// channels, `[c_in][k][k][OB]` (missing channels of the last block are zeros).
pub(super) struct Layer {
    weights: Vec<f32>,
    bias: Vec<f32>,
    c_in: usize,
    c_out: usize,
    k: usize,
}

impl Layer {
    pub(super) fn new(conv: &Conv2d) -> Option<Self> {
        let w = conv.weight.val();
        let [c_out, c_in, k, k2] = w.dims();
        if k != k2 {
            return None;
        }
        let data = w.into_data();
        let src = data.as_slice::<f32>().ok()?;
        let blocks = c_out.div_ceil(OB);
        let mut weights = vec![0f32; blocks * c_in * k * k * OB];
        for o in 0..c_out {
            let (b, lane) = (o / OB, o % OB);
            for c in 0..c_in {
                for t in 0..k * k {
                    weights[((b * c_in + c) * k * k + t) * OB + lane] = src[(o * c_in + c) * k * k + t];
                }
            }
        }
        let bias = match &conv.bias {
            Some(b) => b.val().into_data().as_slice::<f32>().ok()?.to_vec(),
            None => vec![0.0; c_out],
        };
        Some(Self { weights, bias, c_in, c_out, k })
    }

    /// Output columns computed together by the kernel picked for this machine.
    fn strip_width() -> usize {
        #[cfg(target_arch = "x86_64")]
        if has_avx2_fma() {
            return 16;
        }
        8
    }

    /// The scratch buffer this layer reads for an `h x w` output: `k - 1` rows and columns of
    /// padding, rows wide enough for whole strips.
    fn padded_input(&self, h: usize, w: usize) -> Padded {
        let s = Self::strip_width();
        Padded::zeros(self.c_in, h + self.k - 1, w.div_ceil(s) * s + self.k - 1)
    }

    /// `out[o][y][x] = act(bias[o] + sum w[o][c][i][j] src[c][y + i][x + j])` for an `h x w`
    /// output (`c_out x h x w`), with ReLU when `relu`.
    fn forward(&self, src: &Padded, h: usize, w: usize, relu: bool) -> Vec<f32> {
        debug_assert_eq!(src.channels, self.c_in);
        debug_assert!(src.rows >= h + self.k - 1);
        let mut out = vec![0f32; self.c_out * h * w];
        // Tasks: (block, first row, the block's planes restricted to a band of rows).
        let band = band_rows(h, self.c_out.div_ceil(OB));
        let mut tasks: Vec<(usize, usize, Vec<&mut [f32]>)> = Vec::new();
        for (b, block) in out.chunks_mut(OB * h * w).enumerate() {
            let mut planes: Vec<_> = block.chunks_mut(h * w).map(|p| p.chunks_mut(band * w)).collect();
            for y0 in (0..h).step_by(band) {
                tasks.push((b, y0, planes.iter_mut().map(|p| p.next().expect("band")).collect()));
            }
        }
        let run = |(b, y0, mut planes): (usize, usize, Vec<&mut [f32]>)| self.block_rows(src, b, y0, w, relu, &mut planes);
        #[cfg(not(target_arch = "wasm32"))]
        {
            use rayon::prelude::*;
            tasks.into_par_iter().for_each(run);
        }
        #[cfg(target_arch = "wasm32")]
        tasks.into_iter().for_each(run);
        out
    }

    /// Rows `y0..` of output block `b`, written into `planes` (one slice per output channel).
    fn block_rows(&self, src: &Padded, b: usize, y0: usize, w: usize, relu: bool, planes: &mut [&mut [f32]]) {
        let rows = planes[0].len() / w;
        let wb = &self.weights[b * self.c_in * self.k * self.k * OB..][..self.c_in * self.k * self.k * OB];
        let bias: [f32; OB] = std::array::from_fn(|o| self.bias.get(b * OB + o).copied().unwrap_or(0.0));
        let geometry = Geometry { plane: src.plane_len(), stride: src.stride, c_in: self.c_in, k: self.k };
        #[cfg(target_arch = "x86_64")]
        if has_avx2_fma() {
            // SAFETY: the CPU has AVX2 and FMA (checked at run time just above).
            unsafe { rows_avx2(&src.data, geometry, wb, bias, y0, rows, w, relu, planes) };
            return;
        }
        rows_generic::<8, false>(&src.data, geometry, wb, bias, y0, rows, w, relu, planes);
    }
}

/// Rows per task: enough tasks to keep two threads busy (natively), few enough to amortise.
fn band_rows(h: usize, blocks: usize) -> usize {
    let wanted_tasks = 8usize.div_ceil(blocks).max(1);
    h.div_ceil(wanted_tasks).max(1)
}

#[cfg(target_arch = "x86_64")]
fn has_avx2_fma() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

#[derive(Clone, Copy)]
struct Geometry {
    plane: usize,
    stride: usize,
    c_in: usize,
    k: usize,
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn rows_avx2(src: &[f32], g: Geometry, wb: &[f32], bias: [f32; OB], y0: usize, rows: usize, w: usize, relu: bool, planes: &mut [&mut [f32]]) {
    rows_generic::<16, true>(src, g, wb, bias, y0, rows, w, relu, planes)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn rows_generic<const XS: usize, const FMA: bool>(src: &[f32], g: Geometry, wb: &[f32], bias: [f32; OB], y0: usize, rows: usize, w: usize, relu: bool, planes: &mut [&mut [f32]]) {
    for r in 0..rows {
        let y = y0 + r;
        for x0 in (0..w).step_by(XS) {
            let acc = strip::<XS, FMA>(src, g, wb, y, x0);
            let n = XS.min(w - x0);
            for (o, plane) in planes.iter_mut().enumerate() {
                let dst = &mut plane[r * w + x0..][..n];
                for (d, &a) in dst.iter_mut().zip(&acc[o]) {
                    let v = a + bias[o];
                    *d = if relu { v.max(0.0) } else { v };
                }
            }
        }
    }
}

/// The [`OB`] x `XS` accumulators of output row `y`, columns `x0..x0 + XS`.
#[inline(always)]
fn strip<const XS: usize, const FMA: bool>(src: &[f32], g: Geometry, wb: &[f32], y: usize, x0: usize) -> [[f32; XS]; OB] {
    let mut acc = [[0f32; XS]; OB];
    let taps = g.k * g.k;
    for c in 0..g.c_in {
        let base = c * g.plane + y * g.stride + x0;
        let wc = &wb[c * taps * OB..][..taps * OB];
        for i in 0..g.k {
            let row = &src[base + i * g.stride..][..XS + g.k - 1];
            for j in 0..g.k {
                let input: &[f32; XS] = row[j..j + XS].try_into().expect("strip");
                let wt: &[f32; OB] = wc[(i * g.k + j) * OB..][..OB].try_into().expect("weights");
                for o in 0..OB {
                    for l in 0..XS {
                        acc[o][l] = if FMA { input[l].mul_add(wt[o], acc[o][l]) } else { acc[o][l] + input[l] * wt[o] };
                    }
                }
            }
        }
    }
    acc
}

/// 2x2 max pooling of `src` (`channels x h x w`), dropping an odd last row or column.
fn pool2(src: &[f32], h: usize, w: usize) -> Vec<f32> {
    let (oh, ow) = (h / 2, w / 2);
    let mut out = Vec::with_capacity(src.len() / (h * w) * oh * ow);
    for plane in src.chunks_exact(h * w) {
        for i in 0..oh {
            let (top, bottom) = (&plane[2 * i * w..][..w], &plane[(2 * i + 1) * w..][..w]);
            out.extend((0..ow).map(|j| top[2 * j].max(top[2 * j + 1]).max(bottom[2 * j].max(bottom[2 * j + 1]))));
        }
    }
    out
}

/// The polar transformer unit on `src` (`channels x azimuths x range_bins`).
fn resample(s: &PolarToCartesian, src: &[f32]) -> Vec<f32> {
    let n = s.cartesian.len();
    let channels = src.len() / s.polar.len();
    let mut out = vec![0f32; channels * n];
    for (plane, dst) in src.chunks_exact(s.polar.len()).zip(out.chunks_exact_mut(n)) {
        for ((o, i), wt) in dst.iter_mut().zip(s.index.chunks_exact(4)).zip(s.weight.chunks_exact(4)) {
            *o = plane[i[0] as usize] * wt[0] + plane[i[1] as usize] * wt[1] + plane[i[2] as usize] * wt[2] + plane[i[3] as usize] * wt[3];
        }
    }
    out
}

/// The network's weights, laid out for the CPU kernels.
pub(super) struct CpuIsm {
    pub(super) encoder: Vec<Layer>,
    pub(super) decoder: Vec<Layer>,
    pub(super) head: Layer,
}

/// One scan's `mu` and `gamma` planes (`height x width` each).
pub(super) struct Maps {
    pub(super) mu: Vec<f32>,
    pub(super) gamma: Vec<f32>,
}

impl CpuIsm {
    /// The forward pass of one scan (`azimuths x range_bins`), the steps of
    /// [`Ism::forward_tensor`](super::Ism::forward_tensor) in the same order.
    pub(super) fn forward(&self, cfg: &super::IsmConfig, samplers: &[&PolarToCartesian], scan: &[f32]) -> Maps {
        let levels = cfg.encoder_channels.len();
        let (mut h, mut w) = (cfg.polar.azimuths, cfg.polar.range_bins);
        let mut x: Vec<f32> = scan.iter().map(|&v| (v - 0.25) * 4.0).collect();
        let mut skips = Vec::with_capacity(levels);
        for l in 0..levels {
            if l > 0 {
                x = pool2(&x, h, w);
                (h, w) = (h / 2, w / 2);
            }
            for layer in &self.encoder[2 * l..2 * l + 2] {
                let pad = layer.k / 2;
                let mut input = layer.padded_input(h, w);
                input.fill(0, &x, h, w, pad, true);
                x = layer.forward(&input, h, w, true);
            }
            skips.push(resample(samplers[l], &x));
        }
        let mut layers = self.decoder.iter();
        let mut below: Option<(Vec<f32>, usize, usize)> = None;
        for l in (0..levels).rev() {
            let grid = samplers[l].cartesian;
            let (h, w) = (grid.height, grid.width);
            let mut z = std::mem::take(&mut skips[l]);
            for n in 0..cfg.decoder_convs[l] {
                let layer = layers.next().expect("decoder layer");
                let pad = layer.k / 2;
                let mut input = layer.padded_input(h, w);
                match below.take().filter(|_| n == 0) {
                    Some((coarse, ch, cw)) => {
                        let c_coarse = coarse.len() / (ch * cw);
                        input.fill_upsampled(0, &coarse, ch, cw, pad);
                        input.fill(c_coarse, &z, h, w, pad, false);
                    }
                    None => input.fill(0, &z, h, w, pad, false),
                }
                z = layer.forward(&input, h, w, true);
            }
            below = Some((z, h, w));
        }
        let (y, h, w) = below.expect("decoder output");
        let mut input = self.head.padded_input(h, w);
        input.fill(0, &y, h, w, 0, false);
        let out = self.head.forward(&input, h, w, false);
        let (mu, raw_gamma) = out.split_at(h * w);
        let floor = cfg.gamma_floor as f32;
        // softplus as burn computes it (log1p(exp(x))), with the linear tail for large x where
        // exp overflows.
        let gamma = raw_gamma[..h * w].iter().map(|&v| if v > 20.0 { v + floor } else { v.exp().ln_1p() + floor }).collect();
        Maps { mu: mu.to_vec(), gamma }
    }
}
