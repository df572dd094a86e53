//! How a map is laid out and how it forgets ([`MapperConfig`]), and how a model's frames are
//! fused into it ([`FusionRule`]).

use super::MAX_FREE_MARGIN_M;
use crate::error::{Error, Result};
use crate::geometry::{CartesianGrid, MAX_GRID_SIDE};
use crate::probit::logit;
use crate::sim::Pose;

/// How the map is laid out and how it forgets.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapperConfig {
    /// Side of a map cell (m).
    pub cell_size_m: f64,
    /// Cells along X (east).
    pub width: usize,
    /// Cells along Y (north).
    pub height: usize,
    /// World position of the map's south-west corner (m), as ROS's `origin`.
    pub origin_m: [f64; 2],
    /// Prior occupancy of every cell.
    pub prior: f32,
    /// Clamping of the log-odds (OctoMap's defaults, -2.0 and 3.5: a cell can always change
    /// back within a few frames).
    pub l_min: f32,
    /// See `l_min`.
    pub l_max: f32,
    /// Reach of the sensor (m): map cells farther from the sensor are not updated.
    pub max_range_m: f64,
    /// Cells whose `gamma` exceeds this are not updated (the paper's Fig. 5(d) segmentation:
    /// "unknown"). `None` trusts `p` as is.
    pub gamma_max: Option<f32>,
    /// Per frame, every cell's log-odds moves this fraction of the way back to the prior
    /// (0: never), so that what moved away fades.
    pub decay: f32,
    /// Bounds `[lo, hi]` on what one frame may say of a cell: its p is clamped into them before
    /// it is fused. The frames of a drive are not independent views (the same wall, the same
    /// shadow, the same error of the ISM), which the filter's sum of log-odds assumes; OctoMap's
    /// sensor model bounds a miss at 0.4 and a hit at 0.7 for that reason. `None`: p as is.
    pub p_bounds: Option<[f32; 2]>,
    /// Hits win: where one of the four ISM cells a map cell reads says occupied (p above this),
    /// the map cell takes the most occupied of them instead of their bilinear blend. OctoMap
    /// counts a voxel that one scan both passes through and hits as a hit; here a thin wall one
    /// ISM cell thick, blended with the confident free space in front of it, would otherwise
    /// read as free whenever the map's cell centre falls between the two, frame after frame.
    /// `None`: always bilinear.
    pub hit_p: Option<f32>,
    /// Free space stops short of what a frame hits: within this distance (m) of an ISM cell
    /// that is a hit (p above [`Self::hit_p`], which a margin needs), the frame says nothing of
    /// free space (its negative increments become 0; its occupied evidence stays). An object's
    /// face is known only to a cell or so (the ISM's grid, the beam's width, the pose's error),
    /// and free evidence that lands on the face frame after frame adds up in the filter to a
    /// wrongly free outline, the one error a planner cannot afford; occupancy mappers stop
    /// their clearing short of the hit for the same reason. 0: no margin.
    pub free_margin_m: f64,
    /// Free space ends where the frame's line of sight does: on each bearing from the sensor,
    /// beyond the nearest ISM cell whose p exceeds this (and one cell more, the hit's own face),
    /// the frame says nothing of free space; its occupied evidence stays. The radar did not see
    /// what lies behind what it hit; the paper's labels leave those cells unobserved and the
    /// ISM is meant to say "unknown" there, but a network that smooths free space across an
    /// object's shadow says "a little free" behind every parked car, and the Bayes filter adds
    /// that up frame after frame. The classical beam ISMs (and this crate's [`super::BeamModel`])
    /// stop their free space at the first detection for the same reason. Applied to p after
    /// [`Self::p_bounds`]: above their upper bound nothing casts a shadow. `None`: no shadows.
    pub occlusion_p: Option<f32>,
}

impl Default for MapperConfig {
    fn default() -> Self {
        Self {
            cell_size_m: 0.3,
            width: 1000,
            height: 1000,
            origin_m: [-150.0, -150.0],
            prior: 0.5,
            l_min: -2.0,
            l_max: 3.5,
            max_range_m: 90.0,
            gamma_max: None,
            decay: 0.0,
            p_bounds: None,
            hit_p: None,
            free_margin_m: 0.0,
            occlusion_p: None,
        }
    }
}

