//! The batch contract that both command lines keep, `radar-ism infer` / `map` natively and
//! `node www/cli.mjs infer` / `map` on the wasm build: which files of a folder are scans, what
//! a scan's outputs are called and where they go, and the limits of the flags both take.
//! Rules over names and numbers only (no file is read here), compiled natively and to wasm
//! (`scansInFolder`, `checkBatchOptions`, `occupiedCells` in the wasm build's `wasm::batch`),
//! so that neither command line writes them again.
//!
//! The layout: per scan `OUT/STEM/` holding [`OUTPUT_FILES`] and the [`ENTRY_FILE`] that says
//! which model read which bytes, the folder made visible by one rename of a hidden
//! [`PARTIAL_PREFIX`] folder (all or nothing), beside the run's `summary.json`; a map's four
//! files ([`MAP_FILES`]) in `OUT/` as one set.

use crate::error::{Error, Result};

/// A scan's outputs inside its folder `OUT/STEM/`: p and gamma as f32 `.npy` on the model's
/// Cartesian grid, and their pictures (occupancy in greys, uncertainty in inferno, the
/// Fig. 5(d) segmentation).
pub const OUTPUT_FILES: [&str; 5] =
    ["p.npy", "gamma.npy", "occupancy.png", "uncertainty.png", "segmentation.png"];

/// The record beside [`OUTPUT_FILES`] that a resumed run reads: the settings the scan was
/// inferred with (model digest, scan digest, range resolution, gamma threshold) and the
/// outputs' lengths. A scan is skipped only where both match.
pub const ENTRY_FILE: &str = "infer.json";

/// The prefix of the hidden folder a scan's outputs are written into before one rename makes
/// them `OUT/STEM/`; a killed run's are removed by the next.
pub const PARTIAL_PREFIX: &str = ".radar-ism-partial-";

/// A map's files in `OUT/`, written as one set once every scan has been fused.
pub const MAP_FILES: [&str; 4] = ["map.pgm", "map.yaml", "map.json", "map.png"];

/// The default `--gamma-threshold`: cells with gamma above it are unknown in the segmentation.
pub const DEFAULT_GAMMA_THRESHOLD: f32 = 1.0;

/// A map cell is called occupied (for IoU against labels) where p exceeds this.
pub const OCCUPIED_P: f32 = 0.5;

/// `--cell`'s range (m) for `map`.
pub const CELL_M: (f64, f64) = (0.05, 10.0);

/// What kind of file a scan is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum ScanKind {
    /// A Navtech-layout polar PNG (`STEM.png`).
    Png,
    /// f32 or u8 `.npy` on the model's polar grid (`STEM.npy`).
    Npy,
    /// The simulator's `.npy` twin of a PNG (`STEM.scan.npy`).
    SimNpy,
}

/// A scan of a folder: its stem (the name of its output folder) and its file name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScanFile {
    /// `STEM`.
    pub stem: String,
    /// The file's name in the folder.
    pub file: String,
    /// Its kind.
    pub kind: ScanKind,
}

/// The stem and kind of `name` if it names a scan: `STEM.png`, `STEM.npy` or `STEM.scan.npy`
/// (the extension in any case) where STEM is not empty and holds no dot, so that what
/// `simulate`, `label` and `infer` write beside a scan (`STEM.labels.png`, `STEM.truth.png`,
/// ...) and hidden files are not scans.
pub fn scan_stem(name: &str) -> Option<(&str, ScanKind)> {
    let lower = name.to_ascii_lowercase();
    let (cut, kind) = if lower.ends_with(".scan.npy") {
        (".scan.npy".len(), ScanKind::SimNpy)
    } else if lower.ends_with(".npy") {
        (".npy".len(), ScanKind::Npy)
    } else if lower.ends_with(".png") {
        (".png".len(), ScanKind::Png)
    } else {
        return None;
    };
    let stem = &name[..name.len() - cut];
    (!stem.is_empty() && !stem.contains(['.', '/', '\\', '\0'])).then_some((stem, kind))
}

/// The scans among a folder's file names, one per stem (a PNG before `STEM.npy` before the
/// simulator's `STEM.scan.npy`), sorted by stem.
pub fn scans_in_folder<'a>(names: impl IntoIterator<Item = &'a str>) -> Vec<ScanFile> {
    let mut by_stem = std::collections::BTreeMap::<&str, (ScanKind, &str)>::new();
    for name in names {
        if let Some((stem, kind)) = scan_stem(name) {
            let keep = by_stem.get(stem).is_none_or(|&(k, n)| (kind, name) < (k, n));
            if keep {
                by_stem.insert(stem, (kind, name));
            }
        }
    }
    by_stem
        .into_iter()
        .map(|(stem, (kind, file))| ScanFile { stem: stem.into(), file: file.into(), kind })
        .collect()
}

