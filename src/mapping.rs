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

mod beam;
mod config;
#[cfg(not(target_arch = "wasm32"))]
pub mod eval;
mod export;
mod occlusion;
pub mod poses;

pub use beam::{BeamModel, lidar_map, truth_detections};
pub use config::{FusionOverrides, FusionRule, MapperConfig};
pub use export::{
    Header, MapMetaData, OccupancyGrid, ROS_FREE_THRESH, ROS_OCCUPIED_THRESH, RosPose,
};

use self::config::check_poses;
use crate::error::{Error, Result};
use crate::geometry::CartesianGrid;
use crate::model::IsmMap;
use crate::probit::logit;
use crate::sim::Pose;

/// The widest [`MapperConfig::free_margin_m`]: a margin is a cell or a few, not a blindfold.
pub const MAX_FREE_MARGIN_M: f64 = 10.0;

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
    /// free evidence near its hits is withheld first, and with [`MapperConfig::occlusion_p`]
    /// its free evidence beyond the first hit on each bearing. Cells whose four ISM neighbours
    /// are not all within the ISM grid are left alone.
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
        if let Some(o) = cfg.occlusion_p {
            occlusion::withhold_free_beyond_hits(&mut increment, &g, logit(o) - l0);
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
    fn shadows_keep_what_lies_behind_a_wall_unknown_and_the_street_before_it_free() {
        // An ISM that smooths free space across the wall: free (0.1) before and behind a
        // one-cell wall (0.8) 5 m ahead, as a network does behind every parked car.
        let g = CartesianGrid::new(40, 40, 0.5).unwrap();
        let (wall, _) = g.cell_of(5.0, 0.0).unwrap();
        let p: Vec<f32> =
            (0..g.len()).map(|k| if k / g.width == wall { 0.8 } else { 0.1 }).collect();
        let ism = IsmMap::from_probability(g, p).unwrap();
        let fused = |occlusion_p: Option<f32>| {
            let mut m = Mapper::new(MapperConfig { occlusion_p, ..small() }).unwrap();
            m.update(&ism, pose(0.0, 0.0, std::f64::consts::FRAC_PI_2)).unwrap();
            let at = |x: f64, y: f64| {
                let (r, c) = m.config().cell_of(x, y).unwrap();
                m.probability()[r * m.config().width + c]
            };
            (at(0.1, 3.0), at(0.1, 7.0), at(-3.0, -3.0))
        };
        let (before, behind, back) = fused(None);
        assert!(before < 0.2 && behind < 0.2 && back < 0.2, "{before} {behind} {back}");
        let (before, behind, back) = fused(Some(0.7));
        assert!(before < 0.2, "the street before the wall stays free: {before}");
        assert_eq!(behind, 0.5, "behind the wall the frame says nothing");
        assert!(back < 0.2, "no wall behind the sensor, no shadow: {back}");
        // A threshold above the wall's p casts no shadow.
        assert!(fused(Some(0.9)).1 < 0.2);
        for bad in [0.5, 1.0, f32::NAN] {
            let e = MapperConfig { occlusion_p: Some(bad), ..small() }.validate().unwrap_err();
            assert!(e.to_string().contains("occlusion_p"), "{bad}: {e}");
        }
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
}
