//! How much a scan looks like real radar: statistics computed the same way on real Navtech
//! scans and on simulated ones at the same native resolution, so the simulator can be
//! calibrated against real data (issue 15) and the gap stays measured.
//!
//! Per scan ([`ScanStats::of`]), on the native bins:
//! - per range band: quantiles of the 8-bit value, the fraction at 0 (noise below the
//!   quantiser), the noise floor (median) and its spread (1.4826 MAD), and the fraction of
//!   cells a 1D CA-CFAR detects;
//! - the speckle's correlation along range (metres until the intensity's autocorrelation falls
//!   below 0.5) and between neighbouring azimuths (correlation at one row), far from the sensor;
//! - saturation streaks: the fraction of azimuths whose whole profile is lifted, and the mean
//!   run of consecutive such azimuths;
//! - continuous bright returns (walls): the mean run, in metres across azimuth, of detections
//!   at one range, within the bands' reach;
//!
//! and, on the model's polar grid after resampling, the quantiles of the network's input
//! ([`crate::model::input::normalise`]), the statistic the model actually sees, and its bright
//! peaks ([`BrightPeaks`]): how many per azimuth, their tail along range and width across
//! azimuth (the statistics the simulator's speckle, side lobes and facade texture were
//! calibrated on: `results/realism/`).
//!
//! [`compare`] sets the mean and spread of each statistic over real scans against those over
//! simulated ones and says, per statistic, whether the simulator's mean lies within the real
//! scans' spread.

use crate::cfar::CaCfar;
use crate::error::{Error, Result};
use crate::geometry::PolarGrid;
use crate::navtech::NavtechScan;

/// Range bands (m) the per-band statistics cover.
pub const BANDS_M: [(f64, f64); 4] = [(2.0, 10.0), (10.0, 30.0), (30.0, 60.0), (60.0, 88.0)];

/// Named statistics of one scan (name, value), in a fixed order.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ScanStats {
    /// `(name, value)` pairs.
    pub values: Vec<(String, f64)>,
}

/// CA-CFAR along range on native bins of `bin_m`, windows of about 0.5 m guard and 2 m
/// training: at pfa 1e-3 the "returns" of the statistics, at 1e-6 the proxies' strict detector.
pub fn native_cfar(bin_m: f64, pfa: f64) -> CaCfar {
    CaCfar {
        guard: ((0.5 / bin_m).round() as usize).max(1),
        train: ((2.0 / bin_m).round() as usize).max(2),
        pfa,
    }
}

/// Counts per dB assumed to turn bytes into power for CFAR: the CTS350-X's 2 (any other value
/// only rescales CFAR's threshold, which the statistics compare relatively).
pub const COUNTS_PER_DB: f64 = 2.0;

