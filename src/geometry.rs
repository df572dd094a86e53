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

use crate::error::{Error, Result};
use std::f64::consts::TAU;

/// Upper bound on any grid dimension, so no configuration allocates without bound.
pub const MAX_GRID_SIDE: usize = 16_384;
/// Upper bound on cells of a Cartesian grid (4096 x 4096).
pub const MAX_GRID_CELLS: usize = 4096 * 4096;

/// The radar's polar grid: `azimuths x range_bins`, row-major (azimuth-major).
///
/// Read from JSON (configurations, manifests, model files) it is validated as
/// [`PolarGrid::with_offset`] validates it, so no file can hand the code a grid it refuses.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "PolarGridFields")]
pub struct PolarGrid {
    /// Number of azimuths per rotation (rows).
    pub azimuths: usize,
    /// Number of range bins per azimuth (columns).
    pub range_bins: usize,
    /// Radial size of one bin in metres.
    pub bin_size_m: f64,
    /// Azimuth of row 0 in radians, measured clockwise from forward.
    pub azimuth0_rad: f64,
}

impl PolarGrid {
    /// A validated polar grid with azimuth 0 pointing forward.
    pub fn new(azimuths: usize, range_bins: usize, bin_size_m: f64) -> Result<Self> {
        Self::with_offset(azimuths, range_bins, bin_size_m, 0.0)
    }

    /// A validated polar grid whose row 0 lies at `azimuth0_rad`.
    pub fn with_offset(
        azimuths: usize,
        range_bins: usize,
        bin_size_m: f64,
        azimuth0_rad: f64,
    ) -> Result<Self> {
        check_side("azimuths", azimuths, 4)?;
        check_side("range_bins", range_bins, 1)?;
        if azimuths * range_bins > MAX_GRID_CELLS {
            return Err(Error::param(
                "azimuths x range_bins",
                format!("at most {MAX_GRID_CELLS} cells"),
                azimuths * range_bins,
            ));
        }
        if !(bin_size_m.is_finite() && bin_size_m > 1e-4 && bin_size_m <= 100.0) {
            return Err(Error::param("bin_size_m", "a size in (1e-4, 100] metres", bin_size_m));
        }
        // Beyond a turn either way an angle is a mistake (1e308 made every azimuth equal).
        if !(azimuth0_rad.is_finite() && azimuth0_rad.abs() <= std::f64::consts::TAU) {
            return Err(Error::param("azimuth0_rad", "an angle in [-2 pi, 2 pi]", azimuth0_rad));
        }
        Ok(Self { azimuths, range_bins, bin_size_m, azimuth0_rad })
    }

    /// The paper's default: 400 azimuths x 300 bins of 0.3 m (90 m).
    pub fn paper() -> Self {
        Self { azimuths: 400, range_bins: 300, bin_size_m: 0.3, azimuth0_rad: 0.0 }
    }

    /// The Navtech CTS350-X native resolution of Oxford Radar RobotCar: 400 x 3768 of 0.0438 m.
    pub fn navtech() -> Self {
        Self { azimuths: 400, range_bins: 3768, bin_size_m: 0.0438, azimuth0_rad: 0.0 }
    }

    /// Number of cells (`azimuths * range_bins`).
    pub fn len(&self) -> usize {
        self.azimuths * self.range_bins
    }

    /// Always false: validated grids have cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Angular step between rows in radians.
    pub fn azimuth_step_rad(&self) -> f64 {
        TAU / self.azimuths as f64
    }

    /// Azimuth of row `i` in radians.
    pub fn azimuth_rad(&self, i: usize) -> f64 {
        self.azimuth0_rad + i as f64 * self.azimuth_step_rad()
    }

    /// Range of the centre of bin `j` in metres.
    pub fn range_m(&self, j: usize) -> f64 {
        (j as f64 + 0.5) * self.bin_size_m
    }

    /// The radar's reach: the far edge of the last bin.
    pub fn max_range_m(&self) -> f64 {
        self.range_bins as f64 * self.bin_size_m
    }

