//! The paper's evaluation protocol (section IV-B, Table I): IoU of the occupied class and of the
//! free class, and their mean, over observed cells (`o = 1`), with a 2 m x 2 m square at the map's
//! centre (the vehicle) treated as unobserved. Counts are **accumulated over the whole split**
//! (not averaged per frame).
//!
//! Because the simulator knows the truth, the same counts are also taken against the true
//! occupancy in every cell within radar range, and in occluded cells alone (`o = 0` or `2`).
//! For models with uncertainty: AUROC of `gamma` separating occluded from observed cells, and
//! the expected calibration error of `p` on observed cells, with its reliability diagram, and `p`
//! against the truth in occluded cells by deciles of `gamma` ([`OccludedCalibration`]).

use crate::error::Result;
use crate::geometry::{CartesianGrid, CartesianMap};

/// A 2x2 confusion matrix with occupied as the positive class.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Confusion {
    /// Predicted occupied, occupied.
    pub tp: u64,
    /// Predicted occupied, free.
    pub fp: u64,
    /// Predicted free, occupied.
    pub fn_: u64,
    /// Predicted free, free.
    pub tn: u64,
}

impl Confusion {
    /// Adds one cell.
    pub fn add(&mut self, predicted: bool, actual: bool) {
        match (predicted, actual) {
            (true, true) => self.tp += 1,
            (true, false) => self.fp += 1,
            (false, true) => self.fn_ += 1,
            (false, false) => self.tn += 1,
        }
    }

    /// Adds another matrix.
    pub fn merge(&mut self, o: &Confusion) {
        self.tp += o.tp;
        self.fp += o.fp;
        self.fn_ += o.fn_;
        self.tn += o.tn;
    }

    /// IoU of the occupied class: `TP / (TP + FP + FN)`.
    pub fn iou_occupied(&self) -> f64 {
        ratio(self.tp, self.tp + self.fp + self.fn_)
    }

    /// IoU of the free class: `TN / (TN + FN + FP)`.
    pub fn iou_free(&self) -> f64 {
        ratio(self.tn, self.tn + self.fn_ + self.fp)
    }

    /// Mean of the two IoUs.
    pub fn iou_mean(&self) -> f64 {
        0.5 * (self.iou_occupied() + self.iou_free())
    }

    /// Cells counted.
    pub fn total(&self) -> u64 {
        self.tp + self.fp + self.fn_ + self.tn
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 { 0.0 } else { a as f64 / b as f64 }
}

/// Per-cell masks of a grid shared by all frames: the vehicle square and the radar's reach.
#[derive(Debug, Clone)]
pub struct Masks {
    /// Cells of the 2 m x 2 m vehicle square at the centre.
    pub vehicle: Vec<bool>,
    /// Cells within radar range.
    pub in_range: Vec<bool>,
}

impl Masks {
    /// The masks of `grid` for a radar of reach `range_m`.
    pub fn new(grid: &CartesianGrid, range_m: f64) -> Self {
        let mut vehicle = vec![false; grid.len()];
        let mut in_range = vec![false; grid.len()];
        for r in 0..grid.height {
            for c in 0..grid.width {
                let (x, y) = grid.cell_centre_m(r, c);
                vehicle[r * grid.width + c] = x.abs() < 1.0 && y.abs() < 1.0;
                in_range[r * grid.width + c] = (x * x + y * y).sqrt() <= range_m;
            }
        }
        Self { vehicle, in_range }
    }
}

/// Counts of one or more frames for the three regions.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Scores {
    /// Observed cells against the labels.
    pub observed: Confusion,
    /// All cells in range against the truth.
    pub truth: Confusion,
    /// Occluded cells in range against the truth.
    pub occluded: Confusion,
}

impl Scores {
    /// Adds another set of counts.
    pub fn merge(&mut self, o: &Scores) {
        self.observed.merge(&o.observed);
        self.truth.merge(&o.truth);
        self.occluded.merge(&o.occluded);
    }
}

/// Scores one predicted binary map (`predicted[c]` true = occupied) of one frame against its
/// labels, observability and truth, which must share one grid (the masks' and the prediction's).
pub fn score_frame(
    predicted: &[bool],
    labels: &CartesianMap<u8>,
    observability: &CartesianMap<u8>,
    truth: &CartesianMap<u8>,
    masks: &Masks,
) -> Result<Scores> {
    use crate::sim::lidar::observability::OBSERVED;
    labels.ensure_grid("observability", observability)?;
    labels.ensure_grid("truth", truth)?;
    let g = labels.grid();
    crate::error::ensure_len(
        "predicted map",
        predicted.len(),
        g.len(),
        &format!("{} x {} cells", g.height, g.width),
    )?;
    crate::error::ensure_len("masks", masks.vehicle.len(), g.len(), "one per cell")?;
    let mut s = Scores::default();
    for c in 0..predicted.len() {
        if masks.vehicle[c] || !masks.in_range[c] {
            continue;
        }
        let p = predicted[c];
        if observability[c] == OBSERVED {
            s.observed.add(p, labels[c] == 1);
        }
        s.truth.add(p, truth[c] == 1);
        if observability[c] != OBSERVED {
            s.occluded.add(p, truth[c] == 1);
        }
    }
    Ok(s)
}

