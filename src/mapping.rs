//! Occupancy grid mapping over a drive: inverse-sensor-model maps fused with the sensor's poses
//! by the binary Bayes filter (Thrun, Burgard & Fox, *Probabilistic Robotics*, table 9.1), the
//! classical inverse sensor model of CFAR detections along a beam, and the exports robotics
//! users load (ROS `map_server`'s PGM + YAML pair, a `nav_msgs/OccupancyGrid`-shaped JSON).
//!
//! The paper's point (section I) is that an ISM which says "unknown" (p = 0.5) where it cannot
//! see leaves the map alone there: in log-odds the update `logit(p) - logit(prior)` is 0. A
//! classical detector's ISM calls everything short of the first detection free, occluded or
//! not.
//!
//! The map is a fixed grid in the world frame (X east, Y north), stored like a picture of it:
//! row 0 is the northern edge, column 0 the western (a [`CartesianGrid`] looking north, so the
//! truth rasteriser and the figures read it as they read a frame). ROS's layout (row 0 at the
//! origin, the south-west corner) is produced on export.

#[cfg(not(target_arch = "wasm32"))]
pub mod eval;
pub mod poses;

use crate::error::{Error, Result};
use crate::geometry::{CartesianGrid, CartesianMap, MAX_GRID_SIDE, PolarGrid, PolarToCartesian};
use crate::model::IsmMap;
use crate::probit::logit;
use crate::sim::Pose;

/// The widest [`MapperConfig::free_margin_m`]: a margin is a cell or a few, not a blindfold.
pub const MAX_FREE_MARGIN_M: f64 = 10.0;

/// `map_server`'s default thresholds: occupied above 0.65, free below 0.196.
pub const ROS_OCCUPIED_THRESH: f32 = 0.65;
/// See [`ROS_OCCUPIED_THRESH`].
pub const ROS_FREE_THRESH: f32 = 0.196;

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

fn check_poses(poses: &[Pose]) -> Result<()> {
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
/// decides: the gamma cut, hits win and the free margin. `index.json` gives one per variant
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
}

impl FusionRule {
    /// `config` fused by this rule (its layout, prior and clamping kept), checked.
    pub fn apply(&self, config: MapperConfig) -> Result<MapperConfig> {
        let c = MapperConfig {
            gamma_max: self.gamma_max,
            hit_p: self.hit_p,
            free_margin_m: self.free_margin_m,
            ..config
        };
        c.validate()?;
        Ok(c)
    }

    /// This rule with each of `gamma_max`, `hit_p` and `free_margin_m` replaced where given.
    pub fn overridden(
        self,
        gamma_max: Option<f32>,
        hit_p: Option<f32>,
        free_margin_m: Option<f64>,
    ) -> Self {
        Self {
            gamma_max: gamma_max.or(self.gamma_max),
            hit_p: hit_p.or(self.hit_p),
            free_margin_m: free_margin_m.unwrap_or(self.free_margin_m),
        }
    }
}

/// [`MapperConfig::free_margin_m`] on one frame's increments (one per ISM cell of `grid`):
/// every negative increment whose cell centre lies within `margin_m` of a hit's (an increment
/// above `hit`) becomes 0. The hits are found before any increment changes, so the order of
/// the walk does not matter; NaN (cells the gamma cut drops) stays NaN.
fn withhold_free_near_hits(increment: &mut [f32], grid: &CartesianGrid, hit: f32, margin_m: f64) {
    let reach = margin_m / grid.cell_size_m;
    let r = reach.floor() as isize;
    let disc: Vec<(isize, isize)> = (-r..=r)
        .flat_map(|dr| (-r..=r).map(move |dc| (dr, dc)))
        .filter(|&(dr, dc)| ((dr * dr + dc * dc) as f64) <= reach * reach + 1e-9)
        .collect();
    let (h, w) = (grid.height as isize, grid.width as isize);
    let hits: Vec<usize> = (0..increment.len()).filter(|&k| increment[k] > hit).collect();
    for k in hits {
        let (row, col) = ((k / grid.width) as isize, (k % grid.width) as isize);
        for &(dr, dc) in &disc {
            let (rr, cc) = (row + dr, col + dc);
            if rr >= 0 && rr < h && cc >= 0 && cc < w {
                let v = &mut increment[(rr * w + cc) as usize];
                if *v < 0.0 {
                    *v = 0.0;
                }
            }
        }
    }
}

/// A global occupancy grid in log-odds, updated frame by frame.
#[derive(Debug, Clone)]
pub struct Mapper {
    config: MapperConfig,
    log_odds: Vec<f32>,
    prior_log_odds: f32,
    frames: usize,
}