    /// The grid after `factor x factor` max pooling (floor of odd sizes), as the encoder's levels
    /// see it: bins `factor` times longer, row 0 at the mean azimuth of the rows it pools.
    pub fn pooled(&self, factor: usize) -> Result<Self> {
        if factor == 0 || self.azimuths / factor < 4 || self.range_bins / factor < 1 {
            return Err(Error::param(
                "pool factor",
                format!(
                    "a factor leaving >= 4 azimuths and >= 1 bin of {}x{}",
                    self.azimuths, self.range_bins
                ),
                factor,
            ));
        }
        Ok(Self {
            azimuths: self.azimuths / factor,
            range_bins: self.range_bins / factor,
            bin_size_m: self.bin_size_m * factor as f64,
            azimuth0_rad: self.azimuth0_rad + (factor as f64 - 1.0) * 0.5 * self.azimuth_step_rad(),
        })
    }

    /// Fractional (row, bin) coordinates of a point at `range_m`, `azimuth_rad`: row in
    /// `[0, azimuths)` (wrapped), bin as in the SDK (`range / bin - 0.5`).
    pub fn fractional_index(&self, range_m: f64, azimuth_rad: f64) -> (f64, f64) {
        let row = ((azimuth_rad - self.azimuth0_rad) / self.azimuth_step_rad())
            .rem_euclid(self.azimuths as f64);
        (row, range_m / self.bin_size_m - 0.5)
    }
}

/// A scan on its polar grid: one value in `[0, 1]` (the sensor's 8-bit value / 255) per azimuth
/// and range bin, azimuth-major. Built once where a scan enters the library (simulator, Navtech
/// reader, the JS boundary), so that past construction its size cannot disagree with its grid
/// and no value is NaN, infinite or out of range.
#[derive(Debug, Clone, PartialEq)]
pub struct PolarScan {
    grid: PolarGrid,
    values: Vec<f32>,
}

impl std::ops::Index<usize> for PolarScan {
    type Output = f32;
    fn index(&self, k: usize) -> &f32 {
        &self.values[k]
    }
}

impl PolarScan {
    /// `values` on `grid`: an error names the expected and the given length, or the first value
    /// outside `[0, 1]` (NaN included).
    pub fn new(grid: PolarGrid, values: Vec<f32>) -> Result<Self> {
        crate::error::ensure_len(
            "scan",
            values.len(),
            grid.len(),
            &format!("{} azimuths x {} range bins", grid.azimuths, grid.range_bins),
        )?;
        if let Some(k) = values.iter().position(|v| !(0.0..=1.0).contains(v)) {
            return Err(Error::data(format!(
                "scan[{k}] is {}, expected a value in [0, 1] (bytes / 255; azimuth {}, bin {})",
                values[k],
                k / grid.range_bins,
                k % grid.range_bins
            )));
        }
        Ok(Self { grid, values })
    }

    /// The 8-bit values of a sensor (`byte / 255`) on `grid`.
    pub fn from_bytes(grid: PolarGrid, bytes: &[u8]) -> Result<Self> {
        Self::new(grid, bytes.iter().map(|&b| b as f32 / 255.0).collect())
    }

    /// The grid.
    pub fn grid(&self) -> &PolarGrid {
        &self.grid
    }

    /// The values, `azimuths x range_bins`, azimuth-major.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// The values of azimuth `i`.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.values[i * self.grid.range_bins..(i + 1) * self.grid.range_bins]
    }

    /// The values, giving up the grid.
    pub fn into_values(self) -> Vec<f32> {
        self.values
    }

    /// Number of values (azimuths x range bins).
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether the scan has no values (never, for a valid grid).
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The same scan rotated by `k` azimuths (row `i` becomes row `i + k`).
    pub fn shifted(&self, k: usize) -> Self {
        Self { grid: self.grid, values: shift_azimuth(&self.values, &self.grid, k) }
    }
}

/// The Cartesian map: `height x width` cells of `cell_size_m`, sensor at the centre, row-major.
/// Read from JSON it is validated as [`CartesianGrid::new`] validates it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "CartesianGridFields")]
pub struct CartesianGrid {
    /// Rows (along -x: row 0 is forward).
    pub height: usize,
    /// Columns (along +y: column 0 is left).
    pub width: usize,
    /// Side of a square cell in metres.
    pub cell_size_m: f64,
}

