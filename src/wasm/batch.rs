//! The batch contract for the Node CLI and the demo's worker ([`crate::batch`], [`crate::zoo`]):
//! which files of a folder are scans (`scansInFolder`), the outputs' names (`batchLayout`),
//! the flags' limits (`checkBatchOptions`), occupied cells (`occupiedCells`) and the model an
//! index names (`modelInIndex`), each one rule in Rust that the native CLI keeps too.

use super::args::{describe, floats, optional_text, options, text};
use crate::batch;
use wasm_bindgen::prelude::*;

/// A value as JS reads its JSON: through the text, so that an f32 such as a fusion rule's 0.65
/// stays 0.65 (a `serde_json::Value` would hold it as the f64 0.6499999761581421).
fn to_js<T: serde::Serialize>(v: &T) -> Result<JsValue, JsError> {
    let text = serde_json::to_string(v).map_err(|e| JsError::new(&e.to_string()))?;
    js_sys::JSON::parse(&text).map_err(|_| JsError::new("not JSON"))
}

/// The scans among a folder's file names (`STEM.png`, `STEM.npy`, `STEM.scan.npy`, STEM
/// without a dot; one per stem, a PNG first), sorted by stem: `[{ stem, file, kind }]` with
/// `kind` one of `png`, `npy`.
#[wasm_bindgen(js_name = scansInFolder, unchecked_return_type = "{ stem: string; file: string; kind: 'png' | 'npy' }[]")]
pub fn scans_in_folder(
    #[wasm_bindgen(unchecked_param_type = "string[]")] names: JsValue,
) -> Result<JsValue, JsError> {
    let names: Vec<String> = options("names", &names)?
        .ok_or_else(|| JsError::new("names: expected an array of file names"))?;
    let rows: Vec<serde_json::Value> = batch::scans_in_folder(names.iter().map(String::as_str))
        .into_iter()
        .map(|s| {
            let kind = if s.kind == batch::ScanKind::Png { "png" } else { "npy" };
            serde_json::json!({ "stem": s.stem, "file": s.file, "kind": kind })
        })
        .collect();
    to_js(&serde_json::Value::Array(rows))
}

/// The batch layout's names: a scan's `outputFiles` and `entryFile` in `OUT/STEM/`, the
/// `partialPrefix` of the hidden folder they are written into, a map's `mapFiles`.
#[wasm_bindgen(js_name = batchLayout, unchecked_return_type = "{ outputFiles: string[]; entryFile: string; partialPrefix: string; runFiles: string[]; mapFiles: string[]; defaultGammaThreshold: number }")]
pub fn batch_layout() -> Result<JsValue, JsError> {
    to_js(&serde_json::json!({
        "outputFiles": batch::OUTPUT_FILES,
        "entryFile": batch::ENTRY_FILE,
        "partialPrefix": batch::PARTIAL_PREFIX,
        "runFiles": batch::RUN_FILES,
        "mapFiles": batch::MAP_FILES,
        "defaultGammaThreshold": batch::DEFAULT_GAMMA_THRESHOLD,
    }))
}

/// A run's `summary.json` core ([`batch::summary`]): `{ model, count, scans }`, the entries
/// (each a scan's `infer.json` object) sorted by scan, as the native `infer` writes it.
#[wasm_bindgen(js_name = batchSummary, unchecked_return_type = "{ model: string; count: number; scans: object[] }")]
pub fn batch_summary(model_id: &str, entries: JsValue) -> Result<JsValue, JsError> {
    let text =
        js_sys::JSON::stringify(&entries).ok().and_then(|t| t.as_string()).ok_or_else(|| {
            JsError::new(
                "entries: expected an array of infer.json objects, got a value JSON cannot write",
            )
        })?;
    let entries: Vec<serde_json::Value> = serde_json::from_str(&text).map_err(|e| {
        JsError::new(&format!(
            "entries: expected an array of infer.json objects, got {}: {e}",
            describe(&entries)
        ))
    })?;
    to_js(&batch::summary(model_id, entries))
}

/// Refuses a scan's stem that cannot name its output folder `OUT/STEM/`
/// ([`batch::check_output_stem`]): empty, hidden, holding a path separator, or one of the
/// run's own files.
#[wasm_bindgen(js_name = checkOutputStem)]
pub fn check_output_stem(stem: &str) -> Result<(), JsError> {
    Ok(batch::check_output_stem(stem)?)
}

/// What a scan's entry names, as `scanEntry` takes it.
#[derive(serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct EntryFields {
    scan: String,
    outputs: String,
    model: String,
    output_bytes: Vec<usize>,
    settings: serde_json::Value,
}

