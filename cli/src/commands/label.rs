//! `radar-ism label`: the paper's labels made from a drive's lidar (Oxford Radar RobotCar,
//! Boreas or RADIATE layout), written in the layout `simulate` writes; a folder of drives is
//! labelled drive by drive.

use radar_ism::datasets::{DatasetKind, Drive, LabelOptions, label_drive};
use radar_ism::labels::{LabelRule, RuleKind};
use radar_ism::shards::Shard;
use radar_ism::sim::SimConfig;
use radar_ism::{Error, Result};
use radar_ism_cli::args::ShardArgs;
use radar_ism_cli::progress;
use std::path::{Path, PathBuf};

/// Which drive, which rule, where to.
#[derive(clap::Args)]
pub struct Args {
    /// The dataset's layout: oxford, boreas or radiate.
    #[arg(long)]
    dataset: DatasetKind,
    /// A drive's folder (or a folder of drive folders, each labelled into its own).
    src: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Sweeps of each lidar merged per radar scan (the nearest in time).
    #[arg(long, default_value_t = 1)]
    sweeps: usize,
    /// Height band: metres below the lidars (the paper: 0.7).
    #[arg(long, default_value_t = 0.7)]
    band_below: f64,
    /// Height band: metres above the lidars (the paper: 1.0).
    #[arg(long, default_value_t = 1.0)]
    band_above: f64,
    /// Which returns are obstacles: paper (the band above) or map (every return at least
    /// --obstacle-min-height above the local ground, up to the band's top: kerbs and
    /// parked cars occupied, for maps; `src/labels.rs`) or map-silent (map, and free along
    /// the beams where neither the lidar nor the radar scan saw anything).
    #[arg(long, default_value = "paper")]
    rule: RuleKind,
    /// The map rule's least obstacle height above the ground (m).
    #[arg(long, default_value_t = 0.25)]
    obstacle_min_height: f64,
    #[command(flatten)]
    shard: ShardArgs,
    /// RADIATE: the SDK's calibration file (config/default-calib.yaml) to place the lidar
    /// by; without it the lidar is taken at the radar, as the SDK does.
    #[arg(long)]
    calib: Option<PathBuf>,
}

/// Runs `label`.
pub fn run(a: &Args) -> Result<()> {
    let rule = LabelRule {
        kind: a.rule,
        obstacle_min_height_m: a.obstacle_min_height,
        band_below_m: a.band_below,
        band_above_m: a.band_above,
        ..LabelRule::paper(SimConfig::default().polar.max_range_m())
    };
    label(a.dataset, &a.src, &a.out, a.sweeps, rule, a.shard.shard()?, a.calib.as_deref())
}

fn label(
    kind: DatasetKind,
    src: &Path,
    out: &Path,
    sweeps: usize,
    rule: LabelRule,
    shard: Shard,
    calib: Option<&Path>,
) -> Result<()> {
    if !(1..=16).contains(&sweeps) {
        return Err(Error::param("sweeps", "an integer in [1, 16]", sweeps));
    }
    rule.validate()?;
    let cfg = SimConfig::default();
    let mut options = LabelOptions::paper(rule.radar_range_m);
    options.sweeps = sweeps;
    options.rule = rule;
    let open = |dir: &Path| Drive::open_with(kind, dir, calib);
    for (dir, dest) in drives(kind, src, out, &open)? {
        let drive = open(&dir)?;
        // What the labels will be made of, said before the work: a missing lidar folder or
        // missing poses change the labels without failing.
        let lidars: Vec<&str> = drive.lidars.iter().map(|l| l.name.as_str()).collect();
        radar_ism::note!(
            "{}: {} radar scans, lidars: {}; {}",
            dir.display(),
            drive.radar.len(),
            if lidars.is_empty() { "none".to_string() } else { lidars.join(", ") },
            if drive.radar_poses.is_some() {
                "sweeps motion-compensated with the drive's poses"
            } else {
                "no poses: sweeps taken as they are (no motion compensation)"
            }
        );
        let bar = progress::bar(drive.radar.len(), "labelling");
        let run = label_drive(&drive, &dest, &cfg.polar, &cfg.cartesian, &options, shard, &|| {
            bar.inc(1)
        })?;
        bar.finish();
        radar_ism::note!(
            "shard {shard}: labelled {} scans of {} into {} ({} already done)",
            run.labelled,
            dir.display(),
            dest.display(),
            run.skipped
        );
    }
    Ok(())
}

/// One drive, or a folder of drives (each into its own folder under `out`): (drive, output).
fn drives(
    kind: DatasetKind,
    src: &Path,
    out: &Path,
    open: &dyn Fn(&Path) -> Result<Drive>,
) -> Result<Vec<(PathBuf, PathBuf)>> {
    let first = match open(src) {
        Ok(_) => return Ok(vec![(src.to_path_buf(), out.to_path_buf())]),
        Err(first) => first,
    };
    let mut subs: Vec<PathBuf> = std::fs::read_dir(src)
        .map_err(|e| Error::io(src.display(), e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    subs.sort();
    // A folder holding the layout's radar folder is a drive: one that does not open is an
    // error, not skipped (a drive missing from the labels would go unnoticed).
    let radar_folder = match kind {
        DatasetKind::Radiate => "Navtech_Polar",
        _ => "radar",
    };
    let mut found = Vec::new();
    let mut broken = Vec::new();
    for p in subs {
        match open(&p) {
            Ok(_) => {
                let name = p.file_name().expect("a folder has a name").to_owned();
                let target = out.join(name);
                found.push((p, target));
            }
            Err(e) if p.join(radar_folder).is_dir() => broken.push(format!("{}: {e}", p.display())),
            Err(_) => {}
        }
    }
    if !broken.is_empty() {
        return Err(Error::data(format!(
            "{} of the drives in {} cannot be read (label the others by naming each, or fix these):\n  {}",
            broken.len(),
            src.display(),
            broken.join("\n  ")
        )));
    }
    if found.is_empty() {
        return Err(first);
    }
    Ok(found)
}
