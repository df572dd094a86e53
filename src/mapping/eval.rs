//! Maps of whole simulated drives, fused from the deep ISM, the CFAR beam ISM and the lidar's
//! labels, scored against the town's true occupancy (`radar-ism-lab map-eval`).
//!
//! The truth is the town's static objects in the truth height band, rasterised by the rule
//! every frame's truth uses ([`crate::sim::lidar::truth`]) on the map's grid. It is scored
//! where the drive could have seen: cells within the radar's reach of some pose, less the
//! inside of objects (a cell of a footprint whose four neighbours are all occupied: no sensor
//! sees into a building, and counting its interior would score the footprints' areas rather
//! than the maps). Moving objects are not in the truth: a map of a drive is a map of what
//! stays. What they leave behind is scored apart: the cells some mover covered during the drive
//! (and no static object does) that the final map still calls occupied, its ghosts.

use super::{BeamModel, Mapper, MapperConfig, lidar_map, truth_detections};
use crate::cfar::{CaCfar, DEFAULT_SPAN_DB};
use crate::error::Result;
use crate::geometry::{CartesianMap, PolarToCartesian};
use crate::model::IsmMap;
use crate::sim::{Frame, Pose, Simulator};
use crate::zoo::{DeepModel, infer};
use rayon::prelude::*;

/// How maps are thresholded and fused.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Thresholds {
    /// Occupied above this probability.
    pub occupied: f32,
    /// Free below this probability.
    pub free: f32,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self { occupied: super::ROS_OCCUPIED_THRESH, free: super::ROS_FREE_THRESH }
    }
}

/// Where the inverse sensor model of a map comes from.
pub enum Source<'a> {
    /// The deep ISM (its p, and its gamma for [`Fusion::gamma_max`]).
    Deep(&'a DeepModel),
    /// CFAR detections along each beam through the textbook beam model.
    Beam {
        /// The detector (1D CA-CFAR along range, as tuned for Table I).
        detector: CaCfar,
        /// Its beam model.
        model: BeamModel,
    },
    /// The lidar's labels (the upper reference).
    Lidar(BeamModel),
    /// Each frame's true occupancy as a perfect range sensor at the radar's bins reports it
    /// ([`super::truth_detections`]) through a beam model: the ceiling of maps whose free space
    /// ends at the first object on a bearing, which the lidar's labels and every beam ISM are.
    LineOfSight(BeamModel),
}

/// One drive's frames with everything a map needs.
pub struct Drive {
    /// The frames, in order.
    pub frames: Vec<Frame>,
    /// The town's true static occupancy on the map's grid.
    pub truth: CartesianMap<u8>,
    /// The same for the objects that reach into the lidar labels' height band (the paper's
    /// 0.7 m below to 1 m above the roof): what the ISMs were trained to call occupied. Lower
    /// objects (bins, cycle racks, low walls, much of a parked car's body) are in `truth` only.
    pub truth_in_label_band: CartesianMap<u8>,
    /// The cells scored.
    pub region: Vec<bool>,
    /// Cells a moving object (traffic, pedestrians) covered in some frame, as the sensors saw
    /// them, and no static object covers.
    pub swept: Vec<bool>,
    /// The map's layout (covering every pose's reach).
    pub map: MapperConfig,
}