impl MapperConfig {
    /// Validates every field, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
        CartesianGrid::new(self.height, self.width, self.cell_size_m)?;
        if !self.origin_m.iter().all(|v| v.is_finite() && v.abs() < 1e7) {
            return Err(Error::param("origin_m", "finite metres", format!("{:?}", self.origin_m)));
        }
        if !(self.prior > 0.0 && self.prior < 1.0) {
            return Err(Error::param("prior", "a probability in (0, 1)", self.prior));
        }
        let l0 = logit(self.prior);
        if !(self.l_min.is_finite() && self.l_max.is_finite() && self.l_min < l0 && l0 < self.l_max)
        {
            return Err(Error::param(
                "l_min / l_max",
                format!("finite log-odds with l_min < logit(prior) = {l0} < l_max"),
                format!("{} / {}", self.l_min, self.l_max),
            ));
        }
        if !(self.max_range_m.is_finite() && self.max_range_m > 0.0) {
            return Err(Error::param("max_range_m", "a positive range", self.max_range_m));
        }
        if let Some(g) = self.gamma_max
            && !(g.is_finite() && g > 0.0)
        {
            return Err(Error::param("gamma_max", "a positive gamma", g));
        }
        if !(0.0..1.0).contains(&self.decay) {
            return Err(Error::param("decay", "a fraction in [0, 1)", self.decay));
        }
        if let Some([lo, hi]) = self.p_bounds
            && !(lo > 0.0 && lo <= 0.5 && (0.5..1.0).contains(&hi))
        {
            return Err(Error::param(
                "p_bounds",
                "[lo, hi] with 0 < lo <= 0.5 <= hi < 1",
                format!("[{lo}, {hi}]"),
            ));
        }
        if let Some(h) = self.hit_p
            && !(h > 0.5 && h < 1.0)
        {
            return Err(Error::param("hit_p", "a probability in (0.5, 1)", h));
        }
        if !(self.free_margin_m.is_finite()
            && (0.0..=MAX_FREE_MARGIN_M).contains(&self.free_margin_m))
        {
            return Err(Error::param(
                "free_margin_m",
                format!("metres in [0, {MAX_FREE_MARGIN_M}]"),
                self.free_margin_m,
            ));
        }
        if let Some(o) = self.occlusion_p
            && !(o > 0.5 && o < 1.0)
        {
            return Err(Error::param("occlusion_p", "a probability in (0.5, 1)", o));
        }
        if self.free_margin_m > 0.0 && self.hit_p.is_none() {
            return Err(Error::param(
                "free_margin_m",
                "0 unless hit_p says what a hit is",
                self.free_margin_m,
            ));
        }
        Ok(())
    }

    /// A map with cells of `cell_size_m` covering every point within `reach_m` of the poses.
    pub fn covering(poses: &[Pose], reach_m: f64, cell_size_m: f64) -> Result<Self> {
        if poses.is_empty() {
            return Err(Error::data("no poses: a map needs at least one"));
        }
        check_poses(poses)?;
        if !(reach_m.is_finite() && reach_m > 0.0) {
            return Err(Error::param("reach_m", "a positive, finite range (m)", reach_m));
        }
        if !(cell_size_m.is_finite() && cell_size_m > 0.0) {
            return Err(Error::param(
                "cell_size_m",
                "a positive, finite cell size (m)",
                cell_size_m,
            ));
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in poses {
            lo = [lo[0].min(p.x_m), lo[1].min(p.y_m)];
            hi = [hi[0].max(p.x_m), hi[1].max(p.y_m)];
        }
        // In f64 first: a huge extent over a tiny cell must be refused (naming the arguments),
        // not overflow in `as usize`; the grid's own side limit is the bound.
        let sides = [0, 1].map(|k| ((hi[k] - lo[k] + 2.0 * reach_m) / cell_size_m).ceil() + 1.0);
        if sides.iter().any(|&n| n > MAX_GRID_SIDE as f64) {
            // Said in what the caller chose: the poses' extent, the reach and the cell size.
            let need_m = (0..2).map(|k| hi[k] - lo[k] + 2.0 * reach_m).fold(0.0, f64::max);
            return Err(Error::param(
                "cell_size_m",
                format!(
                    "a map at most {MAX_GRID_SIDE} cells a side: a cell of at least {:.3e} m for these poses, or the drive mapped in parts",
                    need_m / (MAX_GRID_SIDE as f64 - 1.0)
                ),
                format!(
                    "{cell_size_m} m cells over poses spanning {:.3e} x {:.3e} m (reach {reach_m} m): {:.3e} x {:.3e} cells",
                    hi[0] - lo[0],
                    hi[1] - lo[1],
                    sides[0],
                    sides[1]
                ),
            ));
        }
        let config = Self {
            cell_size_m,
            width: sides[0] as usize,
            height: sides[1] as usize,
            origin_m: [lo[0] - reach_m, lo[1] - reach_m],
            max_range_m: reach_m,
            ..Self::default()
        };
        config.validate()?;
        Ok(config)
    }

    /// The map's cells as a grid looking north (row 0 the northern edge).
    pub fn grid(&self) -> CartesianGrid {
        CartesianGrid { height: self.height, width: self.width, cell_size_m: self.cell_size_m }
    }

    /// The cell `(row, column)` holding world point `(x, y)`, if on the map.
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<(usize, usize)> {
        let col = ((x_m - self.origin_m[0]) / self.cell_size_m).floor();
        let up = ((y_m - self.origin_m[1]) / self.cell_size_m).floor();
        (col >= 0.0 && up >= 0.0 && (col as usize) < self.width && (up as usize) < self.height)
            .then(|| (self.height - 1 - up as usize, col as usize))
    }

    /// World position of the map's centre.
    pub fn centre_m(&self) -> [f64; 2] {
        [
            self.origin_m[0] + 0.5 * self.width as f64 * self.cell_size_m,
            self.origin_m[1] + 0.5 * self.height as f64 * self.cell_size_m,
        ]
    }
}

