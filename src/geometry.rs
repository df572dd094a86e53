//! Polar and Cartesian grids, the scan typed by its polar grid ([`PolarScan`]: a wrong size or a
//! value outside `[0, 1]` is refused once, where a scan enters), maps typed by their Cartesian
//! grid ([`CartesianMap`]: labels, observability, truth), and the fixed polar-to-Cartesian
//! bilinear sampler: the paper's
//! "polar transformer unit" (section IV-A, Fig. 4's architecture: "polar features u are converted
//! to Cartesian features v through bi-linear interpolation, with a fixed polar to Cartesian grid").
//!
//! # Conventions (those of the Oxford Radar RobotCar SDK's `radar_polar_to_cartesian`)
//! - Sensor frame: `x` points forward, `y` to the right (a right-handed frame seen from below,
//!   as the SDK uses it). The Cartesian image has **row 0 at the far forward edge** (largest
//!   `x`) and **column 0 at the far left** (smallest `y`): forward is up, right is right.
//! - Azimuth is measured from `x` (forward) towards `y` (right), i.e. clockwise seen from above,
//!   in `[0, 2 pi)`: `azimuth = atan2(y, x)`. Row `i` of a polar scan has azimuth
//!   `azimuth0_rad + i * 2 pi / azimuths`.
//! - Range bin `j` covers `[j, j + 1) * bin_size_m`; its centre is `(j + 0.5) * bin_size_m`,
//!   so (as in the SDK) a sample at range `r` reads the fractional bin `r / bin_size_m - 0.5`.
//! - Cell `(row, col)` of a `height x width` grid of `cell_size_m` has its centre at
//!   `x = (height / 2 - 0.5 - row) * cell_size_m`, `y = (col - (width / 2 - 0.5)) * cell_size_m`:
//!   the sensor sits at the grid's centre (for the SDK's even widths, exactly its `coords`).
//! - Azimuth wraps: a cell between the last row and the first is interpolated across the seam
//!   (the SDK's `interpolate_crossover`). Cells nearer than the first bin centre take bin 0;
//!   cells beyond `range_bins * bin_size_m` are outside the radar's range and sample nothing.

//!
//! The polar grid and scan are in `polar`, the Cartesian grid and maps in `cartesian`, the
//! sampler in `sampler`; this file holds the limits, the frame conversions and rotations.

mod cartesian;
mod polar;
mod sampler;

pub use cartesian::{CartesianGrid, CartesianMap};
pub use polar::{PolarGrid, PolarScan};
pub use sampler::PolarToCartesian;

use crate::error::{Error, Result};
use std::f64::consts::TAU;

/// Upper bound on any grid dimension, so no configuration allocates without bound.
pub const MAX_GRID_SIDE: usize = 16_384;

/// Upper bound on cells of a Cartesian grid (4096 x 4096).
pub const MAX_GRID_CELLS: usize = 4096 * 4096;

/// Polar coordinates of a sensor-frame point: `(range_m, azimuth_rad in [0, 2 pi))`.
pub fn to_polar(x_m: f64, y_m: f64) -> (f64, f64) {
    let r = (x_m * x_m + y_m * y_m).sqrt();
    let a = y_m.atan2(x_m);
    (r, if a < 0.0 { a + TAU } else { a })
}

/// Sensor-frame point of polar coordinates.
pub fn from_polar(range_m: f64, azimuth_rad: f64) -> (f64, f64) {
    (range_m * azimuth_rad.cos(), range_m * azimuth_rad.sin())
}

fn check_side(name: &str, value: usize, min: usize) -> Result<()> {
    if value < min || value > MAX_GRID_SIDE {
        return Err(Error::param(name, format!("an integer in [{min}, {MAX_GRID_SIDE}]"), value));
    }
    Ok(())
}

/// Rotates a Cartesian map about the sensor by `angle_rad` in azimuth (clockwise seen from
/// above, as azimuth turns), nearest neighbour; cells whose source lies off the grid get `fill`.
/// Shifting a polar scan by `k` rows rotates its Cartesian picture by `k * 2 pi / azimuths`: this
/// rotates the label maps to match (the paper's rotation augmentation).
pub fn rotate_map_nearest<T: Copy>(
    map: &[T],
    grid: &CartesianGrid,
    angle_rad: f64,
    fill: T,
) -> Vec<T> {
    assert_eq!(map.len(), grid.len());
    let (s, c) = (angle_rad.sin(), angle_rad.cos());
    let mut out = Vec::with_capacity(map.len());
    for row in 0..grid.height {
        for col in 0..grid.width {
            let (x, y) = grid.cell_centre_m(row, col);
            // Inverse rotation: the source of (x, y) lies at azimuth - angle.
            let (sx, sy) = (x * c + y * s, -x * s + y * c);
            out.push(match grid.cell_of(sx, sy) {
                Some((r, k)) => map[r * grid.width + k],
                None => fill,
            });
        }
    }
    out
}

