//! The radar's polar grid ([`PolarGrid`]) and a scan typed by it ([`PolarScan`]), each
//! validated once where it enters (constructors and JSON alike).

use super::{MAX_GRID_CELLS, check_side, shift_azimuth};
use crate::error::{Error, Result};
use std::f64::consts::TAU;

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
