//! `radar-ism-lab robustness`: how the deep ISM holds up when simulated frames are given
//! nuisances real scans show ([`crate::nuisances`]), per nuisance and model, into OUT.

use crate::nuisances;
use crate::real::ModelsArg;
use radar_ism::sim::{Dataset, SimConfig, Split};
use radar_ism::{Error, Result};
use radar_ism_cli::args::IndexArg;
use radar_ism_cli::report::{self, Table};
use rayon::prelude::*;
use std::path::PathBuf;

/// Which frames and models.
#[derive(clap::Args)]
pub struct Args {
    /// train, validation, test or ood.
    #[arg(long, default_value = "validation")]
    split: Split,
    /// Data-set seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Frames scored (every tenth frame of the split: four per drive).
    #[arg(long, default_value_t = 48)]
    count: usize,
    #[command(flatten)]
    models: ModelsArg,
    #[command(flatten)]
    index: IndexArg,
    /// Output folder (robustness.md and robustness.json).
    #[arg(long, default_value = "results/robustness")]
    out: PathBuf,
}

/// Runs `robustness`.
pub fn run(a: &Args) -> Result<()> {
    let (split, seed, count, out) = (a.split, a.seed, a.count, &a.out);
    // Every frame is held while each model and nuisance runs over it.
    if !(1..=10_000).contains(&count) {
        return Err(Error::param("count", "1 to 10000 frames", count));
    }
    let ids = a.models.ids()?;
    let data = Dataset::new(SimConfig::default(), split, seed)?;
    // Every tenth frame: four per 40-frame drive, so few frames still span many towns.
    let frames =
        (0..count).into_par_iter().map(|i| data.frame(i * 10)).collect::<Result<Vec<_>>>()?;
    let zoo = radar_ism::zoo::Zoo::load(&a.index.index)?;
    radar_ism::files::create_folder(out)?;
    let models = &a.models.models;
    let mut md = format!(
        "# Robustness to nuisances real scans show\n\nCommand: `radar-ism-lab robustness --split {split} --seed {seed} --count {count} --models {models}`, {} ({count} frames of the {split} split: every tenth, so four per drive). {}\n\n",
        report::today(),
        CASES
    );
    let mut table = Table::new(&["model", "case", "occupied IoU", "free IoU", "held", "gamma"]);
    let mut json = Vec::new();
    for id in ids {
        let m = zoo.model(id)?;
        for row in nuisances::robustness(&m, &frames)? {
            let f = |v: f64| format!("{v:.3}");
            table.push([
                id.to_string(),
                row.case.clone(),
                f(row.occupied_iou),
                f(row.free_iou),
                f(row.occupied_held),
                f(row.occupied_gamma),
            ]);
            json.push(serde_json::json!({"model": id, "result": row}));
        }
    }
    md.push_str(&table.to_string());
    radar_ism::files::write_atomic(&out.join("robustness.md"), md.as_bytes())?;
    radar_ism::files::write_atomic(
        &out.join("robustness.json"),
        serde_json::to_string_pretty(&json).map_err(|e| Error::data(e.to_string()))?.as_bytes(),
    )?;
    report::text(&md)
}

/// What the cases and the columns are.
const CASES: &str = "Each case gives every frame's scan one nuisance at a fixed level (`robustness_cases` in `lab/src/nuisances.rs`): a range tail behind every return, 30 or 22 dB below it and decaying over 8 bins; weak clutter (each cell at least 0.25 u^3); a Gaussian blur of one azimuth row across azimuth. IoUs on observed cells against the lidar labels (p > 0.5 occupied); held: labelled occupied cells with p > 0.65; gamma: their mean gamma.";
