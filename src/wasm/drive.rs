//! Scans and what the classical methods make of them: the simulated [`Drive`] and its
//! [`SimFrame`]s, dataset and Navtech PNG scans decoded onto the model's grid, the detectors
//! (`detect`, `cfarPolar`) and the beam inverse sensor model (`beamIsm`), and the paper's IoU
//! of a frame (`frameIou`) or of many ([`IouAccumulator`]) against the labels.

use super::args::{bytes, finite, microseconds, options, polar_scan, text, whole};
use super::grids::sampler;
use crate::cfar::{CaCfar, DEFAULT_SPAN_DB, Detector};
use crate::geometry::{CartesianGrid, CartesianMap, PolarGrid, PolarScan};
use crate::sim::{SimConfig, Simulator};
use wasm_bindgen::prelude::*;

/// Options of a simulated drive.
#[derive(serde::Deserialize, serde::Serialize, Default)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct DriveOptions {
    speckle: Option<bool>,
    saturation: Option<bool>,
    phase_noise: Option<bool>,
    ghosts: Option<bool>,
    second_returns: Option<bool>,
    side_lobes: Option<bool>,
    /// The sensor the drive imitates (`"oxford"`, `"boreas-early"`, `"boreas-late"`,
    /// `"radiate"`, or `"simulated"` for the model's own grid); absent: drawn per drive, as
    /// for training.
    sensor: Option<crate::navtech::Layout>,
}

/// A simulated drive: frames of a procedurally generated town (the same seed gives the same
/// frames as the native simulator, bit for bit).
#[wasm_bindgen]
pub struct Drive {
    sim: Simulator,
}

/// One simulated frame.
#[wasm_bindgen]
pub struct SimFrame {
    frame: crate::sim::Frame,
}

#[wasm_bindgen]
impl Drive {
    /// A drive of `seed`; `options` may switch artefacts off: `{ speckle, saturation,
    /// phaseNoise, ghosts, secondReturns, sideLobes }` (booleans), and pick the sensor it
    /// imitates: `sensor: "oxford" | "boreas-early" | "boreas-late" | "radiate" | "simulated"`
    /// (absent: drawn per drive). A sensor of fine bins costs more to simulate (Oxford's
    /// 0.0438 m: ~4x RADIATE's 0.1736 m, `benches/wasm.mjs`).
    #[wasm_bindgen(constructor)]
    pub fn new(
        #[wasm_bindgen(unchecked_param_type = "number")] seed: JsValue,
        #[wasm_bindgen(unchecked_param_type = "DriveOptions | undefined")] options: JsValue,
    ) -> Result<Drive, JsError> {
        let seed = whole("seed", &seed, 0, u32::MAX as u64)?;
        let o: DriveOptions = self::options("drive options", &options)?.unwrap_or_default();
        let mut cfg = SimConfig::default();
        let a = &mut cfg.radar.artefacts;
        a.speckle = o.speckle.unwrap_or(a.speckle);
        a.saturation = o.saturation.unwrap_or(a.saturation);
        a.phase_noise = o.phase_noise.unwrap_or(a.phase_noise);
        a.ghosts = o.ghosts.unwrap_or(a.ghosts);
        a.second_returns = o.second_returns.unwrap_or(a.second_returns);
        a.side_lobes = o.side_lobes.unwrap_or(a.side_lobes);
        if let Some(layout) = o.sensor {
            cfg.sensor.layouts = vec![layout];
        }
        cfg.frames_per_drive = 100_000;
        Ok(Drive { sim: Simulator::new(cfg, seed as u64)? })
    }

    /// Frame `index` (4 Hz), an integer in `[0, 100000)`.
    pub fn frame(
        &self,
        #[wasm_bindgen(unchecked_param_type = "number")] index: JsValue,
    ) -> Result<SimFrame, JsError> {
        let index = whole("index", &index, 0, self.sim.config().frames_per_drive as u64 - 1)?;
        Ok(SimFrame { frame: self.sim.frame(index) })
    }

    /// Azimuths of the scans.
    #[wasm_bindgen(getter)]
    pub fn azimuths(&self) -> usize {
        self.sim.config().polar.azimuths
    }

