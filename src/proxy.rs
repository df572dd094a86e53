//! Label-free checks of a model on real scans (issue 15). Real scans without lidar have no
//! labels, so these proxies ask what any radar engineer would of an occupancy map, with
//! "occupied" meaning `p > 0.65` (ROS map_server's `occupied_thresh`):
//!
//! - **detections held**: of the cells a strict detector finds (CA-CFAR at pfa 1e-6 along
//!   range on the native bins, azimuths lifted by saturation left out), the fraction the model
//!   calls occupied;
//! - **first returns held**: of those, the cells of the first return on each azimuth (its
//!   first run of two or more consecutive detected bins): the surfaces a lidar beside the radar would mostly see
//!   too, so the part of the proxy the paper's lidar labels speak to (detections further out
//!   lie behind a first return, where a model trained on those labels is taught to answer
//!   "unknown");
//! - **line of sight free**: of the cells between the sensor (from 2 m) and the first strict
//!   detection on each azimuth, the fraction the model does *not* call occupied;
//! - **silence not occupied**: of the cells with no return above the noise floor (the
//!   network's input below one noise spread in the cell and its 3 x 3 polar neighbours, no
//!   strict detection within 1 m), the fraction the model calls occupied.
//!
//! Each is counted over the cells of all scans and per scan, so one scan cannot hide behind
//! the others; first returns are also counted per zone (range band of
//! [`crate::realism::BANDS_M`], along the street or across it), so that a model holding fewer
//! real first returns can be told from real scans having theirs elsewhere. They are proxies,
//! not IoU: a model could meet them and still misplace things
//! a lidar would show, which the paper's protocol on labelled data ([`crate::eval`]) measures.

use crate::cfar::CaCfar;
use crate::error::Result;
use crate::geometry::PolarToCartesian;
use crate::navtech::NavtechScan;
use crate::realism::{COUNTS_PER_DB, saturated_rows};

/// `p` above which a cell counts as occupied (ROS map_server's default `occupied_thresh`).
pub const OCCUPIED_P: f32 = 0.65;

/// `p` below which a cell counts as free (ROS map_server's default `free_thresh`).
pub const FREE_P: f32 = 0.196;

/// The strict detector of the proxies: CA-CFAR along range on native bins at pfa 1e-6.
pub fn strict_cfar(bin_m: f64) -> CaCfar {
    crate::realism::native_cfar(bin_m, 1e-6)
}

/// The three cell sets of one scan on the model's Cartesian grid.
#[derive(Debug, Clone)]
pub struct ProxyMasks {
    /// Cells of a strict detection (on the model's polar grid, mapped to Cartesian).
    pub detected: Vec<bool>,
    /// Cells of the first return of their azimuth (its first run of two or more detected bins).
    pub first_return: Vec<bool>,
    /// Cells between the sensor and the first strict detection of their azimuth.
    pub line_of_sight: Vec<bool>,
    /// Cells with no return above the noise floor.
    pub silent: Vec<bool>,
    /// Each cell's zone ([`zone_name`]; [`NO_ZONE`] outside the range bands).
    pub zone: Vec<u8>,
}

/// [`ProxyMasks::zone`] of a cell in none of the range bands.
pub const NO_ZONE: u8 = u8::MAX;

/// Range bands of the first-return breakdown: [`crate::realism::BANDS_M`].
pub const BANDS: usize = crate::realism::BANDS_M.len();

/// Zones of the first-return breakdown: each range band, along the vehicle's axis (within 30
/// degrees of ahead or behind: the street a car drives, its facades seen at a grazing angle)
/// and across it.
pub const ZONES: usize = 2 * BANDS;

/// Within this angle (degrees) of ahead or behind a cell is "along" the vehicle's axis.
pub const ALONG_DEG: f64 = 30.0;

/// The name of zone `z` ("along 10-30 m").
pub fn zone_name(z: usize) -> String {
    let (lo, hi) = crate::realism::BANDS_M[z % BANDS];
    format!("{} {lo:.0}-{hi:.0} m", if z < BANDS { "along" } else { "across" })
}

