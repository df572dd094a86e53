//! Real radar + lidar drives in the public datasets' own layouts (Oxford Radar RobotCar,
//! Boreas, RADIATE), read into one shape ([`Drive`]), labelled with the paper's rule
//! ([`label_scan`], through [`crate::labels`]), and written back by the simulator's exporter
//! (`radar-ism simulate --export`) so that the whole path is tested on drives whose labels
//! are known.
//!
//! One frame convention inside: the **radar frame**, x forward, y right, z down (Navtech's,
//! Oxford's and Boreas'; heights are `-z`), the Cartesian grid's x and y. Each reader turns its
//! dataset's frames into it; each exporter writes the dataset's own.

pub mod boreas;
pub mod export;
pub mod folder;
pub mod oxford;
pub mod radiate;
pub mod rigid;

pub(crate) use crate::error::read_file as read;
use crate::error::{Error, Result};
use crate::geometry::{CartesianGrid, CartesianMap, PolarGrid, PolarScan};
use crate::labels::{CellPolar, LabelRule, Labels};
use crate::navtech::NavtechScan;
use rigid::{PoseTrack, Se3};
use std::path::{Path, PathBuf};

pub use crate::navtech::DatasetKind;

/// A file of a drive and its time (UNIX microseconds).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stamped {
    /// The time: a radar scan's file time, a lidar sweep's reference time.
    pub timestamp_us: i64,
    /// The file.
    pub path: PathBuf,
}

/// One lidar of a drive.
#[derive(Debug, Clone)]
pub struct Lidar {
    /// Its name in the dataset (`velodyne_left`, `lidar`, `velo_lidar`).
    pub name: String,
    /// Its sweeps, in increasing time.
    pub sweeps: Vec<Stamped>,
    /// `T_radar_lidar`: lidar points into the radar frame (x forward, y right, z down).
    pub radar_from_lidar: Se3,
}

/// A lidar return in its lidar's frame, with the time it was measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LidarPoint {
    /// Position (m) in the lidar's frame.
    pub p: [f64; 3],
    /// UNIX microseconds.
    pub t_us: i64,
}

/// A drive: its radar scans, its lidars and (where the dataset has them) the radar's poses.
#[derive(Debug, Clone)]
pub struct Drive {
    /// Which layout.
    pub kind: DatasetKind,
    /// The drive's folder.
    pub root: PathBuf,
    /// Radar scans, in increasing time.
    pub radar: Vec<Stamped>,
    /// The lidars.
    pub lidars: Vec<Lidar>,
    /// `T_world_radar` over time, for motion compensation; `None` where the dataset has no poses
    /// (RADIATE): then each sweep is taken as it is, as its SDK does.
    pub radar_poses: Option<PoseTrack>,
}

impl Drive {
    /// Opens the drive in `dir` in `kind`'s layout.
    pub fn open(kind: DatasetKind, dir: &Path) -> Result<Self> {
        Self::open_with(kind, dir, None)
    }

    /// [`Drive::open`] with a calibration file for layouts whose drives come without one
    /// (RADIATE's `config/default-calib.yaml`; the others carry their own and refuse one).
    pub fn open_with(kind: DatasetKind, dir: &Path, calibration: Option<&Path>) -> Result<Self> {
        if calibration.is_some() && kind != DatasetKind::Radiate {
            return Err(Error::param(
                "calib",
                "no calibration file: Oxford and Boreas drives carry their own extrinsics",
                kind,
            ));
        }
        let drive = match kind {
            DatasetKind::Oxford => oxford::open(dir)?,
            DatasetKind::Boreas => boreas::open(dir)?,
            DatasetKind::Radiate => radiate::open(dir, calibration)?,
        };
        if drive.radar.is_empty() {
            return Err(Error::data(format!("{}: no radar scans found", dir.display())));
        }
        if drive.lidars.iter().all(|l| l.sweeps.is_empty()) {
            return Err(Error::data(format!("{}: no lidar sweeps found", dir.display())));
        }
        Ok(drive)
    }

