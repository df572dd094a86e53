//! Times convolution forward + backward on the autodiff CPU backend: burn's Conv2d against an
//! im2col + matmul formulation of the same layer.
use burn::nn::conv::Conv2dConfig;
use burn::nn::PaddingConfig2d;
use burn::tensor::{Distribution, Tensor};
use std::time::Instant;

fn im2col_conv(x: Tensor<4>, w: Tensor<4>, b: Tensor<1>, k: usize) -> Tensor<4> {
    let [bs, c, h, wd] = x.dims();
    let [o, _, _, _] = w.dims();
    let p = k / 2;
    let x = if p > 0 { x.pad((p, p, 0, 0), burn::tensor::ops::PadMode::Constant(0.0)) } else { x };
    let oh = h - 2 * 0;
    let _ = oh;
    let hh = x.dims()[2] - (k - 1);
    let ww = x.dims()[3] - (k - 1);
    let mut shifts = Vec::new();
    for i in 0..k { for j in 0..k { shifts.push(x.clone().narrow(2, i, hh).narrow(3, j, ww)); } }
    let cols = if k == 1 { shifts.pop().unwrap().reshape([bs, c, hh * ww]) } else { Tensor::stack::<5>(shifts, 2).reshape([bs, c * k * k, hh * ww]) };
    let wm: Tensor<3> = w.reshape([1, o, c * k * k]);
    let y = wm.matmul(cols).add(b.reshape([1, o, 1]));
    y.reshape([bs, o, hh, ww])
}

fn bench(name: &str, d: &burn::tensor::Device, c: usize, o: usize, k: usize, h: usize, w: usize) {
    let conv = Conv2dConfig::new([c, o], [k, k]).with_padding(PaddingConfig2d::Explicit(0, k / 2, 0, k / 2)).init(d);
    for round in 0..2 {
        let x = Tensor::<4>::random([4, c, h, w], Distribution::Default, d).require_grad();
        let t = Instant::now();
        let y = conv.forward(x.clone());
        let _ = y.clone().sum().into_data();
        let f = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let g = y.sum().backward();
        let _ = x.grad(&g).unwrap().into_data();
        let bw = t.elapsed().as_secs_f64() * 1e3;
        let x2 = x.clone().detach().require_grad();
        let t = Instant::now();
        let y2 = im2col_conv(x2.clone(), conv.weight.val(), conv.bias.as_ref().unwrap().val(), k);
        let _ = y2.clone().sum().into_data();
        let f2 = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let g2 = y2.clone().sum().backward();
        let _ = x2.grad(&g2).unwrap().into_data();
        let bw2 = t.elapsed().as_secs_f64() * 1e3;
        if round == 1 {
            let diff = (conv.forward(x.clone().detach()) - y2.detach()).abs().max().into_scalar::<f32>();
            println!("{name}: burn conv fwd {f:.0} bwd {bw:.0} | im2col fwd {f2:.0} bwd {bw2:.0} ms (max diff {diff})");
        }
    }
}

fn main() {
    let backend = std::env::args().skip(1).find(|a| !a.starts_with("--")).unwrap_or_else(|| "flex".into());
    let d = radar_ism::train::cpu_device(&backend, true).unwrap();
    bench("enc 1->8 3x3 400x300", &d, 1, 8, 3, 402, 300);
    bench("enc 8->8 3x3 400x300", &d, 8, 8, 3, 402, 300);
    bench("enc 16->16 3x3 200x150", &d, 16, 16, 3, 202, 150);
    bench("dec 16->8 1x1 600x600", &d, 16, 8, 1, 600, 600);
    bench("dec 20->12 3x3 150x150", &d, 20, 12, 3, 150, 150);
}
