//! The files commands read besides their own: the scans a list of paths names, and the tuned
//! detectors of `tune-baselines`.

use radar_ism::cfar::Detector;
use radar_ism::{Error, Result};
use std::path::{Path, PathBuf};

/// The scans named by `inputs` (files, folders, `.txt` lists, one path a line), sorted by
/// their stems. A folder's scans are those the library's rule lists
/// ([`radar_ism::batch::scans_in_folder`]: `STEM.png`, `STEM.npy`, `STEM.scan.npy`), the rule
/// the Node CLI asks the wasm build for.
pub fn scan_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let entries = std::fs::read_dir(input).map_err(|e| Error::io(input.display(), e))?;
            let mut names = Vec::new();
            for e in entries {
                let e = e.map_err(|e| Error::io(input.display(), e))?;
                // Folders are not scans; a name that cannot be looked at stays and fails alone.
                if !e.path().metadata().is_ok_and(|m| m.is_dir()) {
                    names.extend(e.file_name().to_str().map(String::from));
                }
            }
            let scans = radar_ism::batch::scans_in_folder(names.iter().map(String::as_str));
            out.extend(scans.into_iter().map(|s| input.join(s.file)));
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
    out.sort_by(|a, b| (scan_stem(a), a.file_name()).cmp(&(scan_stem(b), b.file_name())));
    if let Some(w) = out.windows(2).find(|w| scan_stem(&w[0]) == scan_stem(&w[1])) {
        return Err(Error::param(
            "scans",
            "scans with distinct stems (each has its output folder OUT/STEM/)",
            format!("{} and {}", w[0].display(), w[1].display()),
        ));
    }
    if out.is_empty() {
        return Err(Error::param("scans", "at least one Navtech PNG or .npy scan", "none found"));
    }
    Ok(out)
}

/// The stem of a scan's file, the name of its output folder: what the library's rule says
/// (`a.scan.npy` is `a`), else the name less its extension.
pub fn scan_stem(path: &Path) -> String {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    match radar_ism::batch::scan_stem(&name) {
        Some((stem, _)) => stem.to_string(),
        None => path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
    }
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