    /// Reads radar scan `index`.
    pub fn read_radar(&self, index: usize) -> Result<NavtechScan> {
        let s = &self.radar[index];
        match self.kind {
            DatasetKind::Oxford => oxford::read_radar(s),
            DatasetKind::Boreas => boreas::read_radar(s),
            DatasetKind::Radiate => radiate::read_radar(s),
        }
    }

    /// Reads sweep `sweep` of lidar `lidar`.
    pub fn read_sweep(&self, lidar: usize, sweep: usize) -> Result<Vec<LidarPoint>> {
        let s = &self.lidars[lidar].sweeps[sweep];
        match self.kind {
            DatasetKind::Oxford => oxford::read_sweep(s),
            DatasetKind::Boreas => boreas::read_sweep(s),
            DatasetKind::Radiate => radiate::read_sweep(s),
        }
    }

    /// The `count` sweeps of each lidar nearest in time to `t_us`: `(lidar, sweep)` pairs.
    pub fn sweeps_near(&self, t_us: i64, count: usize) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for (l, lidar) in self.lidars.iter().enumerate() {
            let mut by_gap: Vec<usize> = (0..lidar.sweeps.len()).collect();
            by_gap.sort_by_key(|&k| ((lidar.sweeps[k].timestamp_us - t_us).abs(), k));
            out.extend(by_gap.into_iter().take(count).map(|k| (l, k)));
        }
        out
    }
}

/// A Navtech radar's rotation period (4 Hz), for the rows' times of a resampled scan.
pub const NAVTECH_ROTATION_US: i64 = 250_000;

/// What `label` does with one scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelOptions {
    /// The labelling rule: the paper's, or the map rule ([`crate::labels::RuleKind`]).
    pub rule: LabelRule,
    /// Sweeps of each lidar merged per radar scan (the nearest in time).
    pub sweeps: usize,
    /// Most time (microseconds) between a radar scan and a sweep used for it.
    pub max_gap_us: i64,
}

impl LabelOptions {
    /// The paper's (section V): band 0.7 m below to 1 m above the lidars, the nearest sweep of
    /// each lidar, at most 0.2 s away (two periods of a 10 Hz lidar).
    pub fn paper(radar_range_m: f64) -> Self {
        Self { rule: LabelRule::paper(radar_range_m), sweeps: 1, max_gap_us: 200_000 }
    }
}

/// A labelled radar scan: the scan on the model's polar grid and the paper's labels.
#[derive(Debug, Clone)]
pub struct LabelledScan {
    /// The radar scan's time.
    pub timestamp_us: i64,
    /// The scan resampled to the model's polar grid.
    pub scan: PolarScan,
    /// The labels on the model's Cartesian grid.
    pub labels: Labels,
    /// The sweeps used: `(lidar name, sweep time)`.
    pub sweeps: Vec<(String, i64)>,
    /// The radar's pose in the world when the scan was taken, where the drive has poses.
    pub pose: Option<Se3>,
}

/// The row whose beam points nearest to `azimuth_rad` (radar frame, clockwise from forward),
/// among `rows`: a scan's valid rows as `(azimuth, row)` by increasing azimuth.
fn nearest_row(rows: &[(f64, usize)], azimuth_rad: f64) -> usize {
    let a = azimuth_rad.rem_euclid(std::f64::consts::TAU);
    let k = rows.partition_point(|r| r.0 < a);
    let before = if k == 0 { rows.len() - 1 } else { k - 1 };
    let after = k % rows.len();
    let gap = |i: usize| {
        let d = (rows[i].0 - a).abs();
        d.min(std::f64::consts::TAU - d)
    };
    if gap(before) <= gap(after) { rows[before].1 } else { rows[after].1 }
}

