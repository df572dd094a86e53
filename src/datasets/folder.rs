//! The labelled-folder layout: what `radar-ism simulate` and `radar-ism label` write, and what
//! everything downstream reads (`map`, `eval --data`, `train --data`), so that simulated and
//! real drives are read the same way.
//!
//! Per frame `<stem>`: `<stem>.png` (the Navtech layout on the model's polar grid),
//! `<stem>.scan.npy` (float32 `[azimuths, range_bins]` in `[0, 1]`), `<stem>.labels.png` and
//! `<stem>.observability.png` (8-bit, the model's Cartesian grid), and from the simulator
//! `<stem>.truth.png`; `manifest.json` lists the frames with their poses and times.

use crate::error::{Error, Result};
use crate::files::{npy_f32, write_atomic, write_set_atomic};
use crate::geometry::{CartesianGrid, CartesianMap, PolarGrid, PolarScan};
use crate::navtech::NavtechScan;
use crate::sim::Pose;
use std::path::{Path, PathBuf};

/// What the manifest says each file holds.
pub fn encoding() -> serde_json::Value {
    serde_json::json!({
        "scan_png": "Navtech polar layout (int64 LE timestamp, uint16 LE encoder /5600*2pi, valid byte, 8-bit power per bin) on the model's polar grid",
        "native_png": "the same layout at the drive's sensor's native bins (native_range_resolution_m, native_range_bins per frame), as the sensor wrote it; scan_png is it resampled as a real scan is",
        "scan_npy": "f32 [azimuths, range_bins] in [0, 1] on the model's polar grid",
        "labels": "8-bit grey, 1 occupied, 0 free (meaningful where observability is 1)",
        "observability": "8-bit grey, 0 unobserved, 1 observed, 2 partially observed",
        "truth": "8-bit grey, 1 where an object spans the truth height band",
    })
}

/// One frame to write.
pub struct FrameFiles<'a> {
    /// File name stem.
    pub stem: &'a str,
    /// The scan on the model's polar grid.
    pub scan: &'a PolarScan,
    /// The scan's first azimuth time (UNIX microseconds) and rotation period.
    pub scan_time_us: (i64, i64),
    /// Labels `y`, on the model's Cartesian grid.
    pub labels: &'a CartesianMap<u8>,
    /// Observability `o`, on the labels' grid.
    pub observability: &'a CartesianMap<u8>,
    /// The true occupancy, where known (the simulator), on the labels' grid.
    pub truth: Option<&'a CartesianMap<u8>>,
    /// Where the frame was taken, where known.
    pub pose: Option<Pose>,
    /// Seconds since the drive began.
    pub timestamp_s: f64,
}

/// Writes one frame's files into `out` (each atomically) and returns its manifest entry.
pub fn write_frame(out: &Path, frame: &FrameFiles<'_>) -> Result<serde_json::Value> {
    let stem = frame.stem;
    frame.labels.ensure_grid("observability", frame.observability)?;
    if let Some(truth) = frame.truth {
        frame.labels.ensure_grid("truth", truth)?;
    }
    let cartesian = frame.labels.grid();
    let polar = frame.scan.grid();
    let bytes: Vec<u8> =
        frame.scan.values().iter().map(|&v| libm::roundf(v * 255.0) as u8).collect();
    let nav = NavtechScan::from_grid(polar, &bytes, frame.scan_time_us.0, frame.scan_time_us.1)?;
    let grey = |data: &[u8]| crate::render::png_grey(cartesian.width, cartesian.height, data);
    let mut files = vec![
        (out.join(format!("{stem}.png")), nav.encode_png()?),
        (
            out.join(format!("{stem}.scan.npy")),
            npy_f32(&[polar.azimuths as u64, polar.range_bins as u64], frame.scan.values())?,
        ),
        (out.join(format!("{stem}.labels.png")), grey(frame.labels)?),
        (out.join(format!("{stem}.observability.png")), grey(frame.observability)?),
    ];
    if let Some(truth) = frame.truth {
        files.push((out.join(format!("{stem}.truth.png")), grey(truth)?));
    }
    // One set: a frame's files are all there or none are.
    write_set_atomic(&files.iter().map(|(p, b)| (p.as_path(), b.as_slice())).collect::<Vec<_>>())?;
    Ok(serde_json::json!({
        "scan_png": format!("{stem}.png"),
        "scan_npy": format!("{stem}.scan.npy"),
        "labels": format!("{stem}.labels.png"),
        "observability": format!("{stem}.observability.png"),
        "truth": frame.truth.map(|_| format!("{stem}.truth.png")),
        "pose": frame.pose,
        "timestamp_s": frame.timestamp_s,
    }))
}

/// Writes `manifest.json`: `header`'s fields, the grids, the encoding and `frames`.
pub fn write_manifest(
    out: &Path,
    header: serde_json::Map<String, serde_json::Value>,
    polar: &PolarGrid,
    cartesian: &CartesianGrid,
    frames: Vec<serde_json::Value>,
) -> Result<()> {
    write_manifest_as(out, "manifest.json", header, polar, cartesian, frames)
}

/// [`write_manifest`] under another name (a shard's manifest).
pub fn write_manifest_as(
    out: &Path,
    name: &str,
    mut header: serde_json::Map<String, serde_json::Value>,
    polar: &PolarGrid,
    cartesian: &CartesianGrid,
    frames: Vec<serde_json::Value>,
) -> Result<()> {
    header.insert("count".into(), frames.len().into());
    header.insert("polar".into(), serde_json::to_value(polar).expect("json"));
    header.insert("cartesian".into(), serde_json::to_value(cartesian).expect("json"));
    header.insert("encoding".into(), encoding());
    header.insert("frames".into(), frames.into());
    let text = serde_json::to_string_pretty(&serde_json::Value::Object(header)).expect("json");
    write_atomic(&out.join(name), text.as_bytes())
}

