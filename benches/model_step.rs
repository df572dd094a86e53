//! Times the deep ISM's parts natively: inference forward, and a training step split into
//! forward, loss and backward. `cargo bench --bench model_step -- [variant] [backend] [batch] [--inference-only]`.

use burn::tensor::{Device, Tensor};
use radar_ism::loss::{LossConfig, Targets, variational_loss};
use radar_ism::model::IsmConfig;
use std::time::Instant;

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn sync(t: Tensor<4>) {
    let _ = t.into_data();
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let variant = args.first().map(String::as_str).unwrap_or("fast");
    let backend = args.get(1).map(String::as_str).unwrap_or("flex");
    let batch: usize = args.get(2).and_then(|b| b.parse().ok()).unwrap_or(2);
    let cfg = IsmConfig::variant(variant).expect("variant");
    let device = radar_ism::device::named(backend, false).expect("backend");
    let model = cfg.init(&device).expect("model");
    let x = Tensor::<4>::random(
        [1, 1, cfg.polar.azimuths, cfg.polar.range_bins],
        burn::tensor::Distribution::Uniform(0.0, 1.0),
        &device,
    );
    println!(
        "variant {variant}, backend {backend}, {:.2} GFLOP/frame",
        cfg.flops_per_frame().unwrap() as f64 / 1e9
    );
    for _ in 0..2 {
        sync(model.forward(x.clone()).probability());
    }
    let median_ms = |f: &dyn Fn()| {
        let mut times: Vec<f64> = (0..5)
            .map(|_| {
                let t = Instant::now();
                f();
                ms(t)
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times[2]
    };
    println!(
        "inference forward, batch 1: median {:.1} ms",
        median_ms(&|| sync(model.forward(x.clone()).probability()))
    );
    println!(
        "inference forward as burn tensor ops (the training and WebGPU path), batch 1: median {:.1} ms",
        median_ms(&|| sync(model.forward_tensor(x.clone()).probability()))
    );
    if std::env::args().any(|a| a == "--inference-only") {
        return;
    }

    let tdev: Device = radar_ism::device::named(backend, true).expect("backend");
    let model = cfg.init(&tdev).expect("model");
    let (h, w) = (cfg.cartesian.height, cfg.cartesian.width);
    let xb = Tensor::<4>::random(
        [batch, 1, cfg.polar.azimuths, cfg.polar.range_bins],
        burn::tensor::Distribution::Uniform(0.0, 1.0),
        &tdev,
    );
    let ones = Tensor::<4>::ones([batch, 1, h, w], &tdev);
    let targets = Targets {
        occupied: ones.clone().mul_scalar(0.0),
        observed: ones.clone(),
        unobserved: ones.mul_scalar(0.0),
    };
    for samples in [25usize, 4] {
        let loss_cfg = LossConfig { samples, ..LossConfig::default() };
        for round in 0..2 {
            let t = Instant::now();
            let out = model.forward(xb.clone());
            let fwd = ms(t);
            let t = Instant::now();
            let parts = variational_loss(&out, &targets, &loss_cfg);
            let _ = parts.total.clone().into_data();
            let loss = ms(t);
            let t = Instant::now();
            let _grads = parts.total.backward();
            let bwd = ms(t);
            if round == 1 {
                println!(
                    "training step, batch {batch}, L = {samples}: forward {fwd:.0} ms, loss {loss:.0} ms, backward {bwd:.0} ms, {:.2} frames/s",
                    batch as f64 / ((fwd + loss + bwd) / 1e3)
                );
            }
        }
    }
}
