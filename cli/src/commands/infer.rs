//! `radar-ism infer`: the shipped deep ISM on Navtech polar PNGs (or `.npy` scans), each
//! scan's outputs in its folder `OUT/STEM/` (the batch layout both CLIs write,
//! [`radar_ism::batch`]) with a `summary.json`; resumable, and sharded with `--shard K/N`
//! (`merge` joins the shards' summaries).

use radar_ism::batch::{ENTRY_FILE, OUTPUT_FILES};
use radar_ism::files::write_atomic;
use radar_ism::geometry::{PolarScan, PolarToCartesian};
use radar_ism::navtech::NavtechScan;
use radar_ism::shards::Shard;
use radar_ism::{Error, Result, figures};
use radar_ism_cli::args::{IndexArg, RangeResolutionArg, ShardArgs};
use radar_ism_cli::inputs::{scan_files, scan_stem};
use radar_ism_cli::progress;
use std::path::{Path, PathBuf};

/// Which scans, which model, where to.
#[derive(clap::Args)]
pub struct Args {
    /// Navtech polar PNGs or `.npy` scans: files, folders (their `STEM.png`, `STEM.npy` and
    /// `STEM.scan.npy` files) or lists (`.txt`, one path a line).
    #[arg(required = true)]
    scans: Vec<PathBuf>,
    /// Output folder: one folder `STEM/` per scan.
    #[arg(long)]
    out: PathBuf,
    /// Model: deep-ism, deep-ism:NAME or a variant's NAME.
    #[arg(long, default_value = "deep-ism")]
    model: String,
    #[command(flatten)]
    index: IndexArg,
    #[command(flatten)]
    range: RangeResolutionArg,
    /// Cells with gamma above this are unknown in segmentation.png.
    #[arg(long, default_value_t = radar_ism::batch::DEFAULT_GAMMA_THRESHOLD, value_parser = gamma_threshold)]
    gamma_threshold: f32,
    #[command(flatten)]
    shard: ShardArgs,
}

/// `--gamma-threshold`, refused as a bad argument by the library's rule.
fn gamma_threshold(text: &str) -> std::result::Result<f32, String> {
    let g = text.parse::<f32>().map_err(|_| format!("expected a number >= 0, got {text:?}"))?;
    radar_ism::batch::check_gamma_threshold(g).map_err(|e| e.to_string())
}

/// Runs `infer`.
pub fn run(a: &Args) -> Result<()> {
    let shard = a.shard.shard()?;
    let how =
        How { range_resolution: a.range.range_resolution, gamma_threshold: a.gamma_threshold };
    infer(&a.scans, &a.out, &a.model, &a.index.index, how, shard)
}

/// How scans are read and pictured.
#[derive(Clone, Copy)]
struct How {
    range_resolution: Option<f64>,
    gamma_threshold: f32,
}

/// A scan's file on the model's polar grid: a Navtech PNG decoded, or an `.npy` of the grid's
/// shape taken as it is.
fn read_scan(
    path: &Path,
    bytes: &[u8],
    how: How,
    polar: radar_ism::geometry::PolarGrid,
) -> Result<PolarScan> {
    let is_npy = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    let at = |e: Error| Error::data(format!("{}: {e}", path.display()));
    if !is_npy {
        let s = NavtechScan::decode_png(bytes, how.range_resolution).map_err(at)?;
        return s.to_polar_grid(&polar);
    }
    let (shape, data) = radar_ism::files::read_npy(bytes, polar.len() as u64).map_err(at)?;
    if shape != [polar.azimuths as u64, polar.range_bins as u64] {
        return Err(at(Error::data(format!(
            ".npy shape {shape:?}: expected ({}, {}), azimuths x range bins",
            polar.azimuths, polar.range_bins
        ))));
    }
    if !data.iter().all(|v| v.is_finite()) {
        return Err(at(Error::data(".npy scan holds NaN or infinite values")));
    }
    PolarScan::new(polar, data)
}

