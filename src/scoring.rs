//! Table I over a split: every method, classical or deep, scored with the paper's IoU protocol
//! ([`crate::eval`]) against the lidar labels and the true occupancy, with the deep models'
//! calibration and uncertainty reports and pictures like the paper's Fig. 5 (native only).

use crate::cfar::{DEFAULT_SPAN_DB, Detector};
use crate::datasets::FrameSource;
use crate::error::Result;
use crate::eval::{
    Calibration, Confusion, GammaBin, Masks, OccludedCalibration, RocHistogram, Row, Scores,
    score_frame,
};
use crate::figures::{self, Picture};
use crate::geometry::{CartesianMap, PolarToCartesian};
use crate::labels::observability::{OBSERVED, UNOBSERVED};
use crate::model::IsmMap;
use crate::render::Colormap;
use crate::sim::Frame;
use crate::zoo::{DeepModel, infer};
use rayon::prelude::*;
use std::path::Path;

/// A method to score.
#[derive(Debug)]
pub enum Method {
    /// A classical detector.
    Detector(Detector),
    /// A deep model (boxed: it is much larger than a detector).
    Deep(Box<DeepModel>),
}

impl Method {
    fn id(&self) -> String {
        match self {
            Method::Detector(d) => d.id().to_string(),
            Method::Deep(m) => m.id.clone(),
        }
    }
}

/// The three tables of an evaluation.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Observed cells against the labels.
    pub observed: Vec<Row>,
    /// All in-range cells against the truth.
    pub truth: Vec<Row>,
    /// Occluded cells against the truth.
    pub occluded: Vec<Row>,
    /// Deep models only: `p` against the truth in occluded cells, by deciles of `gamma`.
    pub occluded_calibration: Vec<OccludedReport>,
    /// Each method's counts on observed cells, frame by frame (`[method][frame]`, the methods'
    /// order), for intervals ([`crate::eval::paired_bootstrap`]).
    pub per_frame_observed: Vec<Vec<Confusion>>,
    /// The drive of each frame ([`FrameSource::drive`]).
    pub drives: Vec<usize>,
    /// Deep models only: the reliability of `p` on observed cells against the labels (method
    /// id, bins), what a reliability diagram draws.
    pub observed_calibration: Vec<(String, Calibration)>,
}

/// How a deep model's `p` sits against the truth in occluded cells (o = 0 or 2), by how
/// uncertain the model says it is.
#[derive(Debug, Clone, serde::Serialize)]
pub struct OccludedReport {
    /// Method id.
    pub method: String,
    /// Occluded cells scored.
    pub cells: u64,
    /// Fraction of them truly occupied (what a p calibrated to the truth would average).
    pub truth_occupied: f64,
    /// Expected calibration error of `p` against the truth in occluded cells.
    pub ece_truth: f64,
    /// Mean `|p - 0.5|` over the occluded cells of the upper five deciles of `gamma`: near 0
    /// where the model, unsure, says "unknown".
    pub uncertain_half_mean_gap: f64,
    /// Mean `|p - 0.5|` over observed cells, for comparison.
    pub observed_mean_gap: f64,
    /// Fraction of unobserved cells (o = 0) with p in (0.5, 0.51]: "unknown" to gamma and to a
    /// Bayes update's first frame, but a bare p > 0.5 calls them occupied, and a map fusing
    /// many frames adds their small bias up.
    pub unobserved_just_above_half: f64,
    /// Deciles of `gamma` among occluded cells, in increasing `gamma`.
    pub bins: Vec<GammaBin>,
}

