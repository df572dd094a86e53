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

/// Output columns the plain-loop kernel computes together.
const PORTABLE_STRIP: usize = 8;

/// The widest strip of any kernel (AVX2: two vectors of 8); scratch rows are padded to it.
const MAX_STRIP: usize = 16;

thread_local! {
    /// Buffers of earlier passes on this thread, reused: a pass allocates ~60 MB in large
    /// buffers, and fresh ones cost a page fault per 4 KB (a fifth of a native pass).
    static SCRATCH: std::cell::RefCell<Vec<Vec<f32>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// A buffer of `len` floats, from [`SCRATCH`] when one is large enough: its contents are
/// whatever was there (callers overwrite every element).
pub(super) fn take(len: usize) -> Vec<f32> {
    let reused = SCRATCH.with_borrow_mut(|pool| {
        let best = pool
            .iter()
            .enumerate()
            .filter(|(_, v)| v.capacity() >= len)
            .min_by_key(|(_, v)| v.capacity())
            .map(|(i, _)| i);
        best.map(|i| pool.swap_remove(i))
    });
    let mut v = reused.unwrap_or_default();
    // Only a grown tail is written: zeroing whole buffers was a sixth of a pass.
    v.truncate(len);
    v.resize(len, 0.0);
    v
}

/// Returns a buffer to [`SCRATCH`].
pub(super) fn give(v: Vec<f32>) {
    SCRATCH.with_borrow_mut(|pool| pool.push(v));
}

/// Runs `f` on each of `items`: on rayon's threads natively, in turn in wasm.
pub(super) fn for_each<T: Send>(items: impl IntoIterator<Item = T>, f: impl Fn(T) + Sync + Send) {
    #[cfg(not(target_arch = "wasm32"))]
    {
        use rayon::prelude::*;
        items.into_iter().collect::<Vec<_>>().into_par_iter().for_each(f);
    }
    #[cfg(target_arch = "wasm32")]
    items.into_iter().for_each(f);
}

/// A stack of zero-initialised padded planes: `channels x rows x stride`.
pub(super) struct Padded {
    pub(super) data: Vec<f32>,
    pub(super) channels: usize,
    pub(super) rows: usize,
    pub(super) stride: usize,
}

impl Drop for Padded {
    fn drop(&mut self) {
        give(std::mem::take(&mut self.data));
    }
}

impl Padded {
    /// Planes whose contents are undefined until [`Padded::fill`] or
    /// [`Padded::fill_upsampled`] writes each channel, borders included.
    pub(super) fn new(channels: usize, rows: usize, stride: usize) -> Self {
        Self { data: take(channels * rows * stride), channels, rows, stride }
    }

    pub(super) fn plane_len(&self) -> usize {
        self.rows * self.stride
    }

    /// Copies `src` (`channels x h x w`) into channels `c0..`, offset by `pad` rows and columns,
    /// zeros around it; with `circular_rows` the `pad` rows above and below wrap around instead
    /// (the azimuth axis).
    pub(super) fn fill(
        &mut self,
        c0: usize,
        src: &[f32],
        h: usize,
        w: usize,
        pad: usize,
        circular_rows: bool,
    ) {
        let (plane, stride, rows) = (self.plane_len(), self.stride, self.rows);
        for (c, s) in src.chunks_exact(h * w).enumerate() {
            let dst = &mut self.data[(c0 + c) * plane..(c0 + c + 1) * plane];
            for (y, row) in dst.chunks_exact_mut(stride).enumerate() {
                let source = if (pad..pad + h).contains(&y) {
                    Some(y - pad)
                } else if circular_rows && y < pad {
                    Some(h + y - pad)
                } else if circular_rows && y < h + 2 * pad {
                    Some(y - pad - h)
                } else {
                    None
                };
                match source {
                    Some(sy) => {
                        row[..pad].fill(0.0);
                        row[pad..pad + w].copy_from_slice(&s[sy * w..(sy + 1) * w]);
                        row[pad + w..].fill(0.0);
                    }
                    None => row.fill(0.0),
                }
            }
            debug_assert_eq!(dst.len(), rows * stride);
        }
    }

    /// Copies `src` (`channels x h x w`) upsampled 2x (nearest) into channels `c0..`, offset
    /// by `pad`, zeros around it.
    pub(super) fn fill_upsampled(
        &mut self,
        c0: usize,
        src: &[f32],
        h: usize,
        w: usize,
        pad: usize,
    ) {
        let (plane, stride) = (self.plane_len(), self.stride);
        for (c, s) in src.chunks_exact(h * w).enumerate() {
            let dst = &mut self.data[(c0 + c) * plane..(c0 + c + 1) * plane];
            for (y, row) in dst.chunks_exact_mut(stride).enumerate() {
                if !(pad..pad + 2 * h).contains(&y) {
                    row.fill(0.0);
                    continue;
                }
                let sy = (y - pad) / 2;
                row[..pad].fill(0.0);
                for (pair, &v) in
                    row[pad..pad + 2 * w].chunks_exact_mut(2).zip(&s[sy * w..(sy + 1) * w])
                {
                    pair[0] = v;
                    pair[1] = v;
                }
                row[pad + 2 * w..].fill(0.0);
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
    /// Use the plain-loop kernel even where a vector kernel exists (its test).
    portable: bool,
}

impl Layer {
    pub(super) fn new(conv: &Conv2d, portable: bool) -> Option<Self> {
        let w = conv.weight.val();
        let [c_out, c_in, k, k2] = w.dims();
        if k != k2 {
            return None;
        }
        let data = w.into_data();
        let bias = match &conv.bias {
            Some(b) => b.val().into_data().as_slice::<f32>().ok()?.to_vec(),
            None => vec![0.0; c_out],
        };
        Some(Self::from_weights(data.as_slice::<f32>().ok()?, bias, c_in, k, portable))
    }

    /// A layer from burn's weight layout, `[c_out][c_in][k][k]` (`c_out` is `bias.len()`).
    pub(super) fn from_weights(
        src: &[f32],
        bias: Vec<f32>,
        c_in: usize,
        k: usize,
        portable: bool,
    ) -> Self {
        let c_out = bias.len();
        debug_assert_eq!(src.len(), c_out * c_in * k * k);
        let blocks = c_out.div_ceil(OB);
        let mut weights = vec![0f32; blocks * c_in * k * k * OB];
        for o in 0..c_out {
            let (b, lane) = (o / OB, o % OB);
            for c in 0..c_in {
                for t in 0..k * k {
                    weights[((b * c_in + c) * k * k + t) * OB + lane] =
                        src[(o * c_in + c) * k * k + t];
                }
            }
        }
        Self { weights, bias, c_in, c_out, k, portable }
    }

    /// The scratch buffer this layer reads for an `h x w` output: `k - 1` rows and columns of
    /// padding, rows wide enough for whole strips.
    pub(super) fn padded_input(&self, h: usize, w: usize) -> Padded {
        Padded::new(self.c_in, h + self.k - 1, w.div_ceil(MAX_STRIP) * MAX_STRIP + self.k - 1)
    }

    /// `out[o][y][x] = act(bias[o] + sum w[o][c][i][j] src[c][y + i][x + j])` for an `h x w`
    /// output (`c_out x h x w`), with ReLU when `relu`.
    pub(super) fn forward(&self, src: &Padded, h: usize, w: usize, relu: bool) -> Vec<f32> {
        debug_assert_eq!(src.channels, self.c_in);
        debug_assert!(src.rows >= h + self.k - 1);
        let mut out = take(self.c_out * h * w);
        // Tasks: (block, first row, the block's planes restricted to a band of rows).
        let band = band_rows(h, self.c_out.div_ceil(OB));
        let mut tasks: Vec<(usize, usize, Vec<&mut [f32]>)> = Vec::new();
        for (b, block) in out.chunks_mut(OB * h * w).enumerate() {
            let mut planes: Vec<_> =
                block.chunks_mut(h * w).map(|p| p.chunks_mut(band * w)).collect();
            for y0 in (0..h).step_by(band) {
                tasks.push((b, y0, planes.iter_mut().map(|p| p.next().expect("band")).collect()));
            }
        }
        for_each(tasks, |(b, y0, mut planes)| self.block_rows(src, b, y0, w, relu, &mut planes));
        out
    }

    /// Rows `y0..` of output block `b`, written into `planes` (one slice per output channel).
    fn block_rows(
        &self,
        src: &Padded,
        b: usize,
        y0: usize,
        w: usize,
        relu: bool,
        planes: &mut [&mut [f32]],
    ) {
        let wb = &self.weights[b * self.c_in * self.k * self.k * OB..]
            [..self.c_in * self.k * self.k * OB];
        let bias: [f32; OB] =
            std::array::from_fn(|o| self.bias.get(b * OB + o).copied().unwrap_or(0.0));
        let job = Job {
            src: &src.data,
            plane: src.plane_len(),
            stride: src.stride,
            c_in: self.c_in,
            weights: wb,
            bias,
            y0,
            w,
            relu,
        };
        run_kernel(&job, self.k, planes, self.portable);
    }
}

// What only the CPU trainer (`model::grad`, native) asks of a layer.
#[cfg(not(target_arch = "wasm32"))]
impl Layer {
    /// The weight of output `o`, input `c`, tap `t` (`i * k + j`).
    fn weight(&self, o: usize, c: usize, t: usize) -> f32 {
        self.weights[(((o / OB) * self.c_in + c) * self.k * self.k + t) * OB + o % OB]
    }

    /// The layer whose forward pass is this one's gradient with respect to its input: inputs
    /// and outputs swapped, the kernel turned by 180 degrees, no bias. For a stride-1 layer
    /// padded to keep its size, circularly or with zeros, the adjoint of the convolution is
    /// the same convolution of the output's gradient, padded the same way, with that kernel.
    pub(super) fn adjoint(&self) -> Self {
        let (k, kk) = (self.k, self.k * self.k);
        let mut src = vec![0f32; self.c_out * self.c_in * kk];
        for c in 0..self.c_in {
            for o in 0..self.c_out {
                for t in 0..kk {
                    src[(c * self.c_out + o) * kk + (kk - 1 - t)] = self.weight(o, c, t);
                }
            }
        }
        Self::from_weights(&src, vec![0.0; self.c_in], self.c_out, k, self.portable)
    }

    /// Input channels.
    pub(super) fn c_in(&self) -> usize {
        self.c_in
    }

    /// Output channels.
    pub(super) fn c_out(&self) -> usize {
        self.c_out
    }

    /// Kernel size.
    pub(super) fn k(&self) -> usize {
        self.k
    }

    /// Whether the plain-loop kernels are forced.
    pub(super) fn portable(&self) -> bool {
        self.portable
    }
}

/// Rows per task: enough tasks to keep two threads busy (natively), few enough to amortise.
fn band_rows(h: usize, blocks: usize) -> usize {
    let wanted_tasks = 8usize.div_ceil(blocks).max(1);
    h.div_ceil(wanted_tasks).max(1)
}

#[cfg(target_arch = "x86_64")]
pub(super) fn has_avx2_fma() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

/// What one task of a layer reads.
struct Job<'a> {
    /// Padded input planes.
    src: &'a [f32],
    plane: usize,
    stride: usize,
    c_in: usize,
    /// This block's weights, `[c_in][k][k][OB]`.
    weights: &'a [f32],
    bias: [f32; OB],
    /// First output row of the task.
    y0: usize,
    /// Output width.
    w: usize,
    relu: bool,
}

/// Defines a convolution kernel over one vector type: `OB` output channels x `VS` vectors of
/// columns held in registers while the input channels and taps stream past; one vector load
/// per tap and vector feeds `OB` multiply-adds. (Written with explicit vectors: LLVM's
/// auto-vectoriser kept the accumulators of the plain loop in memory, or not in vectors.)
macro_rules! simd_kernel {
    ($(#[$attr:meta])* $name:ident, $lanes:expr, $load:expr, $splat:expr, $madd:expr, $store:expr) => {
        $(#[$attr])*
        unsafe fn $name<const K: usize>(job: &Job, planes: &mut [&mut [f32]]) {
            const VS: usize = 2;
            const XS: usize = VS * $lanes;
            let w = job.w;
            let rows = planes[0].len() / w;
            let zero = $splat(0.0);
            for r in 0..rows {
                let y = job.y0 + r;
                for x0 in (0..w).step_by(XS) {
                    let mut acc = [[zero; VS]; OB];
                    for c in 0..job.c_in {
                        let base = c * job.plane + y * job.stride + x0;
                        let wc = &job.weights[c * K * K * OB..][..K * K * OB];
                        for i in 0..K {
                            let row = &job.src[base + i * job.stride..][..XS + K - 1];
                            for j in 0..K {
                                let input: [_; VS] = std::array::from_fn(|v| unsafe { $load(row[j + v * $lanes..][..$lanes].as_ptr()) });
                                for o in 0..OB {
                                    let wt = $splat(wc[(i * K + j) * OB + o]);
                                    for v in 0..VS {
                                        acc[o][v] = $madd(input[v], wt, acc[o][v]);
                                    }
                                }
                            }
                        }
                    }
                    let mut sums = [[0f32; XS]; OB];
                    for (lanes, acc) in sums.iter_mut().zip(&acc) {
                        for v in 0..VS {
                            unsafe { $store(lanes[v * $lanes..][..$lanes].as_mut_ptr(), acc[v]) };
                        }
                    }
                    write_strip(job, planes, r, x0, &sums);
                }
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
simd_kernel!(
    #[target_feature(enable = "avx2,fma")]
    kernel_avx2,
    8,
    std::arch::x86_64::_mm256_loadu_ps,
    std::arch::x86_64::_mm256_set1_ps,
    std::arch::x86_64::_mm256_fmadd_ps,
    std::arch::x86_64::_mm256_storeu_ps
);

#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
simd_kernel!(
    kernel_simd128,
    4,
    |p: *const f32| core::arch::wasm32::v128_load(p as *const core::arch::wasm32::v128),
    core::arch::wasm32::f32x4_splat,
    |a, b, c| core::arch::wasm32::f32x4_add(core::arch::wasm32::f32x4_mul(a, b), c),
    |p: *mut f32, v| core::arch::wasm32::v128_store(p as *mut core::arch::wasm32::v128, v)
);

/// Whether this build and CPU have a vector kernel (AVX2 + FMA natively, SIMD128 in wasm).
/// Without one [`Ism::forward`](super::Ism::forward) keeps burn's tensor ops: in a wasm build
/// without SIMD128 the plain-loop kernel took 357 ms a pass against their 305 ms
/// (`benches/wasm_cpu_backends.mjs`, BENCHMARKS.md).
pub(super) fn has_vector_kernel() -> bool {
    #[cfg(target_arch = "x86_64")]
    return has_avx2_fma();
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    return true;
    #[allow(unreachable_code)]
    false
}

/// The kernel for `k` (the sizes the configs allow: odd, up to 7) on the best vector unit this
/// build and machine have; `portable` forces the plain-loop kernel (for its test).
fn run_kernel(job: &Job, k: usize, planes: &mut [&mut [f32]], portable: bool) {
    macro_rules! by_size {
        ($kernel:ident) => {
            match k {
                1 => $kernel::<1>(job, planes),
                3 => $kernel::<3>(job, planes),
                5 => $kernel::<5>(job, planes),
                7 => $kernel::<7>(job, planes),
                _ => unreachable!("IsmConfig::validate allows odd kernels up to 7, got {k}"),
            }
        };
    }
    #[cfg(target_arch = "x86_64")]
    if !portable && has_avx2_fma() {
        // SAFETY: the CPU has AVX2 and FMA (checked at run time just above).
        unsafe { by_size!(kernel_avx2) };
        return;
    }
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    if !portable {
        // SAFETY: the build targets SIMD128, so the module only loads where it exists.
        unsafe { by_size!(kernel_simd128) };
        return;
    }
    let _ = portable;
    kernel_portable(job, k, planes);
}

/// The kernel as plain loops, for builds without a vector kernel: `OB` x 8 accumulators.
fn kernel_portable(job: &Job, k: usize, planes: &mut [&mut [f32]]) {
    const XS: usize = PORTABLE_STRIP;
    let w = job.w;
    let rows = planes[0].len() / w;
    for r in 0..rows {
        let y = job.y0 + r;
        for x0 in (0..w).step_by(XS) {
            let mut acc = [[0f32; XS]; OB];
            for c in 0..job.c_in {
                let base = c * job.plane + y * job.stride + x0;
                let wc = &job.weights[c * k * k * OB..][..k * k * OB];
                for i in 0..k {
                    let row = &job.src[base + i * job.stride..][..XS + k - 1];
                    for j in 0..k {
                        let input: &[f32; XS] = row[j..j + XS].try_into().expect("strip");
                        for o in 0..OB {
                            let wt = wc[(i * k + j) * OB + o];
                            for l in 0..XS {
                                acc[o][l] += input[l] * wt;
                            }
                        }
                    }
                }
            }
            write_strip(job, planes, r, x0, &acc);
        }
    }
}

/// Writes a strip's sums (row `r` of the task, columns `x0..`) with bias and activation.
#[inline(always)]
fn write_strip<const XS: usize>(
    job: &Job,
    planes: &mut [&mut [f32]],
    r: usize,
    x0: usize,
    sums: &[[f32; XS]; OB],
) {
    let w = job.w;
    let n = XS.min(w - x0);
    for ((plane, sums), bias) in planes.iter_mut().zip(sums).zip(job.bias) {
        for (d, &a) in plane[r * w + x0..][..n].iter_mut().zip(sums) {
            let v = a + bias;
            *d = if job.relu { larger(v, 0.0) } else { v };
        }
    }
}

/// The larger of two values. `f32::max` is a call to libm's `fmaxf` in wasm (a tenth of a
/// wasm pass, for its NaN rules); this differs from it only for NaN features, which checked
/// scans and finite weights do not produce.
#[inline(always)]
fn larger(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// 2x2 max pooling of `src` (`channels x h x w`), dropping an odd last row or column.
pub(super) fn pool2(src: &[f32], h: usize, w: usize) -> Vec<f32> {
    let (oh, ow) = (h / 2, w / 2);
    let mut out = take(src.len() / (h * w) * oh * ow);
    for_each(src.chunks_exact(h * w).zip(out.chunks_exact_mut(oh * ow)), |(plane, dst)| {
        for (i, row) in dst.chunks_exact_mut(ow).enumerate() {
            let (top, bottom) = (&plane[2 * i * w..][..w], &plane[(2 * i + 1) * w..][..w]);
            for (j, o) in row.iter_mut().enumerate() {
                *o = larger(
                    larger(top[2 * j], top[2 * j + 1]),
                    larger(bottom[2 * j], bottom[2 * j + 1]),
                );
            }
        }
    });
    out
}

/// The polar transformer unit on `src` (`channels x azimuths x range_bins`). The source is
/// first interleaved (`[azimuth][range][channel]`), so that each of a cell's four neighbours is
/// one cache line of all its channels rather than one line per channel, and the bilinear table
/// is read once for all channels.
pub(super) fn resample(s: &PolarToCartesian, src: &[f32]) -> Vec<f32> {
    let n = s.cartesian.len();
    let m = s.polar.len();
    let channels = src.len() / m;
    let mut interleaved = take(src.len());
    for (c, plane) in src.chunks_exact(m).enumerate() {
        for (p, &v) in plane.iter().enumerate() {
            interleaved[p * channels + c] = v;
        }
    }
    let mut out = take(channels * n);
    let band = n.div_ceil(16);
    let mut planes: Vec<_> = out.chunks_mut(n).map(|p| p.chunks_mut(band)).collect();
    let tasks: Vec<(usize, Vec<&mut [f32]>)> = (0..n.div_ceil(band))
        .map(|t| (t * band, planes.iter_mut().map(|p| p.next().expect("band")).collect()))
        .collect();
    let interleaved_ref = &interleaved;
    for_each(tasks, |(first, mut dst)| {
        let cells = dst[0].len();
        let (index, weight) =
            (&s.index[4 * first..4 * (first + cells)], &s.weight[4 * first..4 * (first + cells)]);
        for (cell, (i, wt)) in index.chunks_exact(4).zip(weight.chunks_exact(4)).enumerate() {
            let at = |k: usize| &interleaved_ref[i[k] as usize * channels..][..channels];
            let (a, b, c, d) = (at(0), at(1), at(2), at(3));
            for (ch, plane) in dst.iter_mut().enumerate() {
                plane[cell] = a[ch] * wt[0] + b[ch] * wt[1] + c[ch] * wt[2] + d[ch] * wt[3];
            }
        }
    });
    give(interleaved);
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

/// What a training pass keeps of a forward pass for its backward pass: each convolution's
/// padded input (its weights' gradient reads it) and activated output (the ReLU's mask, and
/// the pooling's choice), and the head's raw output (softplus' slope).
#[derive(Default)]
pub(super) struct Tape {
    /// Per encoder convolution, in order.
    pub(super) encoder: Vec<Recorded>,
    /// Per decoder convolution, in order.
    pub(super) decoder: Vec<Recorded>,
    /// The head's input.
    pub(super) head_input: Option<Padded>,
    /// The head's output: `mu`, then gamma before softplus.
    pub(super) head_output: Vec<f32>,
}

/// One convolution as the forward pass ran it.
#[cfg_attr(target_arch = "wasm32", allow(dead_code))] // only `model::grad` reads it
pub(super) struct Recorded {
    pub(super) input: Padded,
    pub(super) output: Vec<f32>,
}

impl Drop for Recorded {
    fn drop(&mut self) {
        give(std::mem::take(&mut self.output));
    }
}

impl Drop for Tape {
    fn drop(&mut self) {
        give(std::mem::take(&mut self.head_output));
    }
}

impl CpuIsm {
    /// The forward pass of one scan (`azimuths x range_bins`): the plan's steps in the order
    /// [`Ism::forward_tensor`](super::Ism::forward_tensor) takes them. With a `tape`, what
    /// the backward pass needs is kept there ([`Tape`]) instead of being reused.
    pub(super) fn forward(
        &self,
        plan: &super::plan::Plan,
        samplers: &[&PolarToCartesian],
        scan: &[f32],
        mut tape: Option<&mut Tape>,
    ) -> Maps {
        let mut x = take(scan.len());
        for (o, &v) in x.iter_mut().zip(scan) {
            *o = (v - plan.input_offset) * plan.input_scale;
        }
        // Runs one layer on its filled input, keeping both on the tape when there is one.
        let mut run = |layer: &Layer,
                       input: Padded,
                       h: usize,
                       w: usize,
                       relu: bool,
                       encoder: bool|
         -> Vec<f32> {
            let output = layer.forward(&input, h, w, relu);
            match tape.as_deref_mut() {
                Some(t) => {
                    let mut kept = take(output.len());
                    kept.copy_from_slice(&output);
                    let kept = Recorded { input, output: kept };
                    if encoder { t.encoder.push(kept) } else { t.decoder.push(kept) }
                }
                None => drop(input),
            }
            output
        };
        let mut layers = self.encoder.iter();
        let mut skips = Vec::with_capacity(plan.encoder.len());
        let (mut h, mut w) = (0, 0);
        for (level, sampler) in plan.encoder.iter().zip(samplers) {
            if level.pooled {
                let pooled = pool2(&x, h, w);
                give(std::mem::replace(&mut x, pooled));
            }
            (h, w) = (level.polar.azimuths, level.polar.range_bins);
            for c in &level.convs {
                let layer = layers.next().expect("encoder layer");
                let mut input = layer.padded_input(h, w);
                input.fill(0, &x, h, w, c.kernel / 2, c.circular_rows > 0);
                give(std::mem::replace(&mut x, run(layer, input, h, w, c.relu, true)));
            }
            skips.push(resample(sampler, &x));
        }
        give(x);
        let mut layers = self.decoder.iter();
        let mut below: Option<(Vec<f32>, usize, usize)> = None;
        for level in &plan.decoder {
            let (h, w) = (level.grid.height, level.grid.width);
            let mut z = std::mem::take(&mut skips[level.level]);
            for (n, c) in level.convs.iter().enumerate() {
                let layer = layers.next().expect("decoder layer");
                let pad = c.kernel / 2;
                let mut input = layer.padded_input(h, w);
                match below.take().filter(|_| n == 0) {
                    Some((coarse, ch, cw)) => {
                        input.fill_upsampled(0, &coarse, ch, cw, pad);
                        input.fill(level.upsampled_channels, &z, h, w, pad, false);
                        give(coarse);
                    }
                    None => input.fill(0, &z, h, w, pad, false),
                }
                give(std::mem::replace(&mut z, run(layer, input, h, w, c.relu, false)));
            }
            below = Some((z, h, w));
        }
        let (y, h, w) = below.expect("decoder output");
        let mut input = self.head.padded_input(h, w);
        input.fill(0, &y, h, w, 0, false);
        give(y);
        let out = self.head.forward(&input, h, w, plan.head.relu);
        let (mu, raw_gamma) = out.split_at(h * w);
        let floor = plan.gamma_floor as f32;
        let mut gamma = vec![0f32; h * w];
        // softplus as burn computes it (log1p(exp(x))), with the linear tail where exp would
        // overflow.
        for_each(gamma.chunks_mut(w).zip(raw_gamma.chunks(w)), |(dst, src)| {
            for (g, &v) in dst.iter_mut().zip(src) {
                *g = if v > 20.0 { v + floor } else { v.exp().ln_1p() + floor };
            }
        });
        let maps = Maps { mu: mu.to_vec(), gamma };
        match tape {
            Some(t) => {
                t.head_input = Some(input);
                t.head_output = out;
            }
            None => give(out),
        }
        maps
    }
}