/// Occupancy and uncertainty of every scan of the shard into `out/STEM/`, each folder written
/// whole by one rename with its entry (`infer.json`) inside: a finished scan is skipped.
fn infer(
    inputs: &[PathBuf],
    out: &Path,
    model: &str,
    models: &Path,
    how: How,
    shard: Shard,
) -> Result<()> {
    let zoo = radar_ism::zoo::Zoo::load(models)?;
    let m = zoo.model(model)?;
    let model_sha256 = zoo.variant(model)?.sha256.clone();
    let cfg = m.model.config().clone();
    let g = cfg.cartesian;
    let inside = PolarToCartesian::new(cfg.polar, cfg.cartesian).inside;
    let files: Vec<PathBuf> = scan_files(inputs)?
        .into_iter()
        .filter(|f| shard.owns(&f.file_name().unwrap_or_default().to_string_lossy()))
        .collect();
    std::fs::create_dir_all(out).map_err(|e| Error::io(out.display(), e))?;
    radar_ism::files::remove_partials(out);
    let bar = progress::bar(files.len(), "inferring");
    let (mut entries, mut done, mut failed) = (Vec::new(), 0usize, Vec::new());
    for scan in &files {
        let stem = scan_stem(scan);
        let result = (|| -> Result<(serde_json::Value, bool)> {
            radar_ism::batch::check_output_stem(&stem)?;
            let folder = out.join(&stem);
            let bytes = radar_ism::error::read_file(scan)?;
            // A finished scan is skipped only if the same model read the same bytes the same
            // way and its outputs are there as they were written; otherwise it is inferred
            // again (a resumed run with another --model, or a scan replaced under its name,
            // must not keep the old maps). The Node CLI writes and reads the same entry.
            let settings = serde_json::json!({
                "model_sha256": model_sha256,
                "scan_sha256": radar_ism::model::weights_sha256(&bytes),
                "range_resolution_m": how.range_resolution,
                "gamma_threshold": how.gamma_threshold,
            });
            if let Some(entry) = finished_entry(&folder, &settings) {
                return Ok((entry, true));
            }
            let polar = read_scan(scan, &bytes, how, cfg.polar)?;
            let maps = radar_ism::zoo::infer_scans(&m, &[&polar])?;
            let map = &maps[0];
            let heat = |v: &[f32], c, hi| -> Result<Vec<u8>> {
                figures::heat_map(&g, v, c, 0.0, hi)?.mask_outside(&inside).png()
            };
            let classes =
                radar_ism::render::segment::classify(map.p(), map.gamma(), how.gamma_threshold);
            let segmentation = figures::Picture {
                width: g.width,
                height: g.height,
                rgba: radar_ism::render::segmentation_rgba(&classes),
            }
            .mask_outside(&inside)
            .png()?;
            let shape = [g.height as u64, g.width as u64];
            let data: [Vec<u8>; 5] = [
                radar_ism::files::npy_f32(&shape, map.p())?,
                radar_ism::files::npy_f32(&shape, map.gamma())?,
                heat(map.p(), radar_ism::render::Colormap::Greys, 1.0)?,
                heat(map.gamma(), radar_ism::render::Colormap::Inferno, 2.0)?,
                segmentation,
            ];
            let scan_name = scan.file_name().map(|n| n.to_string_lossy().into_owned());
            let entry = radar_ism::batch::entry(
                scan_name.as_deref().unwrap_or_default(),
                &stem,
                &m.id,
                &data.iter().map(Vec::len).collect::<Vec<_>>(),
                settings,
                map.p(),
                map.gamma(),
                &inside,
            )?;
            // One folder, one rename: a scan is done when its folder is there, and a failure
            // leaves none of its files.
            let entry_json = serde_json::to_string_pretty(&entry).expect("json");
            let mut set: Vec<(&str, &[u8])> =
                OUTPUT_FILES.iter().zip(&data).map(|(n, d)| (*n, d.as_slice())).collect();
            set.push((ENTRY_FILE, entry_json.as_bytes()));
            radar_ism::files::write_folder_atomic(&folder, &set)?;
            Ok((entry, false))
        })();
        match result {
            Ok((entry, skipped)) => {
                done += skipped as usize;
                entries.push(entry);
            }
            Err(e) => {
                progress::say(&bar, format!("{}: {e}", scan.display()));
                failed.push(e);
            }
        }
        bar.inc(1);
    }
    bar.finish();
    let summary = radar_ism::batch::summary(&m.id, entries);
    let name = shard.summary_name("summary.json");
    write_atomic(
        &out.join(&name),
        serde_json::to_string_pretty(&summary).expect("json").as_bytes(),
    )?;
    radar_ism::note!(
        "shard {shard}: {} scans into {} ({done} already done, {} failed); {name}",
        files.len() - failed.len(),
        out.display(),
        failed.len()
    );
    match failed.len() {
        0 => Ok(()),
        // One scan asked for and failed: its own error (and exit status).
        1 if files.len() == 1 => Err(failed.remove(0)),
        n => Err(Error::data(format!("{n} of {} scans failed (named above)", files.len()))),
    }
}

/// The entry `infer` (native or Node) wrote in a scan's folder, if it was written with
/// `settings` and the folder's outputs still have the lengths it recorded (a deleted or
/// truncated map is made again).
fn finished_entry(folder: &Path, settings: &serde_json::Value) -> Option<serde_json::Value> {
    let entry: serde_json::Value =
        serde_json::from_slice(&radar_ism::error::read_file(&folder.join(ENTRY_FILE)).ok()?)
            .ok()?;
    let lengths = entry["output_bytes"].as_object()?;
    let intact = OUTPUT_FILES.iter().all(|name| {
        std::fs::symlink_metadata(folder.join(name)).is_ok_and(|m| {
            m.is_file() && Some(m.len()) == lengths.get(*name).and_then(|v| v.as_u64())
        })
    });
    (entry["settings"] == *settings && intact).then_some(entry)
}
