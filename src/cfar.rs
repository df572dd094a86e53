//! Classical detectors, the paper's baselines (section IV-B): cell-averaging CFAR in 1D along
//! range on the polar scan and in 2D on the Cartesian scan, static thresholding, and
//! ordered-statistic CFAR in 1D (a standard stronger baseline the paper did not try).
//!
//! All run on linear power, recovered from the log-compressed scan (`scan in [0, 1]` spans
//! `span_db` decibels). Costs are O(N) per scan: window sums come from prefix sums (1D) and
//! summed-area tables (2D), order statistics from a sliding 256-bin histogram.
//!
//! Edges: near the ends of a range line (1D) or the grid (2D) the training window is cut to the
//! cells that exist, and the threshold factor is recomputed for that smaller count, so the false
//! alarm rate stays the design `pfa` (a cell with no training cell at all is never a detection).

use crate::error::{Error, Result};
use crate::geometry::{PolarScan, PolarToCartesian};

/// How a `[0, 1]` scan value maps to power: `P = 10^(value * span_db / 10)`.
pub const DEFAULT_SPAN_DB: f64 = 72.0;

/// Cell-averaging CFAR parameters (1D: cells along range; 2D: the square's half-widths).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaCfar {
    /// Guard cells on each side of the cell under test.
    pub guard: usize,
    /// Training cells on each side (2D: ring width).
    pub train: usize,
    /// Design probability of false alarm.
    pub pfa: f64,
}

/// Ordered-statistic CFAR parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OsCfar {
    /// Guard cells on each side.
    pub guard: usize,
    /// Training cells on each side.
    pub train: usize,
    /// Rank of the order statistic as a fraction of the training cells (0.75 is usual).
    pub rank: f64,
    /// Design probability of false alarm.
    pub pfa: f64,
}

/// Static threshold on the scan value (`[0, 1]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaticThreshold {
    /// Cells above this value are occupied.
    pub threshold: f64,
}

fn check_pfa(pfa: f64) -> Result<()> {
    if pfa.is_finite() && pfa > 0.0 && pfa < 1.0 {
        Ok(())
    } else {
        Err(Error::param("pfa", "a probability in (0, 1)", pfa))
    }
}

/// The square-law CA-CFAR threshold factor for `n` training cells:
/// `alpha = n (pfa^(-1/n) - 1)`.
pub fn ca_alpha(n: usize, pfa: f64) -> f64 {
    n as f64 * (libm::pow(pfa, -1.0 / n as f64) - 1.0)
}

