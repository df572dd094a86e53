//! `radar-ism-lab plan`: a model's structure as JSON (levels, channels, kernels, paddings,
//! skips, FLOPs), what `scripts/onnx_twin.py` builds its twin from.

use radar_ism::{Error, Result};
use radar_ism_cli::report;

/// Which model.
#[derive(clap::Args)]
pub struct Args {
    /// A variant (fast, large, tiny) or a model config JSON (e.g. www/models/fast.json).
    #[arg(default_value = "fast")]
    config: String,
}

/// Runs `plan`.
pub fn run(a: &Args) -> Result<()> {
    let plan = radar_ism::model::IsmConfig::load(&a.config)?.plan()?;
    report!("{}", serde_json::to_string_pretty(&plan).map_err(|e| Error::data(e.to_string()))?);
    Ok(())
}