/// Azimuth rows whose profile is lifted as a whole (receiver saturation): their median over
/// 5-60 m stands more than 3 spreads above the median of all rows' medians.
pub fn saturated_rows(scan: &NavtechScan) -> Vec<bool> {
    let bin = scan.range_resolution_m;
    let (a, b) = ((5.0 / bin) as usize, ((60.0 / bin) as usize).min(scan.bins));
    if b <= a + 1 {
        return vec![false; scan.rows()];
    }
    let medians: Vec<f64> = (0..scan.rows())
        .map(|i| {
            let mut v: Vec<u8> = scan.power[i * scan.bins + a..i * scan.bins + b].to_vec();
            v.sort_unstable();
            v[v.len() / 2] as f64
        })
        .collect();
    let mut sorted = medians.clone();
    sorted.sort_by(f64::total_cmp);
    let centre = sorted[sorted.len() / 2];
    let mut dev: Vec<f64> = medians.iter().map(|m| (m - centre).abs()).collect();
    dev.sort_by(f64::total_cmp);
    let spread = (1.4826 * dev[dev.len() / 2]).max(1.0);
    medians.iter().map(|&m| m > centre + 3.0 * spread.max(3.0)).collect()
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn mean_run(flags: impl Iterator<Item = bool>) -> f64 {
    let (mut runs, mut total, mut current) = (0usize, 0usize, 0usize);
    for f in flags {
        if f {
            current += 1;
        } else if current > 0 {
            runs += 1;
            total += current;
            current = 0;
        }
    }
    if current > 0 {
        runs += 1;
        total += current;
    }
    if runs == 0 { 0.0 } else { total as f64 / runs as f64 }
}

impl ScanStats {
    /// The statistics of `scan` (native bins), with the network's input on `model_grid`.
    pub fn of(scan: &NavtechScan, model_grid: &PolarGrid) -> Result<Self> {
        let bin = scan.range_resolution_m;
        let (rows, bins) = (scan.rows(), scan.bins);
        if rows < 8 || bins < 16 {
            return Err(Error::data(format!(
                "a scan of {rows} rows x {bins} bins is too small for statistics (at least 8 x 16)"
            )));
        }
        let mut values = Vec::new();
        let mut push = |name: String, v: f64| values.push((name, v));
        let detections =
            native_cfar(bin, 1e-3).detect_polar(&scan.native_scan()?, 255.0 / COUNTS_PER_DB)?;
        let saturated = saturated_rows(scan);
        for (lo, hi) in BANDS_M {
            let (a, b) = (((lo / bin) as usize).min(bins), ((hi / bin) as usize).min(bins));
            let mut band: Vec<f64> = Vec::new();
            let mut detected = 0usize;
            for i in (0..rows).filter(|&i| !saturated[i]) {
                band.extend(scan.power[i * bins + a..i * bins + b].iter().map(|&v| v as f64));
                detected += detections[i * bins + a..i * bins + b].iter().filter(|&&d| d).count();
            }
            let n = band.len().max(1) as f64;
            band.sort_by(f64::total_cmp);
            let name = |what: &str| format!("{what} {lo:.0}-{hi:.0} m");
            let floor = quantile(&band, 0.5);
            let mut dev: Vec<f64> = band.iter().map(|v| (v - floor).abs()).collect();
            dev.sort_by(f64::total_cmp);
            push(name("zero fraction"), band.iter().filter(|&&v| v == 0.0).count() as f64 / n);
            push(name("floor (median)"), floor);
            push(name("floor spread (1.4826 MAD)"), 1.4826 * quantile(&dev, 0.5));
            push(name("q90"), quantile(&band, 0.9));
            push(name("q99"), quantile(&band, 0.99));
            push(name("CFAR fraction"), detected as f64 / n);
        }
        // Speckle correlation far from the sensor (60-88 m or what the scan covers of it).
        let (a, b) = (((60.0 / bin) as usize).min(bins - 8), ((88.0 / bin) as usize).min(bins));
        let width = b - a;
        let centred: Vec<Vec<f64>> = (0..rows)
            .filter(|&i| !saturated[i])
            .map(|i| {
                let row: Vec<f64> =
                    scan.power[i * bins + a..i * bins + b].iter().map(|&v| v as f64).collect();
                let m = row.iter().sum::<f64>() / width as f64;
                row.into_iter().map(|v| v - m).collect()
            })
            .collect();
        let var: f64 = centred.iter().flatten().map(|v| v * v).sum::<f64>().max(1e-12);
        let acf = |lag: usize| {
            centred
                .iter()
                .map(|r| r.iter().zip(&r[lag..]).map(|(x, y)| x * y).sum::<f64>())
                .sum::<f64>()
                / var
        };
        let half = (1..width / 2).find(|&k| acf(k) < 0.5).unwrap_or(width / 2);
        push("speckle correlation length in range (m)".into(), half as f64 * bin);
        let az: f64 = centred
            .windows(2)
            .map(|w| w[0].iter().zip(&w[1]).map(|(x, y)| x * y).sum::<f64>())
            .sum::<f64>()
            / var;
        push("speckle correlation between azimuths".into(), az);
        push(
            "saturated azimuth fraction".into(),
            saturated.iter().filter(|&&s| s).count() as f64 / rows as f64,
        );
        push("saturation streak length (azimuths)".into(), mean_run(saturated.iter().copied()));
        // Walls: runs across azimuth of detections at one 0.3 m range cell, in metres, over the
        // bands' ranges only: a run's length in metres grows with range, so a real scan read out
        // to 165 m against a simulated one rendered to the model's reach would compare far
        // cells with none (the first version did: 2.18 m real against 1.27 m simulated).
        let cell = (0.3 / bin).round().max(1.0) as usize;
        let reach_m = BANDS_M[BANDS_M.len() - 1].1;
        let cells = (bins / cell).min((reach_m / (cell as f64 * bin)).floor() as usize);
        let pooled: Vec<bool> = (0..rows)
            .flat_map(|i| (0..cells).map(move |c| (i, c)))
            .map(|(i, c)| {
                !saturated[i]
                    && detections[i * bins + c * cell..i * bins + (c + 1) * cell].iter().any(|&d| d)
            })
            .collect();
        let (mut metres, mut runs) = (0.0, 0usize);
        for c in (2.0 / 0.3) as usize..cells {
            let r = (c as f64 + 0.5) * cell as f64 * bin;
            let run = mean_run((0..rows).map(|i| pooled[i * cells + c]));
            if run > 0.0 {
                metres += run * r * std::f64::consts::TAU / rows as f64;
                runs += 1;
            }
        }
        push(
            "bright return length across azimuth (m)".into(),
            if runs == 0 { 0.0 } else { metres / runs as f64 },
        );
        // What the network sees.
        let input = crate::model::input::normalise(&scan.to_polar_grid(model_grid)?);
        let mut x: Vec<f64> =
            input.iter().map(|&v| (v * crate::model::input::SCALE) as f64).collect();
        let peaks = BrightPeaks::of(&x, model_grid.azimuths, model_grid.range_bins);
        push("bright peaks per azimuth (input above 7 spreads)".into(), peaks.per_azimuth);
        push("azimuths with a bright peak (fraction)".into(), peaks.azimuths_with_one);
        push(
            "tail behind a bright peak (spreads, 2.4-3.6 m behind less before)".into(),
            peaks.tail,
        );
        push("bright peak width across azimuth (rows above half its height)".into(), peaks.width);
        x.sort_by(f64::total_cmp);
        for q in [0.9, 0.99, 0.999] {
            push(format!("network input q{} (noise spreads)", q * 100.0), quantile(&x, q));
        }
        push(
            "network input above 5 spreads (fraction)".into(),
            x.iter().filter(|&&v| v > 5.0).count() as f64 / x.len() as f64,
        );
        Ok(Self { values })
    }
}

/// Local maxima along range of the network's input above [`BrightPeaks::LEVEL`] noise spreads
/// (the returns a network keys on), on the model's polar grid: how many per azimuth, and their
/// mean shape around them along range and across azimuth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrightPeaks {
    /// Peaks per azimuth row.
    pub per_azimuth: f64,
    /// Fraction of rows holding at least one.
    pub azimuths_with_one: f64,
    /// Mean input 8-12 bins behind a peak less the mean 8-12 bins in front of it: a range tail.
    pub tail: f64,
    /// Rows across azimuth, at the peak's range, that stay above half the peak's height over the
    /// row's median (the mean over peaks).
    pub width: f64,
}