impl Drive {
    /// The first `frames` frames of a simulated drive (generated in parallel), the truth and
    /// the scored region on a map of `cell_size_m` covering them.
    pub fn simulate(sim: &Simulator, frames: usize, cell_size_m: f64) -> Result<Self> {
        let frames: Vec<Frame> =
            (0..frames.min(sim.len())).into_par_iter().map(|i| sim.frame(i)).collect();
        let poses: Vec<Pose> = frames.iter().map(|f| f.pose).collect();
        let reach = sim.config().polar.max_range_m();
        let map = MapperConfig::covering(&poses, reach, cell_size_m)?;
        let grid = map.grid();
        // Objects rasterised on the map by the rule every frame's truth uses.
        let lidar = &sim.config().lidar;
        let on_map_in = |band: [f64; 2], objects: &[crate::sim::world::Object]| {
            let objects: Vec<&crate::sim::world::Object> = objects.iter().collect();
            let (centre, north) = (map.centre_m(), std::f64::consts::FRAC_PI_2);
            let cfg = crate::sim::lidar::LidarConfig { truth_band_m: band, ..lidar.clone() };
            crate::sim::lidar::truth(&cfg, &objects, centre, north, &grid)
        };
        let on_map = |objects: &[crate::sim::world::Object]| on_map_in(lidar.truth_band_m, objects);
        let truth = on_map(&sim.world().statics);
        let label_band =
            [lidar.roof_m - lidar.band_below_roof_m, lidar.roof_m + lidar.band_above_roof_m];
        let truth_in_label_band = on_map_in(label_band, &sim.world().statics);
        let mut region = vec![false; grid.len()];
        for p in &poses {
            for_cells_within(&map, p, reach, |k| region[k] = true);
        }
        let (h, w) = (grid.height, grid.width);
        let occupied = |r: usize, c: usize| truth[r * w + c] > 0;
        for r in 1..h.saturating_sub(1) {
            for c in 1..w.saturating_sub(1) {
                if occupied(r, c)
                    && occupied(r - 1, c)
                    && occupied(r + 1, c)
                    && occupied(r, c - 1)
                    && occupied(r, c + 1)
                {
                    region[r * w + c] = false;
                }
            }
        }
        let mut swept = vec![false; grid.len()];
        for i in 0..frames.len() {
            let at = on_map(&sim.movers(i));
            for (k, &m) in at.iter().enumerate() {
                swept[k] |= m > 0 && truth[k] == 0;
            }
        }
        Ok(Self { frames, truth, truth_in_label_band, region, swept, map })
    }

    /// The poses of the frames.
    pub fn poses(&self) -> Vec<Pose> {
        self.frames.iter().map(|f| f.pose).collect()
    }

    /// The ISM maps of every frame from `source` on the model's `sampler` grid.
    pub fn isms(&self, source: &Source<'_>, sampler: &PolarToCartesian) -> Result<Vec<IsmMap>> {
        match source {
            Source::Deep(model) => infer(model, &self.frames),
            Source::Beam { detector, model } => self
                .frames
                .par_iter()
                .map(|f| {
                    let d = detector.detect_polar(&f.scan, DEFAULT_SPAN_DB)?;
                    model.map(&d, sampler)
                })
                .collect(),
            Source::Lidar(model) => {
                self.frames.iter().map(|f| lidar_map(&f.labels, &f.observability, model)).collect()
            }
            Source::LineOfSight(model) => self
                .frames
                .par_iter()
                .map(|f| model.map(&truth_detections(&f.truth, &sampler.polar), sampler))
                .collect(),
        }
    }

    /// The map fused from `isms` (one per frame) with the frames' poses (made noisy by
    /// `how.pose_noise`, if given: the truth stays where it is).
    pub fn fuse(&self, isms: &[IsmMap], how: &Fusion) -> Result<Mapper> {
        let mut m = Mapper::new(MapperConfig {
            gamma_max: how.gamma_max,
            decay: how.decay,
            p_bounds: how.p_bounds,
            hit_p: how.hit_p,
            free_margin_m: how.free_margin_m,
            occlusion_p: how.occlusion_p,
            l_min: how.clamp.map_or(self.map.l_min, |c| c[0]),
            l_max: how.clamp.map_or(self.map.l_max, |c| c[1]),
            ..self.map.clone()
        })?;
        let poses = match &how.pose_noise {
            Some(n) => n.apply(&self.poses()),
            None => self.poses(),
        };
        for (ism, pose) in isms.iter().zip(poses) {
            m.update(ism, pose)?;
        }
        Ok(m)
    }

    /// The counts of a fused map against the truth.
    pub fn score(&self, map: &Mapper, t: Thresholds) -> MapCounts {
        self.score_against(&self.truth, map, t)
    }

