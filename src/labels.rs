//! The paper's partial occupancy labels from lidar returns (section IV-A, Fig. 2), written once
//! for the simulator's lidar ([`crate::sim::lidar`]) and for real point clouds
//! ([`crate::datasets`]).
//!
//! The rule, as Fig. 2's caption states it:
//! - returns within a height band around the lidars (0.7 m below the roof to 1 m above, section
//!   V) are projected onto the Cartesian grid; a cell with a return is occupied
//!   (`y = 1, o = 1`);
//! - ray tracing along each azimuth from the vehicle's centre, cells in front of the first
//!   return are free (`y = 0, o = 1`);
//! - cells between the first and the last return, and cells on azimuths with no return at all,
//!   are partially observed (`o = 2`);
//! - cells behind the last return are unobserved (`o = 0`), and so is everything beyond the
//!   radar's reach (the radar cannot see there, so no label can teach it anything).
//!
//! Choices the paper leaves open, named here: the ray tracing runs on
//! [`LabelRule::azimuths`] azimuth bins (720: 0.5 deg, about the beam spacing of two HDL-32E
//! lidars at the grid's far corners); a cell counts as in front of the first return when its
//! far edge (centre + half a cell) is, so a free cell never touches the return's cell.

use crate::error::{Error, Result};
use crate::geometry::{CartesianGrid, CartesianMap};

/// Observability codes of the paper.
pub mod observability {
    /// No label: behind the last return (probably fully occluded).
    pub const UNOBSERVED: u8 = 0;
    /// Labelled occupied or free.
    pub const OBSERVED: u8 = 1;
    /// Between first and last return, or on an azimuth without return.
    pub const PARTIAL: u8 = 2;

    /// Checks that every value is one of the three codes, naming the first that is not (what a
    /// labelled folder's PNG or the JS API brings in).
    pub fn check(codes: &[u8]) -> crate::Result<()> {
        match codes.iter().position(|&o| o > PARTIAL) {
            None => Ok(()),
            Some(i) => Err(crate::Error::data(format!(
                "observability[{i}] is {}, expected {UNOBSERVED} (unobserved), {OBSERVED} (observed) or {PARTIAL} (partially observed)",
                codes[i]
            ))),
        }
    }
}

/// Checks that a binary map (labels `y`, the truth) holds only 0 (free) and 1 (occupied),
/// naming the first value that is not: a map stored as 0 / 255 would otherwise score as if
/// nothing were occupied.
pub fn check_binary(name: &str, values: &[u8]) -> Result<()> {
    match values.iter().position(|&v| v > 1) {
        None => Ok(()),
        Some(i) => Err(Error::data(format!(
            "{name}[{i}] is {}, expected 0 (free) or 1 (occupied)",
            values[i]
        ))),
    }
}

/// The labelling rule's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelRule {
    /// Lower edge of the height band, metres below the lidars (the paper: 0.7 m below the roof).
    pub band_below_m: f64,
    /// Upper edge of the height band, metres above the lidars (the paper: 1 m above the roof).
    pub band_above_m: f64,
    /// Azimuth bins of the ray tracing.
    pub azimuths: usize,
    /// The radar's reach (m): cells beyond it are unobserved.
    pub radar_range_m: f64,
}

impl LabelRule {
    /// Whether a return `height_m` above (negative: below) the lidars is in the band.
    pub fn in_band(&self, height_m: f64) -> bool {
        height_m >= -self.band_below_m && height_m <= self.band_above_m
    }

    /// Validates the rule.
    pub fn validate(&self) -> Result<()> {
        let ok = |v: f64| v.is_finite() && (0.0..=10.0).contains(&v);
        if !(ok(self.band_below_m) && ok(self.band_above_m)) {
            return Err(Error::param(
                "band",
                "0 to 10 metres below and above the lidars",
                format!("{} / {}", self.band_below_m, self.band_above_m),
            ));
        }
        if !(8..=16_384).contains(&self.azimuths) {
            return Err(Error::param("label azimuths", "an integer in [8, 16384]", self.azimuths));
        }
        if !(self.radar_range_m.is_finite() && self.radar_range_m > 0.0) {
            return Err(Error::param(
                "radar range",
                "a positive number of metres",
                self.radar_range_m,
            ));
        }
        Ok(())
    }
}

/// Cartesian labels of one frame.
#[derive(Debug, Clone)]
pub struct Labels {
    /// `y`: 1 occupied, 0 free (meaningful where `observability == 1`).
    pub occupancy: CartesianMap<u8>,
    /// `o`: 0 unobserved, 1 observed, 2 partially observed.
    pub observability: CartesianMap<u8>,
    /// In-band lidar points in the sensor frame `(x forward, y right)`, metres.
    pub points: Vec<[f32; 2]>,
}

/// Per-cell polar lookup of a Cartesian grid (range and ray-tracing azimuth bin), shared by
/// every frame on that grid.
#[derive(Debug, Clone)]
pub struct CellPolar {
    range_m: Vec<f32>,
    bin: Vec<u16>,
}