impl BrightPeaks {
    /// Noise spreads above the floor a peak must reach.
    pub const LEVEL: f64 = 7.0;
    const REACH: usize = 12;

    /// The peaks of `x` (`rows x bins`, row-major, in noise spreads).
    pub fn of(x: &[f64], rows: usize, bins: usize) -> Self {
        let (mut count, mut with_one, mut tail, mut width) = (0usize, 0usize, 0.0, 0.0);
        let r = Self::REACH;
        let mut row_medians: Vec<f64> = Vec::with_capacity(rows);
        for row in x.chunks_exact(bins) {
            let mut sorted = row.to_vec();
            sorted.sort_by(f64::total_cmp);
            row_medians.push(quantile(&sorted, 0.5));
        }
        for i in 0..rows {
            let row = &x[i * bins..(i + 1) * bins];
            let mut seen = false;
            for j in r..bins.saturating_sub(r) {
                let v = row[j];
                if v <= Self::LEVEL || v < row[j - 1] || v < row[j + 1] {
                    continue;
                }
                count += 1;
                seen = true;
                let mean = |k: std::ops::RangeInclusive<usize>| {
                    let n = k.clone().count() as f64;
                    k.map(|k| row[k]).sum::<f64>() / n
                };
                tail += mean(j + 8..=j + r) - mean(j - r..=j - 8);
                let half = row_medians[i] + 0.5 * (v - row_medians[i]);
                let above = |step: i64| {
                    (1..rows as i64 / 2)
                        .take_while(|k| {
                            let ii = (i as i64 + step * k).rem_euclid(rows as i64) as usize;
                            x[ii * bins + j] > half
                        })
                        .count()
                };
                width += (1 + above(1) + above(-1)) as f64;
            }
            with_one += seen as usize;
        }
        let n = count.max(1) as f64;
        Self {
            per_azimuth: count as f64 / rows.max(1) as f64,
            azimuths_with_one: with_one as f64 / rows.max(1) as f64,
            tail: tail / n,
            width: width / n,
        }
    }
}

