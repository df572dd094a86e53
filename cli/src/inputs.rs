//! The files commands read besides their own: the scans a list of paths names, and the tuned
//! detectors of `tune-baselines`.

use radar_ism::cfar::Detector;
use radar_ism::{Error, Result};
use std::path::{Path, PathBuf};

/// The scans named by `inputs` (files, folders of `STEM.png`, `.txt` lists), by file name.
pub fn scan_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let entries = std::fs::read_dir(input).map_err(|e| Error::io(input.display(), e))?;
            for e in entries {
                let path = e.map_err(|e| Error::io(input.display(), e))?.path();
                let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
                // `STEM.png` only: a labelled folder's labels.png, truth.png... are not scans.
                if name.to_ascii_lowercase().ends_with(".png") && name.matches('.').count() == 1 {
                    out.push(path);
                }
            }
        } else if input.extension().and_then(|e| e.to_str()) == Some("txt") {
            let text = String::from_utf8_lossy(&radar_ism::error::read_file(input)?).into_owned();
            let base = input.parent().unwrap_or(Path::new("."));
            out.extend(
                text.lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty() && !l.starts_with('#'))
                    .map(|l| base.join(l)),
            );
        } else {
            out.push(input.clone());
        }
    }
    out.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
    if let Some(w) = out.windows(2).find(|w| w[0].file_stem() == w[1].file_stem()) {
        return Err(Error::param(
            "scans",
            "scans with distinct file names (their outputs share one folder)",
            format!("{} and {}", w[0].display(), w[1].display()),
        ));
    }
    if out.is_empty() {
        return Err(Error::param("scans", "at least one Navtech PNG", "none found"));
    }
    Ok(out)
}

/// The detectors of a `tune-baselines` file (`results/tuned-baselines.json`).
pub fn load_detectors(path: &Path) -> Result<Vec<Detector>> {
    let text = radar_ism::error::read_file(path).map_err(|e| match e {
        Error::Io { context, source } => Error::Io {
            context: format!("{context} (run `radar-ism-lab tune-baselines` first)"),
            source,
        },
        other => other,
    })?;
    let v: serde_json::Value = serde_json::from_slice(&text)
        .map_err(|e| Error::data(format!("{}: {e}", path.display())))?;
    serde_json::from_value(v["detectors"].clone())
        .map_err(|e| Error::data(format!("{}: detectors: {e}", path.display())))
}

/// The 1D CA-CFAR of a `tune-baselines` file (what the maps' beam model reads).
pub fn load_cfar_1d(path: &Path) -> Result<radar_ism::cfar::CaCfar> {
    load_detectors(path)?
        .into_iter()
        .find_map(|d| match d {
            Detector::Cfar1dPolar(c) => Some(c),
            _ => None,
        })
        .ok_or_else(|| Error::data(format!("{}: no cfar-1d-polar detector", path.display())))
}
