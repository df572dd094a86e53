//! Two roof-mounted 32-beam lidars (HDL-32-like) merged into one 360-degree scan, and the
//! paper's partial labels made from it (section IV-A, Fig. 2), plus the true occupancy.
//!
//! The labels follow the paper's rule, written once in [`crate::labels`] for simulated and real
//! point clouds alike: this module only casts the beams ([`scan`]) and keeps the returns in the
//! height band ([`crate::labels::LabelRule::in_band`]).
//!
//! Lidar and radar share one timestamp per frame: the world is frozen for the sweep, so no
//! ego-motion compensation is needed (the paper compensated its 10 Hz lidar to the radar's
//! azimuth timestamps; we simulate the already-compensated result).

use super::rng::SimRng;
use super::world::{Crossing, Object, Scene, Stamp, Vec2};
use crate::error::{Error, Result};
use crate::geometry::{CartesianGrid, CartesianMap};
use crate::labels::LabelRule;

pub use crate::labels::{CellPolar, Labels, observability};

/// Lidar parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    /// Height of the roof (and of the lidars) above the ground (m).
    pub roof_m: f64,
    /// Lateral offsets of the lidars from the centre line (m): two roof lidars.
    pub offsets_m: Vec<f64>,
    /// Elevation angles of the beams (deg).
    pub elevations_deg: Vec<f64>,
    /// Azimuth step (deg).
    pub azimuth_step_deg: f64,
    /// Maximum range (m).
    pub max_range_m: f64,
    /// Lower edge of the labelling band below the roof (m).
    pub band_below_roof_m: f64,
    /// Upper edge of the labelling band above the roof (m).
    pub band_above_roof_m: f64,
    /// Azimuth bins used to ray-trace the labels.
    pub label_azimuths: usize,
    /// Height band (m above ground) of what counts as truly occupied.
    pub truth_band_m: [f64; 2],
    /// Which returns the labels count as obstacles: the paper's band or the map rule
    /// ([`crate::labels::RuleKind`]).
    pub label_rule: crate::labels::RuleKind,
    /// The map rule's least obstacle height above the ground (m).
    pub obstacle_min_height_m: f64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        // HDL-32E: 32 beams from +10.67 to -30.67 deg in 1.33 deg steps.
        let elevations_deg = (0..32).map(|k| 10.67 - 1.3333 * k as f64).collect();
        Self {
            roof_m: 1.9,
            offsets_m: vec![-0.5, 0.5],
            elevations_deg,
            azimuth_step_deg: 0.2,
            max_range_m: 100.0,
            band_below_roof_m: 0.7,
            band_above_roof_m: 1.0,
            label_azimuths: 720,
            truth_band_m: [0.25, 3.0],
            label_rule: crate::labels::RuleKind::Paper,
            obstacle_min_height_m: 0.25,
        }
    }
}

impl LidarConfig {
    /// Validates every field, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
        if self.elevations_deg.is_empty()
            || self.elevations_deg.len() > 256
            || self.elevations_deg.iter().any(|e| !(e.is_finite() && e.abs() < 89.0))
        {
            return Err(Error::param(
                "lidar.elevations_deg",
                "1 to 256 finite angles within +-89 deg",
                format!("{} beams", self.elevations_deg.len()),
            ));
        }
        if self.offsets_m.is_empty()
            || self.offsets_m.len() > 8
            || self.offsets_m.iter().any(|o| !(o.is_finite() && o.abs() < 5.0))
        {
            return Err(Error::param(
                "lidar.offsets_m",
                "1 to 8 offsets within +-5 m",
                format!("{:?}", self.offsets_m),
            ));
        }
        let check = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(Error::param(format!("lidar.{name}"), format!("a value in [{lo}, {hi}]"), v))
            }
        };
        check("roof_m", self.roof_m, 0.2, 10.0)?;
        check("obstacle_min_height_m", self.obstacle_min_height_m, 0.05, 2.0)?;
        check("azimuth_step_deg", self.azimuth_step_deg, 0.05, 10.0)?;
        check("max_range_m", self.max_range_m, 1.0, 500.0)?;
        check("band_below_roof_m", self.band_below_roof_m, 0.0, 10.0)?;
        check("band_above_roof_m", self.band_above_roof_m, 0.0, 10.0)?;
        check("truth_band_m[0]", self.truth_band_m[0], 0.0, 10.0)?;
        check("truth_band_m[1]", self.truth_band_m[1], self.truth_band_m[0], 20.0)?;
        if !(8..=16_384).contains(&self.label_azimuths) {
            return Err(Error::param(
                "lidar.label_azimuths",
                "an integer in [8, 16384]",
                self.label_azimuths,
            ));
        }
        Ok(())
    }
}