/// One statistic over two sets of scans.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Comparison {
    /// The statistic.
    pub name: String,
    /// Mean and standard deviation over the real scans.
    pub real: (f64, f64),
    /// Mean and standard deviation over the simulated scans.
    pub sim: (f64, f64),
    /// `(sim mean - real mean) / sqrt(real sd^2 + sim sd^2)`: how many spreads apart.
    pub distance: f64,
    /// Whether the simulated mean lies within the real scans' range widened by one real
    /// standard deviation on each side.
    pub within: bool,
    /// Whether the real mean lies within two standard deviations of the simulated scans: the
    /// simulator draws a sensor and a town per drive, so what matters for a model trained on
    /// it is that real scans fall inside what it draws, not that its mean sits on one drive's.
    pub covered: bool,
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    (m, (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt())
}

/// Compares statistic by statistic (both sets non-empty, same statistics).
pub fn compare(real: &[ScanStats], sim: &[ScanStats]) -> Result<Vec<Comparison>> {
    if real.is_empty() || sim.is_empty() {
        return Err(Error::data("the comparison needs at least one real and one simulated scan"));
    }
    let names: Vec<String> = real[0].values.iter().map(|(n, _)| n.clone()).collect();
    names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let r: Vec<f64> =
                real.iter().map(|s| s.values[k].1).filter(|v| v.is_finite()).collect();
            let s: Vec<f64> = sim.iter().map(|s| s.values[k].1).filter(|v| v.is_finite()).collect();
            let (rm, rs) = mean_sd(&r);
            let (sm, ss) = mean_sd(&s);
            let lo = r.iter().copied().fold(f64::INFINITY, f64::min) - rs;
            let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max) + rs;
            let spread = (rs * rs + ss * ss).sqrt().max(1e-9);
            Ok(Comparison {
                name: name.clone(),
                real: (rm, rs),
                sim: (sm, ss),
                distance: (sm - rm) / spread,
                within: sm >= lo && sm <= hi,
                covered: (rm - sm).abs() <= 2.0 * ss,
            })
        })
        .collect()
}