    /// Range bins of the scans.
    #[wasm_bindgen(getter, js_name = rangeBins)]
    pub fn range_bins(&self) -> usize {
        self.sim.config().polar.range_bins
    }

    /// Range bins the drive's radar renders at (its sensor's native bins out to the model's
    /// range) before the scan is resampled to the model's grid as a real scan is.
    #[wasm_bindgen(getter, js_name = nativeRangeBins)]
    pub fn native_range_bins(&self) -> usize {
        self.sim.native_grid().range_bins
    }

    /// Metres per native range bin (see `nativeRangeBins`).
    #[wasm_bindgen(getter, js_name = nativeBinSizeM)]
    pub fn native_bin_size_m(&self) -> f64 {
        self.sim.native_grid().bin_size_m
    }

    /// Side of the Cartesian maps (cells).
    #[wasm_bindgen(getter, js_name = mapSize)]
    pub fn map_size(&self) -> usize {
        self.sim.config().cartesian.width
    }
}

#[wasm_bindgen]
impl SimFrame {
    /// The scan in `[0, 1]` (`azimuths x rangeBins`).
    #[wasm_bindgen(getter)]
    pub fn scan(&self) -> Vec<f32> {
        self.frame.scan.values().to_vec()
    }
    /// The raw 8-bit scan.
    #[wasm_bindgen(getter, js_name = scanBytes)]
    pub fn scan_bytes(&self) -> Vec<u8> {
        self.frame.scan_bytes.clone()
    }
    /// Lidar labels (1 occupied, 0 free).
    #[wasm_bindgen(getter)]
    pub fn labels(&self) -> Vec<u8> {
        self.frame.labels.values().to_vec()
    }
    /// Observability (0 unobserved, 1 observed, 2 partially observed).
    #[wasm_bindgen(getter)]
    pub fn observability(&self) -> Vec<u8> {
        self.frame.observability.values().to_vec()
    }
    /// True occupancy.
    #[wasm_bindgen(getter)]
    pub fn truth(&self) -> Vec<u8> {
        self.frame.truth.values().to_vec()
    }
    /// Ego pose `[x_m, y_m, heading_rad]`.
    #[wasm_bindgen(getter)]
    pub fn pose(&self) -> Vec<f64> {
        vec![self.frame.pose.x_m, self.frame.pose.y_m, self.frame.pose.heading_rad]
    }
    /// Seconds since the drive began.
    #[wasm_bindgen(getter)]
    pub fn timestamp(&self) -> f64 {
        self.frame.timestamp_s
    }
    /// The scan as the drive's sensor wrote it (its native range bins, `nativeRangeResolution`
    /// metres each) in the Navtech polar PNG layout; `undefined` for a drive rendered on the
    /// model's grid.
    #[wasm_bindgen(js_name = nativePng)]
    pub fn native_png(&self) -> Result<Option<Vec<u8>>, JsError> {
        self.frame.native.as_ref().map(|n| n.encode_png()).transpose().map_err(JsError::from)
    }
    /// Metres per range bin of [`SimFrame::native_png`] (0 when there is none).
    #[wasm_bindgen(getter, js_name = nativeRangeResolution)]
    pub fn native_range_resolution(&self) -> f64 {
        self.frame.native.as_ref().map_or(0.0, |n| n.range_resolution_m)
    }
    /// The scan on the model's polar grid (300 bins of 0.3 m) in the Navtech polar PNG layout,
    /// for download or tests.
    #[wasm_bindgen(js_name = navtechPng)]
    pub fn navtech_png(&self) -> Result<Vec<u8>, JsError> {
        let g = PolarGrid::paper();
        crate::navtech::NavtechScan::from_grid(
            &g,
            &self.frame.scan_bytes,
            (self.frame.timestamp_s * 1e6) as i64,
            250_000,
        )
        .and_then(|s| s.encode_png())
        .map_err(JsError::from)
    }
}

