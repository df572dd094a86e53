//! `radar-ism infer`: the shipped deep ISM on Navtech polar PNGs, occupancy and uncertainty
//! written as PNG and .npy per scan with a `summary.json`; resumable, and sharded with
//! `--shard K/N` (`merge` joins the shards' summaries).

use radar_ism::files::write_atomic;
use radar_ism::geometry::PolarToCartesian;
use radar_ism::navtech::NavtechScan;
use radar_ism::shards::Shard;
use radar_ism::{Error, Result, figures};
use radar_ism_cli::args::{IndexArg, RangeResolutionArg, ShardArgs};
use radar_ism_cli::inputs::scan_files;
use radar_ism_cli::progress;
use std::path::{Path, PathBuf};

/// Which scans, which model, where to.
#[derive(clap::Args)]
pub struct Args {
    /// Navtech polar PNGs: files, folders (their `STEM.png` files) or lists (`.txt`, one
    /// path a line).
    #[arg(required = true)]
    scans: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Model: deep-ism or deep-ism:NAME.
    #[arg(long, default_value = "deep-ism")]
    model: String,
    #[command(flatten)]
    index: IndexArg,
    #[command(flatten)]
    range: RangeResolutionArg,
    #[command(flatten)]
    shard: ShardArgs,
}

/// Runs `infer`.
pub fn run(a: &Args) -> Result<()> {
    let shard = a.shard.shard()?;
    infer(&a.scans, &a.out, &a.model, &a.index.index, a.range.range_resolution, shard)
}

/// Occupancy and uncertainty of every scan of the shard into `out`, each scan's files written
/// atomically and its summary entry (`STEM.infer.json`) last: a finished scan is skipped.
fn infer(
    inputs: &[PathBuf],
    out: &Path,
    model: &str,
    models: &Path,
    range_resolution: Option<f64>,
    shard: Shard,
) -> Result<()> {
    let zoo = radar_ism::zoo::Zoo::load(models)?;
    let m = zoo.model(model)?;
    let cfg = m.model.config().clone();
    let g = cfg.cartesian;
    let inside = PolarToCartesian::new(cfg.polar, cfg.cartesian).inside;
    let files: Vec<PathBuf> = scan_files(inputs)?
        .into_iter()
        .filter(|f| shard.owns(&f.file_name().unwrap_or_default().to_string_lossy()))
        .collect();
    std::fs::create_dir_all(out).map_err(|e| Error::io(out.display(), e))?;
    let bar = progress::bar(files.len(), "inferring");
    let (mut entries, mut done, mut failed) = (Vec::new(), 0usize, Vec::new());
    for scan in &files {
        let stem = scan.file_stem().and_then(|s| s.to_str()).unwrap_or("scan").to_string();
        let entry_path = out.join(format!("{stem}.infer.json"));
        let names =
            ["p.png", "gamma.png", "p.npy", "gamma.npy"].map(|k| out.join(format!("{stem}.{k}")));
        let result = (|| -> Result<(serde_json::Value, bool)> {
            let bytes = radar_ism::error::read_file(scan)?;
            // A finished scan is skipped only if the same model read the same bytes the same
            // way and its outputs are there as they were written; otherwise it is inferred
            // again (a resumed run with another --model, or a scan replaced under its name,
            // must not keep the old maps).
            let settings = serde_json::json!({
                "model": m.id,
                "range_resolution_m": range_resolution,
                "scan_sha256": radar_ism::model::weights_sha256(&bytes),
            });
            if let Some(entry) = finished_entry(&entry_path, &settings, &names) {
                return Ok((entry, true));
            }
            let s = NavtechScan::decode_png(&bytes, range_resolution)
                .map_err(|e| Error::data(format!("{}: {e}", scan.display())))?;
            let polar = s.to_polar_grid(&cfg.polar)?;
            let maps = radar_ism::zoo::infer_scans(&m, &[&polar])?;
            let map = &maps[0];
            let heat = |v: &[f32], c, hi| -> Result<Vec<u8>> {
                figures::heat_map(&g, v, c, 0.0, hi)?.mask_outside(&inside).png()
            };
            let p_png = heat(map.p(), radar_ism::render::Colormap::Greys, 1.0)?;
            let gamma_png = heat(map.gamma(), radar_ism::render::Colormap::Inferno, 2.0)?;
            let shape = [g.height as u64, g.width as u64];
            let p_npy = radar_ism::files::npy_f32(&shape, map.p())?;
            let gamma_npy = radar_ism::files::npy_f32(&shape, map.gamma())?;
            let cells: Vec<usize> = (0..g.len()).filter(|&c| inside[c]).collect();
            let n = cells.len().max(1) as f64;
            let frac = |f: &dyn Fn(f32) -> bool| {
                cells.iter().filter(|&&c| f(map.p()[c])).count() as f64 / n
            };
            let entry = serde_json::json!({
                "scan": scan.file_name().map(|n| n.to_string_lossy().into_owned()),
                "outputs": stem,
                "output_bytes": [p_png.len(), gamma_png.len(), p_npy.len(), gamma_npy.len()],
                "settings": settings,
                "occupied_fraction": frac(&|p| p > 0.65),
                "free_fraction": frac(&|p| p < 0.196),
                "mean_gamma": cells.iter().map(|&c| map.gamma()[c] as f64).sum::<f64>() / n,
            });
            // One set, the entry last: a scan is done when its entry is there, and a failure
            // leaves none of its files.
            let entry_json = serde_json::to_string_pretty(&entry).expect("json");
            radar_ism::files::write_set_atomic(&[
                (&names[0], &p_png),
                (&names[1], &gamma_png),
                (&names[2], &p_npy),
                (&names[3], &gamma_npy),
                (&entry_path, entry_json.as_bytes()),
            ])?;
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
    radar_ism::shards::sort_entries(&mut entries, "scan");
    let summary = serde_json::json!({
        "model": m.id,
        "count": entries.len(),
        "scans": entries,
    });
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

/// The entry `infer` wrote for a scan, if it was written with `settings` and its outputs
/// `names` still have the lengths it recorded (a deleted or truncated map is made again).
fn finished_entry(
    entry_path: &Path,
    settings: &serde_json::Value,
    names: &[PathBuf],
) -> Option<serde_json::Value> {
    let entry: serde_json::Value =
        serde_json::from_slice(&radar_ism::error::read_file(entry_path).ok()?).ok()?;
    let lengths = entry["output_bytes"].as_array()?;
    let intact = lengths.len() == names.len()
        && names.iter().zip(lengths).all(|(name, want)| {
            std::fs::symlink_metadata(name)
                .is_ok_and(|m| m.is_file() && Some(m.len()) == want.as_u64())
        });
    (entry["settings"] == *settings && intact).then_some(entry)
}
