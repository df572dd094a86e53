//! Pictures for the page: colour maps and their legends, the label and segmentation images,
//! maps on the model's grid with the radar's reach masked, PNG encode / decode, and
//! `framePictures`, everything the page draws of one frame without a model (which
//! `Ism.framePictures` extends with the model's maps).

use super::args::{MAX_ARRAY_LEN, bytes, finite, floats, options, polar_scan, text, whole};
use super::drive::{FrameTruth, beam_probability};
#[cfg(doc)]
use super::grids::model_grids;
use super::grids::sampler;
use crate::cfar::{DEFAULT_SPAN_DB, Detector};
use crate::geometry::{CartesianGrid, PolarGrid, PolarScan, PolarToCartesian};
use crate::render::Colormap;
use wasm_bindgen::prelude::*;

/// Colour-maps values into RGBA bytes for a canvas `ImageData` (`map`: greys, viridis, inferno).
#[wasm_bindgen(js_name = colorize)]
pub fn colorize(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] values: JsValue,
    #[wasm_bindgen(unchecked_param_type = "string")] map: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] vmin: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] vmax: JsValue,
) -> Result<Vec<u8>, JsError> {
    let m: Colormap = text("map", &map)?.parse()?;
    let values = floats("values", &values, None)?;
    crate::render::colorize(
        &values,
        m,
        finite("vmin", &vmin)? as f32,
        finite("vmax", &vmax)? as f32,
    )
    .map_err(JsError::from)
}

/// Legend of a colour map: `n` entries of `[value, r, g, b]`, flattened.
#[wasm_bindgen(js_name = colormapLegend)]
/// `vmin < vmax`, finite; `n` from 2 to 256.
pub fn colormap_legend(
    #[wasm_bindgen(unchecked_param_type = "string")] map: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] vmin: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] vmax: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] n: JsValue,
) -> Result<Vec<f32>, JsError> {
    let m: Colormap = text("map", &map)?.parse()?;
    let (vmin, vmax) = (finite("vmin", &vmin)?, finite("vmax", &vmax)?);
    // The legend is computed in f32.
    if vmin.abs() > f32::MAX as f64 || vmax.abs() > f32::MAX as f64 {
        return Err(JsError::new(&format!(
            "vmin, vmax: expected values within +-3.4e38 (32-bit floats), got {vmin:e}, {vmax:e}"
        )));
    }
    if vmax <= vmin {
        return Err(JsError::new(&format!("vmin, vmax: expected vmin < vmax, got {vmin}, {vmax}")));
    }
    let n = whole("n", &n, 2, 256)?;
    Ok(crate::render::legend(m, vmin as f32, vmax as f32, n)
        .into_iter()
        .flat_map(|(v, c)| [v, c[0] as f32, c[1] as f32, c[2] as f32])
        .collect())
}

/// RGBA of the paper's label map (occupied white, free black, partial dark grey, unobserved
/// light grey).
#[wasm_bindgen(js_name = labelsRgba)]
pub fn labels_rgba(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] labels: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] observability: JsValue,
) -> Result<Vec<u8>, JsError> {
    let labels = bytes("labels", &labels, None)?;
    crate::labels::check_binary("labels", &labels)?;
    let observability =
        bytes("observability", &observability, Some((labels.len(), "one per label")))?;
    crate::labels::observability::check(&observability)?;
    crate::render::labels_rgba(&labels, &observability).map_err(JsError::from)
}

thread_local! {
    /// Which cells of the shipped models' map the radar reaches (computed once per instance).
    static MODEL_MAP_INSIDE: Vec<bool> =
        PolarToCartesian::new(PolarGrid::paper(), CartesianGrid::paper()).inside;
}

/// A map on [`model_grids`]'s Cartesian grid coloured with `map` over `[vmin, vmax]`, the cells
/// beyond the radar's reach in the panel colour (they carry no measurement).
#[wasm_bindgen(js_name = mapImage)]
pub fn map_image(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] values: JsValue,
    #[wasm_bindgen(unchecked_param_type = "string")] map: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] vmin: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] vmax: JsValue,
) -> Result<Vec<u8>, JsError> {
    let grid = CartesianGrid::paper();
    let shape = format!("{} x {} map cells", grid.height, grid.width);
    let values = floats("values", &values, Some((grid.len(), &shape)))?;
    let m: Colormap = text("map", &map)?.parse()?;
    masked_map_image(&values, m, finite("vmin", &vmin)? as f32, finite("vmax", &vmax)? as f32)
}

/// [`map_image`] of values already checked to fill the model's Cartesian grid.
pub(super) fn masked_map_image(
    values: &[f32],
    m: Colormap,
    vmin: f32,
    vmax: f32,
) -> Result<Vec<u8>, JsError> {
    let picture = crate::figures::heat_map(&CartesianGrid::paper(), values, m, vmin, vmax)?;
    Ok(MODEL_MAP_INSIDE.with(|inside| picture.mask_outside(inside)).rgba)
}

