//! The backward pass of one frame, layer by layer: convolutions (input and weight gradients),
//! ReLU, 2x2 max pooling, nearest upsampling and the polar transformer unit.

use super::kernels::weight_gradient;
use super::{ConvGradient, Gradients, Net};
use crate::geometry::PolarToCartesian;
use crate::model::cpu::{self, Layer, Tape};
use crate::model::plan;
use rayon::prelude::*;

/// The backward pass of one frame from `d_mu`, `d_gamma` (map cells) to every parameter.
pub(super) fn backward(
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
