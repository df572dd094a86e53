//! The same API checks in headless Chromium, with WebGPU where the browser has it
//! (`wasm-pack test --headless --chrome --release --features wgpu`, as `make
//! test-wasm-browser` runs them).
//!
//! Built with the `wgpu` feature only: without it (`make test-wasm-node`'s build) the file
//! would be linked for wasm only to be skipped (browser tests do not run in Node).
#![cfg(all(target_arch = "wasm32", feature = "wgpu"))]

use radar_ism::wasm;

mod wasm_common;
use wasm_bindgen_test::*;
use wasm_common::{f32a, num, obj, u8a};

wasm_bindgen_test_configure!(run_in_browser);

#[wasm_bindgen_test]
fn probit_head_runs_in_the_browser() {
    let p = wasm::probit_analytic(f32a(&[0.0, 2.0]), f32a(&[0.0, 1e6])).unwrap();
    assert_eq!(p[0], 0.5);
    assert!((p[1] - 0.5).abs() < 1e-3);
    assert!(wasm::probit_analytic(f32a(&[0.0]), f32a(&[f32::INFINITY])).is_err());
}

#[wasm_bindgen_test]
fn resampling_runs_in_the_browser() {
    let cart = wasm::polar_to_cartesian(
        f32a(&vec![0.5f32; 32 * 24]),
        num(32.0),
        num(24.0),
        num(1.0),
        num(40.0),
        num(1.0),
    )
    .unwrap();
    assert!((cart[20 * 40 + 20] - 0.5).abs() < 1e-6);
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn options(backend: &str) -> wasm_bindgen::JsValue {
    let cfg: serde_json::Value = serde_json::from_str(include_str!("fixtures/tiny.json")).unwrap();
    obj(serde_json::json!({ "backend": backend, "config": cfg }))
}

async fn probability(backend: &str) -> (String, Option<String>, Vec<f32>) {
    let ism = wasm::Ism::create(u8a(include_bytes!("fixtures/tiny.bpk")), options(backend))
        .await
        .unwrap();
    let scan = f32s(include_bytes!("fixtures/tiny_scan.f32"));
    let map = ism
        .infer(js_sys::Float32Array::from(scan.as_slice()).into(), num(32.0), num(24.0))
        .await
        .unwrap();
    (ism.backend(), ism.fallback_reason(), map.probability())
}

#[wasm_bindgen_test]
async fn cpu_inference_in_the_browser_equals_native() {
    let (backend, _, p) = probability("cpu").await;
    assert_eq!(backend, "cpu");
    let want = f32s(include_bytes!("fixtures/tiny_p.f32"));
    let worst = p.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "{worst}");
}

/// With the `wgpu` feature and Chromium's `--enable-unsafe-webgpu`, WebGPU runs on the
/// SwiftShader adapter and must agree with the CPU; `auto` lands on WebGPU and says nothing.
#[wasm_bindgen_test]
async fn webgpu_agrees_with_the_cpu() {
    let (backend, why, gpu) = probability("auto").await;
    assert_eq!(backend, "webgpu", "auto fell back: {why:?}");
    assert!(why.is_none());
    let (_, _, cpu) = probability("cpu").await;
    let worst = gpu.iter().zip(&cpu).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-3, "webgpu vs cpu {worst}");
}

/// A GPU lost mid-stream: the failing inference is redone on the CPU, later ones stay there,
/// and `fallbackReason` says what happened.
#[wasm_bindgen_test]
async fn a_gpu_lost_mid_stream_falls_back_to_the_cpu_and_carries_on() {
    let ism =
        wasm::Ism::create(u8a(include_bytes!("fixtures/tiny.bpk")), options("auto")).await.unwrap();
    assert_eq!(ism.backend(), "webgpu");
    let scan = f32s(include_bytes!("fixtures/tiny_scan.f32"));
    let input = || -> wasm_bindgen::JsValue { js_sys::Float32Array::from(scan.as_slice()).into() };
    let first = ism.infer(input(), num(32.0), num(24.0)).await.unwrap().probability();
    ism.simulate_gpu_loss();
    let during = ism
        .infer(input(), num(32.0), num(24.0))
        .await
        .expect("the frame the GPU was lost on is redone on the CPU")
        .probability();
    assert_eq!(ism.backend(), "cpu");
    assert!(ism.fallback_reason().unwrap().contains("WebGPU failed while streaming"));
    let after = ism.infer(input(), num(32.0), num(24.0)).await.unwrap().probability();
    let want = f32s(include_bytes!("fixtures/tiny_p.f32"));
    for p in [&during, &after] {
        let worst = p.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "cpu after the loss {worst}");
    }
    let worst = first.iter().zip(&during).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-3, "webgpu before vs cpu after {worst}");
}
