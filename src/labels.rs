//! The paper's partial occupancy labels from lidar returns (section IV-A, Fig. 2), written once
//! for the simulator's lidar ([`crate::sim::lidar`]) and for real point clouds
//! ([`crate::datasets`]).
//!
//! The rule, as Fig. 2's caption states it:
//! - returns within a height band around the lidars (0.7 m below the roof to 1 m above, section
//!   V) are projected onto the Cartesian grid; a cell with a return is occupied
//!   (`y = 1, o = 1`);
//! - ray tracing along each azimuth from the vehicle's centre, cells in front of the first
//!   return are free (`y = 0, o = 1`);
//! - cells between the first and the last return, and cells on azimuths with no return at all,
//!   are partially observed (`o = 2`);
//! - cells behind the last return are unobserved (`o = 0`), and so is everything beyond the
//!   radar's reach (the radar cannot see there, so no label can teach it anything).
//!
//! Beside the paper's rule, [`RuleKind::Map`] labels what a map is built from. The paper's band
//! starts 1.2 m above the ground, so its lidar passes over kerbs, bollards, low walls and most
//! of a parked car (the radar's beam does not: its elevation beam reaches the ground within a
//! few metres) and the paper's labels call those cells free: a map fused from them drives a
//! robot into kerbside cars. The map rule counts every return at least
//! [`LabelRule::obstacle_min_height_m`] above the local ground (and at most
//! [`LabelRule::band_above_m`] above the lidars, as the paper's) as an obstacle, so a cell is
//! free only in front of the nearest object of any height the lidar saw on that azimuth. The
//! local ground under a return is the lowest return within [`GROUND_WINDOW_M`] of it, capped at
//! a road's steepest grade from the ground near the vehicle: no dataset's ground height is
//! assumed, so the rule works for real drives on sloped streets as for the simulator's flat
//! town.
//!
//! The map rule also counts as free what the lidar saw of the ground beyond the first obstacle.
//! The first object of any height on an azimuth ends that azimuth's free ray, so one bollard,
//! kerb or pedestrian would hide the whole pavement behind it, though the lidar's beams pass
//! over it and land on the ground beyond. A beam that returns from the ground crossed the last
//! stretch before its return lower than [`LabelRule::obstacle_min_height_m`] above the ground:
//! an obstacle of that height there would have stopped it. The cells of that stretch are free
//! ([`LabelRule::label`]), with three exceptions. Cells near an obstacle's cell
//! ([`LOW_BEAM_MARGIN_M`]: the lidar hits a face at a few points, the truth's outline is every
//! cell an object touches). Ground returns in the shadow of a nearer obstacle return on their
//! azimuth, whose beam was no steeper than it and so passed under or through it rather than
//! over: the ground under a car's body or a canopy. And ground returns with no ground seen
//! nearer on their azimuth within [`GROUND_WINDOW_M`]: far out, between two of the lidars'
//! rings on the ground, a low object's face is the lowest return about it and looks like
//! ground. Everything else (ray tracing, partial and unobserved cells) is the paper's.
//!
//! [`RuleKind::MapSilent`] adds what a silent radar beam says. On open ground the lidar sees
//! nothing to stop its rays, and its rings on the ground lie metres apart beyond ~15 m, so
//! the map rule leaves such ground partially observed: a model trained on it learns to call
//! open ground unknown where a radar that saw nothing along its beam calls it free (the
//! textbook beam model, [`crate::mapping::BeamModel`]). Where neither sensor saw anything on
//! an azimuth, no lidar obstacle return on its ray-tracing bin and no radar detection
//! ([`SILENT_BEAM_DETECTOR`] on the scan) on the radar azimuths the bin spans, the cells short
//! of the radar's first detection (less [`LOW_BEAM_MARGIN_M`]) are free: the lidar's beams
//! passed over them with nothing above the ground, and the radar's beam, which reaches the
//! ground, returned nothing from them. Each sensor covers what the other misses: an object
//! below the lidar's beams (a car 40 m off) is a radar detection and stops the ray, and weak
//! radar echoes behind it stay unlabelled, as the paper's rule leaves the space behind a
//! first return. Bins with a lidar return keep the map rule's ray tracing.
//!
//! Choices the paper leaves open, named here: the ray tracing runs on
//! [`LabelRule::azimuths`] azimuth bins (720: 0.5 deg, about the beam spacing of two HDL-32E
//! lidars at the grid's far corners); a cell counts as in front of the first return when its
//! far edge (centre + half a cell) is, so a free cell never touches the return's cell.

use crate::cfar::{CaCfar, DEFAULT_SPAN_DB};
use crate::error::{Error, Result};
use crate::geometry::{CartesianGrid, CartesianMap, PolarScan};

mod ground;
use ground::{GROUND_CELL_M, LocalGround};

