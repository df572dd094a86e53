//! Times convolution forward + backward on the autodiff CPU backend: burn's `Conv2d` against
//! the model's own kernel choice (`radar_ism::model::conv`: im2col + matrix product while
//! training). Layers of the fast variant's shapes, batch 4. `cargo bench --bench conv_grad`.
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::tensor::{Device, Distribution, Tensor};
use radar_ism::model::conv;
use std::time::Instant;

fn fwd_bwd(x: &Tensor<4>, f: impl Fn(Tensor<4>) -> Tensor<4>) -> (f64, f64, Tensor<4>) {
    let x = x.clone().detach().require_grad();
    let t = Instant::now();
    let y = f(x.clone());
    let _ = y.clone().sum().into_data();
    let forward = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let g = y.clone().sum().backward();
    let _ = x.grad(&g).expect("gradient").into_data();
    (forward, t.elapsed().as_secs_f64() * 1e3, y.detach())
}

// One row of the table: every shape parameter is named at the call site.
#[allow(clippy::too_many_arguments)]
fn bench(name: &str, d: &Device, c: usize, o: usize, k: usize, pad_h: usize, h: usize, w: usize) {
    let pad_w = k / 2;
    let layer: Conv2d = Conv2dConfig::new([c, o], [k, k])
        .with_padding(PaddingConfig2d::Explicit(pad_h, pad_w, pad_h, pad_w))
        .init(d);
    let x = Tensor::<4>::random([4, c, h, w], Distribution::Default, d);
    for round in 0..2 {
        let (f1, b1, y1) = fwd_bwd(&x, |x| layer.forward(x));
        let (f2, b2, y2) = fwd_bwd(&x, |x| conv(&layer, x, pad_h, pad_w));
        if round == 1 {
            let diff: f32 = (y1 - y2).abs().max().into_scalar();
            println!(
                "{name}: burn Conv2d forward {f1:.0} + backward {b1:.0} ms | model::conv forward {f2:.0} + backward {b2:.0} ms (max difference {diff:.1e})"
            );
        }
    }
}

fn main() {
    let backend =
        std::env::args().skip(1).find(|a| !a.starts_with("--")).unwrap_or_else(|| "flex".into());
    let d = radar_ism::device::named(&backend, true).expect("backend");
    bench("encoder 1->8 3x3 at 402x300", &d, 1, 8, 3, 0, 402, 300);
    bench("encoder 8->8 3x3 at 402x300", &d, 8, 8, 3, 0, 402, 300);
    bench("encoder 16->16 3x3 at 202x150", &d, 16, 16, 3, 0, 202, 150);
    bench("decoder 16->8 1x1 at 600x600", &d, 16, 8, 1, 0, 600, 600);
    bench("decoder 20->12 3x3 at 150x150", &d, 20, 12, 3, 1, 150, 150);
}