impl CellPolar {
    /// Precomputes each cell's range and azimuth bin.
    pub fn new(grid: &CartesianGrid, azimuths: usize) -> Self {
        let mut range_m = Vec::with_capacity(grid.len());
        let mut bin = Vec::with_capacity(grid.len());
        for row in 0..grid.height {
            for col in 0..grid.width {
                let (x, y) = grid.cell_centre_m(row, col);
                let (r, a) = crate::geometry::to_polar(x, y);
                range_m.push(r as f32);
                bin.push(azimuth_bin(a, azimuths) as u16);
            }
        }
        Self { range_m, bin }
    }

    /// Each cell's range from the grid's centre (m).
    pub fn range_m(&self) -> &[f32] {
        &self.range_m
    }
}

fn azimuth_bin(angle_rad: f64, azimuths: usize) -> usize {
    (angle_rad / std::f64::consts::TAU * azimuths as f64) as usize % azimuths
}

/// The paper's labels from in-band returns `points` (sensor frame, x forward, y right, metres)
/// on `grid` (whose precomputed lookup is `cells`, made with `rule.azimuths`).
pub fn from_points(
    points: Vec<[f32; 2]>,
    grid: &CartesianGrid,
    cells: &CellPolar,
    rule: &LabelRule,
) -> Labels {
    let n = rule.azimuths;
    let mut first = vec![f32::INFINITY; n];
    let mut last = vec![f32::NEG_INFINITY; n];
    let mut occupancy = vec![0u8; grid.len()];
    for p in &points {
        let (r, a) = crate::geometry::to_polar(p[0] as f64, p[1] as f64);
        let b = azimuth_bin(a, n);
        first[b] = first[b].min(r as f32);
        last[b] = last[b].max(r as f32);
        if let Some((row, col)) = grid.cell_of(p[0] as f64, p[1] as f64) {
            occupancy[row * grid.width + col] = 1;
        }
    }
    let half = (0.5 * grid.cell_size_m) as f32;
    let reach = rule.radar_range_m as f32;
    let observability = (0..grid.len())
        .map(|c| {
            let r = cells.range_m[c];
            if r > reach {
                return observability::UNOBSERVED;
            }
            if occupancy[c] == 1 {
                return observability::OBSERVED;
            }
            let b = cells.bin[c] as usize;
            if !first[b].is_finite() {
                observability::PARTIAL
            } else if r + half < first[b] {
                observability::OBSERVED
            } else if r - half <= last[b] {
                observability::PARTIAL
            } else {
                observability::UNOBSERVED
            }
        })
        .collect::<Vec<u8>>();
    for (o, r) in occupancy.iter_mut().zip(&cells.range_m) {
        if *r > reach {
            *o = 0;
        }
    }
    Labels {
        occupancy: CartesianMap::new(*grid, occupancy).expect("one value per cell"),
        observability: CartesianMap::new(*grid, observability).expect("one value per cell"),
        points,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule() -> LabelRule {
        LabelRule { band_below_m: 0.7, band_above_m: 1.0, azimuths: 720, radar_range_m: 50.0 }
    }

    #[test]
    fn a_wall_ahead_labels_free_occupied_partial_and_unobserved() {
        let grid = CartesianGrid { width: 200, height: 200, cell_size_m: 0.5 };
        let cells = CellPolar::new(&grid, 720);
        // A wall 20 m ahead across +-5 m, and a second return 30 m ahead on the same azimuths.
        let mut points = Vec::new();
        for k in -50..=50 {
            points.push([20.0, k as f32 * 0.1]);
            points.push([30.0, k as f32 * 0.15]);
        }
        let l = from_points(points, &grid, &cells, &rule());
        let at = |x: f64, y: f64| {
            let (row, col) = grid.cell_of(x, y).unwrap();
            let c = row * grid.width + col;
            (l.occupancy[c], l.observability[c])
        };
        assert_eq!(at(10.0, 0.0), (0, observability::OBSERVED));
        assert_eq!(at(20.0, 0.0), (1, observability::OBSERVED));
        assert_eq!(at(25.0, 0.0), (0, observability::PARTIAL));
        assert_eq!(at(40.0, 0.0), (0, observability::UNOBSERVED));
        // Behind the sensor no return: partially observed; beyond the radar's reach: unobserved.
        assert_eq!(at(-10.0, 0.0).1, observability::PARTIAL);
        assert_eq!(at(-49.0, -49.0).1, observability::UNOBSERVED);
    }

    #[test]
    fn only_the_three_observability_codes_pass() {
        assert!(observability::check(&[0, 1, 2, 1]).is_ok());
        let e = observability::check(&[0, 1, 3]).unwrap_err().to_string();
        assert!(e.contains("observability[2] is 3, expected 0 (unobserved)"), "{e}");
    }

    #[test]
    fn the_band_is_around_the_lidars() {
        let r = rule();
        assert!(r.in_band(0.0) && r.in_band(-0.7) && r.in_band(1.0));
        assert!(!r.in_band(-0.71) && !r.in_band(1.01));
        assert!(LabelRule { azimuths: 4, ..r }.validate().is_err());
        assert!(LabelRule { band_below_m: f64::NAN, ..r }.validate().is_err());
    }
}