/// The bin of `v` among `n` equal-width bins over `[lo, hi]`, values outside clamped.
fn histogram_bin(lo: f64, hi: f64, n: usize, v: f64) -> usize {
    (((v - lo) / (hi - lo) * n as f64).floor().max(0.0) as usize).min(n - 1)
}

/// Area under the ROC curve of `score` separating positives from negatives (ties count half),
/// from histograms of `bins` equal-width bins over `[lo, hi]`; exact up to the binning.
#[derive(Debug, Clone)]
pub struct RocHistogram {
    lo: f64,
    hi: f64,
    positives: Vec<u64>,
    negatives: Vec<u64>,
}

impl RocHistogram {
    /// An empty histogram over `[lo, hi]` (values outside are clamped).
    pub fn new(lo: f64, hi: f64, bins: usize) -> Self {
        Self { lo, hi, positives: vec![0; bins], negatives: vec![0; bins] }
    }

    fn bin(&self, v: f64) -> usize {
        histogram_bin(self.lo, self.hi, self.positives.len(), v)
    }

    /// Adds one value.
    pub fn add(&mut self, value: f64, positive: bool) {
        let b = self.bin(value);
        if positive { self.positives[b] += 1 } else { self.negatives[b] += 1 }
    }

    /// AUROC: the probability that a random positive scores above a random negative.
    pub fn auroc(&self) -> f64 {
        let (p, n): (u64, u64) = (self.positives.iter().sum(), self.negatives.iter().sum());
        if p == 0 || n == 0 {
            return 0.5;
        }
        let mut below = 0u64;
        let mut area = 0.0;
        for b in 0..self.positives.len() {
            area += self.positives[b] as f64 * (below as f64 + 0.5 * self.negatives[b] as f64);
            below += self.negatives[b];
        }
        area / (p as f64 * n as f64)
    }
}

/// Reliability of probabilities: per confidence bin, the mean prediction and the observed
/// frequency, and the expected calibration error.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Calibration {
    /// Cells per bin.
    pub count: Vec<u64>,
    /// Sum of predicted probabilities per bin.
    pub sum_p: Vec<f64>,
    /// Occupied cells per bin.
    pub positives: Vec<u64>,
}

impl Calibration {
    /// `bins` equal-width bins over `[0, 1]`.
    pub fn new(bins: usize) -> Self {
        Self { count: vec![0; bins], sum_p: vec![0.0; bins], positives: vec![0; bins] }
    }

    /// Adds one prediction and its outcome.
    pub fn add(&mut self, p: f64, occupied: bool) {
        let n = self.count.len();
        let b = ((p * n as f64) as usize).min(n - 1);
        self.count[b] += 1;
        self.sum_p[b] += p;
        self.positives[b] += occupied as u64;
    }

    /// Expected calibration error: `sum_b n_b / N |mean p_b - freq_b|`.
    pub fn ece(&self) -> f64 {
        let total: u64 = self.count.iter().sum();
        if total == 0 {
            return 0.0;
        }
        (0..self.count.len())
            .filter(|&b| self.count[b] > 0)
            .map(|b| {
                let n = self.count[b] as f64;
                (n / total as f64) * (self.sum_p[b] / n - self.positives[b] as f64 / n).abs()
            })
            .sum()
    }
}

/// `p` against the true occupancy in occluded cells, by how uncertain the model says it is
/// (section IV-C): where `gamma` is large the model claims it cannot know, and the KL term of
/// eq. (final_loss) pulls such cells to the prior N(0, 1), whose probit, eq. (analytic_approx), is 0.5.
/// A fine histogram over `gamma` is kept, so that [`Self::quantile_bins`] can report bins of
/// equal cell counts (deciles of `gamma` among occluded cells) whatever the model's scale.
#[derive(Debug, Clone)]
pub struct OccludedCalibration {
    lo: f64,
    hi: f64,
    count: Vec<u64>,
    sum_p: Vec<f64>,
    sum_gap: Vec<f64>,
    occupied: Vec<u64>,
    /// `p` against the truth, by bins of `p`.
    pub against_truth: Calibration,
}