/// The paper's labels for radar scan `index` of `drive`, on `cartesian` (`cells` its lookup),
/// with the scan resampled onto `polar`.
///
/// Every point of the nearest sweeps is moved into the radar frame at the time of the radar
/// azimuth that sees it (the paper's ego-motion compensation "such that the Cartesian map
/// corresponds to the time stamps of each radar azimuth"): `p = T_world_radar(t_azimuth)^-1
/// T_world_radar(t_point) T_radar_lidar p_lidar`. Heights are measured from the lidars
/// (the paper's band is about the roof, where they sit), rays traced from the radar.
pub fn label_scan(
    drive: &Drive,
    index: usize,
    polar: &PolarGrid,
    cartesian: &CartesianGrid,
    cells: &CellPolar,
    options: &LabelOptions,
) -> Result<LabelledScan> {
    let radar = drive.read_radar(index)?;
    let t_scan = drive.radar[index].timestamp_us;
    let scan = radar.to_polar_grid(polar)?;
    let mut rows: Vec<(f64, usize)> =
        (0..radar.rows()).filter(|&i| radar.valid[i]).map(|i| (radar.azimuth_rad(i), i)).collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let scan_pose = match &drive.radar_poses {
        Some(track) => Some(track.at(t_scan)?),
        None => None,
    };
    // Every point with its height above the lidars; the rule picks the obstacles.
    let mut cloud = Vec::new();
    let mut used = Vec::new();
    for (l, k) in drive.sweeps_near(t_scan, options.sweeps) {
        let lidar = &drive.lidars[l];
        let sweep = &lidar.sweeps[k];
        if (sweep.timestamp_us - t_scan).abs() > options.max_gap_us {
            continue;
        }
        used.push((lidar.name.clone(), sweep.timestamp_us));
        // The lidar's height in the radar frame: the band is about it.
        let lidar_height = -lidar.radar_from_lidar.translation.vector.z;
        let points = drive.read_sweep(l, k)?;
        let mut pose_at = PoseCache::default();
        for point in points {
            let mut p = rigid::apply(&lidar.radar_from_lidar, point.p);
            if let (Some(track), Some(scan_pose)) = (&drive.radar_poses, &scan_pose) {
                let world = rigid::apply(&pose_at.get(track, point.t_us)?, p);
                // First into the scan's frame to find the azimuth that sees it, then into the
                // radar frame at that azimuth's time.
                let q = rigid::apply(&scan_pose.inverse(), world);
                let mut row = nearest_row(&rows, q[1].atan2(q[0]));
                // Then to the fixed point: the azimuth seen from where the radar was at that
                // row's time may be another row's (the radar moves while it turns).
                for _ in 0..3 {
                    p = rigid::apply(
                        &pose_at.get(track, radar.timestamps_us[row])?.inverse(),
                        world,
                    );
                    let next = nearest_row(&rows, p[1].atan2(p[0]));
                    if next == row {
                        break;
                    }
                    row = next;
                }
            }
            cloud.push([p[0], p[1], -p[2] - lidar_height]);
        }
    }
    if used.is_empty() {
        return Err(Error::data(format!(
            "radar scan at {t_scan} us: no lidar sweep within {} ms",
            options.max_gap_us / 1000
        )));
    }
    let labels = options.rule.label(&cloud, Some(&scan), cartesian, cells)?;
    Ok(LabelledScan { timestamp_us: t_scan, scan, labels, sweeps: used, pose: scan_pose })
}

/// Poses looked up by time, remembered: the points of a sweep share a few hundred times.
#[derive(Default)]
struct PoseCache {
    entries: std::collections::HashMap<i64, Se3>,
}

impl PoseCache {
    fn get(&mut self, track: &PoseTrack, t_us: i64) -> Result<Se3> {
        if let Some(p) = self.entries.get(&t_us) {
            return Ok(*p);
        }
        let p = track.at(t_us)?;
        self.entries.insert(t_us, p);
        Ok(p)
    }
}

/// The radar frame's pose in the simulator's town (x east, y north, z up) for a simulated
/// pose: forward along the heading, y to its right, z down.
pub fn radar_in_town(pose: &crate::sim::Pose) -> Se3 {
    let (s, c) = pose.heading_rad.sin_cos();
    let m = nalgebra::Matrix4::new(
        c, s, 0.0, pose.x_m, //
        s, -c, 0.0, pose.y_m, //
        0.0, 0.0, -1.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    );
    rigid::from_matrix(&m, "a simulated pose").expect("a proper rotation")
}