/// A scan's entry, its folder's [`ENTRY_FILE`], as both command lines write it: which scan
/// file (`scan`) gave which folder (`outputs`), the model's id, each of [`OUTPUT_FILES`]'
/// length in bytes (`output_bytes`, what a resumed run checks), the `settings` it was inferred
/// with (what a resumed run compares), and over the cells within the radar's reach (`inside`)
/// the fractions called occupied and free by map_server's thresholds
/// ([`crate::mapping::ROS_OCCUPIED_THRESH`], [`crate::mapping::ROS_FREE_THRESH`]) and the mean
/// gamma.
#[allow(clippy::too_many_arguments)]
pub fn entry(
    scan: &str,
    stem: &str,
    model_id: &str,
    output_bytes: &[usize],
    settings: serde_json::Value,
    p: &[f32],
    gamma: &[f32],
    inside: &[bool],
) -> Result<serde_json::Value> {
    let cells = inside.len();
    crate::error::ensure_len(
        "output_bytes",
        output_bytes.len(),
        OUTPUT_FILES.len(),
        "one length per output file",
    )?;
    crate::error::ensure_len("p", p.len(), cells, "one value per map cell")?;
    crate::error::ensure_len("gamma", gamma.len(), cells, "one value per map cell")?;
    let within: Vec<usize> = (0..cells).filter(|&c| inside[c]).collect();
    let n = within.len().max(1) as f64;
    let fraction = |f: &dyn Fn(f32) -> bool| within.iter().filter(|&&c| f(p[c])).count() as f64 / n;
    let lengths: serde_json::Map<String, serde_json::Value> =
        OUTPUT_FILES.iter().zip(output_bytes).map(|(f, &b)| (f.to_string(), b.into())).collect();
    Ok(serde_json::json!({
        "scan": scan,
        "outputs": stem,
        "model": model_id,
        "output_bytes": lengths,
        "settings": settings,
        "occupied_fraction": fraction(&|v| v > crate::mapping::ROS_OCCUPIED_THRESH),
        "free_fraction": fraction(&|v| v < crate::mapping::ROS_FREE_THRESH),
        "mean_gamma": within.iter().map(|&c| f64::from(gamma[c])).sum::<f64>() / n,
    }))
}

/// A run's `summary.json`, as both command lines write it: the model's id, and the entry
/// ([`ENTRY_FILE`]) of every scan whose folder the run wrote or found done, sorted by scan (one
/// order for any listing, worker count or shard split; `radar-ism merge` joins shards' into
/// this). The Node CLI adds its run's figures beside these (`run`, and `iou` for labelled
/// scans); a failed scan has no entry, and is named on stderr and by the exit status.
pub fn summary(model_id: &str, mut entries: Vec<serde_json::Value>) -> serde_json::Value {
    sort_entries(&mut entries, "scan");
    serde_json::json!({ "model": model_id, "count": entries.len(), "scans": entries })
}

/// Sorts summary entries by their field `key` (as JSON text), the one order of a single run
/// and of a merge.
pub fn sort_entries(items: &mut [serde_json::Value], key: &str) {
    items.sort_by_cached_key(|v| v.get(key).map(|k| k.to_string()).unwrap_or_default());
}

/// What a run writes at the top of `OUT/` itself, beside the scans' folders: no scan's folder
/// may take these names (compared without case: some file systems ignore it).
pub const RUN_FILES: [&str; 2] = ["summary.json", "summary.md"];

/// Refuses a stem that cannot name a scan's output folder inside `OUT/`: empty, hidden (a
/// partial folder's [`PARTIAL_PREFIX`] among them), holding a path separator, or one of the
/// run's own [`RUN_FILES`].
pub fn check_output_stem(stem: &str) -> Result<()> {
    if stem.is_empty() || stem.starts_with('.') || stem.contains(['/', '\\', '\0']) {
        return Err(Error::param(
            "scan",
            "a file name whose stem can name a folder inside --out, not empty, hidden or holding a path separator (this one cannot name a folder): rename the file",
            format!("{stem:?}"),
        ));
    }
    if RUN_FILES.iter().any(|f| stem.eq_ignore_ascii_case(f)) {
        return Err(Error::param(
            "scan",
            format!(
                "a stem other than the run's own files {RUN_FILES:?} (the run's own {stem} needs that name): rename the file"
            ),
            format!("{stem:?}"),
        ));
    }
    Ok(())
}

/// `--range-resolution` (metres per range bin) in `(0, MAX_RANGE_RESOLUTION_M]`.
pub fn check_range_resolution_m(m: f64) -> Result<f64> {
    let max = crate::navtech::MAX_RANGE_RESOLUTION_M;
    if m.is_finite() && m > 0.0 && m <= max {
        Ok(m)
    } else {
        Err(Error::param("range-resolution", format!("metres per range bin in (0, {max}]"), m))
    }
}

