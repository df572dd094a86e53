//! The local ground under a point cloud, which the map rules measure obstacle heights from
//! ([`super::RuleKind::Map`]): the lowest return within [`GROUND_WINDOW_M`] of a point, capped
//! at [`MAX_GROUND_GRADE`] from the ground near the vehicle, so that no dataset's ground height
//! is assumed.

use super::{GROUND_WINDOW_M, MAX_GROUND_GRADE};

/// The ground under a point cloud: the lowest return of each cell of a coarse square grid
/// about the sensor, spread over [`GROUND_WINDOW_M`] by a separable minimum filter.
pub(super) struct LocalGround {
    /// Cells per side.
    side: usize,
    /// Metres from the grid's corner to the sensor, along x and y.
    half_m: f64,
    /// Per cell the lowest return within the window (infinite where none).
    ground: Vec<f64>,
    /// The ground near the vehicle: the median of the lowest returns of the cells within
    /// [`NEAR_GROUND_M`].
    pub(super) near: f64,
}

/// Cell size (m) of the ground grid.
pub(super) const GROUND_CELL_M: f64 = 0.5;
/// The reach (m) of the ground near the vehicle.
const NEAR_GROUND_M: f64 = 20.0;
/// The ground grid's largest half-width (m); farther returns get the grade's cap alone.
const GROUND_REACH_M: f64 = 150.0;

impl LocalGround {
    pub(super) fn new(points: &[[f64; 3]]) -> Self {
        let finite = || points.iter().filter(|p| p.iter().all(|v| v.is_finite()));
        let extent = finite().map(|p| p[0].abs().max(p[1].abs())).fold(0.0, f64::max);
        let half_m =
            (extent.min(GROUND_REACH_M) / GROUND_CELL_M).ceil() * GROUND_CELL_M + GROUND_CELL_M;
        let side = (2.0 * half_m / GROUND_CELL_M) as usize;
        let mut lowest = vec![f64::INFINITY; side * side];
        let mut this = Self { side, half_m, ground: Vec::new(), near: f64::NEG_INFINITY };
        for p in finite() {
            if let Some(c) = this.cell(p) {
                lowest[c] = lowest[c].min(p[2]);
            }
        }
        let reach = NEAR_GROUND_M / GROUND_CELL_M;
        let centre = half_m / GROUND_CELL_M;
        let mut near: Vec<f64> = (0..side * side)
            .filter(|&c| {
                let (i, j) = ((c / side) as f64 + 0.5 - centre, (c % side) as f64 + 0.5 - centre);
                lowest[c].is_finite() && i * i + j * j <= reach * reach
            })
            .map(|c| lowest[c])
            .collect();
        near.sort_by(f64::total_cmp);
        this.near = near.get(near.len() / 2).copied().unwrap_or(f64::NEG_INFINITY);
        this.ground = window_min(&lowest, side, (GROUND_WINDOW_M / GROUND_CELL_M).round() as usize);
        this
    }

    fn cell(&self, p: &[f64; 3]) -> Option<usize> {
        let i = ((p[0] + self.half_m) / GROUND_CELL_M).floor();
        let j = ((p[1] + self.half_m) / GROUND_CELL_M).floor();
        let n = self.side as f64;
        (i >= 0.0 && j >= 0.0 && i < n && j < n).then(|| i as usize * self.side + j as usize)
    }

    /// The ground height under `p`.
    pub(super) fn under(&self, p: &[f64; 3]) -> f64 {
        let local = self.cell(p).map_or(f64::INFINITY, |c| self.ground[c]);
        let range = (p[0] * p[0] + p[1] * p[1]).sqrt();
        local.min(self.near + MAX_GROUND_GRADE * range)
    }
}

/// The minimum of each cell's `(2 w + 1)^2` neighbourhood on a `side x side` grid.
fn window_min(values: &[f64], side: usize, w: usize) -> Vec<f64> {
    let pass = |src: &[f64], stride: usize, step: usize| -> Vec<f64> {
        let mut out = vec![f64::INFINITY; src.len()];
        for line in 0..side {
            for k in 0..side {
                let (lo, hi) = (k.saturating_sub(w), (k + w).min(side - 1));
                let m =
                    (lo..=hi).map(|t| src[line * stride + t * step]).fold(f64::INFINITY, f64::min);
                out[line * stride + k * step] = m;
            }
        }
        out
    };
    let rows = pass(values, side, 1);
    pass(&rows, 1, side)
}