/// Observability codes of the paper.
pub mod observability {
    /// No label: behind the last return (probably fully occluded).
    pub const UNOBSERVED: u8 = 0;
    /// Labelled occupied or free.
    pub const OBSERVED: u8 = 1;
    /// Between first and last return, or on an azimuth without return.
    pub const PARTIAL: u8 = 2;

    /// Checks that every value is one of the three codes, naming the first that is not (what a
    /// labelled folder's PNG or the JS API brings in).
    pub fn check(codes: &[u8]) -> crate::Result<()> {
        match codes.iter().position(|&o| o > PARTIAL) {
            None => Ok(()),
            Some(i) => Err(crate::Error::data(format!(
                "observability[{i}] is {}, expected {UNOBSERVED} (unobserved), {OBSERVED} (observed) or {PARTIAL} (partially observed)",
                codes[i]
            ))),
        }
    }
}

/// Checks that a binary map (labels `y`, the truth) holds only 0 (free) and 1 (occupied),
/// naming the first value that is not: a map stored as 0 / 255 would otherwise score as if
/// nothing were occupied.
pub fn check_binary(name: &str, values: &[u8]) -> Result<()> {
    match values.iter().position(|&v| v > 1) {
        None => Ok(()),
        Some(i) => Err(Error::data(format!(
            "{name}[{i}] is {}, expected 0 (free) or 1 (occupied)",
            values[i]
        ))),
    }
}

/// Which lidar returns count as obstacles.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RuleKind {
    /// The paper's (section IV-A): returns in a height band about the lidars. Table I is
    /// scored with it.
    #[default]
    Paper,
    /// For maps: every return above the local ground up to the band's top (module doc).
    Map,
    /// The map rule, and free along the azimuths where neither the lidar nor the radar saw
    /// anything (module doc): needs the radar scan.
    MapSilent,
}

impl std::str::FromStr for RuleKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Self::Paper),
            "map" => Ok(Self::Map),
            "map-silent" => Ok(Self::MapSilent),
            _ => Err(Error::param("label rule", "paper, map or map-silent", s)),
        }
    }
}

impl std::fmt::Display for RuleKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Paper => "paper",
            Self::Map => "map",
            Self::MapSilent => "map-silent",
        })
    }
}

/// Half-width (m) of the square around a return whose lowest return is its local ground
/// ([`RuleKind::Map`]): wide enough to reach the road beside a parked car or a wall's foot.
pub const GROUND_WINDOW_M: f64 = 2.5;

/// The steepest grade (rise over run) the map rule allows the ground between the vehicle and a
/// return: a wall seen only above its foot is not taken for ground. Public roads stay within
/// about 15 %.
pub const MAX_GROUND_GRADE: f64 = 0.15;

/// The radar detector of [`RuleKind::MapSilent`]: 1D CA-CFAR along range, more sensitive than
/// the tuned baseline (`results/tuned-baselines.json`: guard 4, train 32, pfa 1e-2 at its
/// design rate, but scored on IoU, which rewards missing weak echoes), so that a weak echo
/// ends a silent ray rather than being labelled free. Noise alone ends a 300-bin ray early
/// with probability about 1 - (1 - 1e-3)^300 = 0.26: the rule errs towards no label.
pub const SILENT_BEAM_DETECTOR: CaCfar = CaCfar { guard: 2, train: 16, pfa: 1e-3 };

/// The labelling rule's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelRule {
    /// Which returns are obstacles: the paper's band or the map rule.
    pub kind: RuleKind,
    /// [`RuleKind::Map`]: the least height (m) above the local ground of an obstacle's return
    /// (the simulator's truth counts objects from 0.25 m up).
    pub obstacle_min_height_m: f64,
    /// Lower edge of the height band, metres below the lidars (the paper: 0.7 m below the roof).
    pub band_below_m: f64,
    /// Upper edge of the height band, metres above the lidars (the paper: 1 m above the roof).
    pub band_above_m: f64,
    /// Azimuth bins of the ray tracing.
    pub azimuths: usize,
    /// The radar's reach (m): cells beyond it are unobserved.
    pub radar_range_m: f64,
}

impl LabelRule {
    /// The paper's rule (section V): band 0.7 m below to 1 m above the lidars, 720 azimuths.
    pub fn paper(radar_range_m: f64) -> Self {
        Self {
            kind: RuleKind::Paper,
            obstacle_min_height_m: 0.25,
            band_below_m: 0.7,
            band_above_m: 1.0,
            azimuths: 720,
            radar_range_m,
        }
    }

