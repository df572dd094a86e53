//! Times the polar transformer unit's forward and backward pass on the autodiff CPU backend,
//! for two gather layouts (rows of a channel vs rows of a cell), batch 4, 8 channels, at the
//! finest scale (400 x 300 -> 600 x 600). `cargo bench --bench sampler_grad -- [backend]`.
use burn::tensor::{Device, Distribution, Int, Tensor, TensorData};
use radar_ism::geometry::{CartesianGrid, PolarGrid, PolarToCartesian};
use std::time::Instant;

const B: usize = 4;
const C: usize = 8;

fn time_grad(name: &str, d: &Device, op: impl Fn(Tensor<4>) -> Tensor<4>) {
    for round in 0..2 {
        let x = Tensor::<4>::random([B, C, 400, 300], Distribution::Default, d).require_grad();
        let t = Instant::now();
        let loss = op(x.clone()).sum();
        let forward = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let g = loss.backward();
        let _ = x.grad(&g).expect("gradient").into_data();
        let backward = t.elapsed().as_secs_f64() * 1e3;
        if round == 1 {
            println!("{name}: forward {forward:.0} ms, backward {backward:.0} ms");
        }
    }
}

fn main() {
    let backend =
        std::env::args().skip(1).find(|a| !a.starts_with("--")).unwrap_or_else(|| "flex".into());
    let d = radar_ism::device::named(&backend, true).expect("backend");
    let s = PolarToCartesian::new(PolarGrid::paper(), CartesianGrid::paper());
    let n = s.cartesian.len();
    let idx = Tensor::<1, Int>::from_data(
        TensorData::new(s.index.iter().map(|&i| i as i64).collect::<Vec<_>>(), [4 * n]),
        &d,
    );
    let w3 = Tensor::<3>::from_data(TensorData::new(s.weight.clone(), [1, n, 4]), &d);
    let w2 = Tensor::<2>::from_data(TensorData::new(s.weight.clone(), [4 * n, 1]), &d);
    time_grad("rows of a channel (the model's layout)", &d, |x| {
        let flat: Tensor<2> = x.reshape([B * C, 400 * 300]);
        flat.select(1, idx.clone())
            .reshape([B * C, n, 4])
            .mul(w3.clone())
            .sum_dim(2)
            .reshape([B, C, 600, 600])
    });
    time_grad("rows of a cell", &d, |x| {
        let rows: Tensor<2> = x.reshape([B * C, 400 * 300]).transpose();
        let picked = rows.select(0, idx.clone()).mul(w2.clone());
        picked
            .reshape([n, 4, B * C])
            .sum_dim(1)
            .reshape([n, B * C])
            .transpose()
            .reshape([B, C, 600, 600])
    });
}
