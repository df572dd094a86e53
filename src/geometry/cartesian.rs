//! The Cartesian grid around the sensor ([`CartesianGrid`]) and a map typed by it
//! ([`CartesianMap`]: labels, observability, truth), each validated once where it enters.

use super::{MAX_GRID_CELLS, check_side};
use crate::error::{Error, Result};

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