/// `--gamma-threshold`: a finite number >= 0.
pub fn check_gamma_threshold(g: f32) -> Result<f32> {
    if g.is_finite() && g >= 0.0 {
        Ok(g)
    } else {
        Err(Error::param("gamma-threshold", "a number >= 0", g))
    }
}

/// `--cell` (m) in [`CELL_M`].
pub fn check_cell_m(m: f64) -> Result<f64> {
    let (lo, hi) = CELL_M;
    if m.is_finite() && (lo..=hi).contains(&m) {
        Ok(m)
    } else {
        Err(Error::param("cell", format!("metres in [{lo}, {hi}]"), m))
    }
}

/// `--gamma-max`, `--hit-p`, `--free-margin` and `--occlusion-p` over `rule` (a model's
/// `map_fusion`, or plain), checked as the map will use them.
pub fn check_fusion(
    rule: crate::mapping::FusionRule,
    by: crate::mapping::FusionOverrides,
) -> Result<crate::mapping::FusionRule> {
    let rule = rule.overridden(by);
    rule.apply(crate::mapping::MapperConfig::default())?;
    Ok(rule)
}

/// Whether a map cell of probability `p` counts as occupied ([`OCCUPIED_P`]).
pub fn occupied(p: f32) -> bool {
    p > OCCUPIED_P
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_summary_lists_the_entries_by_scan_whatever_order_they_came_in() {
        let entry = |scan: &str| serde_json::json!({ "scan": scan, "outputs": scan });
        let s = summary("deep-ism", vec![entry("b.png"), entry("a.png")]);
        assert_eq!(s["model"], "deep-ism");
        assert_eq!(s["count"], 2);
        assert_eq!(s["scans"][0]["scan"], "a.png");
        assert_eq!(s["scans"][1]["scan"], "b.png");
    }

    #[test]
    fn a_stem_names_a_folder_inside_out_or_is_refused() {
        for ok in ["scan", "scan.v2", "frame_1"] {
            assert!(check_output_stem(ok).is_ok(), "{ok}");
        }
        for bad in ["", ".", "..", "..scan", ".radar-ism-partial-x", "a/b", "a\\b", "a\0"] {
            let e = check_output_stem(bad).unwrap_err().to_string();
            assert!(e.contains("cannot name a folder"), "{bad:?}: {e}");
        }
        for run in ["summary.json", "Summary.MD"] {
            let e = check_output_stem(run).unwrap_err().to_string();
            assert!(e.contains(&format!("the run's own {run} needs")), "{e}");
        }
    }

    #[test]
    fn a_folder_lists_one_scan_per_stem_and_never_what_is_written_beside_it() {
        let names = [
            "b.png",
            "b.scan.npy",
            "b.labels.png",
            "b.truth.png",
            "a.scan.npy",
            "a.npy",
            "c.PNG",
            ".hidden.png",
            ".png",
            "notes.txt",
            "summary.json",
            "x.native.png",
        ];
        let got = scans_in_folder(names);
        let pairs: Vec<(&str, &str)> =
            got.iter().map(|s| (s.stem.as_str(), s.file.as_str())).collect();
        assert_eq!(pairs, [("a", "a.npy"), ("b", "b.png"), ("c", "c.PNG")]);
    }

    #[test]
    fn the_limits_refuse_what_the_command_lines_refuse() {
        assert!(check_range_resolution_m(0.0438).is_ok());
        for bad in [0.0, -1.0, 10.5, f64::NAN] {
            assert!(check_range_resolution_m(bad).is_err(), "{bad}");
        }
        assert!(check_cell_m(0.3).is_ok() && check_cell_m(0.01).is_err());
        assert!(check_gamma_threshold(0.0).is_ok() && check_gamma_threshold(-0.1).is_err());
        let plain = crate::mapping::FusionRule::default();
        let by = |hit_p, free_margin_m, occlusion_p| crate::mapping::FusionOverrides {
            hit_p,
            free_margin_m,
            occlusion_p,
            ..Default::default()
        };
        assert!(check_fusion(plain, by(Some(0.65), Some(0.6), Some(0.7))).is_ok());
        assert!(check_fusion(plain, by(Some(0.5), None, None)).is_err());
        assert!(check_fusion(plain, by(None, Some(0.6), None)).is_err(), "a margin needs a hit p");
        assert!(check_fusion(plain, by(None, None, Some(1.0))).is_err());
        assert!(check_output_stem("a").is_ok() && check_output_stem(".a").is_err());
        assert!(occupied(0.51) && !occupied(0.5));
    }
}