/// Shifts a polar scan by `k` rows (row `i` moves to row `i + k`), i.e. rotates it by
/// `k * 2 pi / azimuths` in azimuth.
pub fn shift_azimuth<T: Copy>(scan: &[T], grid: &PolarGrid, k: usize) -> Vec<T> {
    assert_eq!(scan.len(), grid.len());
    let (a, r) = (grid.azimuths, grid.range_bins);
    let mut out = Vec::with_capacity(scan.len());
    for i in 0..a {
        let src = (i + a - k % a) % a;
        out.extend_from_slice(&scan[src * r..(src + 1) * r]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_and_absurd_sizes_are_errors() {
        assert!(PolarGrid::new(0, 300, 0.3).is_err());
        assert!(PolarGrid::new(400, 0, 0.3).is_err());
        assert!(PolarGrid::new(400, 300, 0.0).is_err());
        assert!(PolarGrid::new(400, 300, f64::NAN).is_err());
        assert!(PolarGrid::new(400, MAX_GRID_SIDE + 1, 0.3).is_err());
        assert!(CartesianGrid::new(600, 0, 0.3).is_err());
        assert!(CartesianGrid::new(10_000, 10_000, 0.3).is_err());
        assert!(CartesianGrid::new(600, 600, -1.0).is_err());
        let e = PolarGrid::new(0, 300, 0.3).unwrap_err().to_string();
        assert!(e.contains("azimuths") && e.contains("got 0"), "{e}");
    }

    #[test]
    fn axes_follow_the_sdk_convention() {
        let g = CartesianGrid::paper();
        // Row 0 is forward (+x), column 0 is left (-y).
        let (x, y) = g.cell_centre_m(0, 0);
        assert!((x - 89.85).abs() < 1e-9 && (y + 89.85).abs() < 1e-9);
        // Azimuth a quarter turn clockwise points right.
        let (r, a) = to_polar(0.0, 10.0);
        assert!((r - 10.0).abs() < 1e-12 && (a - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(g.cell_of(0.1, 0.1), Some((299, 300)));
        assert_eq!(g.cell_of(-0.1, -0.1), Some((300, 299)));
        assert_eq!(g.cell_of(100.0, 0.0), None);
    }

    #[test]
    fn to_polar_inverts_from_polar() {
        for &(r, a) in &[(1.0, 0.1), (50.0, 3.0), (7.5, 6.2)] {
            let (x, y) = from_polar(r, a);
            let (r2, a2) = to_polar(x, y);
            assert!((r - r2).abs() < 1e-9 && (a - a2).abs() < 1e-9);
        }
    }

    #[test]
    fn a_bright_azimuth_lands_where_it_points() {
        let polar = PolarGrid::paper();
        let s = PolarToCartesian::new(polar, CartesianGrid::paper());
        // Row 100 of 400 points right (+y).
        let mut scan = vec![0.0f32; polar.len()];
        for j in 0..polar.range_bins {
            scan[100 * polar.range_bins + j] = 1.0;
        }
        let cart = s.sample(&scan, -1.0).unwrap();
        let g = s.cartesian;
        let (row, col) = g.cell_of(0.0, 50.0).unwrap();
        assert!(cart[row * g.width + col] > 0.5, "right of the sensor must be bright");
        let (row, col) = g.cell_of(50.0, 0.0).unwrap();
        assert!(cart[row * g.width + col] < 1e-6, "ahead must be dark");
        // Corners are beyond 90 m.
        assert_eq!(cart[0], -1.0);
    }

    #[test]
    fn weights_sum_to_one_and_wrap_in_azimuth() {
        let s = PolarToCartesian::paper();
        for c in 0..s.cartesian.len() {
            let w: f32 = s.weight[4 * c..4 * c + 4].iter().sum();
            if s.inside[c] {
                assert!((w - 1.0).abs() < 1e-5);
            } else {
                assert_eq!(w, 0.0);
            }
        }
        // A cell just left of forward (azimuth ~ 2 pi - small) blends the last and the first row.
        let g = s.cartesian;
        let (row, col) = g.cell_of(60.0, -0.1).unwrap();
        let c = row * g.width + col;
        let rows: Vec<u32> = s.index[4 * c..4 * c + 4].iter().map(|i| i / 300).collect();
        assert!(rows.contains(&399) && rows.contains(&0), "{rows:?}");
    }

    #[test]
    fn bilinear_sampling_is_exact_on_a_linear_range_ramp() {
        let polar = PolarGrid::paper();
        let s = PolarToCartesian::new(polar, CartesianGrid::paper());
        let scan: Vec<f32> =
            (0..polar.len()).map(|i| polar.range_m(i % polar.range_bins) as f32).collect();
        let cart = s.sample(&scan, 0.0).unwrap();
        let g = s.cartesian;
        for &(row, col) in &[(100, 250), (300, 420), (450, 120)] {
            let (x, y) = g.cell_centre_m(row, col);
            let (r, _) = to_polar(x, y);
            assert!((cart[row * g.width + col] as f64 - r).abs() < 1e-3, "{row} {col}");
        }
    }

    #[test]
    fn pyramid_halves_each_level() {
        let p = PolarToCartesian::pyramid(PolarGrid::paper(), CartesianGrid::paper(), 4).unwrap();
        let sides: Vec<_> =
            p.iter().map(|s| (s.polar.azimuths, s.polar.range_bins, s.cartesian.height)).collect();
        assert_eq!(sides, vec![(400, 300, 600), (200, 150, 300), (100, 75, 150), (50, 37, 75)]);
        assert!(PolarToCartesian::pyramid(PolarGrid::paper(), CartesianGrid::paper(), 5).is_err());
    }

    #[test]
    fn wrong_length_is_an_error() {
        let s = PolarToCartesian::new(
            PolarGrid::new(8, 4, 1.0).unwrap(),
            CartesianGrid::new(8, 8, 1.0).unwrap(),
        );
        let e = s.sample(&[0.0; 31], 0.0).unwrap_err().to_string();
        assert!(e.contains("31") && e.contains("32"), "{e}");
    }

    #[test]
    fn a_map_is_built_only_with_one_value_per_cell_of_its_grid() {
        let g = CartesianGrid::new(4, 3, 0.5).unwrap();
        let e = CartesianMap::new(g, vec![0u8; 11]).unwrap_err().to_string();
        assert!(e.contains("11 values, expected 12 (4 x 3 cells)"), "{e}");
        let m = CartesianMap::new(g, (0..12u8).collect()).unwrap();
        assert_eq!((m.len(), m[5], *m.grid()), (12, 5, g));
        assert_eq!(m.map(|&v| v as f32 * 0.5).values()[3], 1.5);
        assert!(m.ensure_grid("twin", &CartesianMap::filled(g, 0.0f32)).is_ok());
        let other = CartesianMap::filled(CartesianGrid::new(3, 4, 0.5).unwrap(), 0u8);
        let e = m.ensure_grid("other", &other).unwrap_err().to_string();
        assert!(e.contains("other is on a 3 x 4 grid") && e.contains("the 4 x 3 grid"), "{e}");
    }
}

#[cfg(test)]
mod rotation_tests {
    use super::*;

    #[test]
    fn shifting_the_scan_and_rotating_the_map_agree() {
        let polar = PolarGrid::paper();
        let cart = CartesianGrid::paper();
        let s = PolarToCartesian::new(polar, cart);
        let mut scan = vec![0.0f32; polar.len()];
        for j in 100..150 {
            scan[20 * polar.range_bins + j] = 1.0;
        }
        let k = 57;
        let a = s.sample(&shift_azimuth(&scan, &polar, k), 0.0).unwrap();
        let b = rotate_map_nearest(
            &s.sample(&scan, 0.0).unwrap(),
            &cart,
            k as f64 * polar.azimuth_step_rad(),
            0.0,
        );
        let bright = |m: &[f32]| {
            m.iter()
                .enumerate()
                .filter(|(_, v)| **v > 0.5)
                .map(|(i, _)| i)
                .collect::<std::collections::HashSet<_>>()
        };
        let (ba, bb) = (bright(&a), bright(&b));
        let common = ba.intersection(&bb).count() as f64;
        assert!(common / ba.len().max(1) as f64 > 0.8, "{} {} {}", ba.len(), bb.len(), common);
    }
}