/// Files of `dir` whose name is `<digits>.<extension>`, by their number: the datasets name
/// scans by timestamp or frame number. Two names of one number (`1.png`, `0001.png`) are
/// refused: their outputs would share a name.
pub fn numbered_files(dir: &Path, extension: &str) -> Result<Vec<(i64, PathBuf)>> {
    let mut out = Vec::new();
    for (stem, path) in digit_stems(dir, extension)? {
        let n = stem.parse::<i64>().map_err(|_| {
            Error::data(format!("{}: a file number of more than 18 digits", path.display()))
        })?;
        out.push((n, path));
    }
    sorted_without_twins(out)
}

/// Files of `dir` named by their UNIX time, as Oxford's and Boreas' are, with that time in
/// microseconds. As pyboreas' `get_time_from_filename` reads a name, its first ten digits are
/// seconds and the rest a decimal fraction: 16 digits are microseconds (both datasets), 19
/// nanoseconds (cut to microseconds). A name of fewer than ten digits is no UNIX time (a frame
/// number, or a time in other units) and is refused rather than read as 1970.
pub fn timestamped_files(dir: &Path, extension: &str) -> Result<Vec<(i64, PathBuf)>> {
    let mut out = Vec::new();
    for (stem, path) in digit_stems(dir, extension)? {
        out.push((unix_time_us_of_stem(&stem, &path)?, path));
    }
    sorted_without_twins(out)
}

/// A file name's UNIX time in microseconds (pyboreas' reading: ten digits of seconds, then a
/// decimal fraction).
pub fn unix_time_us_of_stem(stem: &str, path: &Path) -> Result<i64> {
    if stem.len() < 10 || !stem.bytes().all(|b| b.is_ascii_digit()) {
        return Err(Error::data(format!(
            "{}: expected a file named by its UNIX time (at least ten digits of seconds, as Oxford's and Boreas' microsecond names), got \"{stem}\"",
            path.display()
        )));
    }
    let seconds: i64 = stem[..10].parse().expect("ten ascii digits");
    let fraction = &stem[10..];
    let micros: i64 =
        format!("{:0<6}", &fraction[..fraction.len().min(6)]).parse().expect("six ascii digits");
    Ok(seconds * 1_000_000 + micros)
}

/// The stems of `dir`'s `<digits>.<extension>` files (other names are not scans and are left).
fn digit_stems(dir: &Path, extension: &str) -> Result<Vec<(String, PathBuf)>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir.display(), e))?;
    let mut out = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir.display(), e))?.path();
        let Some(stem) = path.file_stem().and_then(|s| s.to_str()) else { continue };
        // `.PNG` as well as `.png`: a copy through another file system may change the case.
        if !path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case(extension))
        {
            continue;
        }
        if !stem.is_empty() && stem.bytes().all(|b| b.is_ascii_digit()) {
            out.push((stem.to_string(), path));
        }
    }
    Ok(out)
}

fn sorted_without_twins(mut files: Vec<(i64, PathBuf)>) -> Result<Vec<(i64, PathBuf)>> {
    files.sort();
    if let Some(w) = files.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(Error::data(format!(
            "{} and {} name the same time or number ({}): one of them must go",
            w[0].1.display(),
            w[1].1.display(),
            w[0].0
        )));
    }
    Ok(files)
}

/// What a labelling run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LabelRun {
    /// Scans labelled now.
    pub labelled: usize,
    /// Scans of the shard found finished (their entry written) and skipped.
    pub skipped: usize,
}