    /// The obstacle returns of `points` (sensor frame: x forward, y right, z up from the
    /// lidars; metres) projected to the ground plane, the input of [`from_points`]: the
    /// paper's band, or the map rule's returns above the local ground (module doc).
    pub fn obstacles(&self, points: &[[f64; 3]]) -> Vec<[f32; 2]> {
        match self.kind {
            RuleKind::Paper => points
                .iter()
                .filter(|p| self.in_band(p[2]))
                .map(|p| [p[0] as f32, p[1] as f32])
                .collect(),
            RuleKind::Map | RuleKind::MapSilent => {
                self.obstacles_above(points, &LocalGround::new(points))
            }
        }
    }

    /// The labels of one lidar cloud `points` (sensor frame: x forward, y right, z up from the
    /// lidars; metres) on `grid` (whose lookup `cells` was made with [`LabelRule::azimuths`]):
    /// [`from_points`] of the [`LabelRule::obstacles`]; for [`RuleKind::Map`] the ground its
    /// beams were seen to cross free too; for [`RuleKind::MapSilent`] also what neither the
    /// lidar nor the radar's `scan` (taken at the same time, on the model's polar grid) saw
    /// anything on (module doc). The scan is read only by [`RuleKind::MapSilent`], which
    /// refuses to label without one.
    pub fn label(
        &self,
        points: &[[f64; 3]],
        scan: Option<&PolarScan>,
        grid: &CartesianGrid,
        cells: &CellPolar,
    ) -> Result<Labels> {
        match self.kind {
            RuleKind::Paper => Ok(from_points(self.obstacles(points), grid, cells, self)),
            RuleKind::Map | RuleKind::MapSilent => {
                let ground = LocalGround::new(points);
                let mut labels =
                    from_points(self.obstacles_above(points, &ground), grid, cells, self);
                let crossed = self.low_beam_cells(points, &ground, grid);
                free_where_crossed(&mut labels, &crossed, cells, self.radar_range_m);
                if self.kind == RuleKind::MapSilent {
                    let scan = scan.ok_or_else(|| {
                        Error::data(
                            "the map-silent label rule reads the radar scan, and none was given",
                        )
                    })?;
                    let silence = radar_silence(scan, self.azimuths)?;
                    free_where_silent(&mut labels, &silence, cells, self.radar_range_m);
                }
                Ok(labels)
            }
        }
    }

    /// [`RuleKind::Map`]'s obstacles: returns at least the least height above `ground`, and
    /// not above the band's top.
    fn obstacles_above(&self, points: &[[f64; 3]], ground: &LocalGround) -> Vec<[f32; 2]> {
        points
            .iter()
            .filter(|p| {
                p[2] <= self.band_above_m && p[2] - ground.under(p) >= self.obstacle_min_height_m
            })
            .map(|p| [p[0] as f32, p[1] as f32])
            .collect()
    }