/// The comparison as a Markdown table.
pub fn markdown(rows: &[Comparison]) -> String {
    let mut s = String::from(
        "| statistic | real (mean ± sd) | simulated (mean ± sd) | distance (spreads) | within the real spread | real within 2 sd of the simulated |\n|---|---|---|---|---|---|\n",
    );
    for c in rows {
        s.push_str(&format!(
            "| {} | {:.3} ± {:.3} | {:.3} ± {:.3} | {:+.2} | {} | {} |\n",
            c.name,
            c.real.0,
            c.real.1,
            c.sim.0,
            c.sim.1,
            c.distance,
            if c.within { "yes" } else { "**no**" },
            if c.covered { "yes" } else { "**no**" }
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(rows: usize, bins: usize, bin: f64, seed: u64, wall: bool) -> NavtechScan {
        let mut rng = crate::sim::rng::SimRng::new(seed);
        let grid = PolarGrid::new(rows, bins, bin).unwrap();
        let power: Vec<u8> = (0..rows * bins)
            .map(|c| {
                let b = c % bins;
                let v = 10.0 * rng.exp1()
                    + if wall && (400..420).contains(&b) && (c / bins).is_multiple_of(4) {
                        120.0
                    } else {
                        0.0
                    };
                v.min(255.0) as u8
            })
            .collect();
        NavtechScan::from_grid(&grid, &power, 0, 250_000).unwrap()
    }

    #[test]
    fn statistics_tell_a_scan_with_walls_from_plain_noise() {
        let g = PolarGrid::new(64, 100, 0.9).unwrap();
        let quiet = ScanStats::of(&scan(64, 1000, 0.09, 1, false), &g).unwrap();
        let walls = ScanStats::of(&scan(64, 1000, 0.09, 2, true), &g).unwrap();
        let get = |s: &ScanStats, name: &str| s.values.iter().find(|(n, _)| n == name).unwrap().1;
        assert!(get(&walls, "q99 30-60 m") > get(&quiet, "q99 30-60 m") + 50.0);
        assert!(
            get(&walls, "network input q99.9 (noise spreads)")
                > get(&quiet, "network input q99.9 (noise spreads)") + 3.0
        );
        let rows = compare(&[quiet.clone(), quiet.clone()], &[walls]).unwrap();
        assert!(rows.iter().any(|c| !c.within));
        assert!(
            compare(std::slice::from_ref(&quiet), std::slice::from_ref(&quiet))
                .unwrap()
                .iter()
                .all(|c| c.within && c.distance.abs() < 1e-9)
        );
    }

    #[test]
    fn wall_length_counts_only_the_bands_reach() {
        // The same scan read to 88 m and to 176 m (the extra half holding long arcs across
        // azimuth, as a real scan's far range does) must give the same wall length.
        let (rows, bin) = (64, 0.088);
        let near = scan(rows, 1000, bin, 4, true);
        let mut far_power = Vec::with_capacity(rows * 2000);
        for i in 0..rows {
            far_power.extend_from_slice(&near.power[i * 1000..(i + 1) * 1000]);
            far_power.extend((0..1000).map(|b| if b == 500 { 250u8 } else { 10u8 }));
        }
        let grid = PolarGrid::new(rows, 2000, bin).unwrap();
        let far = NavtechScan::from_grid(&grid, &far_power, 0, 250_000).unwrap();
        let g = PolarGrid::new(rows, 100, 0.88).unwrap();
        let name = "bright return length across azimuth (m)";
        let get = |s: &NavtechScan| {
            ScanStats::of(s, &g).unwrap().values.iter().find(|(n, _)| n == name).unwrap().1
        };
        let (a, b) = (get(&near), get(&far));
        // (CFAR's training cells at the 88 m edge see the far half: a hair of difference.)
        assert!(a > 0.0 && (a - b).abs() < 0.02 * a, "{a} vs {b}");
    }

    #[test]
    fn a_lifted_azimuth_is_found_as_saturated() {
        let mut s = scan(64, 1000, 0.09, 3, false);
        for b in 0..1000 {
            s.power[5 * 1000 + b] = 200;
        }
        let sat = saturated_rows(&s);
        assert!(sat[5]);
        assert_eq!(sat.iter().filter(|&&x| x).count(), 1);
    }

    #[test]
    fn tiny_scans_are_refused() {
        assert!(
            ScanStats::of(&scan(4, 10, 1.0, 1, false), &PolarGrid::new(4, 10, 1.0).unwrap())
                .is_err()
        );
    }

    #[test]
    fn bright_peaks_count_rows_and_measure_the_tail_and_width() {
        let (rows, bins) = (40, 60);
        let mut x = vec![1.0; rows * bins];
        // One return 3 rows wide at bin 30, with a tail of 2 spreads behind it.
        for i in 9..12 {
            x[i * bins + 30] = if i == 10 { 20.0 } else { 12.0 };
            for j in 31..50 {
                x[i * bins + j] = 3.0;
            }
        }
        let p = BrightPeaks::of(&x, rows, bins);
        assert!((p.per_azimuth - 3.0 / 40.0).abs() < 1e-9, "{p:?}");
        assert!((p.azimuths_with_one - 3.0 / 40.0).abs() < 1e-9);
        assert!((p.tail - 2.0).abs() < 1e-9, "{p:?}");
        // The centre row's peak (20 over a median of 1) keeps rows above 10.5: all three; the
        // side rows' (12) keep rows above 6.5: the three as well.
        assert!((p.width - 3.0).abs() < 1e-9, "{p:?}");
        assert_eq!(BrightPeaks::of(&vec![1.0; rows * bins], rows, bins).per_azimuth, 0.0);
    }
}