/// Decodes a radar file as a dataset stores it (`dataset`: `"oxford"`, `"boreas"` or
/// `"radiate"`; `timestampUs`: its time in UNIX microseconds, the file name's for Oxford and
/// Boreas, the times file's for RADIATE, which sets a Boreas scan's bin size as pyboreas does)
/// and resamples it onto the model's 400 x 300 grid of 0.3 m bins: a `Float32Array` in
/// `[0, 1]`. The same reader as `radar-ism label`'s.
#[wasm_bindgen(js_name = decodeDatasetScan)]
pub fn decode_dataset_scan(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] bytes: JsValue,
    #[wasm_bindgen(unchecked_param_type = "\"oxford\" | \"boreas\" | \"radiate\"")]
    dataset: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] timestamp_us: JsValue,
) -> Result<Vec<f32>, JsError> {
    let kind: crate::navtech::DatasetKind = text("dataset", &dataset)?.parse()?;
    let t = microseconds("timestampUs", &timestamp_us)?;
    let scan =
        crate::navtech::NavtechScan::decode_dataset(&self::bytes("bytes", &bytes, None)?, kind, t)?;
    Ok(scan.to_polar_grid(&PolarGrid::paper())?.into_values())
}

/// Decodes a Navtech polar PNG (Oxford / Boreas layout) and resamples it onto the model's
/// 400 x 300 grid of 0.3 m bins: a `Float32Array` in `[0, 1]`. `rangeResolutionM` of 0 guesses
/// it from the bin count.
#[wasm_bindgen(js_name = decodeNavtechPng)]
pub fn decode_navtech_png(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] png: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] range_resolution_m: JsValue,
) -> Result<Vec<f32>, JsError> {
    let png = bytes("png", &png, None)?;
    let res = match finite("rangeResolutionM", &range_resolution_m)? {
        0.0 => None,
        r if r > 0.0 && r <= crate::navtech::MAX_RANGE_RESOLUTION_M => Some(r),
        r => {
            return Err(JsError::new(&format!(
                "rangeResolutionM: expected 0 (guess from the bin count) or metres per bin in (0, {}], got {r}",
                crate::navtech::MAX_RANGE_RESOLUTION_M
            )));
        }
    };
    let scan = crate::navtech::NavtechScan::decode_png(&png, res)?;
    Ok(scan.to_polar_grid(&PolarGrid::paper())?.into_values())
}

/// Runs a classical detector on a 400 x 300 scan and returns the 600 x 600 map (1 occupied).
/// `options`: `{ method: "cfar-1d-polar", guard, train, pfa }`, `"cfar-2d-cartesian"` (same
/// fields), `{ method: "static-threshold", threshold }` or `{ method: "os-cfar-1d", guard, train,
/// rank, pfa }`.
#[wasm_bindgen(js_name = detect)]
pub fn detect(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] scan: JsValue,
    #[wasm_bindgen(unchecked_param_type = "DetectorOptions")] options: JsValue,
) -> Result<Vec<u8>, JsError> {
    let d: Detector = self::options("detector options", &options)?.ok_or_else(|| JsError::new("detector options: expected an object such as { method: \"cfar-1d-polar\", guard, train, pfa }, got undefined"))?;
    let sampler = sampler();
    let scan = polar_scan(&scan, sampler.polar, "400 azimuths x 300 range bins")?;
    Ok(d.detect(&scan, sampler, DEFAULT_SPAN_DB)?.into_iter().map(|b| b as u8).collect())
}

/// The classical inverse sensor model of a 400 x 300 scan on the 600 x 600 map: a polar
/// detector's detections along each beam through the textbook beam model (`beam`: `{ p_occ,
/// p_free, later_detections }`, as `radar-ism-lab map-eval` tunes it), p per cell, 0.5 unknown.
/// `detector` must be a polar one (`cfar-1d-polar`, `os-cfar-1d` or `static-threshold`).
#[wasm_bindgen(js_name = beamIsm)]
pub fn beam_ism(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] scan: JsValue,
    #[wasm_bindgen(unchecked_param_type = "DetectorOptions")] detector: JsValue,
    #[wasm_bindgen(
        unchecked_param_type = "{ p_occ: number; p_free: number; later_detections: boolean }"
    )]
    beam: JsValue,
) -> Result<Vec<f32>, JsError> {
    let d: Detector = self::options("detector options", &detector)?
        .ok_or_else(|| JsError::new("detector options: expected an object, got undefined"))?;
    let beam: crate::mapping::BeamModel = self::options("beam model", &beam)?.ok_or_else(|| {
        JsError::new("beam model: expected { p_occ, p_free, later_detections }, got undefined")
    })?;
    let sampler = sampler();
    let scan = polar_scan(&scan, sampler.polar, "400 azimuths x 300 range bins")?;
    beam_probability(&d, &beam, &scan)
}