    /// Per ray-tracing azimuth bin, the obstacle returns (at least the least obstacle height
    /// above the ground, however high) by range, each with the steepest elevation slope
    /// (height over range from the lidars) of it and the returns nearer on the bin: a beam
    /// beyond them passes above them only if it is steeper (module doc).
    fn shadows(&self, points: &[[f64; 3]], ground: &LocalGround) -> Shadows {
        let mut per_bin: Vec<Vec<(f32, f32)>> = vec![Vec::new(); self.azimuths];
        for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
            let (range, a) = crate::geometry::to_polar(p[0], p[1]);
            if range > 0.0 && p[2] - ground.under(p) >= self.obstacle_min_height_m {
                per_bin[azimuth_bin(a, self.azimuths)].push((range as f32, (p[2] / range) as f32));
            }
        }
        for returns in &mut per_bin {
            returns.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut steepest = f32::NEG_INFINITY;
            for r in returns.iter_mut() {
                steepest = steepest.max(r.1);
                r.1 = steepest;
            }
        }
        Shadows { per_bin }
    }

    /// The cells of `grid` that a beam ending in a ground return (less than the least obstacle
    /// height above `ground`) crossed lower than that height: no obstacle stands there.
    ///
    /// Two kinds of ground return are not traced. One in the shadow of an obstacle return
    /// nearer on its azimuth bin (its beam is no steeper, so it passed under or through it):
    /// the ground under a car's body or a canopy. And one with no ground seen nearer on its
    /// bin within [`GROUND_WINDOW_M`]: between two of the lidars' rings on the ground a low
    /// object's face is the lowest return about it and looks like ground.
    ///
    /// A beam's height above the ground is taken along the straight line from the ground near
    /// the vehicle to the ground under its return (exact on a street of constant grade, with
    /// no flat road assumed): it falls from the lidars' height `h0` to the return's `e` and
    /// runs below the least height `h` over the last `(h - e) / (h0 - e)` of the beam. Beams
    /// are traced from the sensor's origin (the lidars' offsets from it are a few tens of
    /// centimetres, a few centimetres over that stretch).
    fn low_beam_cells(
        &self,
        points: &[[f64; 3]],
        ground: &LocalGround,
        grid: &CartesianGrid,
    ) -> Vec<bool> {
        let least = self.obstacle_min_height_m;
        let shadows = self.shadows(points, ground);
        let mut seen_ground: Vec<Vec<(f32, usize)>> = vec![Vec::new(); self.azimuths];
        for (i, p) in points.iter().enumerate().filter(|(_, p)| p.iter().all(|v| v.is_finite())) {
            let (range, a) = crate::geometry::to_polar(p[0], p[1]);
            let bin = azimuth_bin(a, self.azimuths);
            if range > 0.0
                && p[2] - ground.under(p) < least
                && !shadows.hides(bin, range as f32, (p[2] / range) as f32)
            {
                seen_ground[bin].push((range as f32, i));
            }
        }
        let window = GROUND_WINDOW_M as f32;
        let step = 0.5 * grid.cell_size_m;
        let mut crossed = vec![false; grid.len()];
        let lidars_above_ground = -ground.near;
        if !(lidars_above_ground.is_finite() && lidars_above_ground > least) {
            return crossed;
        }
        for bin in &mut seen_ground {
            bin.sort_by(|a, b| a.0.total_cmp(&b.0));
            for &(range, i) in bin.iter() {
                let nearest = bin.partition_point(|g| g.0 < range - window);
                let ground_before = bin[nearest].0 <= range - 0.5 * GROUND_CELL_M as f32;
                if !ground_before {
                    continue;
                }
                let p = &points[i];
                let range = f64::from(range);
                let end_above = p[2] - ground.under(p);
                let low_from = (lidars_above_ground - least) / (lidars_above_ground - end_above);
                let start = low_from.clamp(0.0, 1.0) * range;
                let steps = ((range - start) / step).ceil() as usize;
                for k in 0..=steps {
                    let t = (start + k as f64 * step).min(range) / range;
                    if let Some((row, col)) = grid.cell_of(p[0] * t, p[1] * t) {
                        crossed[row * grid.width + col] = true;
                    }
                }
            }
        }
        crossed
    }

    /// Whether a return `height_m` above (negative: below) the lidars is in the band.
    pub fn in_band(&self, height_m: f64) -> bool {
        height_m >= -self.band_below_m && height_m <= self.band_above_m
    }

    /// Validates the rule.
    pub fn validate(&self) -> Result<()> {
        let ok = |v: f64| v.is_finite() && (0.0..=10.0).contains(&v);
        if !(ok(self.band_below_m) && ok(self.band_above_m)) {
            return Err(Error::param(
                "band",
                "0 to 10 metres below and above the lidars",
                format!("{} / {}", self.band_below_m, self.band_above_m),
            ));
        }
        if !(self.obstacle_min_height_m.is_finite()
            && (0.05..=2.0).contains(&self.obstacle_min_height_m))
        {
            return Err(Error::param(
                "obstacle min height",
                "0.05 to 2 metres above the ground",
                self.obstacle_min_height_m,
            ));
        }
        if !(8..=16_384).contains(&self.azimuths) {
            return Err(Error::param("label azimuths", "an integer in [8, 16384]", self.azimuths));
        }
        if !(self.radar_range_m.is_finite() && self.radar_range_m > 0.0) {
            return Err(Error::param(
                "radar range",
                "a positive number of metres",
                self.radar_range_m,
            ));
        }
        Ok(())
    }
}

/// Cartesian labels of one frame.
#[derive(Debug, Clone)]
pub struct Labels {
    /// `y`: 1 occupied, 0 free (meaningful where `observability == 1`).
    pub occupancy: CartesianMap<u8>,
    /// `o`: 0 unobserved, 1 observed, 2 partially observed.
    pub observability: CartesianMap<u8>,
    /// The obstacle returns ([`LabelRule::obstacles`]) in the sensor frame `(x forward, y
    /// right)`, metres.
    pub points: Vec<[f32; 2]>,
}

/// Per-cell polar lookup of a Cartesian grid (range and ray-tracing azimuth bin), shared by
/// every frame on that grid.
#[derive(Debug, Clone)]
pub struct CellPolar {
    range_m: Vec<f32>,
    bin: Vec<u16>,
}

impl CellPolar {
    /// Precomputes each cell's range and azimuth bin.
    pub fn new(grid: &CartesianGrid, azimuths: usize) -> Self {
        let mut range_m = Vec::with_capacity(grid.len());
        let mut bin = Vec::with_capacity(grid.len());
        for row in 0..grid.height {
            for col in 0..grid.width {
                let (x, y) = grid.cell_centre_m(row, col);
                let (r, a) = crate::geometry::to_polar(x, y);
                range_m.push(r as f32);
                bin.push(azimuth_bin(a, azimuths) as u16);
            }
        }
        Self { range_m, bin }
    }

