//! Flags that several commands take, each declared once (flattened into the commands' own
//! arguments with `#[command(flatten)]`).

use radar_ism::Result;
use radar_ism::shards::Shard;
use std::path::PathBuf;

/// `--range-resolution`: metres per range bin in `(0, MAX_RANGE_RESOLUTION_M]`, refused as a
/// bad argument (exit 2) before any scan is read, not blamed on each scan.
pub fn range_resolution_m(text: &str) -> std::result::Result<f64, String> {
    let max = radar_ism::navtech::MAX_RANGE_RESOLUTION_M;
    text.parse::<f64>()
        .ok()
        .and_then(|r| radar_ism::batch::check_range_resolution_m(r).ok())
        .ok_or_else(|| format!("expected metres per range bin in (0, {max}], got {text:?}"))
}

/// `--index`: the shipped models' index. (`--models` is a list of model ids wherever a command
/// takes one, never the index: the alias it was of `--index` in `eval`, `infer`, `map` and
/// `map-eval` is gone.)
#[derive(clap::Args, Clone, Debug)]
pub struct IndexArg {
    /// Shipped models index [default: $RADAR_ISM_MODELS, else www/models/index.json in the
    /// working directory, else in the source tree this binary was built from].
    #[arg(long = "index", value_name = "INDEX", default_value_os_t = radar_ism::zoo::default_index(), hide_default_value = true)]
    pub index: PathBuf,
}

/// `--range-resolution`: how a Navtech PNG's bins are read.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct RangeResolutionArg {
    /// Metres per range bin of the scans (default: guessed from the bin count).
    #[arg(long, value_parser = range_resolution_m)]
    pub range_resolution: Option<f64>,
}

/// `--shard K/N` and `--shards N`: the part of a batch this process does.
#[derive(clap::Args, Clone, Debug)]
pub struct ShardArgs {
    /// Only shard K of N of the scans (split by a hash of their file name; `radar-ism merge
    /// OUT` joins the shards' manifests or summaries); `env` reads K from JOB_COMPLETION_INDEX
    /// or SLURM_ARRAY_TASK_ID (0-based) and N from --shards.
    #[arg(long, default_value = "1/1")]
    pub shard: String,
    /// N for `--shard env`.
    #[arg(long, default_value_t = 1)]
    pub shards: u32,
}

impl ShardArgs {
    /// The shard the flags name (`env`: from the job array's environment).
    pub fn shard(&self) -> Result<Shard> {
        if self.shard == "env" {
            radar_ism::shards::from_environment(self.shards)
        } else {
            self.shard.parse()
        }
    }
}