impl Mapper {
    /// An empty map (every cell at the prior).
    pub fn new(config: MapperConfig) -> Result<Self> {
        config.validate()?;
        let l0 = logit(config.prior);
        Ok(Self {
            log_odds: vec![l0; config.width * config.height],
            prior_log_odds: l0,
            config,
            frames: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MapperConfig {
        &self.config
    }

    /// Frames fused so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Back to the prior everywhere.
    pub fn reset(&mut self) {
        self.log_odds.fill(self.prior_log_odds);
        self.frames = 0;
    }

    /// Slides the map's window by whole cells so that its centre comes as near `(x_m, y_m)` as
    /// the cells allow (a rolling window, as ROS costmaps keep round a robot): what lies in
    /// both windows keeps its log-odds, cells that leave are forgotten, cells that enter start
    /// at the prior. Returns the shift in cells (east, north).
    pub fn recentre(&mut self, x_m: f64, y_m: f64) -> Result<(i64, i64)> {
        if !(x_m.is_finite() && y_m.is_finite() && x_m.abs() < 1e7 && y_m.abs() < 1e7) {
            return Err(Error::data(format!("recentre at ({x_m}, {y_m}): expected finite metres")));
        }
        let cfg = &mut self.config;
        let [cx, cy] = cfg.centre_m();
        let east = ((x_m - cx) / cfg.cell_size_m).round() as i64;
        let north = ((y_m - cy) / cfg.cell_size_m).round() as i64;
        if east == 0 && north == 0 {
            return Ok((0, 0));
        }
        let (w, h) = (cfg.width as i64, cfg.height as i64);
        let mut moved = vec![self.prior_log_odds; self.log_odds.len()];
        for row in 0..h {
            // Row `row` of the new window is row `row - north` of the old one (row 0 the north).
            let old_row = row - north;
            if !(0..h).contains(&old_row) {
                continue;
            }
            let (c0, c1) = ((-east).max(0), (w - east).min(w));
            if c0 >= c1 {
                continue;
            }
            let (to, from) = ((row * w) as usize, (old_row * w) as usize);
            moved[to + c0 as usize..to + c1 as usize].copy_from_slice(
                &self.log_odds[from + (c0 + east) as usize..from + (c1 + east) as usize],
            );
        }
        self.log_odds = moved;
        cfg.origin_m[0] += east as f64 * cfg.cell_size_m;
        cfg.origin_m[1] += north as f64 * cfg.cell_size_m;
        Ok((east, north))
    }

    /// The log-odds of every cell (row 0 the northern edge).
    pub fn log_odds(&self) -> &[f32] {
        &self.log_odds
    }

    /// The occupancy probability of every cell.
    pub fn probability(&self) -> Vec<f32> {
        self.log_odds.iter().map(|&l| 1.0 / (1.0 + (-l).exp())).collect()
    }

    /// Whether each cell has moved from the prior (never updated, or only by p = 0.5: unknown).
    pub fn known(&self) -> Vec<bool> {
        self.log_odds.iter().map(|&l| (l - self.prior_log_odds).abs() > 1e-6).collect()
    }

    /// Fuses one ISM map seen from `pose` (the sensor's position and heading in the world
    /// frame): per map cell within reach, `l += logit(p) - logit(prior)`, clamped to
    /// `[l_min, l_max]`.
    ///
    /// The map is walked cell by cell and each cell reads the ISM map at its own centre, so
    /// whatever the heading, every cell is updated once per frame: no holes where a rotated
    /// ISM grid would leave gaps, no cell counted twice. The read is bilinear in the ISM's
    /// log-odds increments (computed once per ISM cell): nearest sampling would take some ISM
    /// cells twice and skip others at oblique headings, bilinear uses each in proportion.
    /// With [`MapperConfig::hit_p`], a cell one of whose four ISM neighbours is a hit takes
    /// the most occupied of them instead, and with [`MapperConfig::free_margin_m`] the ISM's
    /// free evidence near its hits is withheld first. Cells whose four ISM neighbours are not
    /// all within the ISM grid are left alone.
    pub fn update(&mut self, ism: &IsmMap, pose: Pose) -> Result<()> {
        check_poses(&[pose])?;
        let cfg = &self.config;
        let g = *ism.grid();
        let l0 = self.prior_log_odds;
        // The increment per ISM cell; NaN marks cells the options drop.
        // logit(p) is the probit head's argument, mu / sqrt(1 + pi gamma^2 / 8) (eq.
        // analytic_approx): no logarithm per cell. Capped at the log-odds of p = 1e-4.
        let cap = logit(1.0 - 1e-4);
        let (lo, hi) = cfg.p_bounds.map_or((-cap, cap), |[lo, hi]| (logit(lo), logit(hi)));
        let k = crate::probit::PI_OVER_8 as f32;
        let mut increment: Vec<f32> = ism
            .mu()
            .iter()
            .zip(ism.gamma())
            .map(|(&mu, &gamma)| {
                if cfg.gamma_max.is_some_and(|t| gamma > t) {
                    f32::NAN
                } else {
                    (mu / (1.0 + k * gamma * gamma).sqrt()).clamp(lo, hi) - l0
                }
            })
            .collect();
        // Increments above this are hits (`hit_p`); infinity: none is. (Above `p_bounds`' upper
        // bound nothing is a hit: the increments are clamped below it.)
        let hit = cfg.hit_p.map_or(f32::INFINITY, |h| logit(h) - l0);
        if cfg.free_margin_m > 0.0 {
            withhold_free_near_hits(&mut increment, &g, hit, cfg.free_margin_m);
        }
        if cfg.decay > 0.0 {
            let keep = 1.0 - cfg.decay;
            for l in &mut self.log_odds {
                *l = l0 + (*l - l0) * keep;
            }
        }
        let (fwd, right) = (
            [libm::cos(pose.heading_rad), libm::sin(pose.heading_rad)],
            [libm::sin(pose.heading_rad), -libm::cos(pose.heading_rad)],
        );
        let cs = cfg.cell_size_m;
        let reach = cfg.max_range_m.min(0.5 * (g.height.min(g.width) as f64 - 2.0) * g.cell_size_m);
        let row_of = |y: f64| cfg.height as f64 - 0.5 - (y - cfg.origin_m[1]) / cs;
        let clamp_to = |v: f64, n: usize| v.clamp(0.0, n as f64 - 1.0) as usize;
        let (r0, r1) = (
            clamp_to(row_of(pose.y_m + reach).floor(), cfg.height),
            clamp_to(row_of(pose.y_m - reach).ceil(), cfg.height),
        );
        let (l_min, l_max) = (cfg.l_min, cfg.l_max);
        let (ih, iw, ics) = (g.height as f64, g.width as f64, g.cell_size_m);
        // The ISM grid's fractional (row, column) is affine in the map's column along a row.
        let (step_r, step_c) = (-cs * fwd[0] / ics, cs * right[0] / ics);
        for row in r0..=r1 {
            let wy = cfg.origin_m[1] + (cfg.height as f64 - 0.5 - row as f64) * cs - pose.y_m;
            if wy.abs() > reach {
                continue;
            }
            // The columns whose centres lie within reach on this row.
            let half = (reach * reach - wy * wy).sqrt();
            let first = ((pose.x_m - half - cfg.origin_m[0]) / cs - 0.5).ceil().max(0.0);
            let last = ((pose.x_m + half - cfg.origin_m[0]) / cs - 0.5).floor();
            // A row wholly west or east of the map (the sensor beyond its edge) adds nothing.
            let last = last.min(cfg.width as f64 - 1.0);
            if last < first {
                continue;
            }
            let (c0, c1) = (first as usize, last as usize);
            // Sensor frame (x forward, y right) of the first column's centre, then the ISM's
            // fractional cell.
            let wx = cfg.origin_m[0] + (c0 as f64 + 0.5) * cs - pose.x_m;
            let (x, y) = (wx * fwd[0] + wy * fwd[1], wx * right[0] + wy * right[1]);
            let (fr0, fc0) = (0.5 * ih - 0.5 - x / ics, y / ics + 0.5 * iw - 0.5);
            let cells = &mut self.log_odds[row * cfg.width + c0..=row * cfg.width + c1];
            // The ISM position is affine (so monotonic) in n: the cells whose four ISM
            // neighbours all lie inside the ISM grid are one run, found from both ends, and the
            // loop over it needs no test.
            let at = |n: usize| (fr0 + n as f64 * step_r, fc0 + n as f64 * step_c);
            let inside = |n: usize| {
                let (fr, fc) = at(n);
                fr >= 0.0 && fc >= 0.0 && fr < ih - 1.0 && fc < iw - 1.0
            };
            let Some(start) = (0..cells.len()).find(|&n| inside(n)) else {
                continue;
            };
            let end = (start..cells.len()).rev().find(|&n| inside(n)).expect("start is inside");
            for (n, l) in cells.iter_mut().enumerate().take(end + 1).skip(start) {
                let (fr, fc) = at(n);
                let (r, c) = (fr as usize, fc as usize);
                let (dr, dc) = ((fr - r as f64) as f32, (fc - c as f64) as f32);
                let k = r * g.width + c;
                // The 2 x 2 ISM cells round the point, through one slice of known length: one
                // bounds check instead of four.
                let (w, block) = (g.width, &increment[k..k + g.width + 2]);
                let four = [block[0], block[1], block[w], block[w + 1]];
                // A hit among the four (never when `hit` is infinite; NaN is never above it):
                // four comparisons of values already loaded, no branch but this one.
                let any_hit = (four[0] > hit) | (four[1] > hit) | (four[2] > hit) | (four[3] > hit);
                let v = if any_hit {
                    // The largest, skipping NaN (cells the gamma cut drops) as `f32::max` does,
                    // in two compares each: `f32::max` is a library sequence in wasm.
                    let most = |a: f32, b: f32| if b > a || a.is_nan() { b } else { a };
                    most(most(four[0], four[1]), most(four[2], four[3]))
                } else {
                    (1.0 - dr) * ((1.0 - dc) * four[0] + dc * four[1])
                        + dr * ((1.0 - dc) * four[2] + dc * four[3])
                };
                if v.is_nan() {
                    continue;
                }
                *l = (*l + v).clamp(l_min, l_max);
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// The map as ROS's `nav_msgs/OccupancyGrid` (row 0 at the origin, the south-west corner;
    /// `-1` unknown, else the occupancy in percent).
    pub fn to_occupancy_grid(&self, frame_id: &str) -> OccupancyGrid {
        let cfg = &self.config;
        let known = self.known();
        let p = self.probability();
        let mut data = Vec::with_capacity(p.len());
        for row in (0..cfg.height).rev() {
            for col in 0..cfg.width {
                let k = row * cfg.width + col;
                data.push(if known[k] { (p[k] * 100.0).round() as i8 } else { -1 });
            }
        }
        OccupancyGrid {
            header: Header { frame_id: frame_id.to_string() },
            info: MapMetaData {
                resolution: cfg.cell_size_m,
                width: cfg.width,
                height: cfg.height,
                origin: RosPose {
                    position: [cfg.origin_m[0], cfg.origin_m[1], 0.0],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                },
            },
            data,
        }
    }

    /// The map as `map_saver` writes it (trinary PGM: occupied 0, free 254, unknown 205) and
    /// the YAML `map_server` reads beside it, naming `image`: a path of letters, digits and
    /// `. _ - /` (written into the YAML as a plain scalar, so that no name can add a key).
    pub fn to_map_server(
        &self,
        image: &str,
        occupied_thresh: f32,
        free_thresh: f32,
    ) -> Result<(Vec<u8>, String)> {
        let plain = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-' | '/');
        let starts_well =
            image.starts_with(|c: char| c.is_ascii_alphanumeric() || "._/".contains(c));
        if image.is_empty() || image.len() > 255 || !starts_well || !image.chars().all(plain) {
            return Err(Error::param(
                "image",
                "1 to 255 of letters, digits and . _ - / (not starting with -)",
                format!("{image:?}"),
            ));
        }
        let cfg = &self.config;
        let known = self.known();
        let pixels: Vec<u8> = self
            .probability()
            .iter()
            .zip(&known)
            .map(|(&p, &k)| match () {
                _ if !k => 205,
                _ if p > occupied_thresh => 0,
                _ if p < free_thresh => 254,
                _ => 205,
            })
            .collect();
        let mut pgm =
            format!("P5\n# radar-ism map\n{} {}\n255\n", cfg.width, cfg.height).into_bytes();
        pgm.extend_from_slice(&pixels);
        let yaml = format!(
            "image: {image}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {occupied_thresh}\nfree_thresh: {free_thresh}\n",
            cfg.cell_size_m, cfg.origin_m[0], cfg.origin_m[1]
        );
        Ok((pgm, yaml))
    }
}

/// `nav_msgs/OccupancyGrid`, as JSON (`rosbridge`'s field names).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OccupancyGrid {
    /// `std_msgs/Header` (the frame only).
    pub header: Header,
    /// `nav_msgs/MapMetaData`.
    pub info: MapMetaData,
    /// Row-major from the origin: -1 unknown, 0..100 occupancy in percent.
    pub data: Vec<i8>,
}

/// `std_msgs/Header`'s frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Header {
    /// The frame the map is in (e.g. `map`).
    pub frame_id: String,
}

/// `nav_msgs/MapMetaData`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MapMetaData {
    /// Metres per cell.
    pub resolution: f64,
    /// Cells along X.
    pub width: usize,
    /// Cells along Y.
    pub height: usize,
    /// The pose of cell (0, 0)'s corner.
    pub origin: RosPose,
}

/// `geometry_msgs/Pose` as position `[x, y, z]` and quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RosPose {
    /// Position (m).
    pub position: [f64; 3],
    /// Orientation (identity: the map is axis-aligned with the world).
    pub orientation: [f64; 4],
}

/// The textbook inverse sensor model of detections along a beam (Thrun et al., table 9.2,
/// for a range sensor): per azimuth, cells short of the first detection free, detection cells
/// occupied, the rest unknown.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamModel {
    /// Occupancy given to a detection cell.
    pub p_occ: f32,
    /// Occupancy given to a cell the beam crossed before its first detection.
    pub p_free: f32,
    /// Whether detections past the first count as occupied too (a radar sees past first
    /// returns; cells between them stay unknown either way).
    pub later_detections: bool,
}

impl BeamModel {
    /// Validates the probabilities.
    pub fn validate(&self) -> Result<()> {
        if !(self.p_occ > 0.5 && self.p_occ < 1.0) {
            return Err(Error::param("p_occ", "a probability in (0.5, 1)", self.p_occ));
        }
        if !(self.p_free > 0.0 && self.p_free < 0.5) {
            return Err(Error::param("p_free", "a probability in (0, 0.5)", self.p_free));
        }
        Ok(())
    }

