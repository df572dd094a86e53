//! `radar-ism-lab tune-baselines`: each classical detector's parameters grid-searched on the
//! training split (max mean IoU), written for `eval`, `map` and `map-eval`
//! (`results/tuned-baselines.json`).

use radar_ism::geometry::PolarToCartesian;
use radar_ism::sim::{Dataset, SimConfig, Split};
use radar_ism::{Error, Result};
use radar_ism_cli::progress;
use std::path::PathBuf;

/// Which frames, where to.
#[derive(clap::Args)]
pub struct Args {
    /// Training frames to tune on.
    #[arg(long, default_value_t = 48)]
    count: usize,
    /// Data-set seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the chosen parameters.
    #[arg(long, default_value = "results/tuned-baselines.json")]
    out: PathBuf,
}

/// Runs `tune-baselines`.
pub fn run(a: &Args) -> Result<()> {
    let (count, seed, out) = (a.count, a.seed, &a.out);
    // The frames are held together while the grid search runs over them.
    if !(1..=10_000).contains(&count) {
        return Err(Error::param("count", "1 to 10000 training frames", count));
    }
    let ds = Dataset::new(SimConfig::default(), Split::Train, seed)?;
    let sampler = PolarToCartesian::new(ds.config.polar, ds.config.cartesian);
    radar_ism::note!("generating {count} training frames");
    let frames = radar_ism::baselines::frames(&ds, count)?;
    let total: usize = radar_ism::baselines::grid().iter().map(|g| g.1.len()).sum();
    let bar = progress::bar(total, "tuning");
    let span = radar_ism::cfar::DEFAULT_SPAN_DB;
    let tuned = radar_ism::baselines::tune(&frames, &sampler, span, &|| bar.inc(1))?;
    let (mut chosen, mut report) = (Vec::new(), Vec::new());
    for t in &tuned {
        let c = &t.observed;
        let line = format!(
            "{}: best mean IoU {:.3} (occupied {:.3}, free {:.3}) with {}",
            t.id,
            c.iou_mean(),
            c.iou_occupied(),
            c.iou_free(),
            serde_json::to_string(&t.detector).expect("json")
        );
        progress::say(&bar, line);
        chosen.push(t.detector);
        report.push(serde_json::json!({
            "method": t.id,
            "train_mean_iou": c.iou_mean(),
            "train_occupied_iou": c.iou_occupied(),
            "train_free_iou": c.iou_free(),
            "candidates": t.candidates,
        }));
    }
    bar.finish();
    if let Some(dir) = out.parent() {
        radar_ism::files::create_folder(dir)?;
    }
    let json = serde_json::json!({
        "command": format!("radar-ism-lab tune-baselines --count {count} --seed {seed}"),
        "split": "train", "seed": seed, "count": count, "span_db": span,
        "detectors": chosen, "search": report,
    });
    radar_ism::files::write_atomic(
        out,
        serde_json::to_string_pretty(&json).expect("json").as_bytes(),
    )?;
    radar_ism::note!("wrote {}", out.display());
    Ok(())
}
