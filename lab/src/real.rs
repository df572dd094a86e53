//! What `realism` and `real-eval` read and take: real Navtech scans, and the models to check.

use radar_ism::navtech::NavtechScan;
use radar_ism::{Error, Result};
use radar_ism_cli::inputs::scan_files;
use std::path::{Path, PathBuf};

/// `--real`: the real scans.
#[derive(clap::Args, Clone, Debug)]
pub struct RealArg {
    /// Real Navtech polar PNGs: a folder (its STEM.png files), a .txt list of them or one scan.
    #[arg(long, default_value_os_t = radar_ism::zoo::shipped("www/samples/oxford-radar-robotcar"))]
    pub real: PathBuf,
}

/// `--models`: model ids, comma-separated.
#[derive(clap::Args, Clone, Debug)]
pub struct ModelsArg {
    /// Models to check: deep-ism or deep-ism:NAME, comma-separated.
    #[arg(long, default_value = "deep-ism")]
    pub models: String,
}

impl ModelsArg {
    /// The model ids of the list (at least one).
    pub fn ids(&self) -> Result<Vec<&str>> {
        let models = &self.models;
        let ids: Vec<&str> = models.split(',').map(str::trim).filter(|s| !s.is_empty()).collect();
        if ids.is_empty() {
            return Err(Error::param(
                "models",
                "at least one model id (deep-ism, deep-ism:NAME)",
                models,
            ));
        }
        Ok(ids)
    }
}

/// The Navtech PNGs of a folder, sorted by name, decoded.
pub fn read_real_scans(
    dir: &Path,
    range_resolution: Option<f64>,
) -> Result<Vec<(String, NavtechScan)>> {
    // The scans as `infer` finds them (a folder's `STEM.png`, a `.txt` list, one file); one
    // that cannot be read is named and left out, and the report counts what it read.
    let paths = scan_files(&[dir.to_path_buf()])?;
    let mut scans = Vec::with_capacity(paths.len());
    for p in &paths {
        let read = radar_ism::error::read_file(p).and_then(|bytes| {
            NavtechScan::decode_png(&bytes, range_resolution)
                .map_err(|e| Error::data(format!("{}: {e}", p.display())))
        });
        match read {
            Ok(scan) => scans
                .push((p.file_stem().and_then(|s| s.to_str()).unwrap_or("scan").to_string(), scan)),
            Err(e) => radar_ism::note!("left out: {e}"),
        }
    }
    if scans.is_empty() {
        return Err(Error::data(format!(
            "{}: none of its {} scans could be read (named above)",
            dir.display(),
            paths.len()
        )));
    }
    Ok(scans)
}