/// The beam model's p of a scan on the model's polar grid.
pub(super) fn beam_probability(
    d: &Detector,
    beam: &crate::mapping::BeamModel,
    scan: &PolarScan,
) -> Result<Vec<f32>, JsError> {
    let detections = match d {
        Detector::Cfar1dPolar(c) => c.detect_polar(scan, DEFAULT_SPAN_DB)?,
        Detector::OsCfar1d(c) => c.detect_polar(scan, DEFAULT_SPAN_DB)?,
        Detector::StaticThreshold(c) => c.detect_polar(scan)?,
        Detector::Cfar2dCartesian(_) => {
            return Err(JsError::new(
                "detector options: the beam model needs a polar detector (cfar-1d-polar, os-cfar-1d or static-threshold), got cfar-2d-cartesian",
            ));
        }
    };
    Ok(beam.map(&detections, sampler())?.p().to_vec())
}

/// 1D CA-CFAR along range on a polar scan of any size (e.g. a full-resolution Navtech scan of
/// 400 x 3768): polar detections, 1 where occupied. Values in `[0, 1]` (the sensor's bytes /
/// 255), compressed over the simulator's dynamic range.
#[wasm_bindgen(js_name = cfarPolar)]
pub fn cfar_polar(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] scan: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] azimuths: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] range_bins: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] guard: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] train: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] pfa: JsValue,
) -> Result<Vec<u8>, JsError> {
    let side = crate::geometry::MAX_GRID_SIDE as u64;
    let grid = PolarGrid::new(
        whole("azimuths", &azimuths, 4, side)?,
        whole("rangeBins", &range_bins, 1, side)?,
        1.0,
    )?;
    let cfar = CaCfar {
        guard: whole("guard", &guard, 0, side)?,
        train: whole("train", &train, 1, side)?,
        pfa: finite("pfa", &pfa)?,
    };
    let scan = polar_scan(&scan, grid, "azimuths x rangeBins")?;
    let hits = cfar.detect_polar(&scan, DEFAULT_SPAN_DB)?;
    Ok(hits.into_iter().map(|b| b as u8).collect())
}

/// IoU of a binary map (1 occupied) against the labels over observed cells, the paper's
/// protocol for one frame: `[occupied, free, mean]`.
#[wasm_bindgen(js_name = frameIou)]
pub fn frame_iou(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] predicted: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] labels: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] observability: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] truth: JsValue,
) -> Result<Vec<f64>, JsError> {
    let g = CartesianGrid::paper();
    let [p, labels, observability, truth] = map_set(
        &g,
        [
            ("map", &predicted),
            ("labels", &labels),
            ("observability", &observability),
            ("truth", &truth),
        ],
    )?;
    let p: Vec<bool> = p.iter().map(|&v| v > 0).collect();
    FrameTruth { labels, observability, truth }.iou(&p)
}

/// A simulated frame's labels, observability and truth on the model's Cartesian grid.
pub(super) struct FrameTruth {
    pub(super) labels: CartesianMap<u8>,
    pub(super) observability: CartesianMap<u8>,
    truth: CartesianMap<u8>,
}

impl FrameTruth {
    /// All three, or none when `labels` is `null` / `undefined` (a real scan has no labels).
    pub(super) fn read(
        labels: &JsValue,
        observability: &JsValue,
        truth: &JsValue,
    ) -> Result<Option<Self>, JsError> {
        if labels.is_null() || labels.is_undefined() {
            return Ok(None);
        }
        let [labels, observability, truth] = map_set(
            &CartesianGrid::paper(),
            [("labels", labels), ("observability", observability), ("truth", truth)],
        )?;
        Ok(Some(Self { labels, observability, truth }))
    }

