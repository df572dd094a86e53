//! The shipped weights (`www/models/`) decode into their architecture and reproduce the
//! validation IoU recorded beside them on fixed frames. Refresh the record with
//! `RADAR_ISM_BLESS=1 cargo test --release --test shipped_model` after retraining.

#![cfg(not(target_arch = "wasm32"))]

use radar_ism::eval::{Confusion, Masks, score_frame};
use radar_ism::sim::{Dataset, SimConfig, Split};
use radar_ism::zoo::{Zoo, infer};
use std::path::Path;

#[test]
fn shipped_weights_decode_and_give_the_recorded_validation_iou() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("www/models");
    let zoo =
        Zoo::load(&dir.join("index.json")).expect("www/models/index.json lists the shipped models");
    for id in zoo.method_ids() {
        let m = zoo.model(&id).unwrap_or_else(|e| panic!("{id}: {e}"));
        let cfg = m.model.config().clone();
        let ds = Dataset::new(
            SimConfig { polar: cfg.polar, cartesian: cfg.cartesian, ..SimConfig::default() },
            Split::Validation,
            1,
        )
        .unwrap();
        let frames: Vec<_> = [0usize, 7, 14, 21].iter().map(|&i| ds.frame(i).unwrap()).collect();
        let maps = infer(&m, &frames).unwrap();
        let masks = Masks::new(&cfg.cartesian, cfg.polar.max_range_m());
        let mut c = Confusion::default();
        for (f, o) in frames.iter().zip(&maps) {
            assert!(o.gamma().iter().all(|g| g.is_finite() && *g > 0.0));
            let pred: Vec<bool> = o.p().iter().map(|&p| p > 0.5).collect();
            c.merge(
                &score_frame(&pred, &f.labels, &f.observability, &f.truth, &masks)
                    .unwrap()
                    .observed,
            );
        }
        let got = [c.iou_occupied(), c.iou_free()];
        let record = dir.join(format!("{}.validation.json", id.replace(':', "_")));
        if std::env::var("RADAR_ISM_BLESS").is_ok() {
            std::fs::write(&record, serde_json::to_string_pretty(&serde_json::json!({"split": "validation", "seed": 1, "frames": [0, 7, 14, 21], "occupied_iou": got[0], "free_iou": got[1]})).unwrap()).unwrap();
        }
        let want: serde_json::Value = serde_json::from_slice(
            &std::fs::read(&record).unwrap_or_else(|_| panic!("{} is missing", record.display())),
        )
        .unwrap();
        assert!(
            (got[0] - want["occupied_iou"].as_f64().unwrap()).abs() < 1e-3,
            "{id}: occupied IoU {} vs recorded {}",
            got[0],
            want["occupied_iou"]
        );
        assert!(
            (got[1] - want["free_iou"].as_f64().unwrap()).abs() < 1e-3,
            "{id}: free IoU {} vs recorded {}",
            got[1],
            want["free_iou"]
        );
    }
}

/// Issue 5's calibration claim for the shipped default model, on a few validation frames: in
/// the occluded cells where gamma is largest the model says "unknown" (p near 0.5), far more
/// than on observed cells; and the report's deciles cover every occluded cell once.
#[test]
fn where_the_shipped_model_is_unsure_in_occluded_space_p_sits_near_one_half() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("www/models");
    let zoo = Zoo::load(&dir.join("index.json")).unwrap();
    let model = zoo.model("deep-ism").unwrap();
    let ds = Dataset::new(SimConfig::default(), Split::Validation, 1).unwrap();
    let ev = radar_ism::scoring::evaluate(
        &[radar_ism::scoring::Method::Deep(Box::new(model))],
        &ds,
        3,
        None,
        &|| {},
    )
    .unwrap();
    let r = &ev.occluded_calibration[0];
    assert_eq!(r.bins.len(), 10, "{:?}", r.bins);
    assert_eq!(r.bins.iter().map(|b| b.cells).sum::<u64>(), r.cells);
    assert!(
        r.bins.windows(2).all(|w| w[0].gamma_hi <= w[1].gamma_lo + 1e-9),
        "deciles in increasing gamma"
    );
    assert!(
        r.bins
            .iter()
            .all(|b| (0.0..=1.0).contains(&b.mean_p) && (0.0..=1.0).contains(&b.truth_occupied))
    );
    // 0.009 on the 1000 test frames (MODEL.md), 0.353 on observed cells.
    assert!(
        r.uncertain_half_mean_gap < 0.05,
        "uncertain half of occluded cells: mean |p - 0.5| = {}",
        r.uncertain_half_mean_gap
    );
    assert!(
        r.observed_mean_gap > 4.0 * r.uncertain_half_mean_gap,
        "observed {} vs occluded {}",
        r.observed_mean_gap,
        r.uncertain_half_mean_gap
    );
}