/// A frame of a labelled folder, read back.
#[derive(Debug, Clone)]
pub struct LabelledFrame {
    /// The scan on the model's polar grid.
    pub scan: PolarScan,
    /// Labels `y`.
    pub labels: CartesianMap<u8>,
    /// Observability `o`.
    pub observability: CartesianMap<u8>,
    /// The truth, where the folder has it.
    pub truth: Option<CartesianMap<u8>>,
    /// The pose, where the folder has it.
    pub pose: Option<Pose>,
}

/// A labelled folder: its grids and frames' files.
#[derive(Debug, Clone)]
pub struct LabelledFolder {
    /// The folder.
    pub dir: PathBuf,
    /// The scans' polar grid.
    pub polar: PolarGrid,
    /// The labels' Cartesian grid.
    pub cartesian: CartesianGrid,
    frames: Vec<serde_json::Value>,
}

impl LabelledFolder {
    /// Opens `dir` by its `manifest.json`.
    pub fn open(dir: &Path) -> Result<Self> {
        let path = dir.join("manifest.json");
        let v: serde_json::Value = serde_json::from_slice(&crate::error::read_file(&path)?)
            .map_err(|e| Error::data(format!("{}: not JSON: {e}", path.display())))?;
        // `simulate` keeps its grids inside the simulator's configuration.
        let grid = |key: &str| v.get(key).cloned().or_else(|| v["config"].get(key).cloned());
        // The grids validate as they are read (`PolarGrid`'s and `CartesianGrid`'s serde), so
        // a manifest's absurd or zero sizes are refused here, before any scan is read.
        fn read_grid<T: serde::de::DeserializeOwned>(
            g: Option<serde_json::Value>,
            key: &str,
            path: &Path,
        ) -> Result<T> {
            let g = g.ok_or_else(|| Error::data(format!("{}: no {key} grid", path.display())))?;
            serde_json::from_value(g)
                .map_err(|e| Error::data(format!("{}: its {key} grid: {e}", path.display())))
        }
        let polar: PolarGrid = read_grid(grid("polar"), "polar", &path)?;
        let cartesian: CartesianGrid = read_grid(grid("cartesian"), "cartesian", &path)?;
        let frames = v["frames"]
            .as_array()
            .cloned()
            .ok_or_else(|| Error::data(format!("{}: no \"frames\" array", path.display())))?;
        if frames.is_empty() {
            return Err(Error::data(format!("{}: lists no frames", path.display())));
        }
        Ok(Self { dir: dir.to_path_buf(), polar, cartesian, frames })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the folder lists no frames (never: [`LabelledFolder::open`] refuses).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// A file of frame `index` named by manifest key `key`, which must be a plain file name.
    fn file(&self, index: usize, key: &str) -> Result<Option<PathBuf>> {
        let Some(name) = self.frames[index].get(key).and_then(|n| n.as_str()) else {
            return Ok(None);
        };
        let plain = Path::new(name).file_name().is_some_and(|f| f == name) && name != "..";
        if !plain {
            return Err(Error::data(format!(
                "{}: frames[{index}].{key} is {name:?}; expected a plain file name in the folder",
                self.dir.display()
            )));
        }
        Ok(Some(self.dir.join(name)))
    }

    /// Reads frame `index`: its scan (the Navtech PNG resampled, as a real scan is), labels,
    /// observability, and truth and pose where present; every size checked against the grids.
    pub fn frame(&self, index: usize) -> Result<LabelledFrame> {
        let need = |key: &str| {
            self.file(index, key)?.ok_or_else(|| {
                Error::data(format!("{}: frames[{index}] has no {key}", self.dir.display()))
            })
        };
        let scan_path = need("scan_png")?;
        let scan = NavtechScan::decode_png(
            &crate::error::read_file(&scan_path)?,
            Some(self.polar.bin_size_m),
        )
        .and_then(|s| s.to_polar_grid(&self.polar))
        .map_err(|e| Error::data(format!("{}: {e}", scan_path.display())))?;
        let grey = |path: PathBuf| -> Result<CartesianMap<u8>> {
            let (w, h, data) = crate::render::decode_grey_png(&crate::error::read_file(&path)?)
                .map_err(|e| Error::data(format!("{}: {e}", path.display())))?;
            if (w, h) != (self.cartesian.width, self.cartesian.height) {
                return Err(Error::data(format!(
                    "{}: expected {} x {} cells, got {w} x {h}",
                    path.display(),
                    self.cartesian.width,
                    self.cartesian.height
                )));
            }
            CartesianMap::new(self.cartesian, data)
        };
        let binary = |key: &str| -> Result<CartesianMap<u8>> {
            let path = need(key)?;
            let map = grey(path.clone())?;
            crate::labels::check_binary(key, &map)
                .map_err(|e| Error::data(format!("{}: {e}", path.display())))?;
            Ok(map)
        };
        let labels = binary("labels")?;
        let observability = grey(need("observability")?)?;
        crate::labels::observability::check(&observability)
            .map_err(|e| Error::data(format!("{}: {e}", self.dir.display())))?;
        let truth = match self.file(index, "truth")? {
            Some(_) => Some(binary("truth")?),
            None => None,
        };
        let pose = self.frames[index]
            .get("pose")
            .filter(|p| !p.is_null())
            .map(|p| serde_json::from_value::<Pose>(p.clone()))
            .transpose()
            .map_err(|e| {
                Error::data(format!("{}: frames[{index}].pose: {e}", self.dir.display()))
            })?;
        Ok(LabelledFrame { scan, labels, observability, truth, pose })
    }
}
