//! The shipped models on the 11 real Oxford Radar RobotCar scans in `www/samples/` (issue 15):
//! the first model, trained on the first simulator's raw 8-bit values, answers p ~ 0.5 to real
//! radar; the shipped default must decide (free along the line of sight, no occupied silence)
//! and hold more strict detections than it. Issue 15's own bar (>= 70% of strict detections
//! called occupied) is not met yet by the shipped model (`results/real/real-eval.md`), so this
//! test holds what is true today and fails if it regresses. The proxies are those of
//! `radar-ism-lab real-eval` (`radar_ism::proxy`).

#![cfg(not(target_arch = "wasm32"))]

use radar_ism::geometry::PolarToCartesian;
use radar_ism::navtech::NavtechScan;
use radar_ism::proxy::{ProxyCounts, ProxyMasks};
use radar_ism::zoo::{Zoo, infer_scans};
use std::path::Path;

fn real_scans() -> Vec<NavtechScan> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("www/samples/oxford-radar-robotcar");
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    paths.sort();
    assert_eq!(paths.len(), 11, "the 11 Oxford samples");
    // Every other scan keeps the test short; the command covers all 11.
    paths
        .iter()
        .step_by(2)
        .map(|p| NavtechScan::decode_png(&std::fs::read(p).unwrap(), None).unwrap())
        .collect()
}

fn proxies(zoo: &Zoo, id: &str, scans: &[NavtechScan]) -> ((f64, f64, f64), f64) {
    let m = zoo.model(id).unwrap();
    let cfg = m.model.config().clone();
    let sampler = PolarToCartesian::new(cfg.polar, cfg.cartesian);
    let mut total = ProxyCounts::default();
    let mut spread = 0.0;
    for s in scans {
        let polar = s.to_polar_grid(&cfg.polar).unwrap();
        let maps = infer_scans(&m, &[&polar]).unwrap();
        total.merge(&ProxyCounts::of(maps[0].p(), &ProxyMasks::of(s, &sampler).unwrap()));
        let inside: Vec<f32> =
            maps[0].p().iter().zip(&sampler.inside).filter(|(_, i)| **i).map(|(p, _)| *p).collect();
        spread += inside.iter().map(|p| (p - 0.5).abs() as f64).sum::<f64>() / inside.len() as f64;
    }
    (total.fractions(), spread / scans.len() as f64)
}

#[test]
fn the_shipped_model_reads_real_radar_where_the_first_one_said_unknown() {
    let zoo =
        Zoo::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("www/models/index.json")).unwrap();
    let scans = real_scans();
    let (old, old_spread) = proxies(&zoo, "deep-ism:fast-v1", &scans);
    let (new, new_spread) = proxies(&zoo, "deep-ism", &scans);
    // The first model: p within a hair of 0.5 everywhere, no detection held.
    assert!(
        old.0 < 0.01 && old_spread < 0.05,
        "fast-v1: held {:.3}, mean |p - 0.5| {old_spread:.3}",
        old.0
    );
    // The shipped model decides: free where the radar sees through, unknown behind.
    assert!(
        new_spread > 2.0 * old_spread.max(0.01),
        "mean |p - 0.5| {new_spread:.3} (fast-v1 {old_spread:.3})"
    );
    assert!(new.0 > old.0, "detections held {:.3} (fast-v1 {:.3})", new.0, old.0);
    assert!(new.1 >= 0.80, "line of sight not occupied {:.3}", new.1);
    assert!(new.2 < 0.10, "silent cells occupied {:.3}", new.2);
}