    /// The counts of a fused map against `truth` (one of the drive's) in the scored region.
    pub fn score_against(
        &self,
        truth: &CartesianMap<u8>,
        map: &Mapper,
        t: Thresholds,
    ) -> MapCounts {
        let mut c = MapCounts::default();
        let known = map.known();
        for (k, p) in map.probability().into_iter().enumerate() {
            if !self.region[k] {
                continue;
            }
            let truth = truth[k] > 0;
            let occ = known[k] && p > t.occupied;
            c.swept += self.swept[k] as u64;
            c.ghosts += (self.swept[k] && occ) as u64;
            let free = known[k] && p < t.free;
            c.cells += 1;
            c.truth_occupied += truth as u64;
            c.occ_tp += (occ && truth) as u64;
            c.occ_union += (occ || truth) as u64;
            c.free_tp += (free && !truth) as u64;
            c.free_union += (free || !truth) as u64;
            c.wrongly_free += (free && truth) as u64;
            c.unknown += (!occ && !free) as u64;
            if known[k] {
                let b = ((p * CALIBRATION_BINS as f32) as usize).min(CALIBRATION_BINS - 1);
                c.calibration[b].0 += p as f64;
                c.calibration[b].1 += truth as u64 as f64;
                c.calibration[b].2 += 1.0;
            }
        }
        c
    }
}

/// How the frames of a drive are fused.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Fusion {
    /// Drop cells whose gamma exceeds this.
    pub gamma_max: Option<f32>,
    /// Per-frame fade towards the prior.
    pub decay: f32,
    /// Bounds on each frame's p ([`MapperConfig::p_bounds`]).
    pub p_bounds: Option<[f32; 2]>,
    /// Hits win above this p ([`MapperConfig::hit_p`]).
    pub hit_p: Option<f32>,
    /// No free evidence this near a hit ([`MapperConfig::free_margin_m`]).
    pub free_margin_m: f64,
    /// No free evidence beyond the first hit above this p on a bearing
    /// ([`MapperConfig::occlusion_p`]).
    pub occlusion_p: Option<f32>,
    /// Pose errors, as odometry makes them.
    pub pose_noise: Option<PoseNoise>,
    /// The log-odds clamp `[l_min, l_max]` instead of the map's (OctoMap's -2 / 3.5).
    pub clamp: Option<[f32; 2]>,
}

impl From<super::FusionRule> for Fusion {
    /// A model's own fusion (`index.json`'s `map_fusion`), the rest plain.
    fn from(r: super::FusionRule) -> Self {
        Self {
            gamma_max: r.gamma_max,
            hit_p: r.hit_p,
            free_margin_m: r.free_margin_m,
            occlusion_p: r.occlusion_p,
            ..Self::default()
        }
    }
}

/// Odometry-like pose errors: a drift that grows with the distance driven (position along a
/// fixed random direction, heading at a fixed rate) and independent jitter per frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PoseNoise {
    /// Position drift as a fraction of the distance driven.
    pub drift: f64,
    /// Heading drift (degrees per 100 m driven).
    pub heading_drift_deg_per_100m: f64,
    /// Per-frame position jitter (m, one standard deviation per axis).
    pub jitter_m: f64,
    /// Per-frame heading jitter (degrees, one standard deviation).
    pub jitter_deg: f64,
    /// Seed of the errors.
    pub seed: u64,
}

impl PoseNoise {
    /// The poses as a drifting, jittering odometry would report them.
    pub fn apply(&self, poses: &[Pose]) -> Vec<Pose> {
        let mut rng = crate::sim::rng::SimRng::new(self.seed);
        let direction = rng.range(0.0, std::f64::consts::TAU);
        let mut driven = 0.0;
        let mut prev: Option<Pose> = None;
        poses
            .iter()
            .map(|p| {
                if let Some(q) = prev {
                    driven += (p.x_m - q.x_m).hypot(p.y_m - q.y_m);
                }
                prev = Some(*p);
                let off = self.drift * driven;
                Pose {
                    x_m: p.x_m + off * direction.cos() + self.jitter_m * rng.normal(),
                    y_m: p.y_m + off * direction.sin() + self.jitter_m * rng.normal(),
                    heading_rad: p.heading_rad
                        + (self.heading_drift_deg_per_100m * driven / 100.0
                            + self.jitter_deg * rng.normal())
                        .to_radians(),
                }
            })
            .collect()
    }
}

