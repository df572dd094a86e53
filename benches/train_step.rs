//! Times one training step natively, split into forward, loss, backward and optimiser, and
//! prints it as one JSON line (what `scripts/train_bench.sh` sets beside the PyTorch twin's):
//!
//!     cargo bench --bench train_step -- [variant] [batch] [samples] [--steps N] [--autodiff]
//!
//! By default the CPU trainer (`Ism::train_step_cpu`); `--autodiff` times burn's autodiff
//! over the tensor path instead (the trainer before it), on the same batch and noise. The
//! batch is random: scans of unit normals, targets with ~60 % of cells observed (a fifth of
//! them occupied) and ~30 % unobserved. `peak_rss_mb` is the process's high-water mark.

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use radar_ism::loss::{LossConfig, variational_loss_with_noise};
use radar_ism::model::IsmConfig;
use radar_ism::model::grad::{HostTargets, loss_noise};
use radar_ism::sim::rng::SimRng;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The process's peak resident memory (`VmHWM`), in MB.
fn peak_rss_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let all: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str| all.iter().position(|a| a == name);
    let steps: usize =
        flag("--steps").and_then(|i| all.get(i + 1)).and_then(|v| v.parse().ok()).unwrap_or(5);
    let autodiff = flag("--autodiff").is_some();
    let positional: Vec<&String> = all
        .iter()
        .enumerate()
        .filter(|(i, a)| !a.starts_with("--") && flag("--steps").is_none_or(|s| *i != s + 1))
        .map(|(_, a)| a)
        .collect();
    let variant = positional.first().map(|s| s.as_str()).unwrap_or("fast");
    let batch: usize = positional.get(1).and_then(|v| v.parse().ok()).unwrap_or(4);
    let samples: usize = positional.get(2).and_then(|v| v.parse().ok()).unwrap_or(4);

    radar_ism::process::retain_freed_memory();
    let cfg = IsmConfig::variant(variant).expect("variant");
    let device = radar_ism::device::named("flex", true).expect("device");
    let inner = radar_ism::device::named("flex", false).expect("device");
    let mut model = cfg.init(&device).expect("model");
    let mut optim = AdamConfig::new().init();
    let loss = LossConfig { samples, ..LossConfig::default() };
    let mut rng = SimRng::new(3);
    let input: Vec<f32> = (0..batch * cfg.polar.len()).map(|_| rng.normal() as f32).collect();
    let n = batch * cfg.cartesian.len();
    let mut targets = HostTargets {
        batch,
        occupied: vec![0.0; n],
        observed: vec![0.0; n],
        unobserved: vec![0.0; n],
    };
    for c in 0..n {
        let u = rng.uniform();
        if u < 0.6 {
            targets.observed[c] = 1.0;
            targets.occupied[c] = rng.chance(0.2) as u8 as f32;
        } else if u < 0.9 {
            targets.unobserved[c] = 1.0;
        }
    }
    let (a, r) = (cfg.polar.azimuths, cfg.polar.range_bins);
    let (h, w) = (cfg.cartesian.height, cfg.cartesian.width);
    let tensor_targets = targets.to_tensors(h, w, &device);
    let (mut forward, mut loss_ms, mut backward, mut optimiser, mut total) =
        (vec![], vec![], vec![], vec![], vec![]);
    for step in 0..steps + 2 {
        let t0 = Instant::now();
        let (f, l, b, grads) = if autodiff {
            let clock = Instant::now();
            let x =
                Tensor::<4>::from_data(TensorData::new(input.clone(), [batch, 1, a, r]), &device);
            let out = model.forward_tensor(x);
            let _ = out.mu.clone().into_data();
            let f = clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            let eps = Tensor::<5>::from_data(
                TensorData::new(
                    loss_noise(step as u64, batch, h, w, samples),
                    [samples, batch, 1, h, w],
                ),
                &device,
            );
            let parts = variational_loss_with_noise(&out, &tensor_targets, &loss, eps);
            let _ = parts.total.clone().into_data();
            let l = clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            let grads = GradientsParams::from_grads(parts.total.backward(), &model);
            (f, l, clock.elapsed().as_secs_f64(), grads)
        } else {
            let s = model.train_step_cpu(&input, &targets, &loss, step as u64).expect("step");
            let grads = model.register_gradients(&s.gradients, &inner);
            (s.times.forward_s, s.times.loss_s, s.times.backward_s, grads)
        };
        let clock = Instant::now();
        model = optim.step(1e-3, model, grads);
        let o = clock.elapsed().as_secs_f64();
        let all = t0.elapsed().as_secs_f64();
        if step >= 2 {
            forward.push(f * 1e3);
            loss_ms.push(l * 1e3);
            backward.push(b * 1e3);
            optimiser.push(o * 1e3);
            total.push(all * 1e3);
        }
    }
    let step_ms = median(total);
    let line = serde_json::json!({
        "who": if autodiff { "autodiff" } else { "ours" },
        "variant": variant,
        "threads": rayon::current_num_threads(),
        "batch": batch,
        "samples": samples,
        "steps": steps,
        "forward_ms": median(forward),
        "loss_ms": median(loss_ms),
        "backward_ms": median(backward),
        "optimiser_ms": median(optimiser),
        "step_ms": step_ms,
        "frames_per_s": batch as f64 / (step_ms / 1e3),
        "peak_rss_mb": peak_rss_mb(),
    });
    println!("{line}");
}