/// The Fig. 5(d) segmentation of a map on [`model_grids`]'s grid as RGBA (occupied white, free
/// black, unknown grey where `gamma > gammaThreshold`), beyond the radar's reach masked.
#[wasm_bindgen(js_name = segmentationImage)]
pub fn segmentation_image(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] p: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] gamma: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] gamma_threshold: JsValue,
) -> Result<Vec<u8>, JsError> {
    let grid = CartesianGrid::paper();
    let shape = format!("{} x {} map cells", grid.height, grid.width);
    let p = floats("p", &p, Some((grid.len(), &shape)))?;
    let gamma = floats("gamma", &gamma, Some((grid.len(), &shape)))?;
    let t = finite("gammaThreshold", &gamma_threshold)?;
    let classes = crate::render::segment::classify(&p, &gamma, t as f32);
    let picture = crate::figures::Picture {
        width: grid.width,
        height: grid.height,
        rgba: crate::render::segmentation_rgba(&classes),
    };
    Ok(MODEL_MAP_INSIDE.with(|inside| picture.mask_outside(inside)).rgba)
}

/// RGBA of a segmentation (0 free black, 1 occupied white, 2 unknown grey).
#[wasm_bindgen(js_name = segmentationRgba)]
pub fn segmentation_rgba(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] classes: JsValue,
) -> Result<Vec<u8>, JsError> {
    let classes = bytes("classes", &classes, None)?;
    if let Some(i) = classes.iter().position(|&c| c > 2) {
        return Err(JsError::new(&format!(
            "classes[{i}] is {}, expected 0 (free), 1 (occupied) or 2 (unknown)",
            classes[i]
        )));
    }
    Ok(crate::render::segmentation_rgba(&classes))
}

/// Milliseconds from the host's clock (`performance.now()` where there is one).
pub(super) fn now_ms() -> f64 {
    let performance = js_sys::Reflect::get(&js_sys::global(), &"performance".into()).ok();
    performance
        .and_then(|p| {
            let now = js_sys::Reflect::get(&p, &"now".into()).ok()?;
            now.dyn_ref::<js_sys::Function>()?.call0(&p).ok()?.as_f64()
        })
        .unwrap_or_else(js_sys::Date::now)
}

/// Sets `key` of a result object.
pub(super) fn put(o: &js_sys::Object, key: &str, v: impl Into<JsValue>) -> Result<(), JsError> {
    js_sys::Reflect::set(o, &key.into(), &v.into())
        .map(|_| ())
        .map_err(|_| JsError::new(&format!("could not set {key} on the frame's result")))
}

/// The parts of [`frame_pictures`] that need no model, into `out`; the detections are returned
/// for the caller's own use.
pub(super) fn classical_pictures(
    out: &js_sys::Object,
    scan: &PolarScan,
    detector: &Detector,
    beam: Option<&crate::mapping::BeamModel>,
    truth: Option<&FrameTruth>,
) -> Result<(), JsError> {
    let sampler = sampler();
    let timings = js_sys::Object::new();
    put(
        out,
        "polar",
        js_sys::Uint8Array::from(
            &crate::render::colorize(scan.values(), Colormap::Greys, 0.0, 1.0)?[..],
        ),
    )?;
    put(
        out,
        "cart",
        js_sys::Uint8Array::from(
            &masked_map_image(&sampler.sample_scan(scan)?, Colormap::Greys, 0.0, 1.0)?[..],
        ),
    )?;
    if let Some(t) = truth {
        put(
            out,
            "labels",
            js_sys::Uint8Array::from(&crate::render::labels_rgba(&t.labels, &t.observability)?[..]),
        )?;
        put(out, "labelValues", js_sys::Uint8Array::from(&t.labels[..]))?;
        put(out, "obsValues", js_sys::Uint8Array::from(&t.observability[..]))?;
    }
    let t0 = now_ms();
    let cfar = detector.detect(scan, sampler, DEFAULT_SPAN_DB)?;
    put(&timings, "cfar", now_ms() - t0)?;
    let cfar_values: Vec<f32> = cfar.iter().map(|&b| b as u8 as f32).collect();
    put(
        out,
        "cfar",
        js_sys::Uint8Array::from(&masked_map_image(&cfar_values, Colormap::Greys, 0.0, 1.0)?[..]),
    )?;
    if let Some(t) = truth {
        put(out, "iouCfar", js_sys::Float64Array::from(&t.iou(&cfar)?[..]))?;
    }
    if let Some(b) = beam {
        put(out, "beamP", js_sys::Float32Array::from(&beam_probability(detector, b, scan)?[..]))?;
    }
    put(out, "timings", timings)?;
    Ok(())
}