/// Calls `f` with the index of every map cell whose centre lies within `reach_m` of `pose`.
fn for_cells_within(map: &MapperConfig, pose: &Pose, reach_m: f64, mut f: impl FnMut(usize)) {
    let cs = map.cell_size_m;
    let (cx, cy) = ((pose.x_m - map.origin_m[0]) / cs, (pose.y_m - map.origin_m[1]) / cs);
    let n = (reach_m / cs).ceil() as i64 + 1;
    let r2 = (reach_m / cs) * (reach_m / cs);
    for dy in -n..=n {
        for dx in -n..=n {
            let (col, up) = (cx.floor() as i64 + dx, cy.floor() as i64 + dy);
            if col < 0 || up < 0 || col as usize >= map.width || up as usize >= map.height {
                continue;
            }
            let (ex, ey) = (col as f64 + 0.5 - cx, up as f64 + 0.5 - cy);
            if ex * ex + ey * ey <= r2 {
                f((map.height - 1 - up as usize) * map.width + col as usize);
            }
        }
    }
}

/// Reliability bins of the fused probability.
pub const CALIBRATION_BINS: usize = 10;

/// Counts of one or more fused maps against the truth (they add up over drives).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MapCounts {
    /// Scored cells.
    pub cells: u64,
    /// Truly occupied scored cells.
    pub truth_occupied: u64,
    /// Called occupied and occupied.
    pub occ_tp: u64,
    /// Called occupied or occupied.
    pub occ_union: u64,
    /// Called free and free.
    pub free_tp: u64,
    /// Called free or free.
    pub free_union: u64,
    /// Called free but occupied (what a planner would drive into).
    pub wrongly_free: u64,
    /// Called neither.
    pub unknown: u64,
    /// Scored cells a mover covered ([`Drive::swept`]).
    pub swept: u64,
    /// Of them, called occupied.
    pub ghosts: u64,
    /// Per bin of p: sum of p, occupied count, cells (known cells only).
    pub calibration: [(f64, f64, f64); CALIBRATION_BINS],
}

impl MapCounts {
    /// Adds another map's counts.
    pub fn merge(&mut self, o: &MapCounts) {
        self.cells += o.cells;
        self.truth_occupied += o.truth_occupied;
        self.occ_tp += o.occ_tp;
        self.occ_union += o.occ_union;
        self.free_tp += o.free_tp;
        self.free_union += o.free_union;
        self.wrongly_free += o.wrongly_free;
        self.unknown += o.unknown;
        self.swept += o.swept;
        self.ghosts += o.ghosts;
        for (a, b) in self.calibration.iter_mut().zip(&o.calibration) {
            a.0 += b.0;
            a.1 += b.1;
            a.2 += b.2;
        }
    }

    /// The scores.
    pub fn scores(&self) -> MapScores {
        let r = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        let known: f64 = self.calibration.iter().map(|b| b.2).sum();
        let ece = if known == 0.0 {
            0.0
        } else {
            self.calibration.iter().map(|&(p, y, _)| (p - y).abs()).sum::<f64>() / known
        };
        MapScores {
            occupied_iou: r(self.occ_tp, self.occ_union),
            free_iou: r(self.free_tp, self.free_union),
            wrongly_free: r(self.wrongly_free, self.truth_occupied),
            unknown: r(self.unknown, self.cells),
            ghosts: r(self.ghosts, self.swept),
            ece,
            cells: self.cells,
        }
    }
}

/// What a fused map scores.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MapScores {
    /// IoU of the cells called occupied with the truly occupied.
    pub occupied_iou: f64,
    /// IoU of the cells called free with the truly free.
    pub free_iou: f64,
    /// Fraction of truly occupied cells called free.
    pub wrongly_free: f64,
    /// Fraction of scored cells called neither.
    pub unknown: f64,
    /// Fraction of the cells movers covered that the map still calls occupied.
    pub ghosts: f64,
    /// Expected calibration error of the fused p against the truth (known cells).
    pub ece: f64,
    /// Scored cells.
    pub cells: u64,
}