impl LidarConfig {
    /// The labelling rule this lidar's band and ray tracing follow, for a radar of reach
    /// `radar_range_m`.
    pub fn rule(&self, radar_range_m: f64) -> LabelRule {
        LabelRule {
            kind: self.label_rule,
            obstacle_min_height_m: self.obstacle_min_height_m,
            band_below_m: self.band_below_roof_m,
            band_above_m: self.band_above_roof_m,
            azimuths: self.label_azimuths,
            radar_range_m,
        }
    }
}

/// One lidar return.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Return {
    /// Which lidar ([`LidarConfig::offsets_m`]'s index).
    pub lidar: usize,
    /// Sensor frame (vehicle centre, x forward, y right), metres.
    pub x_m: f64,
    /// Sensor frame, metres to the right.
    pub y_m: f64,
    /// Height above the ground (m).
    pub z_m: f64,
}

/// Casts every beam of the lidars (ground returns included) in `scene`.
pub fn scan(
    cfg: &LidarConfig,
    scene: &Scene<'_>,
    origin: Vec2,
    heading_rad: f64,
    seed: u64,
) -> Vec<Return> {
    let mut rng = SimRng::new(seed);
    let (fwd, right) = (
        [libm::cos(heading_rad), libm::sin(heading_rad)],
        [libm::sin(heading_rad), -libm::cos(heading_rad)],
    );
    let slopes: Vec<f64> = cfg.elevations_deg.iter().map(|e| libm::tan(e.to_radians())).collect();
    let steps = (360.0 / cfg.azimuth_step_deg).round() as usize;
    let mut returns = Vec::new();
    let mut stamp = Stamp::default();
    let mut crossings: Vec<Crossing<'_>> = Vec::new();
    for (lidar, &offset) in cfg.offsets_m.iter().enumerate() {
        let o = [origin[0] + right[0] * offset, origin[1] + right[1] * offset];
        for s in 0..steps {
            let az =
                (s as f64 + 0.5 * (offset > 0.0) as u8 as f64) * cfg.azimuth_step_deg.to_radians();
            let (c, sn) = (libm::cos(az), libm::sin(az));
            let dir = [c * fwd[0] + sn * right[0], c * fwd[1] + sn * right[1]];
            scene.cast(o, dir, cfg.max_range_m, &mut stamp, &mut crossings);
            for &k in &slopes {
                if let Some((d, z)) =
                    first_hit(&crossings, cfg.roof_m, k, cfg.max_range_m, &mut rng)
                {
                    returns.push(Return { lidar, x_m: d * c, y_m: offset + d * sn, z_m: z });
                }
            }
        }
    }
    returns
}

/// The returns as a point cloud with heights from the lidars (what [`LabelRule`] reads).
fn from_lidars(cfg: &LidarConfig, returns: &[Return]) -> Vec<[f64; 3]> {
    returns.iter().map(|r| [r.x_m, r.y_m, r.z_m - cfg.roof_m]).collect()
}

/// Casts the lidars and labels `grid` by the lidar's rule ([`LidarConfig::rule`]), for a radar
/// whose scan of the same scene is `radar` (read by [`crate::labels::RuleKind::MapSilent`]).
#[allow(clippy::too_many_arguments)]
pub fn label(
    cfg: &LidarConfig,
    scene: &Scene<'_>,
    origin: Vec2,
    heading_rad: f64,
    grid: &CartesianGrid,
    cells: &CellPolar,
    radar: &crate::geometry::PolarScan,
    seed: u64,
) -> Result<Labels> {
    let rule = cfg.rule(radar.grid().max_range_m());
    let returns = scan(cfg, scene, origin, heading_rad, seed);
    rule.label(&from_lidars(cfg, &returns), Some(radar), grid, cells)
}

