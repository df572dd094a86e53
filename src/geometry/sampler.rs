//! The fixed polar-to-Cartesian bilinear sampler, the paper's "polar transformer unit"
//! ([`PolarToCartesian`]): four polar neighbours and weights per Cartesian cell, wrapping in
//! azimuth.

use super::{CartesianGrid, PolarGrid, PolarScan, to_polar};
use crate::error::{Error, Result};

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