/// 95 % intervals of a map's scores over drives (`[2.5th, 97.5th]` percentiles).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ScoreIntervals {
    /// Of [`MapScores::occupied_iou`].
    pub occupied_iou: [f64; 2],
    /// Of [`MapScores::free_iou`].
    pub free_iou: [f64; 2],
    /// Of [`MapScores::wrongly_free`].
    pub wrongly_free: [f64; 2],
}

/// Intervals of the scores of the maps `a` (one [`MapCounts`] per drive), or of their
/// difference from the maps `b` of the same drives (`a - b`, paired), from a bootstrap that
/// draws whole drives with replacement: the cells of one drive see the same streets and are
/// not independent. Each resample pools the drawn drives' counts, as the point figure does.
pub fn drive_intervals(
    a: &[MapCounts],
    b: Option<&[MapCounts]>,
    resamples: usize,
    seed: u64,
) -> Result<ScoreIntervals> {
    if a.is_empty() || resamples == 0 || b.is_some_and(|b| b.len() != a.len()) {
        return Err(crate::Error::data(format!(
            "drive bootstrap: expected at least one drive, one resample and as many drives of each map, got {} drives, {resamples} resamples and {:?}",
            a.len(),
            b.map(<[MapCounts]>::len)
        )));
    }
    let mut rng = crate::sim::rng::SimRng::new(seed);
    let n = a.len() as u64;
    let scores = |maps: &[MapCounts], picks: &[usize]| {
        let mut pooled = MapCounts::default();
        for &k in picks {
            pooled.merge(&maps[k]);
        }
        let s = pooled.scores();
        [s.occupied_iou, s.free_iou, s.wrongly_free]
    };
    let draws: Vec<[f64; 3]> = (0..resamples)
        .map(|_| {
            let picks: Vec<usize> = (0..a.len()).map(|_| rng.below(n) as usize).collect();
            let x = scores(a, &picks);
            match b {
                Some(b) => {
                    let y = scores(b, &picks);
                    [x[0] - y[0], x[1] - y[1], x[2] - y[2]]
                }
                None => x,
            }
        })
        .collect();
    let interval = |j: usize| {
        let mut v: Vec<f64> = draws.iter().map(|d| d[j]).collect();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        [at(0.025), at(0.975)]
    };
    Ok(ScoreIntervals {
        occupied_iou: interval(0),
        free_iou: interval(1),
        wrongly_free: interval(2),
    })
}

/// The beam models a grid search tries for the CFAR ISM.
pub fn beam_candidates() -> Vec<BeamModel> {
    let mut out = Vec::new();
    for p_occ in [0.6, 0.7, 0.8, 0.9] {
        for p_free in [0.2, 0.3, 0.4, 0.45] {
            for later_detections in [false, true] {
                out.push(BeamModel { p_occ, p_free, later_detections });
            }
        }
    }
    out
}

/// The candidate whose fused maps have the highest mean of occupied and free IoU over
/// `drives` (the training split's, as the detectors were tuned), with its scores.
pub fn tune_beam(
    drives: &[Drive],
    detector: CaCfar,
    sampler: &PolarToCartesian,
    t: Thresholds,
    tried: &(dyn Fn() + Sync),
) -> Result<(BeamModel, MapScores)> {
    // Detections once per frame; each candidate only re-fuses.
    let detections: Vec<Vec<Vec<bool>>> = drives
        .iter()
        .map(|d| {
            d.frames
                .par_iter()
                .map(|f| detector.detect_polar(&f.scan, DEFAULT_SPAN_DB))
                .collect::<Result<Vec<_>>>()
        })
        .collect::<Result<_>>()?;
    let scored: Vec<(BeamModel, MapScores)> = beam_candidates()
        .into_par_iter()
        .map(|model| {
            let mut total = MapCounts::default();
            for (drive, dets) in drives.iter().zip(&detections) {
                let isms =
                    dets.iter().map(|d| model.map(d, sampler)).collect::<Result<Vec<_>>>()?;
                total.merge(&drive.score(&drive.fuse(&isms, &Fusion::default())?, t));
            }
            tried();
            Ok((model, total.scores()))
        })
        .collect::<Result<_>>()?;
    best_mean_iou(scored, "beam-model")
}