/// One bin of [`OccludedCalibration::quantile_bins`].
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct GammaBin {
    /// Lowest `gamma` of the bin (histogram resolution).
    pub gamma_lo: f64,
    /// Highest `gamma` of the bin.
    pub gamma_hi: f64,
    /// Occluded cells in the bin.
    pub cells: u64,
    /// Mean `p`.
    pub mean_p: f64,
    /// Fraction of the bin's cells that are truly occupied.
    pub truth_occupied: f64,
    /// Mean `|p - 0.5|`: 0 where the model says "unknown", 0.5 where it is certain.
    pub mean_gap: f64,
}

impl OccludedCalibration {
    /// An empty record; `gamma` is histogrammed in `bins` bins over `[lo, hi]` (clamped).
    pub fn new(lo: f64, hi: f64, bins: usize) -> Self {
        Self {
            lo,
            hi,
            count: vec![0; bins],
            sum_p: vec![0.0; bins],
            sum_gap: vec![0.0; bins],
            occupied: vec![0; bins],
            against_truth: Calibration::new(10),
        }
    }

    /// Adds one occluded cell.
    pub fn add(&mut self, gamma: f64, p: f64, truly_occupied: bool) {
        let b = histogram_bin(self.lo, self.hi, self.count.len(), gamma);
        self.count[b] += 1;
        self.sum_p[b] += p;
        self.sum_gap[b] += (p - 0.5).abs();
        self.occupied[b] += truly_occupied as u64;
        self.against_truth.add(p, truly_occupied);
    }

    /// Cells added.
    pub fn cells(&self) -> u64 {
        self.count.iter().sum()
    }

    /// `parts` bins of (as near as the histogram allows) equal cell counts, in increasing
    /// `gamma`; empty bins are left out.
    pub fn quantile_bins(&self, parts: usize) -> Vec<GammaBin> {
        let total = self.cells();
        let width = (self.hi - self.lo) / self.count.len() as f64;
        let mut out = Vec::new();
        let (mut start, mut acc) = (0usize, GammaBin::default());
        let mut seen = 0u64;
        for b in 0..self.count.len() {
            if acc.cells == 0 {
                start = b;
            }
            acc.cells += self.count[b];
            acc.mean_p += self.sum_p[b];
            acc.truth_occupied += self.occupied[b] as f64;
            acc.mean_gap += self.sum_gap[b];
            seen += self.count[b];
            let boundary = (out.len() as u64 + 1) * total / parts.max(1) as u64;
            if acc.cells > 0 && (seen >= boundary || b + 1 == self.count.len()) {
                let n = acc.cells as f64;
                out.push(GammaBin {
                    gamma_lo: self.lo + start as f64 * width,
                    gamma_hi: self.lo + (b + 1) as f64 * width,
                    cells: acc.cells,
                    mean_p: acc.mean_p / n,
                    truth_occupied: acc.truth_occupied / n,
                    mean_gap: acc.mean_gap / n,
                });
                acc = GammaBin::default();
            }
        }
        out
    }

    /// Fraction of the occluded cells that are truly occupied.
    pub fn truth_occupied(&self) -> f64 {
        let n = self.cells();
        if n == 0 { 0.0 } else { self.occupied.iter().sum::<u64>() as f64 / n as f64 }
    }
}

/// A 95 % interval of a difference in IoU between two methods scored on the same frames.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Interval {
    /// The difference on all the frames.
    pub point: f64,
    /// 2.5th percentile of the resampled differences.
    pub lo: f64,
    /// 97.5th percentile.
    pub hi: f64,
}