impl ProxyMasks {
    /// The masks of `scan` for a model reading `polar` and writing through `sampler`.
    pub fn of(scan: &NavtechScan, sampler: &PolarToCartesian) -> Result<Self> {
        let polar = sampler.polar;
        let bin = scan.range_resolution_m;
        let hits = strict_cfar(bin).detect_polar(&scan.native_scan()?, 255.0 / COUNTS_PER_DB)?;
        let saturated = saturated_rows(scan);
        // Native rows to model rows by azimuth, native bins pooled into the model's bins (any
        // detection among them counts).
        let (mut detected, mut excluded) = (vec![false; polar.len()], vec![false; polar.len()]);
        for i in 0..scan.rows() {
            let a = scan.azimuth_rad(i) - polar.azimuth0_rad;
            let row = ((a / polar.azimuth_step_rad()).round() as i64)
                .rem_euclid(polar.azimuths as i64) as usize;
            for b in 0..scan.bins {
                let r = (b as f64 + 0.5) * bin;
                let j = (r / polar.bin_size_m) as usize;
                if j >= polar.range_bins {
                    break;
                }
                if saturated[i] {
                    excluded[row * polar.range_bins + j] = true;
                } else if hits[i * scan.bins + b] {
                    detected[row * polar.range_bins + j] = true;
                }
            }
        }
        let start = (2.0 / polar.bin_size_m).ceil() as usize;
        let near = (1.0 / polar.bin_size_m).ceil() as usize;
        let x = crate::model::input::normalise(&scan.to_polar_grid(&polar)?);
        let quiet_threshold = 1.0 / crate::model::input::SCALE;
        let (mut sight, mut silent) = (vec![false; polar.len()], vec![false; polar.len()]);
        let mut first_return = vec![false; polar.len()];
        let rb = polar.range_bins;
        for i in 0..polar.azimuths {
            let row = i * rb;
            if excluded[row..row + rb].iter().any(|&e| e) {
                for d in &mut detected[row..row + rb] {
                    *d = false;
                }
                continue;
            }
            let first = (start..rb).find(|&j| detected[row + j]);
            if let Some(f) = first {
                for s in &mut sight[row + start..row + f.saturating_sub(1).max(start)] {
                    *s = true;
                }
            }
            // The first return: the first run of at least two detected bins (a surface is
            // thicker than one bin; a lone bin may be a false alarm).
            if let Some(f) = (start..rb - 1).find(|&j| detected[row + j] && detected[row + j + 1]) {
                for j in (f..rb).take_while(|&j| detected[row + j]) {
                    first_return[row + j] = true;
                }
            }
            for j in start..rb {
                let quiet = (-1i64..=1).all(|di| {
                    let ii = (i as i64 + di).rem_euclid(polar.azimuths as i64) as usize;
                    (j.saturating_sub(1)..=(j + 1).min(rb - 1))
                        .all(|jj| x[ii * rb + jj] < quiet_threshold)
                });
                let clear =
                    (j.saturating_sub(near)..=(j + near).min(rb - 1)).all(|jj| !detected[row + jj]);
                silent[row + j] = quiet && clear;
            }
        }
        Ok(Self {
            detected: sampler.sample_nearest(&detected, false)?,
            first_return: sampler.sample_nearest(&first_return, false)?,
            line_of_sight: sampler.sample_nearest(&sight, false)?,
            silent: sampler.sample_nearest(&silent, false)?,
            zone: cell_zones(&sampler.cartesian),
        })
    }
}

/// The zone of every cell of `grid` (by its centre's distance and bearing from the sensor).
fn cell_zones(grid: &crate::geometry::CartesianGrid) -> Vec<u8> {
    let along = ALONG_DEG.to_radians().tan();
    let mut zones = Vec::with_capacity(grid.len());
    for row in 0..grid.height {
        for col in 0..grid.width {
            let (x, y) = grid.cell_centre_m(row, col);
            let r = x.hypot(y);
            let band = crate::realism::BANDS_M.iter().position(|&(lo, hi)| r >= lo && r < hi);
            let across = (y.abs() > x.abs() * along) as usize;
            zones.push(band.map_or(NO_ZONE, |b| (across * BANDS + b) as u8));
        }
    }
    zones
}

/// Cell counts of the three proxies for one or more scans.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ProxyCounts {
    /// Strict-detection cells, and those called occupied.
    pub detected: (u64, u64),
    /// First-return cells, and those called occupied.
    pub first_return: (u64, u64),
    /// Line-of-sight cells, and those not called occupied.
    pub line_of_sight: (u64, u64),
    /// Silent cells, and those called occupied.
    pub silent: (u64, u64),
    /// First-return cells in each zone ([`zone_name`]): whether a model holds real first
    /// returns less everywhere, or real scans have theirs where it holds any scan's less, and
    /// whether what it does not hold it calls unsure or free.
    pub first_return_by_zone: [ZoneCounts; ZONES],
}

/// First-return cells of one zone.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ZoneCounts {
    /// First-return cells.
    pub cells: u64,
    /// Those called occupied (`p > OCCUPIED_P`).
    pub occupied: u64,
    /// Those called free (`p < FREE_P`).
    pub free: u64,
}