/// Scores `methods` on frames `0..count` of `source` (a simulated split or labelled folders);
/// `tick` is called once per frame. With `png`, writes Fig. 5-like pictures of the first frames
/// there (the charts of [`Evaluation::observed_calibration`] and
/// [`OccludedReport::bins`] are the caller's to draw). Where `source` has no true occupancy (real drives), only the table against the lidar
/// labels is filled: the truth and occluded tables and the occluded calibration stay empty.
pub fn evaluate(
    methods: &[Method],
    source: &dyn FrameSource,
    count: usize,
    png: Option<&Path>,
    tick: &(dyn Fn() + Sync),
) -> Result<Evaluation> {
    let (polar, cartesian) = source.grids();
    let sampler = PolarToCartesian::new(polar, cartesian);
    let masks = Masks::new(&sampler.cartesian, sampler.polar.max_range_m());
    let has_truth = source.has_truth();
    let mut scores = vec![Scores::default(); methods.len()];
    let mut per_frame_observed: Vec<Vec<Confusion>> =
        vec![Vec::with_capacity(count); methods.len()];
    let mut rocs: Vec<RocHistogram> =
        methods.iter().map(|_| RocHistogram::new(0.0, 8.0, 4000)).collect();
    let mut cals: Vec<Calibration> = methods.iter().map(|_| Calibration::new(10)).collect();
    let mut occluded_cals: Vec<OccludedCalibration> =
        methods.iter().map(|_| OccludedCalibration::new(0.0, 8.0, 4000)).collect();
    let mut observed_gap: Vec<(f64, u64)> = vec![(0.0, 0); methods.len()];
    let mut just_above_half: Vec<(u64, u64)> = vec![(0, 0); methods.len()];
    if let Some(dir) = png {
        crate::files::create_folder(dir)?;
    }
    let chunk = 32;
    for start in (0..count).step_by(chunk) {
        let frames: Vec<Frame> = (start..(start + chunk).min(count))
            .into_par_iter()
            .map(|i| source.frame(i))
            .collect::<Result<_>>()?;
        let mut maps: Vec<Vec<Vec<bool>>> = Vec::new(); // [method][frame]
        for (mi, m) in methods.iter().enumerate() {
            match m {
                Method::Detector(d) => {
                    let det: Vec<Vec<bool>> = frames
                        .par_iter()
                        .map(|f| d.detect(&f.scan, &sampler, DEFAULT_SPAN_DB))
                        .collect::<Result<_>>()?;
                    maps.push(det);
                }
                Method::Deep(model) => {
                    let out = infer(model, &frames)?;
                    for (f, o) in frames.iter().zip(&out) {
                        f.labels.ensure_on("a frame's labels", o.grid())?;
                        for c in 0..f.labels.len() {
                            if masks.vehicle[c] || !masks.in_range[c] {
                                continue;
                            }
                            rocs[mi].add(o.gamma()[c] as f64, f.observability[c] != OBSERVED);
                            if f.observability[c] == OBSERVED {
                                cals[mi].add(o.p()[c] as f64, f.labels[c] == 1);
                                observed_gap[mi].0 += (o.p()[c] as f64 - 0.5).abs();
                                observed_gap[mi].1 += 1;
                            } else {
                                if f.observability[c] == UNOBSERVED {
                                    let p = o.p()[c];
                                    just_above_half[mi].0 += (p > 0.5 && p <= 0.51) as u64;
                                    just_above_half[mi].1 += 1;
                                }
                                occluded_cals[mi].add(
                                    o.gamma()[c] as f64,
                                    o.p()[c] as f64,
                                    f.truth[c] == 1,
                                );
                            }
                        }
                    }
                    if let (Some(dir), true) = (png, start == 0) {
                        for (k, o) in out.iter().enumerate().take(4) {
                            deep_pictures(dir, k, &model.id, o, &sampler)?;
                        }
                    }
                    maps.push(
                        out.into_iter().map(|o| o.p().iter().map(|&p| p > 0.5).collect()).collect(),
                    );
                }
            }
        }
        for (mi, per_frame) in maps.iter().enumerate() {
            for (f, pred) in frames.iter().zip(per_frame) {
                let s = score_frame(pred, &f.labels, &f.observability, &f.truth, &masks)?;
                per_frame_observed[mi].push(s.observed);
                scores[mi].merge(&s);
            }
        }
        if let (Some(dir), true) = (png, start == 0) {
            for (k, f) in frames.iter().enumerate().take(4) {
                let mut row = vec![
                    figures::cartesian_radar(&sampler, &f.scan)?,
                    figures::label_map(&f.labels, &f.observability)?.mask_outside(&sampler.inside),
                ];
                for per_frame in &maps {
                    let occ = CartesianMap::new(
                        sampler.cartesian,
                        per_frame[k].iter().map(|&b| b as u8).collect(),
                    )?;
                    row.push(figures::binary_map(&occ)?.mask_outside(&sampler.inside));
                }
                crate::files::write_atomic(
                    &dir.join(format!("frame{k}_methods.png")),
                    &Picture::row(&row)?.png()?,
                )?;
            }
            let names: Vec<String> = methods.iter().map(Method::id).collect();
            let readme = format!(
                "frameK_methods.png: scan (Cartesian), lidar labels, then each method's map (white occupied, black free), in this order: {}\n\
                     frameK_MODEL_uncertainty.png: p, gamma (0 to 2), then occupied / free / unknown at the 25th, 50th and 75th percentile of gamma (Fig. 5(d))\n\
                     MODEL_reliability.png: observed cells, per bin of p the fraction labelled occupied (bars) and the bin's mean p (dots), against the diagonal\n\
                     MODEL_occluded_calibration.png: occluded cells, per decile of gamma (most certain left) the mean p and the fraction truly occupied; p = 0.5 is unknown\n",
                names.join(", ")
            );
            crate::files::write_atomic(&dir.join("README.txt"), readme.as_bytes())?;
        }
        for _ in 0..frames.len() {
            tick();
        }
    }
    let mut ev = Evaluation {
        observed: Vec::new(),
        truth: Vec::new(),
        occluded: Vec::new(),
        occluded_calibration: Vec::new(),
        per_frame_observed,
        drives: (0..count).map(|i| source.drive(i)).collect(),
        observed_calibration: Vec::new(),
    };
    for (mi, m) in methods.iter().enumerate() {
        let id = m.id();
        let mut row = Row::new(&id, &scores[mi].observed);
        if let Method::Deep(_) = m {
            row.auroc_occlusion = Some(rocs[mi].auroc());
            row.ece = Some(cals[mi].ece());
            ev.observed_calibration.push((id.clone(), cals[mi].clone()));
            if !has_truth {
                ev.observed.push(row);
                continue;
            }
            let oc = &occluded_cals[mi];
            let bins = oc.quantile_bins(10);
            let upper = &bins[bins.len() / 2..];
            let upper_cells: u64 = upper.iter().map(|b| b.cells).sum();
            let report = OccludedReport {
                method: id.clone(),
                cells: oc.cells(),
                truth_occupied: oc.truth_occupied(),
                ece_truth: oc.against_truth.ece(),
                uncertain_half_mean_gap: upper
                    .iter()
                    .map(|b| b.mean_gap * b.cells as f64)
                    .sum::<f64>()
                    / upper_cells.max(1) as f64,
                observed_mean_gap: observed_gap[mi].0 / observed_gap[mi].1.max(1) as f64,
                unobserved_just_above_half: just_above_half[mi].0 as f64
                    / just_above_half[mi].1.max(1) as f64,
                bins,
            };
            ev.occluded_calibration.push(report);
        }
        ev.observed.push(row);
        if !has_truth {
            continue;
        }
        ev.truth.push(Row::new(&id, &scores[mi].truth));
        ev.occluded.push(Row::new(&id, &scores[mi].occluded));
    }
    Ok(ev)
}