/// Labels the radar scans of `drive` that belong to `shard` into the labelled-folder layout
/// under `out` ([`folder`]), calling `done` after each. Stems are the scans' times, so outputs
/// sort as the drive runs. Each scan's files are written atomically and its manifest entry
/// (`<stem>.entry.json`) last: a scan whose entry exists is finished and skipped, so a killed
/// run restarts where it stopped. The shard's manifest (`manifest.json`, or
/// `manifest.shard-K-of-N.json` for [`crate::shards::merge`]) lists its scans.
#[allow(clippy::too_many_arguments)]
pub fn label_drive(
    drive: &Drive,
    out: &Path,
    polar: &PolarGrid,
    cartesian: &CartesianGrid,
    options: &LabelOptions,
    shard: crate::shards::Shard,
    done: &(dyn Fn() + Sync),
) -> Result<LabelRun> {
    use rayon::prelude::*;
    options.rule.validate()?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out.display(), e))?;
    let cells = CellPolar::new(cartesian, options.rule.azimuths);
    let t0 = drive.radar[0].timestamp_us;
    let origin = drive.radar_poses.as_ref().map(|t| t.at(t0)).transpose()?;
    let mine: Vec<usize> = (0..drive.radar.len())
        .filter(|&i| {
            let name = drive.radar[i].path.file_name().map(|n| n.to_string_lossy().into_owned());
            shard.owns(&name.unwrap_or_default())
        })
        .collect();
    let labelling = serde_json::json!({
        "rule": options.rule.kind,
        "obstacle_min_height_m": options.rule.obstacle_min_height_m,
        "band_below_m": options.rule.band_below_m,
        "band_above_m": options.rule.band_above_m,
        "azimuths": options.rule.azimuths,
        "radar_range_m": options.rule.radar_range_m,
        "sweeps_per_lidar": options.sweeps,
        "max_gap_us": options.max_gap_us,
        "motion_compensated": drive.radar_poses.is_some(),
    });
    // What a scan's files depend on: a finished scan is kept on a rerun only if they are the
    // same (a rerun with another band or grid labels it again instead of mixing two rules).
    let settings =
        serde_json::json!({ "labelling": labelling, "polar": polar, "cartesian": cartesian });
    let results = mine
        .into_par_iter()
        .map(|i| -> Result<(serde_json::Value, bool)> {
            let stem = drive.radar[i].timestamp_us.to_string();
            let entry_path = out.join(format!("{stem}.entry.json"));
            if let Ok(bytes) = read(&entry_path)
                && let Ok(entry) = serde_json::from_slice::<serde_json::Value>(&bytes)
                && entry["settings"] == settings
            {
                let mut entry = entry;
                // The manifest lists a frame's files, as a fresh run's does.
                if let Some(o) = entry.as_object_mut() {
                    o.remove("settings");
                }
                done();
                return Ok((entry, false));
            }
            let l = label_scan(drive, i, polar, cartesian, &cells, options)?;
            // Poses relative to the drive's first scan, in the maps' convention (x forward of
            // the first scan, y to its left, heading counter-clockwise).
            let pose = match (&l.pose, &origin) {
                (Some(p), Some(o)) => {
                    let rel = o.inverse() * p;
                    let t = rel.translation.vector;
                    Some(crate::sim::Pose { x_m: t.x, y_m: -t.y, heading_rad: -rigid::yaw(&rel) })
                }
                _ => None,
            };
            let mut entry = folder::write_frame(
                out,
                &folder::FrameFiles {
                    stem: &stem,
                    scan: &l.scan,
                    scan_time_us: (l.timestamp_us, NAVTECH_ROTATION_US),
                    labels: &l.labels.occupancy,
                    observability: &l.labels.observability,
                    truth: None,
                    pose,
                    timestamp_s: (l.timestamp_us - t0) as f64 * 1e-6,
                },
            )?;
            entry["source"] = serde_json::json!({
                "radar": drive.radar[i].path.file_name().map(|n| n.to_string_lossy().into_owned()),
                "sweeps": l.sweeps.iter().map(|(n, t)| serde_json::json!({"lidar": n, "timestamp_us": t})).collect::<Vec<_>>(),
            });
            let text = serde_json::to_string_pretty(&{
                let mut saved = entry.clone();
                saved["settings"] = settings.clone();
                saved
            })
            .expect("json");
            crate::files::write_atomic(&entry_path, text.as_bytes())?;
            done();
            Ok((entry, true))
        })
        .collect::<Result<Vec<_>>>()?;
    let labelled = results.iter().filter(|r| r.1).count();
    let skipped = results.len() - labelled;
    let mut entries: Vec<serde_json::Value> = results.into_iter().map(|r| r.0).collect();
    crate::shards::sort_entries(&mut entries, "scan_png");
    let mut header = serde_json::Map::new();
    header.insert("dataset".into(), drive.kind.to_string().into());
    // The drive folder's name, not its path: shards on other machines mount it elsewhere.
    let name = drive.root.file_name().map(|n| n.to_string_lossy().into_owned());
    header.insert("source".into(), name.unwrap_or_default().into());
    header.insert("labelling".into(), labelling);
    folder::write_manifest_as(
        out,
        &shard.summary_name("manifest.json"),
        header,
        polar,
        cartesian,
        entries,
    )?;
    Ok(LabelRun { labelled, skipped })
}