/// One zone's first returns as fractions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoneFractions {
    /// The zone's share of all first-return cells.
    pub share: f64,
    /// The fraction of its first-return cells called occupied.
    pub occupied: f64,
    /// The fraction called free.
    pub free: f64,
}

impl ProxyCounts {
    /// Counts `p` (the model's Cartesian map) against `masks`.
    pub fn of(p: &[f32], masks: &ProxyMasks) -> Self {
        let count = |mask: &[bool], hit: &dyn Fn(f32) -> bool| {
            mask.iter()
                .zip(p)
                .filter(|(m, _)| **m)
                .fold((0u64, 0u64), |(n, k), (_, &v)| (n + 1, k + hit(v) as u64))
        };
        let mut first_return_by_zone = [ZoneCounts::default(); ZONES];
        for ((&first, &zone), &v) in masks.first_return.iter().zip(&masks.zone).zip(p) {
            if first && zone != NO_ZONE {
                let c = &mut first_return_by_zone[zone as usize];
                c.cells += 1;
                c.occupied += (v > OCCUPIED_P) as u64;
                c.free += (v < FREE_P) as u64;
            }
        }
        Self {
            first_return_by_zone,
            detected: count(&masks.detected, &|v| v > OCCUPIED_P),
            first_return: count(&masks.first_return, &|v| v > OCCUPIED_P),
            line_of_sight: count(&masks.line_of_sight, &|v| v <= OCCUPIED_P),
            silent: count(&masks.silent, &|v| v > OCCUPIED_P),
        }
    }

    /// Adds another scan's counts.
    pub fn merge(&mut self, o: &Self) {
        for (a, b) in [
            (&mut self.detected, o.detected),
            (&mut self.first_return, o.first_return),
            (&mut self.line_of_sight, o.line_of_sight),
            (&mut self.silent, o.silent),
        ] {
            a.0 += b.0;
            a.1 += b.1;
        }
        for (a, b) in self.first_return_by_zone.iter_mut().zip(o.first_return_by_zone) {
            a.cells += b.cells;
            a.occupied += b.occupied;
            a.free += b.free;
        }
    }

    /// Per zone: its share of all first-return cells, and the fractions of its first-return
    /// cells called occupied and called free.
    pub fn first_returns_by_zone(&self) -> [ZoneFractions; ZONES] {
        let all: u64 = self.first_return_by_zone.iter().map(|c| c.cells).sum();
        let f = |k: u64, n: u64| if n == 0 { f64::NAN } else { k as f64 / n as f64 };
        self.first_return_by_zone.map(|c| ZoneFractions {
            share: f(c.cells, all),
            occupied: f(c.occupied, c.cells),
            free: f(c.free, c.cells),
        })
    }

    /// `(detections held, line of sight free, silence occupied)` as fractions.
    pub fn fractions(&self) -> (f64, f64, f64) {
        let f = |(n, k): (u64, u64)| if n == 0 { f64::NAN } else { k as f64 / n as f64 };
        (f(self.detected), f(self.line_of_sight), f(self.silent))
    }

    /// First returns held: the fraction of first-return cells called occupied.
    pub fn first_returns_held(&self) -> f64 {
        let (n, k) = self.first_return;
        if n == 0 { f64::NAN } else { k as f64 / n as f64 }
    }
}