impl CartesianGrid {
    /// A validated Cartesian grid.
    pub fn new(height: usize, width: usize, cell_size_m: f64) -> Result<Self> {
        check_side("height", height, 2)?;
        check_side("width", width, 2)?;
        if height * width > MAX_GRID_CELLS {
            return Err(Error::param(
                "height x width",
                format!("at most {MAX_GRID_CELLS} cells"),
                height * width,
            ));
        }
        if !(cell_size_m.is_finite() && cell_size_m > 1e-3 && cell_size_m <= 100.0) {
            return Err(Error::param("cell_size_m", "a size in (1e-3, 100] metres", cell_size_m));
        }
        Ok(Self { height, width, cell_size_m })
    }

    /// The paper's map: 600 x 600 cells of 0.3 m (180 m x 180 m).
    pub fn paper() -> Self {
        Self { height: 600, width: 600, cell_size_m: 0.3 }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.height * self.width
    }

    /// Always false: validated grids have cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The grid downsampled by `factor` (cells `factor` times larger), as the decoder's levels.
    pub fn downsampled(&self, factor: usize) -> Result<Self> {
        if factor == 0 || !self.height.is_multiple_of(factor) || !self.width.is_multiple_of(factor)
        {
            return Err(Error::param(
                "downsample factor",
                format!("a divisor of {}x{}", self.height, self.width),
                factor,
            ));
        }
        Self::new(self.height / factor, self.width / factor, self.cell_size_m * factor as f64)
    }

    /// Sensor-frame position `(x forward, y right)` of the centre of cell `(row, col)`.
    pub fn cell_centre_m(&self, row: usize, col: usize) -> (f64, f64) {
        let x = (self.height as f64 * 0.5 - 0.5 - row as f64) * self.cell_size_m;
        let y = (col as f64 - (self.width as f64 * 0.5 - 0.5)) * self.cell_size_m;
        (x, y)
    }

    /// The cell containing sensor-frame point `(x, y)`, if it lies on the grid.
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<(usize, usize)> {
        let row = (self.height as f64 * 0.5 - x_m / self.cell_size_m).floor();
        let col = (self.width as f64 * 0.5 + y_m / self.cell_size_m).floor();
        if row >= 0.0 && col >= 0.0 && (row as usize) < self.height && (col as usize) < self.width {
            Some((row as usize, col as usize))
        } else {
            None
        }
    }
}

/// A map on its Cartesian grid: one value per cell, row-major (labels, observability, the true
/// occupancy, an ISM's p). Built once where a map is made or read, so that past construction its
/// size cannot disagree with its grid; code that takes two maps asks [`CartesianMap::ensure_grid`]
/// instead of comparing lengths. It reads as a slice of its values (`Deref`).
#[derive(Debug, Clone, PartialEq)]
pub struct CartesianMap<T> {
    grid: CartesianGrid,
    values: Vec<T>,
}

impl<T> CartesianMap<T> {
    /// `values` on `grid`: an error names the expected and the given length.
    pub fn new(grid: CartesianGrid, values: Vec<T>) -> Result<Self> {
        crate::error::ensure_len(
            "map",
            values.len(),
            grid.len(),
            &format!("{} x {} cells", grid.height, grid.width),
        )?;
        Ok(Self { grid, values })
    }

    /// Every cell of `grid` holding `value`.
    pub fn filled(grid: CartesianGrid, value: T) -> Self
    where
        T: Clone,
    {
        Self { values: vec![value; grid.len()], grid }
    }

    /// The grid.
    pub fn grid(&self) -> &CartesianGrid {
        &self.grid
    }

    /// The values, row-major.
    pub fn values(&self) -> &[T] {
        &self.values
    }

    /// The values, row-major, to change in place (the size stays the grid's).
    pub fn values_mut(&mut self) -> &mut [T] {
        &mut self.values
    }

    /// The values, giving up the grid.
    pub fn into_values(self) -> Vec<T> {
        self.values
    }

    /// The same grid's map of `f` of each value.
    pub fn map<U>(&self, f: impl FnMut(&T) -> U) -> CartesianMap<U> {
        CartesianMap { grid: self.grid, values: self.values.iter().map(f).collect() }
    }

    /// An error unless `other` lies on this map's grid (`what` names it in the message).
    pub fn ensure_grid<U>(&self, what: &str, other: &CartesianMap<U>) -> Result<()> {
        other.ensure_on(what, &self.grid)
    }

