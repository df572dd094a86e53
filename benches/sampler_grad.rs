//! Times the polar transformer unit's forward and backward pass on the autodiff CPU backend,
//! for the two gather layouts (channels-major rows vs cell-major rows).
use burn::tensor::{Distribution, Int, Tensor, TensorData};
use radar_ism::geometry::{CartesianGrid, PolarGrid, PolarToCartesian};
use std::time::Instant;

fn main() {
    let backend = std::env::args().skip(1).find(|a| !a.starts_with("--")).unwrap_or_else(|| "flex".into());
    let d = radar_ism::train::cpu_device(&backend, true).unwrap();
    let s = PolarToCartesian::new(PolarGrid::paper(), CartesianGrid::paper());
    let n = s.cartesian.len();
    let idx = Tensor::<1, Int>::from_data(TensorData::new(s.index.iter().map(|&i| i as i64).collect::<Vec<_>>(), [4 * n]), &d);
    let w3 = Tensor::<3>::from_data(TensorData::new(s.weight.clone(), [1, n, 4]), &d);
    let w2 = Tensor::<2>::from_data(TensorData::new(s.weight.clone(), [4 * n, 1]), &d);
    let (b, c) = (4usize, 8usize);
    for round in 0..2 {
        let x = Tensor::<4>::random([b, c, 400, 300], Distribution::Default, &d).require_grad();
        let t = Instant::now();
        let flat: Tensor<2> = x.clone().reshape([b * c, 400 * 300]);
        let y = flat.select(1, idx.clone()).reshape([b * c, n, 4]).mul(w3.clone()).sum_dim(2);
        let loss = y.sum();
        let f = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let g = loss.backward();
        let _ = x.grad(&g).unwrap().into_data();
        let bw = t.elapsed().as_secs_f64() * 1e3;
        if round == 1 { println!("channel rows: forward {f:.0} ms, backward {bw:.0} ms"); }

        let x = Tensor::<4>::random([b, c, 400, 300], Distribution::Default, &d).require_grad();
        let t = Instant::now();
        let rows: Tensor<2> = x.clone().reshape([b * c, 400 * 300]).transpose(); // [cells, b*c]
        let picked = rows.select(0, idx.clone()).mul(w2.clone()); // [4n, b*c]
        let y = picked.reshape([n, 4, b * c]).sum_dim(1).reshape([n, b * c]).transpose().reshape([b, c, 600, 600]);
        let loss = y.sum();
        let f = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let g = loss.backward();
        let _ = x.grad(&g).unwrap().into_data();
        let bw = t.elapsed().as_secs_f64() * 1e3;
        if round == 1 { println!("cell rows: forward {f:.0} ms, backward {bw:.0} ms"); }
    }
}