/// Fig. 5(d): segmentation into occupied / free / unknown at increasing gamma thresholds, beside
/// p and gamma.
fn deep_pictures(
    dir: &Path,
    k: usize,
    id: &str,
    o: &IsmMap,
    sampler: &PolarToCartesian,
) -> Result<()> {
    let g = sampler.cartesian;
    let mut row = vec![
        figures::heat_map(&g, o.p(), Colormap::Greys, 0.0, 1.0)?.mask_outside(&sampler.inside),
        figures::heat_map(&g, o.gamma(), Colormap::Inferno, 0.0, 2.0)?
            .mask_outside(&sampler.inside),
    ];
    let mut sorted: Vec<f32> = o.gamma().to_vec();
    sorted.sort_by(f32::total_cmp);
    for q in [0.25, 0.5, 0.75] {
        let t = sorted[((sorted.len() - 1) as f64 * q) as usize];
        let seg = crate::render::segmentation_rgba(&crate::render::segment::classify(
            o.p(),
            o.gamma(),
            t,
        ));
        row.push(
            Picture { width: g.width, height: g.height, rgba: seg }.mask_outside(&sampler.inside),
        );
    }
    crate::files::write_atomic(
        &dir.join(format!("frame{k}_{}_uncertainty.png", id.replace(':', "_"))),
        &Picture::row(&row)?.png()?,
    )?;
    Ok(())
}