    /// The polar occupancy of polar detections (`azimuths x range_bins`).
    pub fn polar(&self, detections: &[bool], grid: &PolarGrid) -> Result<Vec<f32>> {
        self.validate()?;
        crate::error::ensure_len(
            "detections",
            detections.len(),
            grid.len(),
            &format!("{} azimuths x {} range bins", grid.azimuths, grid.range_bins),
        )?;
        let mut p = vec![0.5f32; detections.len()];
        for (beam, out) in
            detections.chunks_exact(grid.range_bins).zip(p.chunks_exact_mut(grid.range_bins))
        {
            let first = beam.iter().position(|&d| d).unwrap_or(beam.len());
            out[..first].fill(self.p_free);
            for (o, &d) in out.iter_mut().zip(beam).skip(first) {
                if d {
                    *o = self.p_occ;
                    if !self.later_detections {
                        break;
                    }
                }
            }
        }
        Ok(p)
    }

    /// [`BeamModel::polar`] on the sampler's Cartesian grid, as an ISM map (unknown outside
    /// the range).
    pub fn map(&self, detections: &[bool], sampler: &PolarToCartesian) -> Result<IsmMap> {
        let polar = self.polar(detections, &sampler.polar)?;
        IsmMap::from_probability(sampler.cartesian, sampler.sample(&polar, 0.5)?)
    }
}

/// The lidar's labels as an ISM map (the upper reference): observed occupied `p_occ`, observed
/// free `p_free`, the rest (unobserved, partially observed) unknown.
pub fn lidar_map(
    labels: &CartesianMap<u8>,
    observability: &CartesianMap<u8>,
    model: &BeamModel,
) -> Result<IsmMap> {
    use crate::sim::lidar::observability::OBSERVED;
    model.validate()?;
    labels.ensure_grid("observability", observability)?;
    let grid = *labels.grid();
    let p = labels
        .iter()
        .zip(observability.iter())
        .map(|(&y, &o)| match (o == OBSERVED, y == 1) {
            (true, true) => model.p_occ,
            (true, false) => model.p_free,
            _ => 0.5,
        })
        .collect();
    IsmMap::from_probability(grid, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x_m: f64, y_m: f64, heading_rad: f64) -> Pose {
        Pose { x_m, y_m, heading_rad }
    }

    /// A small ISM grid with one value everywhere.
    fn uniform(p: f32) -> IsmMap {
        IsmMap::from_probability(CartesianGrid::new(40, 40, 0.5).unwrap(), vec![p; 1600]).unwrap()
    }

    fn small() -> MapperConfig {
        MapperConfig {
            cell_size_m: 0.5,
            width: 80,
            height: 60,
            origin_m: [-20.0, -15.0],
            max_range_m: 8.0,
            ..MapperConfig::default()
        }
    }

    #[test]
    fn unknown_is_a_no_op_and_updates_commute() {
        let mut m = Mapper::new(small()).unwrap();
        m.update(&uniform(0.5), pose(0.0, 0.0, 0.3)).unwrap();
        assert!(m.known().iter().all(|k| !k), "p = 0.5 leaves every cell at the prior");
        let (a, b) = (uniform(0.7), uniform(0.3));
        let (pa, pb) = (pose(1.0, 0.5, 0.2), pose(-2.0, 1.0, 2.0));
        let mut ab = Mapper::new(MapperConfig { l_max: 50.0, l_min: -50.0, ..small() }).unwrap();
        ab.update(&a, pa).unwrap();
        ab.update(&b, pb).unwrap();
        let mut ba = Mapper::new(MapperConfig { l_max: 50.0, l_min: -50.0, ..small() }).unwrap();
        ba.update(&b, pb).unwrap();
        ba.update(&a, pa).unwrap();
        let worst =
            ab.log_odds().iter().zip(ba.log_odds()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
        assert!(worst < 1e-5, "order matters by {worst}");
    }

    #[test]
    fn a_sensor_beyond_any_edge_of_the_map_updates_only_what_it_reaches() {
        // small(): x in [-20, 20], y in [-15, 15], reach 8 m. Poses just past each edge, and
        // far past them: the first touch a strip, the second nothing (and neither panics).
        for (x, y, touches) in [
            (23.0, 0.0, true),
            (-23.0, 0.0, true),
            (0.0, 18.0, true),
            (0.0, -18.0, true),
            (400.0, 0.0, false),
            (-400.0, 0.0, false),
            (0.0, 400.0, false),
            (30.0, 25.0, false),
        ] {
            let mut m = Mapper::new(small()).unwrap();
            m.update(&uniform(0.8), pose(x, y, 0.4)).unwrap();
            let updated = m.log_odds().iter().filter(|&&l| l != 0.0).count();
            assert_eq!(updated > 0, touches, "sensor at ({x}, {y}): {updated} cells updated");
        }
    }

    #[test]
    fn covering_refuses_sizes_it_cannot_build() {
        let poses = [pose(0.0, 0.0, 0.0), pose(50.0, 10.0, 0.0)];
        assert!(MapperConfig::covering(&poses, 90.0, 0.3).is_ok());
        for (reach, cell) in
            [(90.0, 0.0), (90.0, f64::NAN), (f64::INFINITY, 0.3), (0.0, 0.3), (90.0, 1e-9)]
        {
            let e = MapperConfig::covering(&poses, reach, cell).unwrap_err().to_string();
            assert!(
                e.contains("reach_m") || e.contains("cell_size_m"),
                "reach {reach}, cell {cell}: {e}"
            );
        }
        // Poses 100 km apart: the message says what to change, in the caller's terms.
        let far = [pose(0.0, 0.0, 0.0), pose(1e5, 0.0, 0.0)];
        let e = MapperConfig::covering(&far, 90.0, 0.3).unwrap_err().to_string();
        assert!(e.contains("poses spanning 1.000e5") && e.contains("a cell of at least"), "{e}");
    }

    #[test]
    fn clamping_bounds_the_log_odds_so_a_cell_can_change_back() {
        let mut m = Mapper::new(small()).unwrap();
        for _ in 0..50 {
            m.update(&uniform(0.95), pose(0.0, 0.0, 0.0)).unwrap();
        }
        assert!(m.log_odds().iter().all(|&l| l <= 3.5));
        assert!(m.log_odds().contains(&3.5));
        // Three frames of free space bring the sensor's own cell back below 0.5.
        for _ in 0..3 {
            m.update(&uniform(0.1), pose(0.0, 0.0, 0.0)).unwrap();
        }
        let centre = m.config().grid().cell_of(0.0, 0.0).map(|(r, c)| r * 80 + c).unwrap();
        assert!(m.probability()[centre] < 0.5);
    }

    #[test]
    fn every_cell_within_reach_is_updated_once_whatever_the_heading() {
        for heading in [0.0, 0.3, std::f64::consts::FRAC_PI_4, 2.0, -1.1] {
            let mut m = Mapper::new(MapperConfig { l_max: 50.0, l_min: -50.0, ..small() }).unwrap();
            m.update(&uniform(0.75), pose(0.25, -0.25, heading)).unwrap();
            let step = logit(0.75);
            let cfg = m.config().clone();
            for (k, &l) in m.log_odds().iter().enumerate() {
                let (row, col) = (k / cfg.width, k % cfg.width);
                let x = cfg.origin_m[0] + (col as f64 + 0.5) * 0.5 - 0.25;
                let y = cfg.origin_m[1] + (cfg.height as f64 - 0.5 - row as f64) * 0.5 + 0.25;
                let r = (x * x + y * y).sqrt();
                if r < 7.5 {
                    assert!((l - step).abs() < 1e-4, "heading {heading}: cell at {r} m has {l}");
                } else if r > 8.0 {
                    assert_eq!(l, 0.0, "heading {heading}: cell at {r} m beyond reach");
                }
            }
        }
    }

    /// An ISM of 40 x 40 cells of 0.5 m: free (0.05) up to a one-cell wall (0.8) 5 m ahead,
    /// unknown (0.5) behind it.
    fn wall_ahead() -> IsmMap {
        let g = CartesianGrid::new(40, 40, 0.5).unwrap();
        let (wall, _) = g.cell_of(5.0, 0.0).unwrap();
        let p: Vec<f32> = (0..g.len())
            .map(|k| match k / g.width {
                r if r == wall => 0.8,
                r if r > wall => 0.05,
                _ => 0.5,
            })
            .collect();
        IsmMap::from_probability(g, p).unwrap()
    }

    #[test]
    fn a_thin_wall_behind_free_space_survives_a_half_cell_offset_only_when_hits_win() {
        // The ISM: free (0.05) up to a one-cell wall (0.8) 5 m ahead, unknown behind. The pose
        // puts every map cell centre half an ISM cell off, so each reads two ISM rows.
        let ism = wall_ahead();
        let at_wall = |hit_p: Option<f32>| {
            let mut m = Mapper::new(MapperConfig { hit_p, ..small() }).unwrap();
            // The map cell centred at (0.25, 5.25) is 4.5 m ahead: between the wall's ISM row
            // (4.75 m) and the free row before it (4.25 m).
            m.update(&ism, pose(0.0, 0.75, std::f64::consts::FRAC_PI_2)).unwrap();
            let (r, c) = m.config().cell_of(0.1, 5.3).unwrap();
            m.probability()[r * m.config().width + c]
        };
        assert!(at_wall(None) < 0.5, "blended with the free cell in front: {}", at_wall(None));
        assert!((at_wall(Some(0.65)) - 0.8).abs() < 1e-4, "the hit: {}", at_wall(Some(0.65)));
        assert!(MapperConfig { hit_p: Some(0.5), ..small() }.validate().is_err());
    }

    #[test]
    fn a_free_margin_keeps_a_face_seen_two_cells_apart_from_being_called_free() {
        // The ISM of the test above, its cells on the map's, fused from two poses a metre (two
        // ISM cells) apart along the heading, turn about: the face the first pose sees is free
        // space to the second, as a misregistered face is frame after frame. (Hits win already
        // covers one cell: a map cell whose 2 x 2 ISM neighbours hold a hit takes it.)
        let ism = wall_ahead();
        let column = |free_margin_m: f64| {
            let mut m =
                Mapper::new(MapperConfig { hit_p: Some(0.65), free_margin_m, ..small() }).unwrap();
            for k in 0..20 {
                let y = if k % 2 == 0 { 0.0 } else { 1.0 };
                m.update(&ism, pose(0.0, y, std::f64::consts::FRAC_PI_2)).unwrap();
            }
            let prob = m.probability();
            let cfg = m.config().clone();
            (0..16)
                .map(|k| {
                    let (r, c) = cfg.cell_of(0.25, 0.25 + 0.5 * k as f64).unwrap();
                    prob[r * cfg.width + c]
                })
                .collect::<Vec<f32>>()
        };
        let occupied = |col: &[f32]| col.iter().filter(|&&p| p > ROS_OCCUPIED_THRESH).count();
        let free = |col: &[f32]| col.iter().filter(|&&p| p < ROS_FREE_THRESH).count();
        let (plain, margin) = (column(0.0), column(1.0));
        // Without the margin the nearer face (two map cells with hits winning) is outvoted by
        // the other pose's free space; with it, both faces stand.
        assert_eq!(occupied(&plain), 2, "{plain:?}");
        assert_eq!(occupied(&margin), 4, "both faces: {margin:?}");
        // What the margin costs: the two cells in front of the nearer face, which only the
        // other pose calls free now, are free all the same; the street before them is too.
        assert_eq!(free(&margin), free(&plain) - 2, "plain {plain:?}, margin {margin:?}");
        assert!(free(&margin) >= 8, "{margin:?}");
    }

    #[test]
    fn a_free_margin_needs_hits_and_a_sane_distance() {
        let ok = MapperConfig { hit_p: Some(0.65), free_margin_m: 0.6, ..small() };
        assert!(ok.validate().is_ok());
        let e = MapperConfig { hit_p: None, ..ok.clone() }.validate().unwrap_err().to_string();
        assert!(e.contains("free_margin_m") && e.contains("hit_p"), "{e}");
        for bad in [-0.1, f64::NAN, f64::INFINITY, MAX_FREE_MARGIN_M + 1.0] {
            let e = MapperConfig { free_margin_m: bad, ..ok.clone() }.validate().unwrap_err();
            assert!(e.to_string().contains("free_margin_m"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_wall_ahead_lands_where_the_pose_puts_it() {
        // The ISM sees one occupied cell 5 m ahead; the sensor stands at (3, 2) facing north,
        // so the map's occupied cell is at (3, 7).
        let g = CartesianGrid::new(40, 40, 0.5).unwrap();
        let mut p = vec![0.5f32; g.len()];
        let (r, c) = g.cell_of(5.0, 0.0).unwrap();
        for dr in 0..2 {
            for dc in 0..2 {
                p[(r - 1 + dr) * g.width + c - 1 + dc] = 0.9;
            }
        }
        let mut m = Mapper::new(small()).unwrap();
        m.update(
            &IsmMap::from_probability(g, p).unwrap(),
            pose(3.0, 2.0, std::f64::consts::FRAC_PI_2),
        )
        .unwrap();
        let prob = m.probability();
        let best = (0..prob.len()).max_by(|&a, &b| prob[a].total_cmp(&prob[b])).unwrap();
        let cfg = m.config();
        let x = cfg.origin_m[0] + (best % cfg.width) as f64 * 0.5 + 0.25;
        let y = cfg.origin_m[1] + (cfg.height as f64 - 0.5 - (best / cfg.width) as f64) * 0.5;
        assert!((x - 3.0).abs() <= 0.5 && (y - 7.0).abs() <= 0.5, "peak at ({x}, {y})");
    }

    /// A hand-made world whose truth is known exactly (a solid block and a long wall) and a
    /// drive through it of poses at unaligned headings. Each frame's ISM is what a perfect range
    /// sensor at the pose reports: free along every clear line of sight, occupied at the first
    /// surface it meets, unknown behind. The fused map must then hold what was seen and nothing
    /// else: the drive's pose-to-map transform, the filter and the sampling together.
    #[test]
    fn a_drive_through_a_hand_made_world_maps_what_was_seen_and_nothing_else() {
        let occupied = |x: f64, y: f64| {
            let block = (4.0..7.0).contains(&x) && (-3.0..2.0).contains(&y);
            let wall = (-12.0..12.0).contains(&x) && (6.0..6.5).contains(&y);
            block || wall
        };
        // Whether the segment from (x0, y0) to (x1, y1) is clear of surfaces until `short`
        // metres before its end.
        let clear = |x0: f64, y0: f64, x1: f64, y1: f64, short: f64| {
            let d = (x1 - x0).hypot(y1 - y0);
            let steps = ((d - short).max(0.0) / 0.05) as usize;
            (0..steps).all(|s| {
                let t = s as f64 * 0.05 / d;
                !occupied(x0 + (x1 - x0) * t, y0 + (y1 - y0) * t)
            })
        };
        let g = CartesianGrid::new(40, 40, 0.5).unwrap();
        let reach = 7.5;
        let perfect_ism = |pose: Pose| {
            let (s, c) = pose.heading_rad.sin_cos();
            let p = (0..g.len())
                .map(|k| {
                    // The ISM cell's centre in the sensor frame (x forward, y right), then the
                    // world.
                    let x = (0.5 * g.height as f64 - 0.5 - (k / g.width) as f64) * g.cell_size_m;
                    let y = ((k % g.width) as f64 - 0.5 * g.width as f64 + 0.5) * g.cell_size_m;
                    let (wx, wy) = (pose.x_m + x * c + y * s, pose.y_m + x * s - y * c);
                    match () {
                        _ if x.hypot(y) > reach => 0.5,
                        _ if !clear(pose.x_m, pose.y_m, wx, wy, 0.35) => 0.5,
                        _ if occupied(wx, wy) => 0.9,
                        _ => 0.1,
                    }
                })
                .collect();
            IsmMap::from_probability(g, p).unwrap()
        };
        let drive = [
            pose(-6.0, 0.0, 0.2),
            pose(-3.0, -1.0, 0.9),
            pose(0.0, 0.5, -0.4),
            pose(2.0, 4.0, 2.8),
            pose(-1.0, 3.0, 1.6),
        ];
        for hit_p in [None, Some(0.65)] {
            let mut m = Mapper::new(MapperConfig { hit_p, ..small() }).unwrap();
            for &p in &drive {
                m.update(&perfect_ism(p), p).unwrap();
            }
            let cfg = m.config().clone();
            let (prob, known) = (m.probability(), m.known());
            let centre = |k: usize| {
                let x = cfg.origin_m[0] + ((k % cfg.width) as f64 + 0.5) * cfg.cell_size_m;
                let y = cfg.origin_m[1]
                    + ((cfg.height - 1 - k / cfg.width) as f64 + 0.5) * cfg.cell_size_m;
                (x, y)
            };
            let near_surface = |x: f64, y: f64, by: f64| {
                (-4..=4).any(|i| {
                    (-4..=4).any(|j| occupied(x + by * i as f64 / 4.0, y + by * j as f64 / 4.0))
                })
            };
            let (mut called_occ, mut occ_right, mut faces, mut faces_found) = (0, 0, 0, 0);
            let (mut clear_free, mut clear_free_found, mut wrongly_free) = (0, 0, 0);
            for k in 0..prob.len() {
                let (x, y) = centre(k);
                let truth = occupied(x, y);
                let seen_clearly = drive.iter().any(|p| {
                    (x - p.x_m).hypot(y - p.y_m) < reach - 1.0 && clear(p.x_m, p.y_m, x, y, 0.0)
                });
                if prob[k] > ROS_OCCUPIED_THRESH {
                    called_occ += 1;
                    occ_right += near_surface(x, y, 0.5) as usize;
                }
                if truth && known[k] && prob[k] < ROS_FREE_THRESH {
                    wrongly_free += 1;
                }
                // A face: an occupied cell one of whose neighbours a pose sees clearly.
                let face = truth
                    && [(0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (0.0, -0.5)].iter().any(|(dx, dy)| {
                        !occupied(x + dx, y + dy)
                            && drive.iter().any(|p| {
                                (x + dx - p.x_m).hypot(y + dy - p.y_m) < reach - 1.5
                                    && clear(p.x_m, p.y_m, x + dx, y + dy, 0.0)
                            })
                    });
                if face {
                    faces += 1;
                    faces_found += (prob[k] > ROS_OCCUPIED_THRESH) as usize;
                }
                if !truth && seen_clearly && !near_surface(x, y, 1.0) {
                    clear_free += 1;
                    clear_free_found += (prob[k] < ROS_FREE_THRESH) as usize;
                }
                // Nothing is known of what no pose could see: inside the block more than a
                // bilinear read (an ISM cell and a half) from its faces, or behind the wall.
                if (5.2..5.8).contains(&x) && (-1.8..0.8).contains(&y) || y > 7.25 {
                    assert!(!known[k], "{hit_p:?}: ({x}, {y}) is hidden but has p {}", prob[k]);
                }
            }
            let precision = occ_right as f64 / called_occ as f64;
            let recall = faces_found as f64 / faces as f64;
            let free = clear_free_found as f64 / clear_free as f64;
            // Bilinear blends a face with the free cell before it (0.82 of the faces found);
            // hits win keeps them (0.96).
            let want = if hit_p.is_some() { 0.9 } else { 0.75 };
            assert!(
                precision > 0.95,
                "{hit_p:?}: {occ_right} of {called_occ} occupied lie on a surface"
            );
            assert!(recall > want, "{hit_p:?}: {faces_found} of {faces} faces seen found occupied");
            assert!(free > 0.98, "{hit_p:?}: {clear_free_found} of {clear_free} clear cells free");
            assert_eq!(wrongly_free, 0, "{hit_p:?}: occupied cells called free");
        }
    }

    #[test]
    fn a_high_gamma_is_dropped_and_decay_fades_towards_the_prior() {
        let g = CartesianGrid::new(40, 40, 0.5).unwrap();
        let sure = IsmMap::new(g, vec![3.0; 1600], vec![0.1; 1600], vec![0.95; 1600]).unwrap();
        let unsure = IsmMap::new(g, vec![3.0; 1600], vec![3.0; 1600], vec![0.75; 1600]).unwrap();
        let mut m = Mapper::new(MapperConfig { gamma_max: Some(1.0), ..small() }).unwrap();
        m.update(&unsure, pose(0.0, 0.0, 0.0)).unwrap();
        assert!(m.known().iter().all(|k| !k));
        m.update(&sure, pose(0.0, 0.0, 0.0)).unwrap();
        assert!(m.known().iter().any(|&k| k));
        let mut d = Mapper::new(MapperConfig { decay: 0.5, ..small() }).unwrap();
        d.update(&sure, pose(0.0, 0.0, 0.0)).unwrap();
        let before: f32 = d.log_odds().iter().sum();
        d.update(&uniform(0.5), pose(0.0, 0.0, 0.0)).unwrap();
        let after: f32 = d.log_odds().iter().sum();
        assert!((after - 0.5 * before).abs() < 1e-3 * before.abs());
    }

    #[test]
    fn a_recentred_window_keeps_what_it_shares_with_a_larger_map() {
        // A map fused in a small window that follows the drive, against the same frames fused
        // into one large map: wherever the small window lies at the end, it holds exactly what
        // the large map holds there, less what it forgot when the window moved away.
        let ism = |k: usize| {
            let g = CartesianGrid::new(40, 40, 0.5).unwrap();
            let p =
                (0..g.len()).map(|i| 0.5 + 0.4 * ((i * 7 + k * 13) as f32 * 0.01).sin()).collect();
            IsmMap::from_probability(g, p).unwrap()
        };
        let drive: Vec<Pose> =
            (0..8).map(|k| pose(3.0 * k as f64, 0.5 * k as f64, 0.1 * k as f64)).collect();
        let large = MapperConfig { width: 200, height: 120, origin_m: [-50.0, -30.0], ..small() };
        let mut big = Mapper::new(large).unwrap();
        let mut rolling = Mapper::new(small()).unwrap();
        let mut moved = (0, 0);
        for (k, p) in drive.iter().enumerate() {
            let (e, n) = rolling.recentre(p.x_m, p.y_m).unwrap();
            moved = (moved.0 + e, moved.1 + n);
            rolling.update(&ism(k), *p).unwrap();
            big.update(&ism(k), *p).unwrap();
        }
        assert_eq!(moved, (42, 7), "21 m east, 3.5 m north in cells of 0.5 m");
        let c = rolling.config().clone();
        assert_eq!(c.origin_m, [-20.0 + 21.0, -15.0 + 3.5]);
        let last = drive.last().unwrap();
        let (mut same, mut checked) = (0, 0);
        for (k, &l) in rolling.log_odds().iter().enumerate() {
            let x = c.origin_m[0] + ((k % c.width) as f64 + 0.5) * c.cell_size_m;
            let y = c.origin_m[1] + ((c.height - 1 - k / c.width) as f64 + 0.5) * c.cell_size_m;
            let (r, col) = big.config().cell_of(x, y).unwrap();
            let b = big.log_odds()[r * big.config().width + col];
            // Within reach of the last pose: seen by the frames the window held all along.
            if (x - last.x_m).hypot(y - last.y_m) < 5.0 {
                checked += 1;
                same += ((l - b).abs() < 1e-5) as usize;
            }
        }
        assert!(checked > 300 && same == checked, "{same} of {checked} cells as in the large map");
        assert_eq!(rolling.recentre(c.centre_m()[0], c.centre_m()[1]).unwrap(), (0, 0));
        assert!(rolling.recentre(f64::NAN, 0.0).is_err());
        // A jump beyond the window forgets everything.
        rolling.recentre(1000.0, 0.0).unwrap();
        assert!(rolling.known().iter().all(|k| !k));
    }

    #[test]
    fn bounds_limit_what_one_frame_says() {
        // Ten frames of p = 0.05 would call a cell free at once; bounded to 0.4, each frame
        // adds logit(0.4) and p = 0.5 still adds nothing.
        let bounded = MapperConfig { p_bounds: Some([0.4, 0.7]), ..small() };
        let mut m = Mapper::new(bounded.clone()).unwrap();
        m.update(&uniform(0.05), pose(0.0, 0.0, 0.0)).unwrap();
        let l = m.log_odds().iter().copied().filter(|&l| l != 0.0).fold(0.0f32, f32::min);
        assert!((l - logit(0.4)).abs() < 1e-5, "{l}");
        m.update(&uniform(0.99), pose(0.0, 0.0, 0.0)).unwrap();
        let l = m.log_odds().iter().copied().fold(f32::NEG_INFINITY, f32::max);
        assert!((l - (logit(0.4) + logit(0.7))).abs() < 1e-5, "{l}");
        let mut n = Mapper::new(bounded).unwrap();
        n.update(&uniform(0.5), pose(0.0, 0.0, 0.0)).unwrap();
        assert!(n.log_odds().iter().all(|&l| l.abs() < 1e-6));
        for bad in [[0.6, 0.7], [0.4, 0.45], [0.0, 0.7], [0.4, 1.0], [f32::NAN, 0.7]] {
            assert!(
                Mapper::new(MapperConfig { p_bounds: Some(bad), ..small() }).is_err(),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn bad_options_and_poses_are_errors() {
        assert!(Mapper::new(MapperConfig { prior: 1.0, ..small() }).is_err());
        assert!(Mapper::new(MapperConfig { l_min: 0.5, ..small() }).is_err());
        assert!(Mapper::new(MapperConfig { width: 0, ..small() }).is_err());
        assert!(Mapper::new(MapperConfig { decay: 1.0, ..small() }).is_err());
        let mut m = Mapper::new(small()).unwrap();
        let e = m.update(&uniform(0.7), pose(f64::NAN, 0.0, 0.0)).unwrap_err().to_string();
        assert!(e.contains("pose"), "{e}");
        assert!(MapperConfig::covering(&[], 10.0, 0.3).is_err());
    }

    #[test]
    fn exports_follow_ros_conventions() {
        let mut m = Mapper::new(small()).unwrap();
        // Occupied ahead (north of) the sensor, free behind.
        let g = CartesianGrid::new(40, 40, 0.5).unwrap();
        let p: Vec<f32> = (0..g.len()).map(|k| if k / 40 < 20 { 0.9 } else { 0.1 }).collect();
        m.update(
            &IsmMap::from_probability(g, p).unwrap(),
            pose(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        )
        .unwrap();
        let grid = m.to_occupancy_grid("map");
        assert_eq!(grid.data.len(), 80 * 60);
        assert_eq!(grid.info.origin.position, [-20.0, -15.0, 0.0]);
        // Row 0 of the ROS data is the southern edge: at the sensor's column, south is free.
        let (row_south, row_north) = ((15.0 - 3.0) / 0.5, (15.0 + 3.0) / 0.5);
        let col = (20.0 / 0.5) as usize;
        assert!(grid.data[row_south as usize * 80 + col] < 20);
        assert!(grid.data[row_north as usize * 80 + col] > 80);
        assert_eq!(grid.data[0], -1, "the corner was never seen");
        let (pgm, yaml) = m.to_map_server("map.pgm", ROS_OCCUPIED_THRESH, ROS_FREE_THRESH).unwrap();
        assert!(pgm.starts_with(b"P5\n"));
        for bad in ["a.pgm\nnegate: 1", "", "-a.pgm", "a b.pgm", "a:b"] {
            assert!(m.to_map_server(bad, 0.65, 0.196).is_err(), "{bad:?} was taken");
        }
        assert!(m.to_map_server("maps/drive_1.pgm", 0.65, 0.196).is_ok());
        assert_eq!(pgm.len() - pgm.iter().rposition(|&b| b == b'\n').unwrap() - 1, 80 * 60);
        assert!(yaml.contains("origin: [-20, -15, 0.0]") && yaml.contains("free_thresh: 0.196"));
    }

    #[test]
    fn the_beam_model_frees_up_to_the_first_detection_and_leaves_the_rest_unknown() {
        let grid = PolarGrid::new(4, 10, 1.0).unwrap();
        let mut d = vec![false; 40];
        d[3] = true;
        d[7] = true;
        let m = BeamModel { p_occ: 0.8, p_free: 0.3, later_detections: false };
        let p = m.polar(&d, &grid).unwrap();
        assert_eq!(&p[..10], &[0.3, 0.3, 0.3, 0.8, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]);
        assert!(p[10..20].iter().all(|&v| v == 0.3), "a beam with no detection is free");
        let later = BeamModel { later_detections: true, ..m }.polar(&d, &grid).unwrap();
        assert_eq!(later[7], 0.8);
        assert!(BeamModel { p_occ: 0.4, ..m }.validate().is_err());
        assert!(m.polar(&d[..39], &grid).is_err());
    }
}