pub(super) fn check_poses(poses: &[Pose]) -> Result<()> {
    for (i, p) in poses.iter().enumerate() {
        if !(p.x_m.is_finite() && p.y_m.is_finite() && p.heading_rad.is_finite()) {
            return Err(Error::data(format!(
                "pose {i} is ({}, {}, {}), expected finite x, y (m) and yaw (rad)",
                p.x_m, p.y_m, p.heading_rad
            )));
        }
    }
    Ok(())
}

/// How a model's frames are fused into a map, where the model's and not the map's layout
/// decides: the gamma cut, hits win, the free margin and the shadows. `index.json` gives one per variant
/// (`map_fusion`, chosen on validation drives by `radar-ism-lab map-eval`), which `radar-ism map`,
/// the Node CLI and the demo apply unless told otherwise.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionRule {
    /// [`MapperConfig::gamma_max`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gamma_max: Option<f32>,
    /// [`MapperConfig::hit_p`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hit_p: Option<f32>,
    /// [`MapperConfig::free_margin_m`].
    pub free_margin_m: f64,
    /// [`MapperConfig::occlusion_p`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub occlusion_p: Option<f32>,
}

impl FusionRule {
    /// `config` fused by this rule (its layout, prior and clamping kept), checked.
    pub fn apply(&self, config: MapperConfig) -> Result<MapperConfig> {
        let c = MapperConfig {
            gamma_max: self.gamma_max,
            hit_p: self.hit_p,
            free_margin_m: self.free_margin_m,
            occlusion_p: self.occlusion_p,
            ..config
        };
        c.validate()?;
        Ok(c)
    }

    /// This rule with each part that `by` gives replaced: a model's own rule under a user's
    /// flags.
    pub fn overridden(self, by: FusionOverrides) -> Self {
        Self {
            gamma_max: by.gamma_max.or(self.gamma_max),
            hit_p: by.hit_p.or(self.hit_p),
            free_margin_m: by.free_margin_m.unwrap_or(self.free_margin_m),
            occlusion_p: by.occlusion_p.or(self.occlusion_p),
        }
    }
}

/// The parts of a [`FusionRule`] a user gives (flags, JS options); `None` keeps the model's.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FusionOverrides {
    /// [`MapperConfig::gamma_max`].
    pub gamma_max: Option<f32>,
    /// [`MapperConfig::hit_p`].
    pub hit_p: Option<f32>,
    /// [`MapperConfig::free_margin_m`].
    pub free_margin_m: Option<f64>,
    /// [`MapperConfig::occlusion_p`].
    pub occlusion_p: Option<f32>,
}