/// How much two methods' occupied, free and mean IoU differ (`a` minus `b`), with 95 %
/// intervals from a paired bootstrap over groups of frames: `groups[i]` names frame `i`'s
/// drive, and a resample draws whole drives with replacement, since the frames of one drive see
/// the same streets and are not independent. `a[i]` and `b[i]` are frame `i`'s counts.
pub fn paired_bootstrap(
    a: &[Confusion],
    b: &[Confusion],
    groups: &[usize],
    resamples: usize,
    seed: u64,
) -> Result<[Interval; 3]> {
    if a.len() != b.len() || a.len() != groups.len() || a.is_empty() || resamples == 0 {
        return Err(crate::Error::data(format!(
            "paired bootstrap: expected as many counts of each method as group names, and at least one frame and one resample, got {}, {}, {} and {resamples}",
            a.len(),
            b.len(),
            groups.len()
        )));
    }
    // Counts per drive, so that a resample adds drives, not frames.
    let mut ids: Vec<usize> = groups.to_vec();
    ids.sort_unstable();
    ids.dedup();
    let mut per: Vec<(Confusion, Confusion)> = vec![Default::default(); ids.len()];
    for ((x, y), g) in a.iter().zip(b).zip(groups) {
        let k = ids.binary_search(g).expect("every group was collected");
        per[k].0.merge(x);
        per[k].1.merge(y);
    }
    let diff = |pick: &mut dyn FnMut() -> usize| {
        let (mut x, mut y) = (Confusion::default(), Confusion::default());
        for _ in 0..per.len() {
            let k = pick();
            x.merge(&per[k].0);
            y.merge(&per[k].1);
        }
        [
            x.iou_occupied() - y.iou_occupied(),
            x.iou_free() - y.iou_free(),
            x.iou_mean() - y.iou_mean(),
        ]
    };
    let mut all = 0..per.len();
    let point = diff(&mut || all.next().expect("one pass over the drives"));
    let mut rng = crate::sim::rng::SimRng::new(seed);
    let n = per.len() as u64;
    let draws: Vec<[f64; 3]> =
        (0..resamples).map(|_| diff(&mut || rng.below(n) as usize)).collect();
    let interval = |j: usize| {
        let mut v: Vec<f64> = draws.iter().map(|d| d[j]).collect();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        Interval { point: point[j], lo: at(0.025), hi: at(0.975) }
    };
    Ok([interval(0), interval(1), interval(2)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bootstrap_interval_holds_the_difference_and_widens_with_disagreeing_drives() {
        let c = |tp, fp, fn_, tn| Confusion { tp, fp, fn_, tn };
        // Method a finds 20 more of 100 occupied cells than b on every frame of four drives.
        let a: Vec<Confusion> = (0..8).map(|_| c(60, 20, 40, 880)).collect();
        let b: Vec<Confusion> = (0..8).map(|_| c(40, 20, 60, 880)).collect();
        let groups: Vec<usize> = (0..8).map(|i| i / 2).collect();
        let [occ, _, mean] = paired_bootstrap(&a, &b, &groups, 500, 1).unwrap();
        assert!((occ.point - (0.5 - 40.0 / 120.0)).abs() < 1e-12, "{occ:?}");
        assert!((occ.lo - occ.point).abs() < 1e-12 && (occ.hi - occ.point).abs() < 1e-12);
        assert!(mean.point > 0.0);
        // The same lead on average, but one drive where b wins: the interval widens round it.
        let mut mixed = a.clone();
        mixed[0] = c(20, 20, 80, 880);
        mixed[1] = c(20, 20, 80, 880);
        mixed[2] = c(100, 20, 0, 880);
        mixed[3] = c(100, 20, 0, 880);
        let [occ, ..] = paired_bootstrap(&mixed, &b, &groups, 2000, 1).unwrap();
        assert!(occ.lo < occ.point && occ.point < occ.hi, "{occ:?}");
        assert!(occ.lo < 0.1 && occ.hi > 0.2, "drives disagree, so the interval is wide: {occ:?}");
        // One group: every resample is the whole set.
        let [occ, ..] = paired_bootstrap(&mixed, &b, &[0; 8], 100, 1).unwrap();
        assert_eq!((occ.lo, occ.hi), (occ.point, occ.point));
        assert!(paired_bootstrap(&a, &b[1..], &groups, 10, 1).is_err());
        assert!(paired_bootstrap(&a, &b, &groups, 0, 1).is_err());
    }

    #[test]
    fn iou_of_a_known_confusion_matrix() {
        let c = Confusion { tp: 2, fp: 1, fn_: 1, tn: 6 };
        assert!((c.iou_occupied() - 0.5).abs() < 1e-12);
        assert!((c.iou_free() - 0.75).abs() < 1e-12);
        assert!((c.iou_mean() - 0.625).abs() < 1e-12);
    }

    #[test]
    fn the_vehicle_square_and_unobserved_cells_are_excluded() {
        let g = CartesianGrid::new(20, 20, 0.3).unwrap();
        let m = Masks::new(&g, 100.0);
        // A 2 m square of 0.3 m cells: the 6 x 6 cells whose centres lie within +-1 m.
        assert_eq!(m.vehicle.iter().filter(|v| **v).count(), 36);
        let n = g.len();
        let predicted = vec![true; n];
        let labels = CartesianMap::filled(g, 1u8);
        let mut obs = CartesianMap::filled(g, 1u8);
        obs.values_mut()[0] = 0;
        let s = score_frame(&predicted, &labels, &obs, &labels, &m).unwrap();
        assert_eq!(s.observed.total(), (n - 36 - 1) as u64);
        assert_eq!(s.occluded.total(), 1);
        assert_eq!(s.truth.total(), (n - 36) as u64);
        // Maps of another grid, or a prediction of another size, are refused with both sizes.
        let other = CartesianMap::filled(CartesianGrid::new(20, 10, 0.3).unwrap(), 0u8);
        let e = score_frame(&predicted, &labels, &other, &labels, &m).unwrap_err().to_string();
        assert!(e.contains("observability is on a 20 x 10 grid") && e.contains("20 x 20"), "{e}");
        let e = score_frame(&predicted[1..], &labels, &obs, &labels, &m).unwrap_err().to_string();
        assert!(e.contains("399 values, expected 400"), "{e}");
    }

    #[test]
    fn auroc_and_ece_behave() {
        let mut r = RocHistogram::new(0.0, 1.0, 100);
        for i in 0..100 {
            r.add(0.5 + i as f64 / 250.0, true);
            r.add(i as f64 / 250.0, false);
        }
        assert!(r.auroc() > 0.99);
        let mut r2 = RocHistogram::new(0.0, 1.0, 10);
        r2.add(0.3, true);
        r2.add(0.3, false);
        assert!((r2.auroc() - 0.5).abs() < 1e-12);
        let mut c = Calibration::new(10);
        for i in 0..1000 {
            c.add(0.25, i % 4 == 0);
        }
        assert!(c.ece() < 1e-9);
        let mut c = Calibration::new(10);
        c.add(0.95, false);
        assert!((c.ece() - 0.95).abs() < 1e-9);
    }

    #[test]
    fn occluded_calibration_bins_hold_equal_counts_and_the_right_means() {
        let mut c = OccludedCalibration::new(0.0, 4.0, 400);
        // 1000 cells with gamma spread over [0, 2); the uncertain half says 0.5, the rest 0.9.
        for i in 0..1000 {
            let gamma = i as f64 * 0.002;
            let p = if gamma >= 1.0 { 0.5 } else { 0.9 };
            c.add(gamma, p, i % 5 == 0);
        }
        let bins = c.quantile_bins(4);
        assert_eq!(bins.len(), 4);
        assert!(bins.iter().all(|b| b.cells == 250), "{bins:?}");
        assert!((bins[0].mean_p - 0.9).abs() < 1e-12 && (bins[3].mean_p - 0.5).abs() < 1e-12);
        assert!((bins[0].mean_gap - 0.4).abs() < 1e-12 && bins[3].mean_gap.abs() < 1e-12);
        assert!((bins[2].gamma_lo - 1.0).abs() < 1e-9 && (bins[3].gamma_hi - 2.0).abs() < 1e-9);
        assert!((c.truth_occupied() - 0.2).abs() < 1e-12);
        assert!(bins.iter().all(|b| (b.truth_occupied - 0.2).abs() < 1e-12));
        // Half the cells say 0.9 against a truth of 0.2, half 0.5: ECE = (0.7 + 0.3) / 2.
        assert!((c.against_truth.ece() - 0.5).abs() < 1e-9, "{}", c.against_truth.ece());
    }

    #[test]
    fn occluded_calibration_of_nothing_is_empty() {
        let c = OccludedCalibration::new(0.0, 8.0, 100);
        assert!(c.quantile_bins(10).is_empty());
        assert_eq!(c.truth_occupied(), 0.0);
    }
}

/// A row of a results table.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Row {
    /// Method id (`cfar-1d-polar`, `deep-ism`, ...).
    pub method: String,
    /// IoU of the occupied class.
    pub occupied: f64,
    /// IoU of the free class.
    pub free: f64,
    /// Mean IoU.
    pub mean: f64,
    /// AUROC of gamma separating occluded from observed cells (deep models only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub auroc_occlusion: Option<f64>,
    /// Expected calibration error of p on observed cells (deep models only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ece: Option<f64>,
}

impl Row {
    /// A row from counts.
    pub fn new(method: &str, c: &Confusion) -> Self {
        Self {
            method: method.to_string(),
            occupied: c.iou_occupied(),
            free: c.iou_free(),
            mean: c.iou_mean(),
            auroc_occlusion: None,
            ece: None,
        }
    }
}

/// Markdown table `Method | Occupied | Free | Mean`.
pub fn markdown(rows: &[Row]) -> String {
    let mut s = String::from("| Method | Occupied | Free | Mean |\n|---|---|---|---|\n");
    for r in rows {
        s.push_str(&format!(
            "| {} | {:.3} | {:.3} | {:.3} |\n",
            r.method, r.occupied, r.free, r.mean
        ));
    }
    s
}