/// Labelled frames to score or train on: a simulated split ([`crate::sim::Dataset`]) or
/// labelled folders ([`Folders`]), read the same way by `eval` and `train`.
pub trait FrameSource: Sync {
    /// The scans' polar grid and the labels' Cartesian grid.
    fn grids(&self) -> (PolarGrid, CartesianGrid);
    /// Number of frames (`None`: as many as asked, the simulator).
    fn count(&self) -> Option<usize>;
    /// Frame `index`.
    fn frame(&self, index: usize) -> Result<crate::sim::Frame>;
    /// Whether frames carry the true occupancy (the simulator's), not only lidar labels.
    fn has_truth(&self) -> bool;
    /// The drive frame `index` belongs to (frames of one drive see the same streets: a
    /// bootstrap resamples them together).
    fn drive(&self, index: usize) -> usize;
}

impl FrameSource for crate::sim::Dataset {
    fn grids(&self) -> (PolarGrid, CartesianGrid) {
        (self.config.polar, self.config.cartesian)
    }
    fn count(&self) -> Option<usize> {
        None
    }
    fn frame(&self, index: usize) -> Result<crate::sim::Frame> {
        crate::sim::Dataset::frame(self, index)
    }
    fn has_truth(&self) -> bool {
        true
    }
    fn drive(&self, index: usize) -> usize {
        index / self.config.frames_per_drive
    }
}

/// One or more labelled folders (`simulate` or `label` output) as one sequence of frames.
#[derive(Debug, Clone)]
pub struct Folders {
    folders: Vec<folder::LabelledFolder>,
    starts: Vec<usize>,
    total: usize,
    truth: bool,
}

/// `dir` if it holds a `manifest.json`, else its folders that do (sorted), else an error
/// saying what was looked for.
fn labelled_folders(dir: &Path) -> Result<Vec<PathBuf>> {
    if dir.join("manifest.json").exists() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir.display(), e))?;
    let mut inside: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("manifest.json").is_file())
        .collect();
    inside.sort();
    if inside.is_empty() {
        return Err(Error::data(format!(
            "{}: no manifest.json here or in its folders (a folder `label` or `simulate` wrote)",
            dir.display()
        )));
    }
    Ok(inside)
}

impl Folders {
    /// Opens `dirs`, each a labelled folder or a folder of them (what `label` writes for a
    /// folder of drives: one labelled folder per drive); all must share one pair of grids, and
    /// none may be named twice (its frames would count twice).
    pub fn open(dirs: &[PathBuf]) -> Result<Self> {
        if dirs.is_empty() {
            return Err(Error::param("data", "at least one labelled folder", "none"));
        }
        let mut labelled: Vec<PathBuf> = Vec::new();
        for d in dirs {
            labelled.extend(labelled_folders(d)?);
        }
        let mut seen = std::collections::HashSet::new();
        for d in &labelled {
            if !seen.insert(std::fs::canonicalize(d).unwrap_or_else(|_| d.clone())) {
                return Err(Error::param(
                    "data",
                    "each labelled folder once",
                    format!("{} twice", d.display()),
                ));
            }
        }
        let folders =
            labelled.iter().map(|d| folder::LabelledFolder::open(d)).collect::<Result<Vec<_>>>()?;
        let first = (folders[0].polar, folders[0].cartesian);
        if let Some(f) = folders.iter().find(|f| (f.polar, f.cartesian) != first) {
            return Err(Error::data(format!(
                "{}: its grids ({:?}, {:?}) differ from {}'s ({:?}, {:?})",
                f.dir.display(),
                f.polar,
                f.cartesian,
                folders[0].dir.display(),
                first.0,
                first.1
            )));
        }
        let mut starts = Vec::new();
        let mut total = 0;
        for f in &folders {
            starts.push(total);
            total += f.len();
        }
        // Truth only where every frame of every folder has it (checked on the first of each).
        let truth =
            folders.iter().all(|f| f.frame(0).map(|fr| fr.truth.is_some()).unwrap_or(false));
        Ok(Self { folders, starts, total, truth })
    }