/// The targets: detections held >= 0.70, line of sight free >= 0.80, silence
/// occupied < 0.10.
pub fn meets_targets(f: (f64, f64, f64)) -> bool {
    f.0 >= 0.70 && f.1 >= 0.80 && f.2 < 0.10
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{CartesianGrid, PolarGrid};

    /// A scan of noise with a wall at 20 m on every azimuth and a second one behind it at 32 m.
    fn walled(rows: usize, bins: usize, bin: f64) -> NavtechScan {
        let mut rng = crate::sim::rng::SimRng::new(5);
        let grid = PolarGrid::new(rows, bins, bin).unwrap();
        let (wall, behind) = ((20.0 / bin) as usize, (32.0 / bin) as usize);
        let power = (0..rows * bins)
            .map(|c| {
                if (c % bins).abs_diff(wall) <= 2 || (c % bins).abs_diff(behind) <= 2 {
                    130
                } else {
                    (6.0 * rng.exp1()).min(40.0) as u8
                }
            })
            .collect::<Vec<u8>>();
        NavtechScan::from_grid(&grid, &power, 0, 250_000).unwrap()
    }

    /// The masks of [`walled`] on a 0.4 m grid, and that grid.
    fn walled_masks() -> (ProxyMasks, CartesianGrid) {
        let polar = PolarGrid::new(64, 100, 0.4).unwrap();
        let sampler = PolarToCartesian::new(polar, CartesianGrid::new(200, 200, 0.4).unwrap());
        (ProxyMasks::of(&walled(64, 1000, 0.04), &sampler).unwrap(), sampler.cartesian)
    }

    #[test]
    fn masks_put_the_wall_detected_the_street_in_sight_and_behind_it_silent_or_not() {
        let (m, g) = walled_masks();
        let at = |x: f64, y: f64| g.cell_of(x, y).map(|(r, c)| r * g.width + c).unwrap();
        assert!(m.detected[at(20.0, 0.0)] && m.first_return[at(20.0, 0.0)]);
        assert!(m.detected[at(32.0, 0.0)] && !m.first_return[at(32.0, 0.0)]);
        assert!(m.line_of_sight[at(10.0, 0.0)] && !m.line_of_sight[at(30.0, 0.0)]);
        assert!(!m.silent[at(20.0, 0.0)]);
        // A map that marks the wall and nothing else meets every target.
        let p: Vec<f32> = m.detected.iter().map(|&d| if d { 0.9 } else { 0.3 }).collect();
        assert!(meets_targets(ProxyCounts::of(&p, &m).fractions()));
        // The first shipped model's answer on real scans, 0.5 everywhere, holds no detection.
        let half = vec![0.5f32; g.len()];
        let counts = ProxyCounts::of(&half, &m);
        let f = counts.fractions();
        assert_eq!(f.0, 0.0);
        assert_eq!(counts.first_returns_held(), 0.0);
        // A map that marks only the first wall holds every first return, not the detections
        // behind it (the second wall, the noise's false alarms).
        let first: Vec<f32> = m.first_return.iter().map(|&d| if d { 0.9 } else { 0.3 }).collect();
        let counts = ProxyCounts::of(&first, &m);
        assert_eq!(counts.first_returns_held(), 1.0);
        assert!(counts.fractions().0 < 0.5, "{counts:?}");
        assert!(!meets_targets(f));
    }

    #[test]
    fn first_returns_are_broken_down_by_zone() {
        let (m, g) = walled_masks();
        let at = |x: f64, y: f64| g.cell_of(x, y).map(|(r, c)| r * g.width + c).unwrap();
        assert_eq!(m.zone[at(5.0, 0.0)], 0);
        assert_eq!(zone_name(0), "along 2-10 m");
        assert_eq!(m.zone[at(0.0, -20.0)] as usize, BANDS + 1);
        assert_eq!(zone_name(BANDS + 1), "across 10-30 m");
        assert_eq!(m.zone[at(-20.0, 5.0)], 1);
        assert_eq!(m.zone[at(0.5, 0.5)], NO_ZONE);
        // The wall at 20 m on every azimuth is the first return, in the two 10-30 m zones (a
        // third of the bearings along, two thirds across); the map holds it ahead only.
        let p: Vec<f32> = (0..g.len())
            .map(|i| {
                let ahead = g.cell_centre_m(i / g.width, i % g.width).0 > 0.0;
                if m.first_return[i] && ahead { 0.9 } else { 0.3 }
            })
            .collect();
        let zones = ProxyCounts::of(&p, &m).first_returns_by_zone();
        let (along, across) = (zones[1], zones[BANDS + 1]);
        // (A noise run or two near the sensor may count as a first return too.)
        assert!(along.share + across.share > 0.99, "{zones:?}");
        assert!((along.share - 1.0 / 3.0).abs() < 0.03, "{zones:?}");
        for z in [along, across] {
            assert!((z.occupied - 0.5).abs() < 0.05, "{zones:?}");
            // 0.3 is neither occupied nor free.
            assert_eq!(z.free, 0.0, "{zones:?}");
        }
        assert!(zones[2].share == 0.0 && zones[3].share == 0.0, "{zones:?}");
        assert!(zones[3].occupied.is_nan(), "{zones:?}");
        // A map that calls every first return free.
        let free = vec![0.1f32; g.len()];
        assert_eq!(ProxyCounts::of(&free, &m).first_returns_by_zone()[1].free, 1.0);
        let mut twice = ProxyCounts::of(&p, &m);
        twice.merge(&ProxyCounts::of(&p, &m));
        assert_eq!(twice.first_returns_by_zone()[1], along);
        assert_eq!(
            twice.first_return_by_zone[1].cells,
            2 * ProxyCounts::of(&p, &m).first_return_by_zone[1].cells
        );
    }
}