/// The candidate of the highest mean of occupied and free IoU (the first of equals).
fn best_mean_iou<T>(scored: Vec<(T, MapScores)>, what: &str) -> Result<(T, MapScores)> {
    let mean = |s: &MapScores| 0.5 * (s.occupied_iou + s.free_iou);
    scored
        .into_iter()
        .reduce(|a, b| if mean(&b.1) > mean(&a.1) { b } else { a })
        .ok_or_else(|| crate::Error::data(format!("no {what} candidates")))
}

/// The bounds a grid search tries for the deep ISM's p ([`MapperConfig::p_bounds`]): none, and
/// OctoMap's 0.4 / 0.7 among its neighbours.
pub fn bound_candidates() -> Vec<Option<[f32; 2]>> {
    let mut out = vec![None];
    for lo in [0.3, 0.4, 0.45] {
        for hi in [0.6, 0.7, 0.8, 0.9] {
            out.push(Some([lo, hi]));
        }
    }
    out
}

/// The bounds on the deep ISM's p whose fused maps have the highest mean of occupied and free
/// IoU over `drives` (`isms`: each drive's ISM maps), the objective [`tune_beam`] tunes the CFAR
/// beam model by, on the same drives; with their scores.
pub fn tune_bounds(
    drives: &[Drive],
    isms: &[Vec<IsmMap>],
    t: Thresholds,
    tried: &(dyn Fn() + Sync),
) -> Result<(Option<[f32; 2]>, MapScores)> {
    let scored: Vec<(Option<[f32; 2]>, MapScores)> = bound_candidates()
        .into_par_iter()
        .map(|p_bounds| {
            let mut total = MapCounts::default();
            for (drive, maps) in drives.iter().zip(isms) {
                let how = Fusion { p_bounds, ..Fusion::default() };
                total.merge(&drive.score(&drive.fuse(maps, &how)?, t));
            }
            tried();
            Ok((p_bounds, total.scores()))
        })
        .collect::<Result<_>>()?;
    best_mean_iou(scored, "bound")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(occ_tp: u64, truth: u64, wrongly_free: u64) -> MapCounts {
        MapCounts {
            cells: 1000,
            truth_occupied: truth,
            occ_tp,
            occ_union: truth + 20,
            free_tp: 500,
            free_union: 900,
            wrongly_free,
            ..MapCounts::default()
        }
    }

    #[test]
    fn drive_intervals_hold_the_pooled_score_and_pair_maps_of_the_same_drives() {
        let a: Vec<MapCounts> =
            (0..12).map(|d| counts(40 + 3 * (d % 4), 100, 10 + d % 5)).collect();
        let pooled = {
            let mut p = MapCounts::default();
            a.iter().for_each(|c| p.merge(c));
            p.scores()
        };
        let i = drive_intervals(&a, None, 400, 7).unwrap();
        assert!(i.occupied_iou[0] < pooled.occupied_iou && pooled.occupied_iou < i.occupied_iou[1]);
        assert!(i.wrongly_free[0] < pooled.wrongly_free && pooled.wrongly_free < i.wrongly_free[1]);
        // A map better by the same margin on every drive: a paired interval that is narrow
        // and excludes zero, though the drives differ among themselves.
        let b: Vec<MapCounts> =
            a.iter().map(|c| MapCounts { occ_tp: c.occ_tp - 5, ..*c }).collect();
        let d = drive_intervals(&a, Some(&b), 400, 7).unwrap();
        assert!(d.occupied_iou[0] > 0.0, "{d:?}");
        assert!(d.occupied_iou[1] - d.occupied_iou[0] < i.occupied_iou[1] - i.occupied_iou[0]);
        assert_eq!(d.wrongly_free, [0.0, 0.0]);
        assert!(drive_intervals(&a, Some(&b[1..]), 10, 1).is_err());
        assert!(drive_intervals(&[], None, 10, 1).is_err());
    }
    use crate::sim::{Dataset, SimConfig, Split};

    #[test]
    fn pose_noise_drifts_with_the_distance_driven() {
        let straight: Vec<Pose> =
            (0..11).map(|i| Pose { x_m: 10.0 * i as f64, y_m: 0.0, heading_rad: 0.0 }).collect();
        let n = PoseNoise {
            drift: 0.02,
            heading_drift_deg_per_100m: 1.0,
            jitter_m: 0.0,
            jitter_deg: 0.0,
            seed: 3,
        };
        let noisy = n.apply(&straight);
        assert_eq!(noisy[0], straight[0], "no error before the car has moved");
        let err = (noisy[10].x_m - 100.0).hypot(noisy[10].y_m);
        assert!((err - 2.0).abs() < 1e-9, "2 % of 100 m: {err}");
        assert!((noisy[10].heading_rad - 1f64.to_radians()).abs() < 1e-12);
        let jittery = PoseNoise { jitter_m: 0.5, ..n }.apply(&straight);
        assert_ne!(jittery, noisy);
    }

    #[test]
    fn counts_add_up_and_score_a_perfect_map_perfectly() {
        let mut c = MapCounts {
            cells: 10,
            truth_occupied: 2,
            occ_tp: 2,
            occ_union: 2,
            free_tp: 8,
            free_union: 8,
            ..Default::default()
        };
        c.calibration[9] = (2.0, 2.0, 2.0);
        c.calibration[0] = (0.0, 0.0, 8.0);
        let s = c.scores();
        assert_eq!(
            (s.occupied_iou, s.free_iou, s.wrongly_free, s.unknown, s.ece),
            (1.0, 1.0, 0.0, 0.0, 0.0)
        );
        let mut twice = c;
        twice.merge(&c);
        assert_eq!(twice.cells, 20);
        assert_eq!(twice.scores().occupied_iou, 1.0);
    }

    #[test]
    fn a_drive_maps_close_to_its_lidar_map_and_movers_sweep_cells_apart_from_the_truth() {
        let cfg = SimConfig { frames_per_drive: 6, ..SimConfig::default() };
        let sim = Dataset::new(cfg.clone(), Split::Test, 0).unwrap().drive(0).unwrap();
        let d = Drive::simulate(&sim, 6, 0.3).unwrap();
        let sampler = PolarToCartesian::new(cfg.polar, cfg.cartesian);
        let t = Thresholds::default();
        let lidar_model = BeamModel { p_occ: 0.9, p_free: 0.2, later_detections: false };
        let lidar = d
            .fuse(&d.isms(&Source::Lidar(lidar_model), &sampler).unwrap(), &Fusion::default())
            .unwrap();
        let beam = Source::Beam {
            detector: CaCfar { guard: 1, train: 32, pfa: 1e-3 },
            model: BeamModel { p_occ: 0.8, p_free: 0.2, later_detections: true },
        };
        let cfar = d.fuse(&d.isms(&beam, &sampler).unwrap(), &Fusion::default()).unwrap();
        let (ls, cs) = (d.score(&lidar, t).scores(), d.score(&cfar, t).scores());
        // Against each other: what the lidar map calls free, the radar map seldom calls
        // occupied, and what it calls occupied, the radar map seldom calls free.
        let (lp, cp) = (lidar.probability(), cfar.probability());
        let (lk, ck) = (lidar.known(), cfar.known());
        let both = |a: &dyn Fn(usize) -> bool, b: &dyn Fn(usize) -> bool| {
            let n = (0..lp.len()).filter(|&k| d.region[k] && a(k)).count();
            let m = (0..lp.len()).filter(|&k| d.region[k] && a(k) && b(k)).count();
            (m as f64 / n.max(1) as f64, n)
        };
        let (free_called_occ, lidar_free) =
            both(&|k| lk[k] && lp[k] < t.free, &|k| ck[k] && cp[k] > t.occupied);
        let (occ_called_free, lidar_occ) =
            both(&|k| lk[k] && lp[k] > t.occupied, &|k| ck[k] && cp[k] < t.free);
        // A map fused with every heading turned half round must agree far less: the agreement
        // is the poses', not chance.
        let turned: Vec<Pose> = d
            .poses()
            .iter()
            .map(|p| Pose { heading_rad: p.heading_rad + std::f64::consts::PI, ..*p })
            .collect();
        let mut wrong = Mapper::new(d.map.clone()).unwrap();
        for (ism, &p) in d.isms(&beam, &sampler).unwrap().iter().zip(&turned) {
            wrong.update(ism, p).unwrap();
        }
        let (wp, wk) = (wrong.probability(), wrong.known());
        let lidar_occupied = |k: usize| lk[k] && lp[k] > t.occupied;
        let (agree, _) = both(&lidar_occupied, &|k| ck[k] && cp[k] > t.occupied);
        let (agree_wrong, _) = both(&lidar_occupied, &|k| wk[k] && wp[k] > t.occupied);
        assert!(lidar_free > 1000 && lidar_occ > 100, "{lidar_free} free, {lidar_occ} occupied");
        assert!(free_called_occ < 0.12, "{free_called_occ} of the lidar's free called occupied");
        assert!(occ_called_free < 0.15, "{occ_called_free} of the lidar's occupied called free");
        assert!(
            agree > 3.0 * agree_wrong,
            "agreement {agree}, with the poses turned {agree_wrong}"
        );
        assert!(ls.occupied_iou > cs.occupied_iou, "the lidar map is the upper reference");
        // Movers leave cells apart from the truth; the lidar map, fused from instants that each
        // see them where they are, keeps few of them.
        let swept = d.swept.iter().filter(|&&s| s).count();
        assert!(swept > 100, "{swept} cells swept by movers");
        assert!((0..d.swept.len()).all(|k| !(d.swept[k] && d.truth[k] > 0)));
        assert!(ls.ghosts < 0.2, "the lidar map keeps {} of the movers' cells", ls.ghosts);
    }

    #[test]
    fn the_region_covers_the_reach_and_leaves_out_the_inside_of_buildings() {
        let cfg = SimConfig { frames_per_drive: 4, ..SimConfig::default() };
        let sim = Dataset::new(cfg, Split::Test, 0).unwrap().drive(0).unwrap();
        let d = Drive::simulate(&sim, 2, 1.0).unwrap();
        let g = d.map.grid();
        assert_eq!(d.truth.len(), g.len());
        // Cells whose centre is within reach of a pose, found independently of the region's
        // own loop: their count is the area of the two discs' union (to a ring of cells along
        // its edge), and the region is them less the cells inside buildings.
        let poses: Vec<Pose> = d.frames.iter().map(|f| f.pose).collect();
        let reach = sim.config().polar.max_range_m();
        let cs = d.map.cell_size_m;
        let near = |k: usize| {
            let (row, col) = (k / g.width, k % g.width);
            let x = d.map.origin_m[0] + (col as f64 + 0.5) * cs;
            let y = d.map.origin_m[1] + ((g.height - 1 - row) as f64 + 0.5) * cs;
            poses.iter().any(|p| (x - p.x_m).hypot(y - p.y_m) <= reach)
        };
        let within: Vec<bool> = (0..g.len()).map(near).collect();
        let count = within.iter().filter(|&&w| w).count() as f64 * cs * cs;
        let gap = (poses[0].x_m - poses[1].x_m).hypot(poses[0].y_m - poses[1].y_m);
        let lens = 2.0 * reach * reach * (gap / (2.0 * reach)).acos()
            - 0.5 * gap * (4.0 * reach * reach - gap * gap).sqrt();
        let union = 2.0 * std::f64::consts::PI * reach * reach - lens;
        let ring = 2.0 * std::f64::consts::PI * reach * cs;
        assert!((count - union).abs() < ring, "{count} m2 within reach, the union is {union} m2");
        let outside = (0..g.len()).filter(|&k| d.region[k] && !within[k]).count();
        assert!(outside <= 10, "{outside} scored cells beyond the reach");
        let interior = (0..g.len()).filter(|&k| within[k] && !d.region[k]).count();
        let buildings = (0..g.len()).filter(|&k| within[k] && d.truth[k] > 0).count();
        assert!(interior <= buildings, "only occupied cells are left out");
        assert!(interior > 0, "building interiors are left out");
    }
}
