//! `radar-ism simulate`: frames of a split written as Navtech PNG + .npy scans, label PNGs and
//! a manifest, or whole drives in a dataset's own layout (`--export`).

use radar_ism::datasets::DatasetKind;
use radar_ism::files::write_atomic;
use radar_ism::geometry::PolarToCartesian;
use radar_ism::navtech::NavtechScan;
use radar_ism::sim::{Dataset, SimConfig, Split};
use radar_ism::{Error, Result, figures};
use radar_ism_cli::progress;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// What `simulate` writes.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: DataArgs,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Also write pictures like the paper's Fig. 2 and 3.
    #[arg(long)]
    png: bool,
    /// Write the drives in a dataset's own layout instead (oxford, boreas, radiate: radar
    /// scans, lidar point clouds, times, poses, calibration), one folder per drive, for
    /// `radar-ism label`.
    #[arg(long)]
    export: Option<DatasetKind>,
}

/// Which frames.
#[derive(clap::Args, Clone)]
struct DataArgs {
    /// train, validation, test or ood (towns of the style training never sees).
    #[arg(long, default_value = "test")]
    split: Split,
    /// Number of frames.
    #[arg(long, default_value_t = 100)]
    count: usize,
    /// Data-set seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Simulator configuration (JSON; missing fields take defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Use the native-resolution Navtech profile (400 x 3768 bins of 0.0438 m).
    #[arg(long)]
    navtech: bool,
    /// The labels' rule: paper (Table I's), map (every obstacle above the ground) or
    /// map-silent (map, and free along beams neither sensor saw anything on); see
    /// `label --rule`. Overrides the configuration's `lidar.label_rule`.
    #[arg(long)]
    label_rule: Option<radar_ism::labels::RuleKind>,
}

impl DataArgs {
    fn dataset(&self) -> Result<Dataset> {
        let mut config: SimConfig = match &self.config {
            Some(p) => serde_json::from_slice(&radar_ism::error::read_file(p)?)
                .map_err(|e| Error::data(format!("{}: {e}", p.display())))?,
            None if self.navtech => SimConfig::navtech(),
            None => SimConfig::default(),
        };
        if let Some(rule) = self.label_rule {
            config.lidar.label_rule = rule;
        }
        if self.count == 0 || self.count > 10_000_000 {
            return Err(Error::param("count", "an integer in [1, 1e7]", self.count));
        }
        Dataset::new(config, self.split, self.seed)
    }
}

/// Runs `simulate`.
pub fn run(a: &Args) -> Result<()> {
    match a.export {
        None => simulate(&a.data, &a.out, a.png),
        Some(kind) => export(&a.data, kind, &a.out),
    }
}

fn simulate(data: &DataArgs, out: &Path, png: bool) -> Result<()> {
    let ds = data.dataset()?;
    radar_ism::files::create_folder(out)?;
    let cfg = ds.config.clone();
    let sampler = PolarToCartesian::new(cfg.polar, cfg.cartesian);
    let bar = progress::bar(data.count, "simulating");
    let entries: Vec<serde_json::Value> = (0..data.count)
        .into_par_iter()
        .map(|i| -> Result<serde_json::Value> {
            let f = ds.frame(i)?;
            let stem = format!("{i:06}");
            let start_us = 1_600_000_000_000_000i64
                + (f.timestamp_s * 1e6) as i64
                + ds.drive_seed(i / cfg.frames_per_drive) as i64 % 1_000_000_000;
            let mut entry = radar_ism::datasets::folder::write_frame(
                out,
                &radar_ism::datasets::folder::FrameFiles {
                    stem: &stem,
                    scan: &f.scan,
                    scan_time_us: (start_us, (1e6 / cfg.frame_rate_hz) as i64),
                    labels: &f.labels,
                    observability: &f.observability,
                    truth: Some(&f.truth),
                    pose: Some(f.pose),
                    timestamp_s: f.timestamp_s,
                },
            )?;
            // The scan as its sensor wrote it (native bins, like a real data set's file).
            let native = f.native.as_ref().map(|n| NavtechScan {
                timestamps_us: n
                    .timestamps_us
                    .iter()
                    .map(|t| t + start_us - (f.timestamp_s * 1e6) as i64)
                    .collect(),
                ..n.clone()
            });
            if let Some(n) = &native {
                write_atomic(&out.join(format!("{stem}.native.png")), &n.encode_png()?)?;
            }
            if png {
                let fig = figures::Picture::row(&[
                    figures::radar_with_lidar(&sampler, &f.scan, &f.lidar_points)?,
                    figures::label_map(&f.labels, &f.observability)?.mask_outside(&sampler.inside),
                    figures::binary_map(&f.truth)?.mask_outside(&sampler.inside),
                ])?;
                write_atomic(&out.join(format!("{stem}.fig2.png")), &fig.png()?)?;
                let fig3 = figures::cartesian_radar(&sampler, &f.scan)?;
                write_atomic(&out.join(format!("{stem}.fig3.png")), &fig3.png()?)?;
            }
            bar.inc(1);
            entry["index"] = i.into();
            entry["native_png"] = native.as_ref().map(|_| format!("{stem}.native.png")).into();
            entry["native_range_resolution_m"] =
                native.as_ref().map(|n| n.range_resolution_m).into();
            entry["native_range_bins"] = native.as_ref().map(|n| n.bins).into();
            entry["drive_seed"] = ds.drive_seed(i / cfg.frames_per_drive).to_string().into();
            Ok(entry)
        })
        .collect::<Result<_>>()?;
    bar.finish();
    let mut header = serde_json::Map::new();
    header.insert("split".into(), serde_json::to_value(ds.split).expect("json"));
    header.insert("seed".into(), ds.seed.into());
    header.insert("config".into(), serde_json::to_value(&cfg).expect("json"));
    radar_ism::datasets::folder::write_manifest(out, header, &cfg.polar, &cfg.cartesian, entries)?;
    radar_ism::note!("wrote {} frames to {}", data.count, out.display());
    Ok(())
}

fn export(data: &DataArgs, kind: DatasetKind, out: &Path) -> Result<()> {
    use radar_ism::datasets::export;
    let base = data.dataset()?;
    let ds = Dataset::new(export::config_for(kind, &base.config), base.split, base.seed)?;
    let bar = progress::bar(data.count, "exporting");
    let written = export::export(kind, &ds, 0..data.count, out, &|| bar.inc(1))?;
    bar.finish();
    radar_ism::note!("wrote {} frames in the {kind} layout under {}", written.len(), out.display());
    Ok(())
}
