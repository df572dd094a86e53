//! Tuning and scoring of the classical detectors over a split (native only; the detectors
//! themselves live in `cfar` and run in wasm too). Grid search maximises the mean IoU on the
//! training split, as the paper did.

use crate::cfar::{CaCfar, Detector, OsCfar, StaticThreshold};
use crate::error::{Error, Result};
use crate::eval::{Masks, Scores, score_frame};
use crate::geometry::PolarToCartesian;
use crate::sim::{Dataset, Frame};
use rayon::prelude::*;

/// The candidate parameters of each detector.
pub fn grid() -> Vec<(&'static str, Vec<Detector>)> {
    let pfas = [1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 1e-4];
    let mut ca1 = Vec::new();
    let mut os = Vec::new();
    for &guard in &[1usize, 2, 4] {
        for &train in &[4usize, 8, 16, 32] {
            for &pfa in &pfas {
                ca1.push(Detector::Cfar1dPolar(CaCfar { guard, train, pfa }));
            }
        }
        for &train in &[8usize, 16] {
            for &rank in &[0.5, 0.75] {
                for &pfa in &pfas {
                    os.push(Detector::OsCfar1d(OsCfar { guard, train, rank, pfa }));
                }
            }
        }
    }
    let mut ca2 = Vec::new();
    for &guard in &[1usize, 2, 3] {
        for &train in &[1usize, 2, 4] {
            for &pfa in &pfas {
                ca2.push(Detector::Cfar2dCartesian(CaCfar { guard, train, pfa }));
            }
        }
    }
    let st = (10..=40)
        .map(|k| Detector::StaticThreshold(StaticThreshold { threshold: k as f64 * 0.02 }))
        .collect();
    vec![
        ("cfar-1d-polar", ca1),
        ("cfar-2d-cartesian", ca2),
        ("static-threshold", st),
        ("os-cfar-1d", os),
    ]
}

/// Scores `detectors` on `frames`, returning one set of counts per detector.
pub fn score(
    detectors: &[Detector],
    frames: &[Frame],
    sampler: &PolarToCartesian,
    span_db: f64,
) -> Result<Vec<Scores>> {
    let masks = Masks::new(&sampler.cartesian, sampler.polar.max_range_m());
    let per_frame: Vec<Vec<Scores>> = frames
        .par_iter()
        .map(|f| {
            detectors
                .iter()
                .map(|d| {
                    score_frame(
                        &d.detect(&f.scan, sampler, span_db)?,
                        &f.labels,
                        &f.observability,
                        &f.truth,
                        &masks,
                    )
                })
                .collect::<Result<Vec<_>>>()
        })
        .collect::<Result<_>>()?;
    let mut total = vec![Scores::default(); detectors.len()];
    for s in per_frame {
        for (t, x) in total.iter_mut().zip(&s) {
            t.merge(x);
        }
    }
    Ok(total)
}

/// The grid search's pick for one detector family.
#[derive(Debug, Clone)]
pub struct Tuned {
    /// The family (`cfar-1d-polar`, ...).
    pub id: &'static str,
    /// The candidate with the highest mean IoU on the tuning frames (the first of equals).
    pub detector: Detector,
    /// Its confusion against the labels on observed cells.
    pub observed: crate::eval::Confusion,
    /// How many candidates were tried.
    pub candidates: usize,
}

/// Grid search over [`grid`]: for each family, the candidate of highest mean IoU on `frames`
/// (the paper's choice), calling `tried` after each candidate (for a progress bar).
pub fn tune(
    frames: &[Frame],
    sampler: &PolarToCartesian,
    span_db: f64,
    tried: &dyn Fn(),
) -> Result<Vec<Tuned>> {
    let mut out = Vec::new();
    for (id, candidates) in grid() {
        let mut best: Option<(f64, Detector, crate::eval::Confusion)> = None;
        for d in &candidates {
            let s = score(std::slice::from_ref(d), frames, sampler, span_db)?[0];
            let m = s.observed.iou_mean();
            if best.as_ref().is_none_or(|b| m > b.0) {
                best = Some((m, *d, s.observed));
            }
            tried();
        }
        let (_, detector, observed) =
            best.ok_or_else(|| Error::data(format!("no candidates for {id}")))?;
        out.push(Tuned { id, detector, observed, candidates: candidates.len() });
    }
    Ok(out)
}

/// Generates `count` frames of a data set in parallel, one per drive (so that tuning sees as
/// many towns, styles and sensors as frames), each at a different point of its drive.
pub fn frames(ds: &Dataset, count: usize) -> Result<Vec<Frame>> {
    let per = ds.config.frames_per_drive;
    (0..count).into_par_iter().map(|i| ds.frame(i * per + (i * 7) % per)).collect()
}