    /// The paper's IoU of a map against the labels on observed cells: occupied, free, mean.
    pub(super) fn iou(&self, occupied: &[bool]) -> Result<Vec<f64>, JsError> {
        let g = CartesianGrid::paper();
        let masks = crate::eval::Masks::new(&g, PolarGrid::paper().max_range_m());
        let s = crate::eval::score_frame(
            occupied,
            &self.labels,
            &self.observability,
            &self.truth,
            &masks,
        )?
        .observed;
        Ok(vec![s.iou_occupied(), s.iou_free(), s.iou_mean()])
    }
}

/// A predicted map with its labels, observability (0, 1 or 2) and truth, all on `grid`.
fn map_set<const N: usize>(
    grid: &CartesianGrid,
    arrays: [(&str, &JsValue); N],
) -> Result<[CartesianMap<u8>; N], JsError> {
    let shape = format!("{} x {} cells", grid.height, grid.width);
    let mut out = Vec::with_capacity(N);
    for (name, v) in arrays {
        let values = bytes(name, v, Some((grid.len(), &shape)))?;
        match name {
            "observability" => crate::labels::observability::check(&values)?,
            "labels" | "truth" => crate::labels::check_binary(name, &values)?,
            _ => {}
        }
        out.push(CartesianMap::new(*grid, values)?);
    }
    Ok(out.try_into().unwrap_or_else(|_| unreachable!("one map per array")))
}

/// Accumulates the paper's IoU counts over many frames (counts summed over the set, not IoU
/// averaged per frame), on the default 600 x 600 map.
#[wasm_bindgen]
pub struct IouAccumulator {
    scores: crate::eval::Scores,
    frames: u32,
    masks: crate::eval::Masks,
}

impl Default for IouAccumulator {
    fn default() -> Self {
        Self::new()
    }
}

#[wasm_bindgen]
impl IouAccumulator {
    /// An empty accumulator.
    #[wasm_bindgen(constructor)]
    pub fn new() -> IouAccumulator {
        let g = CartesianGrid::paper();
        IouAccumulator {
            scores: Default::default(),
            frames: 0,
            masks: crate::eval::Masks::new(&g, PolarGrid::paper().max_range_m()),
        }
    }

    /// Adds one frame: a binary map (non-zero occupied) with its labels, observability and
    /// truth, all 600 x 600.
    pub fn add(
        &mut self,
        #[wasm_bindgen(unchecked_param_type = "Uint8Array")] predicted: JsValue,
        #[wasm_bindgen(unchecked_param_type = "Uint8Array")] labels: JsValue,
        #[wasm_bindgen(unchecked_param_type = "Uint8Array")] observability: JsValue,
        #[wasm_bindgen(unchecked_param_type = "Uint8Array")] truth: JsValue,
    ) -> Result<(), JsError> {
        let g = CartesianGrid::paper();
        let [p, labels, observability, truth] = map_set(
            &g,
            [
                ("map", &predicted),
                ("labels", &labels),
                ("observability", &observability),
                ("truth", &truth),
            ],
        )?;
        let p: Vec<bool> = p.iter().map(|&v| v > 0).collect();
        self.scores.merge(&crate::eval::score_frame(
            &p,
            &labels,
            &observability,
            &truth,
            &self.masks,
        )?);
        self.frames += 1;
        Ok(())
    }

    /// Frames added.
    #[wasm_bindgen(getter)]
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// `[occupied, free, mean]` IoU over observed cells against the labels (the paper's Table I).
    pub fn observed(&self) -> Vec<f64> {
        iou3(&self.scores.observed)
    }

    /// `[occupied, free, mean]` IoU against the true occupancy of all cells in range.
    pub fn truth(&self) -> Vec<f64> {
        iou3(&self.scores.truth)
    }

    /// `[occupied, free, mean]` IoU against the truth in occluded cells (o = 0 or 2).
    pub fn occluded(&self) -> Vec<f64> {
        iou3(&self.scores.occluded)
    }
}

fn iou3(c: &crate::eval::Confusion) -> Vec<f64> {
    vec![c.iou_occupied(), c.iou_free(), c.iou_mean()]
}