    /// An error unless this map lies on `grid` (`what` names the map in the message).
    pub fn ensure_on(&self, what: &str, grid: &CartesianGrid) -> Result<()> {
        if self.grid == *grid {
            return Ok(());
        }
        let (a, b) = (grid, &self.grid);
        Err(Error::data(format!(
            "{what} is on a {} x {} grid of {} m cells, expected the {} x {} grid of {} m cells",
            b.height, b.width, b.cell_size_m, a.height, a.width, a.cell_size_m
        )))
    }
}

impl<'a, T> IntoIterator for &'a CartesianMap<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.values.iter()
    }
}

impl<T> std::ops::Deref for CartesianMap<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.values
    }
}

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

/// [`PolarGrid`]'s fields as a file holds them, before validation.
#[derive(serde::Deserialize)]
struct PolarGridFields {
    azimuths: usize,
    range_bins: usize,
    bin_size_m: f64,
    azimuth0_rad: f64,
}

impl TryFrom<PolarGridFields> for PolarGrid {
    type Error = Error;
    fn try_from(f: PolarGridFields) -> Result<Self> {
        Self::with_offset(f.azimuths, f.range_bins, f.bin_size_m, f.azimuth0_rad)
    }
}

/// [`CartesianGrid`]'s fields as a file holds them, before validation.
#[derive(serde::Deserialize)]
struct CartesianGridFields {
    height: usize,
    width: usize,
    cell_size_m: f64,
}

impl TryFrom<CartesianGridFields> for CartesianGrid {
    type Error = Error;
    fn try_from(f: CartesianGridFields) -> Result<Self> {
        Self::new(f.height, f.width, f.cell_size_m)
    }
}

fn check_side(name: &str, value: usize, min: usize) -> Result<()> {
    if value < min || value > MAX_GRID_SIDE {
        return Err(Error::param(name, format!("an integer in [{min}, {MAX_GRID_SIDE}]"), value));
    }
    Ok(())
}

/// For every Cartesian cell, its four polar neighbours and bilinear weights (a fixed grid
/// sampler). Cells outside the radar's range have zero weights and `inside == false`.
///
/// Neighbour `k` of cell `c` is the flat polar index `index[4 c + k]` (`row * range_bins + bin`)
/// with weight `weight[4 c + k]`; weights of an inside cell sum to 1.
#[derive(Debug, Clone)]
pub struct PolarToCartesian {
    /// The polar grid sampled from.
    pub polar: PolarGrid,
    /// The Cartesian grid sampled onto.
    pub cartesian: CartesianGrid,
    /// Flat polar indices, four per cell.
    pub index: Vec<u32>,
    /// Bilinear weights, four per cell.
    pub weight: Vec<f32>,
    /// Whether each cell lies within the radar's range.
    pub inside: Vec<bool>,
}

impl PolarToCartesian {
    /// Precomputes the sampler of `polar` onto `cartesian`.
    pub fn new(polar: PolarGrid, cartesian: CartesianGrid) -> Self {
        let n = cartesian.len();
        let mut index = vec![0u32; 4 * n];
        let mut weight = vec![0f32; 4 * n];
        let mut inside = vec![false; n];
        let max_range = polar.max_range_m();
        let last_bin = (polar.range_bins - 1) as f64;
        for row in 0..cartesian.height {
            for col in 0..cartesian.width {
                let c = row * cartesian.width + col;
                let (x, y) = cartesian.cell_centre_m(row, col);
                let (r, a) = to_polar(x, y);
                if r > max_range {
                    continue;
                }
                inside[c] = true;
                let (v, u) = polar.fractional_index(r, a);
                let u = u.clamp(0.0, last_bin);
                let u0 = (u.floor() as usize).min(polar.range_bins - 1);
                let u1 = (u0 + 1).min(polar.range_bins - 1);
                let fu = (u - u0 as f64) as f32;
                let v0 = (v.floor() as usize) % polar.azimuths;
                let v1 = (v0 + 1) % polar.azimuths;
                let fv = (v - v.floor()) as f32;
                let rb = polar.range_bins;
                let k = 4 * c;
                index[k] = (v0 * rb + u0) as u32;
                index[k + 1] = (v0 * rb + u1) as u32;
                index[k + 2] = (v1 * rb + u0) as u32;
                index[k + 3] = (v1 * rb + u1) as u32;
                weight[k] = (1.0 - fv) * (1.0 - fu);
                weight[k + 1] = (1.0 - fv) * fu;
                weight[k + 2] = fv * (1.0 - fu);
                weight[k + 3] = fv * fu;
            }
        }
        Self { polar, cartesian, index, weight, inside }
    }