    /// Each cell's range from the grid's centre (m).
    pub fn range_m(&self) -> &[f32] {
        &self.range_m
    }
}

fn azimuth_bin(angle_rad: f64, azimuths: usize) -> usize {
    (angle_rad / std::f64::consts::TAU * azimuths as f64) as usize % azimuths
}

/// The labels from obstacle returns `points` ([`LabelRule::obstacles`]) (sensor frame, x forward, y right, metres)
/// on `grid` (whose precomputed lookup is `cells`, made with `rule.azimuths`).
pub fn from_points(
    points: Vec<[f32; 2]>,
    grid: &CartesianGrid,
    cells: &CellPolar,
    rule: &LabelRule,
) -> Labels {
    let n = rule.azimuths;
    let mut first = vec![f32::INFINITY; n];
    let mut last = vec![f32::NEG_INFINITY; n];
    let mut occupancy = vec![0u8; grid.len()];
    for p in &points {
        let (r, a) = crate::geometry::to_polar(p[0] as f64, p[1] as f64);
        let b = azimuth_bin(a, n);
        first[b] = first[b].min(r as f32);
        last[b] = last[b].max(r as f32);
        if let Some((row, col)) = grid.cell_of(p[0] as f64, p[1] as f64) {
            occupancy[row * grid.width + col] = 1;
        }
    }
    let half = (0.5 * grid.cell_size_m) as f32;
    let reach = rule.radar_range_m as f32;
    let observability = (0..grid.len())
        .map(|c| {
            let r = cells.range_m[c];
            if r > reach {
                return observability::UNOBSERVED;
            }
            if occupancy[c] == 1 {
                return observability::OBSERVED;
            }
            let b = cells.bin[c] as usize;
            if !first[b].is_finite() {
                observability::PARTIAL
            } else if r + half < first[b] {
                observability::OBSERVED
            } else if r - half <= last[b] {
                observability::PARTIAL
            } else {
                observability::UNOBSERVED
            }
        })
        .collect::<Vec<u8>>();
    for (o, r) in occupancy.iter_mut().zip(&cells.range_m) {
        if *r > reach {
            *o = 0;
        }
    }
    Labels {
        occupancy: CartesianMap::new(*grid, occupancy).expect("one value per cell"),
        observability: CartesianMap::new(*grid, observability).expect("one value per cell"),
        points,
    }
}

/// How far (m) a cell that a low beam crossed must be from an obstacle's cell to be labelled
/// free ([`RuleKind::Map`]): the lidar hits a face at a few points, the truth's outline is
/// every cell the object touches.
pub const LOW_BEAM_MARGIN_M: f64 = 0.3;

/// The obstacle returns of each ray-tracing azimuth bin, nearest first, each with the steepest
/// elevation slope of it and every nearer return.
struct Shadows {
    per_bin: Vec<Vec<(f32, f32)>>,
}

impl Shadows {
    /// Whether a beam of elevation slope `slope` to `range_m` on `bin` is no steeper than an
    /// obstacle return nearer on the bin: it passed under or through it.
    fn hides(&self, bin: usize, range_m: f32, slope: f32) -> bool {
        let returns = &self.per_bin[bin];
        let nearer = returns.partition_point(|r| r.0 < range_m);
        nearer > 0 && returns[nearer - 1].1 >= slope
    }
}

/// Per cell of `labels`' grid, whether an obstacle's cell lies within [`LOW_BEAM_MARGIN_M`]
/// (the lidar hits a face at a few points, the truth's outline is every cell the object
/// touches).
fn near_obstacles(labels: &Labels) -> Vec<bool> {
    let grid = *labels.occupancy.grid();
    let (h, w) = (grid.height, grid.width);
    let m = (LOW_BEAM_MARGIN_M / grid.cell_size_m).ceil() as usize;
    let occupied = labels.occupancy.values();
    (0..grid.len())
        .map(|cell| {
            let (row, col) = (cell / w, cell % w);
            (row.saturating_sub(m)..=(row + m).min(h - 1)).any(|r| {
                (col.saturating_sub(m)..=(col + m).min(w - 1)).any(|c| occupied[r * w + c] > 0)
            })
        })
        .collect()
}

/// Marks free the cells of `labels` that a low beam `crossed`, within `reach_m` of the sensor,
/// unless an obstacle's cell lies within [`LOW_BEAM_MARGIN_M`].
fn free_where_crossed(labels: &mut Labels, crossed: &[bool], cells: &CellPolar, reach_m: f64) {
    let near = near_obstacles(labels);
    for (c, o) in labels.observability.values_mut().iter_mut().enumerate() {
        if crossed[c] && f64::from(cells.range_m[c]) <= reach_m && !near[c] {
            *o = observability::OBSERVED;
        }
    }
}