/// The arguments every frame call shares.
pub(super) type FrameInput =
    (PolarScan, Detector, Option<crate::mapping::BeamModel>, Option<FrameTruth>);

/// Reads the arguments every frame call shares, before anything waits (the caller may reuse
/// its buffers).
pub(super) fn frame_arguments(
    scan: &JsValue,
    detector: &JsValue,
    beam: &JsValue,
    labels: &JsValue,
    observability: &JsValue,
    truth: &JsValue,
) -> Result<FrameInput, JsError> {
    let scan = polar_scan(scan, PolarGrid::paper(), "400 azimuths x 300 range bins")?;
    let detector: Detector = self::options("detector options", detector)?
        .ok_or_else(|| JsError::new("detector options: expected an object such as { method: \"cfar-1d-polar\", guard, train, pfa }, got undefined"))?;
    let beam: Option<crate::mapping::BeamModel> = self::options("beam model", beam)?;
    Ok((scan, detector, beam, FrameTruth::read(labels, observability, truth)?))
}

/// Everything the page draws of one frame without a model, in one call (the scan crosses once):
/// an object with `polar` and `cart` (the scan as RGBA), `cfar` (the detector's map as RGBA),
/// `beamP` (the beam model's p, when `beam` is given), `timings.cfar` (ms) and, when `labels` is
/// given (with `observability` and `truth`), `labels` (RGBA), `labelValues`, `obsValues` and
/// `iouCfar` (occupied, free, mean). `Ism.framePictures` adds the model's maps.
#[wasm_bindgen(js_name = framePictures, unchecked_return_type = "FramePictures")]
pub fn frame_pictures(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] scan: JsValue,
    #[wasm_bindgen(unchecked_param_type = "DetectorOptions")] detector: JsValue,
    #[wasm_bindgen(unchecked_param_type = "BeamModel | null | undefined")] beam: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Uint8Array | null | undefined")] labels: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Uint8Array | null | undefined")] observability: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Uint8Array | null | undefined")] truth: JsValue,
) -> Result<js_sys::Object, JsError> {
    let (scan, detector, beam, frame_truth) =
        frame_arguments(&scan, &detector, &beam, &labels, &observability, &truth)?;
    let out = js_sys::Object::new();
    classical_pictures(&out, &scan, &detector, beam.as_ref(), frame_truth.as_ref())?;
    Ok(out)
}

/// Encodes RGBA bytes (from `colorize`, `labelsRgba`, ...) of a `width x height` image as a
/// PNG file.
#[wasm_bindgen(js_name = encodePngRgba)]
pub fn encode_png_rgba(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] rgba: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] width: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] height: JsValue,
) -> Result<Vec<u8>, JsError> {
    let (width, height) = image_size(&width, &height)?;
    let rgba = bytes("rgba", &rgba, Some((4 * width * height, "4 bytes per pixel")))?;
    crate::render::png_rgba(width, height, &rgba).map_err(JsError::from)
}

/// Encodes 8-bit grey bytes of a `width x height` image as a PNG file.
#[wasm_bindgen(js_name = encodePngGrey)]
pub fn encode_png_grey(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] grey: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] width: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] height: JsValue,
) -> Result<Vec<u8>, JsError> {
    let (width, height) = image_size(&width, &height)?;
    let grey = bytes("grey", &grey, Some((width * height, "1 byte per pixel")))?;
    crate::render::png_grey(width, height, &grey).map_err(JsError::from)
}

/// An image's size: 1 to 16384 pixels a side, at most 2^26 pixels.
fn image_size(width: &JsValue, height: &JsValue) -> Result<(usize, usize), JsError> {
    let (width, height) = (whole("width", width, 1, 16384)?, whole("height", height, 1, 16384)?);
    if width * height > (MAX_ARRAY_LEN / 4) as usize {
        return Err(JsError::new(&format!(
            "image size {width} x {height}: expected at most {} pixels",
            MAX_ARRAY_LEN / 4
        )));
    }
    Ok((width, height))
}

/// An 8-bit greyscale image: `width` pixels per row, `height` rows, row-major `data` (a copy
/// on each read).
#[wasm_bindgen(getter_with_clone)]
pub struct GreyImage {
    /// Pixels per row.
    #[wasm_bindgen(readonly)]
    pub width: usize,
    /// Rows.
    #[wasm_bindgen(readonly)]
    pub height: usize,
    /// Row-major bytes.
    #[wasm_bindgen(readonly)]
    pub data: Vec<u8>,
}

/// Decodes an 8-bit greyscale PNG (the simulator's label, observability and truth maps).
#[wasm_bindgen(js_name = decodeGreyPng)]
pub fn decode_grey_png(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] png: JsValue,
) -> Result<GreyImage, JsError> {
    let (width, height, data) = crate::render::decode_grey_png(&bytes("png", &png, None)?)?;
    Ok(GreyImage { width, height, data })
}
