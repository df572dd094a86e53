//! Times the building blocks of the model on the CPU backends (where the time goes).
use burn::tensor::{Distribution, Tensor};
use radar_ism::geometry::{CartesianGrid, PolarGrid, PolarToCartesian};
use radar_ism::model::{Sampler, circular_pad_azimuth, upsample2};
use std::time::Instant;

fn time(name: &str, f: impl Fn() -> Tensor<4>) {
    let _ = f().into_data();
    let t = Instant::now();
    for _ in 0..3 {
        let _ = f().into_data();
    }
    println!("{name}: {:.1} ms", t.elapsed().as_secs_f64() * 1e3 / 3.0);
}

fn main() {
    let backend =
        std::env::args().skip(1).find(|a| !a.starts_with("--")).unwrap_or_else(|| "flex".into());
    let d = radar_ism::device::named(&backend, false).unwrap();
    let s = Sampler::new(&PolarToCartesian::new(PolarGrid::paper(), CartesianGrid::paper()), &d);
    let x8 = Tensor::<4>::random([1, 8, 400, 300], Distribution::Default, &d);
    time("sampler 8ch 400x300 -> 600x600 (host loop, inference on CPU)", || s.forward(x8.clone()));
    time("sampler 8ch 400x300 -> 600x600 (tensor ops, training and WebGPU)", || {
        s.forward_tensor(x8.clone())
    });
    time("circular pad 8ch", || circular_pad_azimuth(x8.clone(), 1));
    let c = burn::nn::conv::Conv2dConfig::new([8, 8], [3, 3])
        .with_padding(burn::nn::PaddingConfig2d::Explicit(0, 1, 0, 1))
        .init(&d);
    time("conv3x3 8->8 at 402x300", || c.forward(circular_pad_azimuth(x8.clone(), 1)));
    let y = Tensor::<4>::random([1, 8, 300, 300], Distribution::Default, &d);
    time("upsample2 8ch 300->600", || upsample2(y.clone()));
    let z = Tensor::<4>::random([1, 16, 600, 600], Distribution::Default, &d);
    let c1 = burn::nn::conv::Conv2dConfig::new([16, 8], [1, 1]).init(&d);
    time("conv1x1 16->8 at 600x600", || c1.forward(z.clone()));
    time("cat 8+8 at 600", || {
        Tensor::cat(vec![z.clone().narrow(1, 0, 8), z.clone().narrow(1, 8, 8)], 1)
    });
    time("relu 16ch 600", || burn::tensor::activation::relu(z.clone()));
}