/// Per ray-tracing azimuth bin (of `azimuths`), how far (m) the radar's beam saw nothing: the
/// near edge of the first [`SILENT_BEAM_DETECTOR`] detection on any radar azimuth of `scan`
/// that the bin spans (the rows nearest its two edges and every row between), infinite where
/// there is none.
fn radar_silence(scan: &PolarScan, azimuths: usize) -> Result<Vec<f32>> {
    let grid = scan.grid();
    let detections = SILENT_BEAM_DETECTOR.detect_polar(scan, DEFAULT_SPAN_DB)?;
    let per_row: Vec<f32> = detections
        .chunks_exact(grid.range_bins)
        .map(|beam| {
            beam.iter()
                .position(|&d| d)
                .map_or(f32::INFINITY, |j| (j as f64 * grid.bin_size_m) as f32)
        })
        .collect();
    let step = grid.azimuth_step_rad();
    let rows = grid.azimuths as i64;
    let row_of = |angle: f64| ((angle - grid.azimuth0_rad) / step).round() as i64;
    Ok((0..azimuths)
        .map(|b| {
            let lo = row_of(b as f64 / azimuths as f64 * std::f64::consts::TAU);
            let hi = row_of((b + 1) as f64 / azimuths as f64 * std::f64::consts::TAU);
            (lo..=hi).map(|i| per_row[i.rem_euclid(rows) as usize]).fold(f32::INFINITY, f32::min)
        })
        .collect())
}