    /// Checks that the folders' grids are `polar` and `cartesian` (a model's), naming both.
    pub fn expect_grids(&self, polar: &PolarGrid, cartesian: &CartesianGrid) -> Result<()> {
        let (p, c) = self.grids();
        if (p, c) != (*polar, *cartesian) {
            return Err(Error::data(format!(
                "{}: labelled on {p:?} and {c:?}; the model reads {polar:?} and {cartesian:?}",
                self.folders[0].dir.display()
            )));
        }
        Ok(())
    }
}

impl FrameSource for Folders {
    fn grids(&self) -> (PolarGrid, CartesianGrid) {
        (self.folders[0].polar, self.folders[0].cartesian)
    }
    fn count(&self) -> Option<usize> {
        Some(self.total)
    }
    fn frame(&self, index: usize) -> Result<crate::sim::Frame> {
        if index >= self.total {
            return Err(Error::param("frame", format!("an index below {}", self.total), index));
        }
        let k = self.starts.partition_point(|&s| s <= index) - 1;
        let f = self.folders[k].frame(index - self.starts[k])?;
        let grid = *f.labels.grid();
        let no_truth = || CartesianMap::filled(grid, 0);
        Ok(crate::sim::Frame {
            scan_bytes: f.scan.values().iter().map(|&v| libm::roundf(v * 255.0) as u8).collect(),
            scan: f.scan,
            power: Vec::new(),
            native: None,
            labels: f.labels,
            observability: f.observability,
            truth: f.truth.unwrap_or_else(no_truth),
            lidar_points: Vec::new(),
            pose: f.pose.unwrap_or(crate::sim::Pose { x_m: 0.0, y_m: 0.0, heading_rad: 0.0 }),
            timestamp_s: 0.0,
        })
    }
    fn has_truth(&self) -> bool {
        self.truth
    }
    /// Each folder is one drive (as `label` writes them).
    fn drive(&self, index: usize) -> usize {
        self.starts.partition_point(|&s| s <= index).saturating_sub(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_are_read_as_pyboreas_reads_their_time() {
        let p = Path::new("x");
        assert_eq!(unix_time_us_of_stem("1606417230036848", p).unwrap(), 1_606_417_230_036_848);
        assert_eq!(unix_time_us_of_stem("1606417230036848123", p).unwrap(), 1_606_417_230_036_848);
        assert_eq!(unix_time_us_of_stem("16064172300", p).unwrap(), 1_606_417_230_000_000);
        assert_eq!(unix_time_us_of_stem("1606417230", p).unwrap(), 1_606_417_230_000_000);
        for bad in ["000123", "160641723", ""] {
            let e = unix_time_us_of_stem(bad, p).unwrap_err().to_string();
            assert!(e.contains("UNIX time"), "{bad}: {e}");
        }
    }

    #[test]
    fn two_files_of_one_time_or_number_are_refused() {
        let dir = std::env::temp_dir().join(format!("radar-ism-twins-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for name in ["1.png", "0001.PNG", "notes.txt"] {
            std::fs::write(dir.join(name), b"").unwrap();
        }
        let e = numbered_files(&dir, "png").unwrap_err().to_string();
        assert!(e.contains("the same time or number"), "{e}");
        std::fs::remove_file(dir.join("0001.PNG")).unwrap();
        assert_eq!(numbered_files(&dir, "png").unwrap().len(), 1);
        // A microsecond name and a nanosecond name of the same microsecond.
        std::fs::remove_file(dir.join("1.png")).unwrap();
        for name in ["1606417230036848.png", "1606417230036848999.png"] {
            std::fs::write(dir.join(name), b"").unwrap();
        }
        let e = timestamped_files(&dir, "png").unwrap_err().to_string();
        assert!(e.contains("the same time or number"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