/// A scan's `infer.json` entry ([`batch::entry`]), as the native `infer` writes it: the names
/// and settings given, each output's length (`outputBytes`, in `batchLayout().outputFiles`'
/// order), and from the model's `p` and `gamma` (Cartesian, on the shipped models' grid) the
/// fractions called occupied and free within the radar's reach and the mean gamma.
#[wasm_bindgen(js_name = scanEntry, unchecked_return_type = "object")]
pub fn scan_entry(
    #[wasm_bindgen(
        unchecked_param_type = "{ scan: string; outputs: string; model: string; outputBytes: number[]; settings: object }"
    )]
    fields: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] p: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] gamma: JsValue,
) -> Result<JsValue, JsError> {
    let f: EntryFields = options("entry", &fields)?.ok_or_else(|| {
        JsError::new(&format!("entry: expected an object, got {}", describe(&fields)))
    })?;
    let inside = &super::grids::sampler().inside;
    let shape = (inside.len(), "one value per cell of the model's Cartesian grid");
    let (p, gamma) = (floats("p", &p, Some(shape))?, floats("gamma", &gamma, Some(shape))?);
    let entry = batch::entry(
        &f.scan,
        &f.outputs,
        &f.model,
        &f.output_bytes,
        f.settings,
        &p,
        &gamma,
        inside,
    )?;
    to_js(&entry)
}

/// The batch flags, each optional, as `checkBatchOptions` takes them.
#[derive(serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct BatchOptions {
    range_resolution_m: Option<f64>,
    gamma_threshold: Option<f32>,
    cell_m: Option<f64>,
    fusion: Option<crate::mapping::FusionRule>,
    gamma_max: Option<f32>,
    hit_p: Option<f32>,
    free_margin_m: Option<f64>,
    occlusion_p: Option<f32>,
}

/// Checks the batch flags against the library's limits (throws naming the flag, what was
/// expected and what came) and returns the map's fusion rule: `fusion` (a model's
/// `map_fusion`, absent for plain) with `gammaMax`, `hitP`, `freeMarginM`, `occlusionP`
/// replacing its parts.
#[wasm_bindgen(js_name = checkBatchOptions, unchecked_return_type = "{ fusion: { gamma_max?: number; hit_p?: number; free_margin_m: number; occlusion_p?: number } }")]
pub fn check_batch_options(
    #[wasm_bindgen(
        unchecked_param_type = "{ rangeResolutionM?: number; gammaThreshold?: number; cellM?: number; fusion?: object; gammaMax?: number; hitP?: number; freeMarginM?: number; occlusionP?: number }"
    )]
    o: JsValue,
) -> Result<JsValue, JsError> {
    let o: BatchOptions = options("options", &o)?.ok_or_else(|| {
        JsError::new(&format!("options: expected an object, got {}", describe(&o)))
    })?;
    if let Some(m) = o.range_resolution_m {
        batch::check_range_resolution_m(m)?;
    }
    if let Some(g) = o.gamma_threshold {
        batch::check_gamma_threshold(g)?;
    }
    if let Some(m) = o.cell_m {
        batch::check_cell_m(m)?;
    }
    let by = crate::mapping::FusionOverrides {
        gamma_max: o.gamma_max,
        hit_p: o.hit_p,
        free_margin_m: o.free_margin_m,
        occlusion_p: o.occlusion_p,
    };
    #[derive(serde::Serialize)]
    struct Checked {
        fusion: crate::mapping::FusionRule,
    }
    to_js(&Checked { fusion: batch::check_fusion(o.fusion.unwrap_or_default(), by)? })
}

/// 1 where a map cell counts as occupied (p above the library's threshold), else 0.
#[wasm_bindgen(js_name = occupiedCells)]
pub fn occupied_cells(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] p: JsValue,
) -> Result<Vec<u8>, JsError> {
    Ok(floats("p", &p, None)?.iter().map(|&v| batch::occupied(v) as u8).collect())
}

/// The model `spec` names in an index (its text, `what` naming it in errors): a method id
/// (`deep-ism`, `deep-ism:NAME`) or a bare variant name; none: the index's default, or with
/// `forMaps` its `maps` variant. `{ id, name, weights, config, sha256, omega, mapFusion }`,
/// `weights` and `config` relative to the index.
#[wasm_bindgen(js_name = modelInIndex, unchecked_return_type = "{ id: string; name: string; weights: string; config: string; sha256: string; omega: number; mapFusion: object | null; names: string[] }")]
pub fn model_in_index(
    #[wasm_bindgen(unchecked_param_type = "string")] index: JsValue,
    #[wasm_bindgen(unchecked_param_type = "string | undefined")] spec: JsValue,
    #[wasm_bindgen(unchecked_param_type = "boolean | undefined")] for_maps: JsValue,
) -> Result<JsValue, JsError> {
    let index = crate::zoo::Index::parse(text("index", &index)?.as_bytes(), "index.json")?;
    let spec = match optional_text("spec", &spec)? {
        Some(s) => s,
        None if for_maps.is_truthy() => index.map_method_id(),
        None => "deep-ism".to_string(),
    };
    let v = index.variant(&spec)?;
    #[derive(serde::Serialize)]
    #[serde(rename_all = "camelCase")]
    struct Found<'a> {
        id: String,
        name: &'a str,
        weights: &'a str,
        config: &'a str,
        sha256: &'a str,
        omega: f64,
        map_fusion: Option<crate::mapping::FusionRule>,
        names: Vec<&'a str>,
    }
    to_js(&Found {
        id: index.method_id(&v.name),
        name: &v.name,
        weights: &v.weights,
        config: &v.config,
        sha256: &v.sha256,
        omega: v.omega,
        map_fusion: v.map_fusion,
        names: index.variants.iter().map(|v| v.name.as_str()).collect(),
    })
}