/// Marks free, on the ray-tracing bins with no obstacle return, the cells short of the radar's
/// `silence` on their bin by [`LOW_BEAM_MARGIN_M`] (their far edge), within `reach_m`, unless
/// an obstacle's cell lies within that margin ([`RuleKind::MapSilent`]).
fn free_where_silent(labels: &mut Labels, silence: &[f32], cells: &CellPolar, reach_m: f64) {
    let n = silence.len();
    let mut returns = vec![false; n];
    for p in &labels.points {
        let (_, a) = crate::geometry::to_polar(f64::from(p[0]), f64::from(p[1]));
        returns[azimuth_bin(a, n)] = true;
    }
    let grid = *labels.occupancy.grid();
    let short = (0.5 * grid.cell_size_m + LOW_BEAM_MARGIN_M) as f32;
    let near = near_obstacles(labels);
    for (c, o) in labels.observability.values_mut().iter_mut().enumerate() {
        let (r, b) = (cells.range_m[c], cells.bin[c] as usize);
        if !returns[b] && f64::from(r) <= reach_m && r + short < silence[b] && !near[c] {
            *o = observability::OBSERVED;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule() -> LabelRule {
        LabelRule::paper(50.0)
    }

    #[test]
    fn a_wall_ahead_labels_free_occupied_partial_and_unobserved() {
        let grid = CartesianGrid { width: 200, height: 200, cell_size_m: 0.5 };
        let cells = CellPolar::new(&grid, 720);
        // A wall 20 m ahead across +-5 m, and a second return 30 m ahead on the same azimuths.
        let mut points = Vec::new();
        for k in -50..=50 {
            points.push([20.0, k as f32 * 0.1]);
            points.push([30.0, k as f32 * 0.15]);
        }
        let l = from_points(points, &grid, &cells, &rule());
        let at = |x: f64, y: f64| {
            let (row, col) = grid.cell_of(x, y).unwrap();
            let c = row * grid.width + col;
            (l.occupancy[c], l.observability[c])
        };
        assert_eq!(at(10.0, 0.0), (0, observability::OBSERVED));
        assert_eq!(at(20.0, 0.0), (1, observability::OBSERVED));
        assert_eq!(at(25.0, 0.0), (0, observability::PARTIAL));
        assert_eq!(at(40.0, 0.0), (0, observability::UNOBSERVED));
        // Behind the sensor no return: partially observed; beyond the radar's reach: unobserved.
        assert_eq!(at(-10.0, 0.0).1, observability::PARTIAL);
        assert_eq!(at(-49.0, -49.0).1, observability::UNOBSERVED);
    }

    /// A street seen by the lidars (2 m up): road returns every half metre on every azimuth
    /// (rising ahead at `grade`), a kerb-high box 10 m ahead and a wall 20 m ahead.
    fn street(grade: f64) -> Vec<[f64; 3]> {
        let ground = |x: f64, _y: f64| -2.0 + grade * x;
        let mut points = Vec::new();
        for a in 0..360 {
            let (s, c) = (a as f64).to_radians().sin_cos();
            for k in 2..80 {
                let r = k as f64 * 0.5;
                points.push([r * c, r * s, ground(r * c, r * s)]);
            }
        }
        for k in -25..=25 {
            let y = k as f64 * 0.1;
            points.push([10.0, y, ground(10.0, y) + 0.4]);
            for z in [0.5, 1.5, 2.0] {
                points.push([20.0, y, ground(20.0, y) + z]);
            }
        }
        points
    }

    #[test]
    fn the_map_rule_sees_a_kerb_the_papers_band_passes_over() {
        let grid = CartesianGrid { width: 200, height: 200, cell_size_m: 0.5 };
        let cells = CellPolar::new(&grid, 720);
        for grade in [0.0, 0.06] {
            let at = |rule: &LabelRule, x: f64| {
                let l = rule.label(&street(grade), None, &grid, &cells).unwrap();
                let (row, col) = grid.cell_of(x, 0.0).unwrap();
                let c = row * grid.width + col;
                (l.occupancy[c], l.observability[c])
            };
            let paper = LabelRule::paper(50.0);
            let map = LabelRule { kind: RuleKind::Map, ..paper };
            // The paper's band (1.3 to 3 m above this road) sees the wall only: the kerb is free.
            assert_eq!(at(&paper, 10.0), (0, observability::OBSERVED), "grade {grade}");
            assert_eq!(at(&paper, 20.0), (1, observability::OBSERVED), "grade {grade}");
            // The map rule: the kerb occupied, the road before it free, however the road
            // climbs; behind it the road its beams reached is free too, but not the cell that
            // touches the kerb's.
            assert_eq!(at(&map, 10.0), (1, observability::OBSERVED), "grade {grade}");
            assert_eq!(at(&map, 5.0), (0, observability::OBSERVED), "grade {grade}");
            assert_eq!(at(&map, 15.0), (0, observability::OBSERVED), "grade {grade}");
            assert_eq!(at(&map, 10.3), (0, observability::PARTIAL), "grade {grade}");
            // No road return is an obstacle; every kerb return is.
            let obstacles = map.obstacles(&street(grade));
            assert!(obstacles.iter().all(|p| p[0] == 10.0 || p[0] == 20.0), "grade {grade}");
            assert_eq!(obstacles.iter().filter(|p| p[0] == 10.0).count(), 51, "grade {grade}");
        }
    }

    #[test]
    fn the_map_rule_leaves_the_ground_no_beam_reached_unknown() {
        let grid = CartesianGrid { width: 200, height: 200, cell_size_m: 0.5 };
        let cells = CellPolar::new(&grid, 720);
        let map = LabelRule { kind: RuleKind::Map, ..LabelRule::paper(50.0) };
        // The kerb's shadow: no road return between it and the wall.
        let shadowed: Vec<[f64; 3]> = street(0.0)
            .into_iter()
            .filter(|p| !(p[0] > 10.0 && p[0] < 20.0 && p[1].abs() < 2.5 && p[2] < -1.9))
            .collect();
        let l = map.label(&shadowed, None, &grid, &cells).unwrap();
        let at = |x: f64, y: f64| {
            let (row, col) = grid.cell_of(x, y).unwrap();
            l.observability[row * grid.width + col]
        };
        assert_eq!(at(15.0, 0.0), observability::PARTIAL);
        // Beside the shadow the road was seen.
        assert_eq!(at(15.0, 4.0), observability::OBSERVED);
        // A beam from 2 m up landing on the road 15 m ahead ran below 0.25 m over its last
        // 1.875 m: from (2 - 0.25) / 2 of 15 m on.
        let ring = [[13.0, 0.0, -2.0], [15.0, 0.0, -2.0]];
        let ground = LocalGround::new(&[ring[0], ring[1], [1.0, 0.0, -2.0]]);
        // Alone on its bin it is not traced: a low object's face between two rings looks the
        // same. With the ground seen 2 m nearer, it is.
        let crossed = map.low_beam_cells(&ring[1..], &ground, &grid);
        assert!(!crossed.contains(&true));
        let crossed = map.low_beam_cells(&ring, &ground, &grid);
        let free: Vec<f64> = (0..grid.len())
            .filter(|&c| crossed[c])
            .map(|c| grid.cell_centre_m(c / grid.width, c % grid.width).0)
            .collect();
        let nearest = free.iter().copied().fold(f64::INFINITY, f64::min);
        assert!((12.9..13.3).contains(&nearest), "nearest crossed cell at {nearest} m");
        assert!(free.iter().all(|&x| x <= 15.25), "{free:?}");
        // The 13 m return had no ground before it: only the 15 m beam was traced.
        assert!(!free.iter().any(|&x| x < 12.5), "{free:?}");
    }

    #[test]
    fn the_silent_rule_frees_what_neither_sensor_saw_short_of_the_radars_first_detection() {
        let grid = CartesianGrid { width: 200, height: 200, cell_size_m: 0.5 };
        let cells = CellPolar::new(&grid, 720);
        // Open ground, its rings seen to 8 m, with a wall 20 m to the left.
        let mut points = Vec::new();
        for a in 0..360 {
            let (s, c) = (a as f64).to_radians().sin_cos();
            for k in 2..16 {
                let r = k as f64 * 0.5;
                points.push([r * c, r * s, -2.0]);
            }
        }
        for k in -50..=50 {
            points.push([k as f64 * 0.1, -20.0, -1.0]);
            for j in 0..12 {
                // The road at the wall's foot, by which the rule knows the ground there.
                points.push([k as f64 * 0.1, -17.0 - 0.5 * j as f64, -2.0]);
            }
        }
        // The radar's noise floor, and an echo 30 m ahead on the azimuths within 5 deg of
        // forward (a car below the lidar's beams).
        let polar = crate::geometry::PolarGrid::new(400, 300, 0.3).unwrap();
        let mut values = vec![0.2f32; polar.len()];
        for row in 0..polar.azimuths {
            let deg = polar.azimuth_rad(row).to_degrees();
            if !(5.0..=355.0).contains(&deg) {
                values[row * polar.range_bins + 100] = 0.9;
            }
        }
        let scan = PolarScan::new(polar, values).unwrap();
        let silent = LabelRule { kind: RuleKind::MapSilent, ..LabelRule::paper(50.0) };
        let map = LabelRule { kind: RuleKind::Map, ..silent };
        let l = silent.label(&points, Some(&scan), &grid, &cells).unwrap();
        let m = map.label(&points, Some(&scan), &grid, &cells).unwrap();
        let at = |l: &Labels, x: f64, y: f64| {
            let (row, col) = grid.cell_of(x, y).unwrap();
            let c = row * grid.width + col;
            (l.occupancy[c], l.observability[c])
        };
        // Ahead: the map rule knows nothing past the rings; the silent rule frees the ground
        // short of the echo (by the margin), not the echo's cells or beyond.
        assert_eq!(at(&m, 20.0, 0.0), (0, observability::PARTIAL));
        assert_eq!(at(&l, 20.0, 0.0), (0, observability::OBSERVED));
        assert_eq!(at(&l, 29.2, 0.0), (0, observability::OBSERVED));
        assert_eq!(at(&l, 29.7, 0.0).1, observability::PARTIAL);
        assert_eq!(at(&l, 35.0, 0.0).1, observability::PARTIAL);
        // Behind, the radar saw nothing to its reach: free to the rule's reach, no further.
        assert_eq!(at(&l, -45.0, 0.0), (0, observability::OBSERVED));
        assert_eq!(at(&l, -49.0, -49.0).1, observability::UNOBSERVED);
        // Towards the wall the lidar's ray tracing stands: the same labels, behind it too.
        for y in [-10.0, -20.0, -25.0] {
            assert_eq!(at(&l, 0.0, y), at(&m, 0.0, y), "y = {y}");
        }
        assert_eq!(at(&l, 0.0, -10.0), (0, observability::OBSERVED));
        assert_eq!(at(&l, 0.0, -20.0), (1, observability::OBSERVED));
        assert_eq!(at(&l, 0.0, -25.0).1, observability::UNOBSERVED);
        let e = silent.label(&points, None, &grid, &cells).unwrap_err().to_string();
        assert!(e.contains("reads the radar scan"), "{e}");
    }

    #[test]
    fn rules_are_named_and_checked() {
        assert_eq!("map".parse::<RuleKind>().unwrap(), RuleKind::Map);
        assert_eq!(RuleKind::Paper.to_string(), "paper");
        let e = "lidar".parse::<RuleKind>().unwrap_err().to_string();
        assert!(e.contains("paper, map or map-silent"), "{e}");
        assert_eq!("map-silent".parse::<RuleKind>().unwrap().to_string(), "map-silent");
        let r = LabelRule { kind: RuleKind::Map, obstacle_min_height_m: 0.0, ..rule() };
        assert!(r.validate().is_err());
    }

    #[test]
    fn only_the_three_observability_codes_pass() {
        assert!(observability::check(&[0, 1, 2, 1]).is_ok());
        let e = observability::check(&[0, 1, 3]).unwrap_err().to_string();
        assert!(e.contains("observability[2] is 3, expected 0 (unobserved)"), "{e}");
    }

    #[test]
    fn the_band_is_around_the_lidars() {
        let r = rule();
        assert!(r.in_band(0.0) && r.in_band(-0.7) && r.in_band(1.0));
        assert!(!r.in_band(-0.71) && !r.in_band(1.01));
        assert!(LabelRule { azimuths: 4, ..r }.validate().is_err());
        assert!(LabelRule { band_below_m: f64::NAN, ..r }.validate().is_err());
    }
}