/// Where a beam of slope `k` from height `h` first stops: `(distance, height)`.
fn first_hit(
    crossings: &[Crossing<'_>],
    h: f64,
    k: f64,
    max_m: f64,
    rng: &mut SimRng,
) -> Option<(f64, f64)> {
    let ground = if k < 0.0 { h / -k } else { f64::INFINITY };
    for c in crossings {
        if c.hit.inside {
            continue;
        }
        let (d0, d1) = (c.hit.enter_m, c.hit.exit_m);
        if d0 > ground.min(max_m) {
            break;
        }
        let (base, top) = (c.object.base_m, c.object.top_m);
        let z0 = h + k * d0;
        let hit = if z0 >= base && z0 <= top {
            Some(d0)
        } else if z0 > top && k < 0.0 {
            let d = (top - h) / k;
            (d <= d1).then_some(d)
        } else if z0 < base && k > 0.0 {
            let d = (base - h) / k;
            (d <= d1).then_some(d)
        } else {
            None
        };
        if let Some(d) = hit {
            if d > ground.min(max_m) {
                break;
            }
            if rng.chance(c.object.kind.material().lidar_pass) {
                continue;
            }
            return Some((d, h + k * d));
        }
    }
    (ground <= max_m).then_some((ground, 0.0))
}

/// The true occupancy: every cell a footprint overlaps, for objects within the truth band.
pub fn truth(
    cfg: &LidarConfig,
    objects: &[&Object],
    origin: Vec2,
    heading_rad: f64,
    grid: &CartesianGrid,
) -> CartesianMap<u8> {
    let mut out = vec![0u8; grid.len()];
    let (fwd, right) = (
        [libm::cos(heading_rad), libm::sin(heading_rad)],
        [libm::sin(heading_rad), -libm::cos(heading_rad)],
    );
    let cs = grid.cell_size_m;
    for o in objects.iter().filter(|o| o.spans(cfg.truth_band_m[0], cfg.truth_band_m[1])) {
        // Footprint in continuous grid coordinates (column, row).
        let pts: Vec<[f64; 2]> = o
            .footprint
            .iter()
            .map(|p| {
                let d = [p[0] - origin[0], p[1] - origin[1]];
                let x = d[0] * fwd[0] + d[1] * fwd[1];
                let y = d[0] * right[0] + d[1] * right[1];
                [y / cs + grid.width as f64 * 0.5, grid.height as f64 * 0.5 - x / cs]
            })
            .collect();
        let rmin = pts.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        let rmax = pts.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
        if rmax < 0.0 || rmin >= grid.height as f64 {
            continue;
        }
        let r0 = rmin.floor().max(0.0) as usize;
        let r1 = (rmax.floor() as usize).min(grid.height - 1);
        for row in r0..=r1 {
            if let Some((c0, c1)) = strip_span(&pts, row as f64, row as f64 + 1.0) {
                if c1 < 0.0 || c0 >= grid.width as f64 {
                    continue;
                }
                let a = c0.floor().max(0.0) as usize;
                let b = (c1.floor() as usize).min(grid.width - 1);
                out[row * grid.width + a..=row * grid.width + b].fill(1);
            }
        }
    }
    CartesianMap::new(*grid, out).expect("one value per cell")
}

/// Column span of a convex polygon within the strip `v0 <= row < v1`.
fn strip_span(pts: &[[f64; 2]], v0: f64, v1: f64) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let n = pts.len();
    for k in 0..n {
        let (a, b) = (pts[k], pts[(k + 1) % n]);
        if a[1] >= v0 && a[1] <= v1 {
            lo = lo.min(a[0]);
            hi = hi.max(a[0]);
        }
        for v in [v0, v1] {
            if (a[1] - v) * (b[1] - v) < 0.0 {
                let t = (v - a[1]) / (b[1] - a[1]);
                let u = a[0] + t * (b[0] - a[0]);
                lo = lo.min(u);
                hi = hi.max(u);
            }
        }
    }
    (lo <= hi).then_some((lo, hi))
}