/// The OS-CFAR threshold factor: solves `pfa = prod_{i=0}^{k-1} (n - i) / (n - i + alpha)`
/// (Rohling 1983) for `alpha` by bisection.
pub fn os_alpha(n: usize, k: usize, pfa: f64) -> f64 {
    let f = |a: f64| {
        (0..k).map(|i| ((n - i) as f64 / ((n - i) as f64 + a)).ln()).sum::<f64>() - pfa.ln()
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    while f(hi) > 0.0 && hi < 1e12 {
        hi *= 2.0;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// Linear power of a `[0, 1]` scan.
pub fn to_power(scan: &[f32], span_db: f64) -> Vec<f64> {
    let mut out = vec![0.0; scan.len()];
    PowerTable::new(span_db).convert(scan, &mut out);
    out
}

/// The exponential of [`to_power`] for the 256 values a sensor byte can take, so that scans
/// of 8-bit data (every real scan, every simulated one) skip the `exp` per cell: the table
/// holds exactly what `exp` gives, and other values still take `exp`.
struct PowerTable {
    k: f64,
    table: [f64; 256],
    /// `q / 255` as f32, the value a byte `q` arrives as.
    levels: [f32; 256],
    /// Whether `(q as f64 / 255) as f32`, a product in the vectorised check, gives exactly
    /// `levels` for every byte (it does in IEEE arithmetic: checked, not assumed).
    levels_by_product: bool,
}

impl PowerTable {
    fn new(span_db: f64) -> Self {
        let k = span_db / 10.0 * std::f64::consts::LN_10;
        let table = std::array::from_fn(|q| ((q as f32 / 255.0) as f64 * k).exp());
        let levels: [f32; 256] = std::array::from_fn(|q| q as f32 / 255.0);
        let levels_by_product =
            levels.iter().enumerate().all(|(q, &l)| (q as f64 * (1.0 / 255.0)) as f32 == l);
        Self { k, table, levels, levels_by_product }
    }

    fn convert(&self, scan: &[f32], out: &mut [f64]) {
        for (o, &v) in out.iter_mut().zip(scan) {
            *o = self.power(v);
        }
    }

    /// [`PowerTable::convert`] of one range line, faster where every value is a byte's level:
    /// rounding and the exactness check are then one vectorised pass, the powers table reads.
    fn convert_line(&self, scan: &[f32], bytes: &mut [u8], out: &mut [f64]) {
        let mut exact = self.levels_by_product;
        for (b, &v) in bytes.iter_mut().zip(scan) {
            // Adding 2^23 rounds `v * 255` in [0, 256) to an integer held in the low mantissa
            // bits; any other value gives some byte whose level is not `v`, so not exact.
            let q = (v * 255.0 + 8_388_608.0).to_bits() as u8;
            exact &= (q as f64 * (1.0 / 255.0)) as f32 == v;
            *b = q;
        }
        if exact {
            for (o, &b) in out.iter_mut().zip(bytes.iter()) {
                *o = self.table[b as usize];
            }
        } else {
            self.convert(scan, out);
        }
    }

    #[inline(always)]
    fn power(&self, v: f32) -> f64 {
        // `v * 255 + 0.5` truncated rounds the values in [0, 1] (a call to `round` is a libm
        // call on baseline x86-64); a wrong guess only costs the `exp` below, because the
        // table is used only where the byte's level is exactly `v` (and then holds exactly what the
        // `exp` gives), so masking any other guess into the table is safe.
        let byte = (v * 255.0 + 0.5) as i32 as usize & 255;
        if self.levels[byte] == v { self.table[byte] } else { (v as f64 * self.k).exp() }
    }
}

/// Cells of a CFAR window, `2 (guard + train) + 1`, or `None` where that overflows (a caller
/// from JS can ask for `train = 2^31` on a 32-bit target).
fn window_cells(guard: usize, train: usize) -> Option<usize> {
    guard.checked_add(train)?.checked_mul(2)?.checked_add(1)
}

/// A window of `guard` and `train` cells each side that fits a line of `len` cells, with at
/// least one training cell.
fn check_window(guard: usize, train: usize, len: usize) -> Result<()> {
    if train == 0 {
        return Err(Error::param("train", "at least 1 training cell", 0));
    }
    if window_cells(guard, train).is_none_or(|w| w > len) {
        return Err(Error::param(
            "guard + train",
            format!("a window of at most {len} cells (2 (guard + train) + 1)"),
            window_text(guard, train),
        ));
    }
    Ok(())
}

/// The window size for an error message, overflow or not.
fn window_text(guard: usize, train: usize) -> String {
    format!("2 ({guard} + {train}) + 1 = {}", 2 * (guard as u128 + train as u128) + 1)
}

/// Azimuths processed together by [`CaCfar::detect_polar`]: their prefix sums are independent
/// chains of additions, so interleaving them hides the latency of each addition.
const CFAR_LANES: usize = 4;

impl CaCfar {
    /// Validates against a line of `len` cells.
    pub fn validate(&self, len: usize) -> Result<()> {
        check_pfa(self.pfa)?;
        check_window(self.guard, self.train, len)
    }

    /// 1D CA-CFAR along range on every azimuth of a polar scan: true where occupied.
    pub fn detect_polar(&self, scan: &PolarScan, span_db: f64) -> Result<Vec<bool>> {
        let (grid, scan) = (scan.grid(), scan.values());
        self.validate(grid.range_bins)?;
        let table = PowerTable::new(span_db);
        let r = grid.range_bins;
        let mut out = vec![false; scan.len()];
        let mut lines = vec![0.0f64; CFAR_LANES * r];
        let mut bytes = vec![0u8; r];
        let mut prefixes = vec![0.0f64; CFAR_LANES * (r + 1)];
        let full = 2 * self.train;
        let alpha_full = ca_alpha(full, self.pfa);
        let mut alpha_cache = vec![0.0f64; full + 1];
        for (n, a) in alpha_cache.iter_mut().enumerate().skip(1) {
            *a = ca_alpha(n, self.pfa);
        }
        let (g, t) = (self.guard as i64, self.train as i64);
        let (gu, tu) = (self.guard, self.train);
        let scale = alpha_full / full as f64;
        for first in (0..grid.azimuths).step_by(CFAR_LANES) {
            let count = CFAR_LANES.min(grid.azimuths - first);
            for lane in 0..count {
                let i = first + lane;
                table.convert_line(
                    &scan[i * r..(i + 1) * r],
                    &mut bytes,
                    &mut lines[lane * r..(lane + 1) * r],
                );
            }
            // Lanes past `count` (the last block) hold earlier lines: summed, never read.
            let mut acc = [0.0f64; CFAR_LANES];
            for j in 0..r {
                for (lane, a) in acc.iter_mut().enumerate() {
                    *a += lines[lane * r + j];
                    prefixes[lane * (r + 1) + j + 1] = *a;
                }
            }
            for lane in 0..count {
                let i = first + lane;
                let line = &lines[lane * r..(lane + 1) * r];
                let prefix = &prefixes[lane * (r + 1)..(lane + 1) * (r + 1)];
                let row = &mut out[i * r..(i + 1) * r];
                // Interior cells have both training windows whole: no clipping, one scale.
                let (lo, hi) = (gu + tu, r.saturating_sub(gu + tu).max(gu + tu));
                if lo < hi {
                    let left_far = &prefix[lo - gu - tu..hi - gu - tu];
                    let left_near = &prefix[lo - gu..hi - gu];
                    let right_near = &prefix[lo + gu + 1..hi + gu + 1];
                    let right_far = &prefix[lo + gu + tu + 1..hi + gu + tu + 1];
                    let windows =
                        left_far.iter().zip(left_near).zip(right_near.iter().zip(right_far));
                    for ((cell, &power), ((&lf, &ln), (&rn, &rf))) in
                        row[lo..hi].iter_mut().zip(&line[lo..hi]).zip(windows)
                    {
                        *cell = power > scale * (ln - lf + rf - rn);
                    }
                }
                let sum = |a: i64, b: i64| -> (f64, usize) {
                    // Cells a..=b clipped to the line.
                    let (a, b) = (a.max(0), b.min(r as i64 - 1));
                    if a > b {
                        (0.0, 0)
                    } else {
                        (prefix[b as usize + 1] - prefix[a as usize], (b - a + 1) as usize)
                    }
                };
                for j in (0..lo.min(r)).chain(hi.max(lo).min(r)..r) {
                    let j = j as i64;
                    let (sl, nl) = sum(j - g - t, j - g - 1);
                    let (sr, nr) = sum(j + g + 1, j + g + t);
                    let n = nl + nr;
                    if n == 0 {
                        continue;
                    }
                    let alpha = if n == full { alpha_full } else { alpha_cache[n] };
                    row[j as usize] = line[j as usize] > alpha * (sl + sr) / n as f64;
                }
            }
        }
        Ok(out)
    }

    /// 2D CA-CFAR on a Cartesian power image (`inside` marks cells within radar range; cells
    /// outside are neither tested nor used for training): a square training ring of width
    /// `train` around a guard square of half-width `guard`.
    pub fn detect_cartesian(
        &self,
        image: &[f64],
        inside: &[bool],
        width: usize,
        height: usize,
    ) -> Result<Vec<bool>> {
        crate::error::ensure_len("image", image.len(), width * height, "height x width")?;
        self.validate(width.min(height))?;
        // Summed-area tables of power and of valid cells.
        let w1 = width + 1;
        let mut sat = vec![0.0f64; w1 * (height + 1)];
        let mut cnt = vec![0u32; w1 * (height + 1)];
        for r in 0..height {
            let (mut row_s, mut row_c) = (0.0, 0u32);
            for c in 0..width {
                if inside[r * width + c] {
                    row_s += image[r * width + c];
                    row_c += 1;
                }
                sat[(r + 1) * w1 + c + 1] = sat[r * w1 + c + 1] + row_s;
                cnt[(r + 1) * w1 + c + 1] = cnt[r * w1 + c + 1] + row_c;
            }
        }
        let boxed = |r: i64, c: i64, h: i64| -> (f64, i64) {
            let (r0, c0) = ((r - h).max(0) as usize, (c - h).max(0) as usize);
            let (r1, c1) = (((r + h + 1) as usize).min(height), ((c + h + 1) as usize).min(width));
            let s = sat[r1 * w1 + c1] - sat[r0 * w1 + c1] - sat[r1 * w1 + c0] + sat[r0 * w1 + c0];
            let n = cnt[r1 * w1 + c1] as i64 - cnt[r0 * w1 + c1] as i64 - cnt[r1 * w1 + c0] as i64
                + cnt[r0 * w1 + c0] as i64;
            (s, n)
        };
        let (g, t) = (self.guard as i64, self.train as i64);
        let full = ((2 * (g + t) + 1).pow(2) - (2 * g + 1).pow(2)) as usize;
        let alpha_full = ca_alpha(full, self.pfa);
        let mut out = vec![false; width * height];
        for r in 0..height as i64 {
            for c in 0..width as i64 {
                let k = r as usize * width + c as usize;
                if !inside[k] {
                    continue;
                }
                let (so, no) = boxed(r, c, g + t);
                let (si, ni) = boxed(r, c, g);
                let n = (no - ni) as usize;
                if n == 0 {
                    continue;
                }
                let alpha = if n == full { alpha_full } else { ca_alpha(n, self.pfa) };
                out[k] = image[k] > alpha * (so - si) / n as f64;
            }
        }
        Ok(out)
    }
}

impl OsCfar {
    /// Validates against a line of `len` cells.
    pub fn validate(&self, len: usize) -> Result<()> {
        check_pfa(self.pfa)?;
        if !(self.rank.is_finite() && self.rank > 0.0 && self.rank <= 1.0) {
            return Err(Error::param("rank", "a fraction in (0, 1]", self.rank));
        }
        check_window(self.guard, self.train, len)
    }

    /// 1D OS-CFAR along range: the noise level is the `rank`-th order statistic of the training
    /// cells (robust to interfering targets in the window). Scan values are quantised to 256
    /// levels (as the sensor's bytes), so a sliding histogram gives the order statistic.
    pub fn detect_polar(&self, scan: &PolarScan, span_db: f64) -> Result<Vec<bool>> {
        let (grid, scan) = (scan.grid(), scan.values());
        self.validate(grid.range_bins)?;
        let r = grid.range_bins;
        let level: Vec<u8> =
            scan.iter().map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
        let lin: Vec<f64> =
            (0..256).map(|b| libm::pow(10.0, b as f64 / 255.0 * span_db / 10.0)).collect();
        let (g, t) = (self.guard as i64, self.train as i64);
        let mut alphas = vec![0.0; 2 * self.train + 1];
        for (n, a) in alphas.iter_mut().enumerate().skip(1) {
            let k = ((self.rank * n as f64).ceil() as usize).clamp(1, n);
            *a = os_alpha(n, k, self.pfa);
        }
        let mut out = vec![false; scan.len()];
        for i in 0..grid.azimuths {
            let line = &level[i * r..(i + 1) * r];
            let mut hist = [0u32; 256];
            let mut n = 0usize;
            let in_window = |j: i64, c: i64| -> bool {
                let d = (c - j).abs();
                d > g && d <= g + t
            };
            // Window of cell 0.
            for c in 0..r as i64 {
                if in_window(0, c) {
                    hist[line[c as usize] as usize] += 1;
                    n += 1;
                }
            }
            for j in 0..r as i64 {
                if j > 0 {
                    // Slide: leaving and entering cells on both sides.
                    for c in [j - 1 - g - t, j - g - 1, j + g, j + g + t] {
                        if c >= 0 && c < r as i64 {
                            let was = in_window(j - 1, c);
                            let is = in_window(j, c);
                            if was != is {
                                let b = line[c as usize] as usize;
                                if is {
                                    hist[b] += 1;
                                    n += 1;
                                } else {
                                    hist[b] -= 1;
                                    n -= 1;
                                }
                            }
                        }
                    }
                }
                if n == 0 {
                    continue;
                }
                let k = ((self.rank * n as f64).ceil() as usize).clamp(1, n);
                let mut acc = 0u32;
                let mut stat = 255usize;
                for (b, &h) in hist.iter().enumerate() {
                    acc += h;
                    if acc as usize >= k {
                        stat = b;
                        break;
                    }
                }
                out[i * r + j as usize] = lin[line[j as usize] as usize] > alphas[n] * lin[stat];
            }
        }
        Ok(out)
    }
}

impl StaticThreshold {
    /// Thresholds a polar scan.
    pub fn detect_polar(&self, scan: &PolarScan) -> Result<Vec<bool>> {
        if !(self.threshold.is_finite() && (0.0..=1.0).contains(&self.threshold)) {
            return Err(Error::param("threshold", "a value in [0, 1]", self.threshold));
        }
        Ok(scan.values().iter().map(|&v| v as f64 > self.threshold).collect())
    }
}

/// Polar detections onto the Cartesian grid (nearest polar cell of each Cartesian cell).
pub fn polar_to_map(detections: &[bool], sampler: &PolarToCartesian) -> Result<Vec<bool>> {
    sampler.sample_nearest(detections, false)
}

/// The Cartesian linear-power image of a scan (bilinear in power) for 2D CFAR.
pub fn cartesian_power(
    scan: &PolarScan,
    sampler: &PolarToCartesian,
    span_db: f64,
) -> Result<Vec<f64>> {
    let p: Vec<f32> = to_power(scan.values(), span_db).into_iter().map(|v| v as f32).collect();
    Ok(sampler.sample(&p, 0.0)?.into_iter().map(|v| v as f64).collect())
}

/// A detector with its parameters, as tuned and scored by `eval`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "method")]
pub enum Detector {
    /// CA-CFAR along range on the polar scan.
    #[serde(rename = "cfar-1d-polar")]
    Cfar1dPolar(CaCfar),
    /// CA-CFAR on the Cartesian scan.
    #[serde(rename = "cfar-2d-cartesian")]
    Cfar2dCartesian(CaCfar),
    /// Static threshold on the polar scan.
    #[serde(rename = "static-threshold")]
    StaticThreshold(StaticThreshold),
    /// OS-CFAR along range on the polar scan.
    #[serde(rename = "os-cfar-1d")]
    OsCfar1d(OsCfar),
}

impl Detector {
    /// Every detector's [`Detector::id`] (their serde tags too).
    pub const IDS: [&'static str; 4] =
        ["cfar-1d-polar", "cfar-2d-cartesian", "static-threshold", "os-cfar-1d"];

    /// The method id used in tables and JSON.
    pub fn id(&self) -> &'static str {
        Self::IDS[match self {
            Detector::Cfar1dPolar(_) => 0,
            Detector::Cfar2dCartesian(_) => 1,
            Detector::StaticThreshold(_) => 2,
            Detector::OsCfar1d(_) => 3,
        }]
    }

    /// The occupancy map (true = occupied) of a polar scan on the sampler's Cartesian grid.
    pub fn detect(
        &self,
        scan: &PolarScan,
        sampler: &PolarToCartesian,
        span_db: f64,
    ) -> Result<Vec<bool>> {
        sampler.ensure_source(scan.grid())?;
        match self {
            Detector::Cfar1dPolar(p) => polar_to_map(&p.detect_polar(scan, span_db)?, sampler),
            Detector::OsCfar1d(p) => polar_to_map(&p.detect_polar(scan, span_db)?, sampler),
            Detector::StaticThreshold(p) => polar_to_map(&p.detect_polar(scan)?, sampler),
            Detector::Cfar2dCartesian(p) => {
                let img = cartesian_power(scan, sampler, span_db)?;
                p.detect_cartesian(
                    &img,
                    &sampler.inside,
                    sampler.cartesian.width,
                    sampler.cartesian.height,
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::PolarGrid;

    fn on(grid: &PolarGrid, values: &[f32]) -> PolarScan {
        PolarScan::new(*grid, values.to_vec()).unwrap()
    }

    #[test]
    fn each_detectors_id_is_its_json_tag() {
        let ca = CaCfar { guard: 1, train: 4, pfa: 1e-3 };
        let os = OsCfar { guard: 1, train: 4, rank: 0.75, pfa: 1e-3 };
        let all = [
            Detector::Cfar1dPolar(ca),
            Detector::Cfar2dCartesian(ca),
            Detector::StaticThreshold(StaticThreshold { threshold: 0.5 }),
            Detector::OsCfar1d(os),
        ];
        for d in all {
            assert_eq!(serde_json::to_value(d).unwrap()["method"], d.id());
        }
        assert_eq!(all.map(|d| d.id()), Detector::IDS);
    }
    use crate::sim::rng::SimRng;

    /// Scan value of a linear power.
    fn value(p: f64) -> f32 {
        (10.0 * p.log10() / DEFAULT_SPAN_DB) as f32
    }

    fn noise_line(len: usize, seed: u64) -> Vec<f64> {
        let mut r = SimRng::new(seed);
        (0..len).map(|_| 1.0 + r.exp1()).collect()
    }

    #[test]
    fn a_single_target_in_flat_noise_is_detected_alone() {
        let grid = PolarGrid::new(4, 200, 0.3).unwrap();
        let mut scan = vec![value(2.0); grid.len()];
        scan[100] = value(500.0);
        let d = CaCfar { guard: 2, train: 8, pfa: 1e-3 }
            .detect_polar(&on(&grid, &scan), DEFAULT_SPAN_DB)
            .unwrap();
        assert!(d[100]);
        assert_eq!(d.iter().filter(|v| **v).count(), 1);
    }

    #[test]
    fn guard_cells_keep_a_wide_target_from_masking_itself() {
        let grid = PolarGrid::new(4, 200, 0.3).unwrap();
        let mut scan = vec![value(2.0); grid.len()];
        scan[98..=102].fill(value(500.0));
        let with_guard = CaCfar { guard: 3, train: 8, pfa: 1e-3 }
            .detect_polar(&on(&grid, &scan), DEFAULT_SPAN_DB)
            .unwrap();
        let without = CaCfar { guard: 0, train: 8, pfa: 1e-3 }
            .detect_polar(&on(&grid, &scan), DEFAULT_SPAN_DB)
            .unwrap();
        assert!(with_guard[100], "the centre of a wide target is found with guard cells");
        assert!(!without[100], "without guard cells the target inflates its own noise estimate");
    }

    #[test]
    fn the_threshold_falls_as_pfa_rises() {
        assert!(ca_alpha(16, 1e-2) < ca_alpha(16, 1e-4));
        assert!(os_alpha(16, 12, 1e-2) < os_alpha(16, 12, 1e-4));
        // Known value: n = 16, pfa = 1e-3 -> alpha = 16 (10^(3/16) - 1) = 8.638.
        assert!((ca_alpha(16, 1e-3) - 8.6385).abs() < 1e-3);
        // The realised false-alarm rate on exponential noise matches the design.
        let grid = PolarGrid::new(200, 400, 0.3).unwrap();
        let mut r = SimRng::new(9);
        // Scaled by 1000 so that the weakest noise sits at 0 dB: a scan holds no negative
        // values, and CA-CFAR's test is the same at any scale.
        let scan: Vec<f32> = (0..grid.len()).map(|_| value(1e3 * r.exp1().max(1e-3))).collect();
        let d = CaCfar { guard: 1, train: 16, pfa: 1e-2 }
            .detect_polar(&on(&grid, &scan), DEFAULT_SPAN_DB)
            .unwrap();
        let rate = d.iter().filter(|v| **v).count() as f64 / d.len() as f64;
        assert!((rate - 1e-2).abs() < 4e-3, "false alarm rate {rate}");
    }

    /// CA-CFAR cell by cell, with the power from `exp` directly (no table).
    fn naive_ca(cfar: &CaCfar, scan: &[f32], azimuths: usize, bins: usize) -> Vec<bool> {
        let k = DEFAULT_SPAN_DB / 10.0 * std::f64::consts::LN_10;
        let p: Vec<f64> = scan.iter().map(|&v| (v as f64 * k).exp()).collect();
        let (g, t) = (cfar.guard as i64, cfar.train as i64);
        let mut out = vec![false; scan.len()];
        for i in 0..azimuths {
            for j in 0..bins as i64 {
                let mut sum = 0.0;
                let mut n = 0;
                for c in 0..bins as i64 {
                    let d = (c - j).abs();
                    if d > g && d <= g + t {
                        sum += p[i * bins + c as usize];
                        n += 1;
                    }
                }
                out[i * bins + j as usize] =
                    n > 0 && p[i * bins + j as usize] > ca_alpha(n, cfar.pfa) * sum / n as f64;
            }
        }
        out
    }

    #[test]
    fn prefix_sum_cfar_matches_a_naive_implementation() {
        // 7 azimuths: one whole block of lanes and a partial one. Real-valued scans take the
        // `exp` path, byte-quantised ones (every sensor's) the table.
        let grid = PolarGrid::new(7, 120, 0.3).unwrap();
        let mut scan = Vec::new();
        for i in 0..7 {
            scan.extend(
                noise_line(120, i).into_iter().map(|p| value(p * if i == 2 { 50.0 } else { 1.0 })),
            );
        }
        let bytes: Vec<f32> = scan.iter().map(|&v| (v * 255.0).round() / 255.0).collect();
        for scan in [&scan, &bytes] {
            for (g, t, pfa) in [(0, 4, 1e-2), (2, 8, 1e-3), (5, 3, 0.1), (0, 59, 1e-3)] {
                let cfar = CaCfar { guard: g, train: t, pfa };
                let fast = cfar.detect_polar(&on(&grid, scan), DEFAULT_SPAN_DB).unwrap();
                let naive = naive_ca(&cfar, scan, 7, 120);
                for (k, (f, n)) in fast.iter().zip(&naive).enumerate() {
                    assert_eq!(f, n, "g {g} t {t} at {},{}", k / 120, k % 120);
                }
            }
        }
    }

    #[test]
    fn the_byte_table_gives_what_exp_gives() {
        let table = PowerTable::new(DEFAULT_SPAN_DB);
        assert!(table.levels_by_product, "(q / 255) as a product differs from the division");
        let exp = |v: f32| (v as f64 * table.k).exp();
        let levels: Vec<f32> = (0..=255).map(|q| q as f32 / 255.0).collect();
        let odd = [
            0.5f32,
            -0.0,
            -1.0 / 255.0,
            1.0 + 1.0 / 255.0,
            2.0,
            1e9,
            -1e9,
            f32::NAN,
            f32::INFINITY,
            0.1,
        ];
        for line in [levels.clone(), odd.to_vec(), levels.iter().chain(&odd).copied().collect()] {
            let (mut bytes, mut out) = (vec![0u8; line.len()], vec![0.0f64; line.len()]);
            table.convert_line(&line, &mut bytes, &mut out);
            for (&v, &p) in line.iter().zip(&out) {
                assert!(p == exp(v) || (p.is_nan() && v.is_nan()), "{v}: {p} vs {}", exp(v));
            }
        }
    }

    #[test]
    fn os_cfar_matches_a_naive_implementation() {
        let grid = PolarGrid::new(4, 90, 0.3).unwrap();
        let mut scan = Vec::new();
        for i in 0..4 {
            scan.extend(noise_line(90, 10 + i).into_iter().map(value));
        }
        scan.iter_mut().for_each(|v| *v = (*v * 255.0).round() / 255.0);
        let os = OsCfar { guard: 2, train: 6, rank: 0.75, pfa: 1e-2 };
        let fast = os.detect_polar(&on(&grid, &scan), DEFAULT_SPAN_DB).unwrap();
        for i in 0..4 {
            for j in 0..90i64 {
                let mut w: Vec<u8> = (0..90i64)
                    .filter(|c| {
                        let d = (c - j).abs();
                        d > 2 && d <= 8
                    })
                    .map(|c| (scan[i * 90 + c as usize] * 255.0).round() as u8)
                    .collect();
                w.sort();
                let n = w.len();
                let k = ((0.75 * n as f64).ceil() as usize).clamp(1, n);
                let lin = |b: u8| 10f64.powf(b as f64 / 255.0 * DEFAULT_SPAN_DB / 10.0);
                let naive = lin((scan[i * 90 + j as usize] * 255.0).round() as u8)
                    > os_alpha(n, k, 1e-2) * lin(w[k - 1]);
                assert_eq!(fast[i * 90 + j as usize], naive, "{i},{j}");
            }
        }
    }

    #[test]
    fn cartesian_cfar_matches_a_naive_implementation() {
        let (w, h) = (30, 24);
        let mut r = SimRng::new(4);
        let img: Vec<f64> =
            (0..w * h).map(|i| r.exp1() * if i == 300 { 80.0 } else { 1.0 }).collect();
        let inside: Vec<bool> = (0..w * h).map(|i| i % 17 != 0).collect();
        let cfar = CaCfar { guard: 1, train: 2, pfa: 1e-2 };
        let fast = cfar.detect_cartesian(&img, &inside, w, h).unwrap();
        for rr in 0..h as i64 {
            for cc in 0..w as i64 {
                let k = rr as usize * w + cc as usize;
                if !inside[k] {
                    assert!(!fast[k]);
                    continue;
                }
                let (mut s, mut n) = (0.0, 0);
                for dr in -3i64..=3 {
                    for dc in -3i64..=3 {
                        let (y, x) = (rr + dr, cc + dc);
                        if dr.abs().max(dc.abs()) <= 1
                            || y < 0
                            || x < 0
                            || y >= h as i64
                            || x >= w as i64
                            || !inside[y as usize * w + x as usize]
                        {
                            continue;
                        }
                        s += img[y as usize * w + x as usize];
                        n += 1;
                    }
                }
                assert_eq!(fast[k], img[k] > ca_alpha(n, 1e-2) * s / n as f64, "{rr},{cc}");
            }
        }
    }

    #[test]
    fn bad_parameters_are_errors() {
        let grid = PolarGrid::new(4, 20, 0.3).unwrap();
        let scan = vec![0.1f32; grid.len()];
        assert!(
            CaCfar { guard: 5, train: 6, pfa: 1e-3 }
                .detect_polar(&on(&grid, &scan), 72.0)
                .unwrap_err()
                .to_string()
                .contains("window")
        );
        assert!(
            CaCfar { guard: 1, train: 2, pfa: 1.5 }.detect_polar(&on(&grid, &scan), 72.0).is_err()
        );
        assert!(
            CaCfar { guard: 1, train: 0, pfa: 0.1 }.detect_polar(&on(&grid, &scan), 72.0).is_err()
        );
        assert!(
            OsCfar { guard: 1, train: 2, rank: 0.0, pfa: 0.1 }
                .detect_polar(&on(&grid, &scan), 72.0)
                .is_err()
        );
        assert!(StaticThreshold { threshold: f64::NAN }.detect_polar(&on(&grid, &scan)).is_err());
        let short = PolarScan::new(grid, scan[1..].to_vec()).unwrap_err().to_string();
        assert!(short.contains("79 values, expected 80"), "{short}");
    }
}
