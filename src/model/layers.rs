//! The network's operations: the polar-to-Cartesian [`Sampler`] (the polar transformer unit),
//! convolution with circular padding in azimuth, 2x2 max pooling and 2x upsampling.

use super::cpu;
use crate::geometry::{CartesianGrid, PolarGrid, PolarToCartesian};
use burn::nn::conv::Conv2d;
use burn::tensor::module::{interpolate, max_pool2d};
use burn::tensor::ops::{InterpolateMode, InterpolateOptions, MaxPoolOptions};
use burn::tensor::{Device, Int, Tensor, TensorData};

/// The fixed polar-to-Cartesian bilinear sampler as a tensor op (a polar transformer unit).
#[derive(Debug, Clone)]
pub struct Sampler {
    /// Flat polar indices, four per Cartesian cell: `[4 * H * W]`.
    index: Tensor<1, Int>,
    /// Bilinear weights: `[1, H * W, 4]`.
    weight: Tensor<3>,
    /// The same indices and weights on the host, for the CPU kernel.
    pub(super) host: std::sync::Arc<PolarToCartesian>,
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

pub(super) fn pool2(x: Tensor<4>) -> Tensor<4> {
    let device = x.device();
    if !device.is_autodiff()
        && crate::device::host_readable(&device)
        && let Some(y) = pool2_host(&x)
    {
        return y;
    }
    pool2_tensor_ops(x)
}

/// [`pool2`] as burn's tensor op (2 x 2, stride 2, no padding): the autodiff and WebGPU path,
/// and what the host loop is tested against.
pub(super) fn pool2_tensor_ops(x: Tensor<4>) -> Tensor<4> {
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
pub(super) fn pool2_host(x: &Tensor<4>) -> Option<Tensor<4>> {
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
