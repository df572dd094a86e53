//! `radar-ism merge`: the per-shard manifests of a sharded `label` run, or summaries of a
//! sharded `infer` run, joined into the one file a single run writes.

use radar_ism::{Error, Result};
use std::path::{Path, PathBuf};

/// Which folder.
#[derive(clap::Args)]
pub struct Args {
    /// The output folder of the sharded runs.
    dir: PathBuf,
}

/// Whether `dir` holds a file whose name starts with `prefix`.
fn has_files(dir: &Path, prefix: &str) -> bool {
    std::fs::read_dir(dir)
        .map(|r| {
            r.filter_map(|e| e.ok()).any(|e| e.file_name().to_string_lossy().starts_with(prefix))
        })
        .unwrap_or(false)
}

/// Runs `merge`.
pub fn run(a: &Args) -> Result<()> {
    let dir = &a.dir;
    // The folder itself, or each drive folder under it (a folder of drives labelled at once).
    let has_shards = |d: &Path| has_files(d, "manifest.shard-") || has_files(d, "summary.shard-");
    let mut dirs = vec![];
    if has_shards(dir) {
        dirs.push(dir.to_path_buf());
    } else {
        let mut subs: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| Error::io(dir.display(), e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir() && has_shards(p))
            .collect();
        subs.sort();
        dirs = subs;
    }
    if dirs.is_empty() {
        return Err(Error::data(format!(
            "{}: no manifest.shard-K-of-N.json or summary.shard-K-of-N.json here or in its folders",
            dir.display()
        )));
    }
    for d in dirs {
        // A `label` run's manifests, an `infer` run's summaries, or both.
        if has_files(&d, "manifest.shard-") {
            let merged = radar_ism::shards::merge(&d, "manifest.json", "frames", "scan_png")?;
            radar_ism::note!("wrote {}", merged.display());
        }
        if has_files(&d, "summary.shard-") {
            let merged = radar_ism::shards::merge(&d, "summary.json", "scans", "scan")?;
            radar_ism::note!("wrote {}", merged.display());
        }
    }
    Ok(())
}