    /// An error unless `grid` is the polar grid this sampler reads.
    pub fn ensure_source(&self, grid: &PolarGrid) -> Result<()> {
        if *grid == self.polar {
            Ok(())
        } else {
            Err(Error::data(format!(
                "scan on a polar grid of {} azimuths x {} bins of {} m, expected {} x {} of {} m",
                grid.azimuths,
                grid.range_bins,
                grid.bin_size_m,
                self.polar.azimuths,
                self.polar.range_bins,
                self.polar.bin_size_m
            )))
        }
    }

    /// The polar scan resampled onto the Cartesian grid (bilinear; 0 outside the range).
    pub fn sample_scan(&self, scan: &PolarScan) -> Result<Vec<f32>> {
        self.ensure_source(scan.grid())?;
        self.sample(scan.values(), 0.0)
    }

    /// The paper's sampler: 400 x 300 polar onto 600 x 600 Cartesian.
    pub fn paper() -> Self {
        Self::new(PolarGrid::paper(), CartesianGrid::paper())
    }

    /// The same pair of grids at `levels` scales: level `l` pools the polar grid and downsamples
    /// the Cartesian grid by `2^l` (600, 300, 150, 75 ... for the paper's grids), as the skip
    /// connections of the decoder need.
    pub fn pyramid(polar: PolarGrid, cartesian: CartesianGrid, levels: usize) -> Result<Vec<Self>> {
        (0..levels)
            .map(|l| {
                let f = 1usize << l;
                Ok(Self::new(polar.pooled(f)?, cartesian.downsampled(f)?))
            })
            .collect()
    }

    /// Resamples one polar channel (`azimuths * range_bins`, row-major) onto the Cartesian grid;
    /// cells outside the range get `outside`.
    pub fn sample(&self, polar: &[f32], outside: f32) -> Result<Vec<f32>> {
        crate::error::ensure_len(
            "polar scan",
            polar.len(),
            self.polar.len(),
            &format!("{} azimuths x {} range bins", self.polar.azimuths, self.polar.range_bins),
        )?;
        let mut out = vec![outside; self.cartesian.len()];
        self.sample_into(polar, &mut out);
        Ok(out)
    }

    /// As [`Self::sample`] into a caller's buffer (cells outside the range left untouched).
    /// Panics if the lengths are wrong: check them at the boundary.
    pub fn sample_into(&self, polar: &[f32], out: &mut [f32]) {
        assert_eq!(polar.len(), self.polar.len());
        assert_eq!(out.len(), self.cartesian.len());
        for (c, o) in out.iter_mut().enumerate() {
            if self.inside[c] {
                *o = self.gather(polar, c);
            }
        }
    }

    /// The bilinear value of Cartesian cell `c` from one polar channel: 0 outside the range,
    /// whose weights are 0. The one place the four taps are summed, for every single-channel
    /// resampling (maps, figures, the model's host path); the CPU network's interleaved
    /// multi-channel version reads the same table.
    #[inline]
    pub fn gather(&self, polar: &[f32], c: usize) -> f32 {
        let (i, w) = (&self.index[4 * c..4 * c + 4], &self.weight[4 * c..4 * c + 4]);
        polar[i[0] as usize] * w[0]
            + polar[i[1] as usize] * w[1]
            + polar[i[2] as usize] * w[2]
            + polar[i[3] as usize] * w[3]
    }

    /// Nearest-neighbour version for labels and booleans: each cell takes the polar cell of its
    /// largest weight (cells outside get `outside`).
    pub fn sample_nearest<T: Copy>(&self, polar: &[T], outside: T) -> Result<Vec<T>> {
        crate::error::ensure_len(
            "polar map",
            polar.len(),
            self.polar.len(),
            "azimuths x range bins",
        )?;
        Ok((0..self.cartesian.len())
            .map(|c| {
                if !self.inside[c] {
                    return outside;
                }
                let k = 4 * c;
                let best = (0..4)
                    .max_by(|&a, &b| self.weight[k + a].total_cmp(&self.weight[k + b]))
                    .unwrap_or(0);
                polar[self.index[k + best] as usize]
            })
            .collect())
    }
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
