//! A convolution's weight gradient `dW[o][c][i][j] = sum_yx dy[o][y][x] xpad[c][y + i][x + j]`:
//! tasks of a few output channels, an AVX2 kernel per kernel size and a portable one, summed
//! in `f32` a few rows at a time and flushed to `f64`.

use super::ConvGradient;
use crate::model::cpu::{self, Layer, Padded};

/// Output channels whose weight gradients one task computes together.
const OB: usize = 4;

/// Rows summed in `f32` before a weight-gradient task adds them to its `f64` totals.
const FLUSH_ROWS: usize = 8;

/// The gradient of `layer`'s weights and bias from its output's `dy` (`c_out x h x w`) and
/// the padded input the forward pass read.
pub(super) fn weight_gradient(
    layer: &Layer,
    dy: &[f32],
    input: &Padded,
    h: usize,
    w: usize,
) -> ConvGradient {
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
