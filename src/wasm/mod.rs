//! The JavaScript API (wasm-bindgen). Thin bindings over the library: each export checks its
//! inputs and returns `Result<_, JsError>` whose message names the argument, what was expected
//! and what came, so that no input traps or poisons the instance.
//!
//! The glue wasm-bindgen writes would coerce arguments silently (`2**32 + 400` to 400 for a
//! `u32`, `"abc"` to 0, `{}` to an empty slice) and copy any array into the module's memory
//! before Rust sees it, so the exports take numbers, arrays and options as `JsValue` (typed
//! `number`, `Float32Array`, ... for TypeScript) and check type, range and length here first
//! ([`MAX_ARRAY_LEN`] elements at most). Options are plain objects read through `JSON.stringify` and serde_json, so that an
//! unknown key anywhere in them (`{varaint: "large"}`) is an error, not ignored. Typed-array
//! copies out.

use crate::cfar::{CaCfar, DEFAULT_SPAN_DB, Detector};
use crate::geometry::{CartesianGrid, CartesianMap, PolarGrid, PolarScan, PolarToCartesian};
use crate::model::{Ism as Network, IsmConfig, scans_to_tensor};
use crate::render::Colormap;
use crate::sim::{SimConfig, Simulator};
use burn::tensor::Device;
use wasm_bindgen::prelude::*;

#[wasm_bindgen(typescript_custom_section)]
const OPTION_TYPES: &str = r#"
/** Options of `new Drive(seed, options)`: artefacts to switch off (all on by default). */
export interface DriveOptions { speckle?: boolean; saturation?: boolean; phaseNoise?: boolean; ghosts?: boolean; secondReturns?: boolean; sideLobes?: boolean; sensor?: 'oxford' | 'boreas-early' | 'boreas-late' | 'radiate' | 'simulated'; }
/** A classical detector and its parameters, as in `www/models/baselines.json`. */
export type DetectorOptions =
  | { method: "cfar-1d-polar"; guard: number; train: number; pfa: number }
  | { method: "cfar-2d-cartesian"; guard: number; train: number; pfa: number }
  | { method: "static-threshold"; threshold: number }
  | { method: "os-cfar-1d"; guard: number; train: number; rank: number; pfa: number };
/** Options of `new Mapper(options)`: the map's layout (cells of `cellSizeM` m, `width` along east, `height` along north, `originM` its south-west corner), the prior, log-odds clamping, the sensor's reach, the gamma cut, per-frame decay, the bounds `[lo, hi]` each frame's p is clamped into before it is fused, and `hitP`: a map cell one of whose four ISM cells has p above it takes the most occupied of them instead of their blend. Defaults: 0.3 m, 1000 x 1000, [-150, -150], 0.5, -2, 3.5, 90 m, none, 0, none, none. */
export interface MapperOptions { cellSizeM?: number; width?: number; height?: number; originM?: [number, number]; prior?: number; lMin?: number; lMax?: number; maxRangeM?: number; gammaMax?: number; decay?: number; pBounds?: [number, number]; hitP?: number; }
/** A sensor pose in the map's frame: x east, y north (m), yaw counter-clockwise from east (rad). */
export interface Pose { x: number; y: number; yaw: number; }
/** `nav_msgs/OccupancyGrid` as rosbridge writes it: data row-major from the origin, -1 unknown, else 0..100. */
export interface OccupancyGrid { header: { frame_id: string }; info: { resolution: number; width: number; height: number; origin: { position: [number, number, number]; orientation: [number, number, number, number] } }; data: number[]; }
/** A scan's name (its file, or the timestamp its file is named by) and where it was taken. */
export interface PosedScan { name: string; x: number; y: number; yaw: number; }
/** The beam model of the classical inverse sensor model, as `radar-ism map-eval` tunes it. */
export interface BeamModel { p_occ: number; p_free: number; later_detections: boolean; }
/** What `framePictures` returns: RGBA pictures of the shipped grids (the polar scan 300 x 400, the others 600 x 600), the values behind them and the frame's IoUs (occupied, free, mean) where labels were given. The `Ism.framePictures` fields come only from a model. */
export interface FramePictures {
  polar: Uint8Array; cart: Uint8Array; cfar: Uint8Array; beamP?: Float32Array;
  labels?: Uint8Array; labelValues?: Uint8Array; obsValues?: Uint8Array; iouCfar?: Float64Array;
  p?: Uint8Array; gamma?: Uint8Array; pValues?: Float32Array; muValues?: Float32Array; gammaValues?: Float32Array; iouModel?: Float64Array;
  timings: { cfar: number; model?: number };
}
/** Options of `Ism.create`: the backend, and the architecture as its JSON config or a variant name. */
export interface IsmOptions { backend?: "auto" | "webgpu" | "cpu" | "cpu-ndarray"; config?: object; variant?: "fast" | "large"; }
"#;

/// The most elements an array argument may have (64 Mi: 256 MiB of `f32`), checked before it
/// is copied into the module's memory.
pub const MAX_ARRAY_LEN: u32 = 1 << 26;

/// The most poses `Mapper.covering` reads: seven hours of a 4 Hz radar.
const MAX_POSES: u32 = 100_000;

/// What a JS value is, for error messages (`a number`, `an Array`, `a Float64Array`, ...).
fn describe(v: &JsValue) -> String {
    if v.is_undefined() {
        return "undefined".into();
    }
    if v.is_null() {
        return "null".into();
    }
    let kind = v.js_typeof().as_string().unwrap_or_default();
    if kind != "object" {
        return match v.as_string() {
            Some(t) => format!("a string of {} characters", t.chars().count()),
            None => format!("a {kind}"),
        };
    }
    let name = js_sys::Reflect::get(v, &JsValue::from_str("constructor"))
        .ok()
        .and_then(|c| c.dyn_into::<js_sys::Function>().ok())
        .and_then(|f| f.name().as_string())
        .filter(|n| !n.is_empty())
        .unwrap_or_else(|| "Object".into());
    let article = if name.starts_with(['A', 'E', 'I', 'O']) { "an" } else { "a" };
    format!("{article} {name}")
}

/// Whether `v` is a typed array of the kind `kind` (`Float32Array`, ...) of any realm: a view
/// of an `ArrayBuffer` whose tag names the kind (a Proxy, or an object made from a typed
/// array's prototype, has neither slot; nothing here can throw).
fn is_typed_array(v: &JsValue, kind: &str) -> bool {
    if !js_sys::ArrayBuffer::is_view(v) {
        return false;
    }
    let Some(object_to_string) = js_sys::Reflect::get(&js_sys::Object::new(), &"toString".into())
        .ok()
        .and_then(|f| f.dyn_into::<js_sys::Function>().ok())
    else {
        return false;
    };
    js_sys::Reflect::apply(&object_to_string, v, &js_sys::Array::new())
        .ok()
        .and_then(|t| t.as_string())
        .is_some_and(|tag| tag == format!("[object {kind}]"))
}

/// A typed-array argument of the kind `kind` (`Float32Array`, ...) as a fresh array of that
/// kind made by `new kind(v)`: the type is checked with `ArrayBuffer.isView` and the object's
/// tag, not `instanceof` (an array of another realm, a worker's or a `vm` context's, is one;
/// a Proxy of one or an object made from its prototype is not), and the copy is made through
/// `Reflect.construct`, which returns what a detached buffer throws instead of unwinding
/// through Rust's frames (an exception passing them would leave a borrowed object borrowed
/// for good). The copy reads the source's own slots only, never a `length` its owner defined.
fn typed_array(name: &str, v: &JsValue, kind: &str) -> Result<JsValue, JsError> {
    if !is_typed_array(v, kind) {
        let got = describe(v);
        let got = if got.ends_with(&format!(" {kind}")) {
            "an imitation of one (a Proxy, or an object made from its prototype)".to_string()
        } else {
            got
        };
        return Err(JsError::new(&format!("{name}: expected a {kind}, got {got}")));
    }
    let constructor = js_sys::Reflect::get(&js_sys::global(), &kind.into())
        .ok()
        .and_then(|c| c.dyn_into::<js_sys::Function>().ok())
        .ok_or_else(|| JsError::new(&format!("{kind} is missing from this JavaScript realm")))?;
    js_sys::Reflect::construct(&constructor, &js_sys::Array::of1(v)).map_err(|e| {
        let why = e
            .dyn_ref::<js_sys::Error>()
            .and_then(|e| e.message().as_string())
            .unwrap_or_else(|| "it cannot be read".into());
        JsError::new(&format!("{name}: the {kind} cannot be read ({why}: a detached buffer?)"))
    })
}

fn check_len(name: &str, len: u32, expected: Option<(usize, &str)>) -> Result<(), JsError> {
    if let Some((n, shape)) = expected
        && len as usize != n
    {
        return Err(JsError::new(&format!("{name} has {len} values, expected {n} ({shape})")));
    }
    if len > MAX_ARRAY_LEN {
        return Err(JsError::new(&format!(
            "{name} has {len} values, expected at most {MAX_ARRAY_LEN}"
        )));
    }
    Ok(())
}

/// A `Float32Array` argument, its length checked before it is copied.
fn floats(name: &str, v: &JsValue, expected: Option<(usize, &str)>) -> Result<Vec<f32>, JsError> {
    let a: js_sys::Float32Array = typed_array(name, v, "Float32Array")?.unchecked_into();
    check_len(name, a.length(), expected)?;
    Ok(a.to_vec())
}

/// A `Uint8Array` argument, its length checked before it is copied.
fn bytes(name: &str, v: &JsValue, expected: Option<(usize, &str)>) -> Result<Vec<u8>, JsError> {
    let a: js_sys::Uint8Array = typed_array(name, v, "Uint8Array")?.unchecked_into();
    check_len(name, a.length(), expected)?;
    Ok(a.to_vec())
}

/// A whole-number argument in `[min, max]`: a JS [`number`], not NaN, a fraction or out of range.
fn whole(name: &str, v: &JsValue, min: u64, max: u64) -> Result<usize, JsError> {
    whole_value(name, number(name, v)?, min, max)
}

/// [`whole`] of a number already read (a field of an object).
fn whole_value(name: &str, v: f64, min: u64, max: u64) -> Result<usize, JsError> {
    if v.is_finite() && v.fract() == 0.0 && v >= min as f64 && v <= max as f64 {
        Ok(v as usize)
    } else {
        Err(JsError::new(&format!(
            "{name}: expected an integer in [{min}, {max}], got {}",
            shown(v)
        )))
    }
}

/// A time in UNIX microseconds: a whole number in `[0, 2^53)`, which a JS number holds exactly
/// (not read through [`whole`]: `usize` is 32 bits wide in wasm32).
fn microseconds(name: &str, v: &JsValue) -> Result<i64, JsError> {
    let v = number(name, v)?;
    if v.is_finite() && v.fract() == 0.0 && (0.0..9_007_199_254_740_992.0).contains(&v) {
        Ok(v as i64)
    } else {
        Err(JsError::new(&format!(
            "{name}: expected whole microseconds in [0, 2^53), got {}",
            shown(v)
        )))
    }
}

/// A number argument: a JS number, nothing the glue would coerce into one (`"400"`, `null`,
/// `true`, `[7]`); NaN and infinities pass here and are refused by [`whole`] or [`finite`],
/// which read it, or by the check of the callee it is handed to.
fn number(name: &str, v: &JsValue) -> Result<f64, JsError> {
    v.as_f64()
        .ok_or_else(|| JsError::new(&format!("{name}: expected a number, got {}", describe(v))))
}

/// A finite number argument: a JS [`number`], not NaN or an infinity.
fn finite(name: &str, v: &JsValue) -> Result<f64, JsError> {
    finite_value(name, number(name, v)?)
}

/// [`finite`] of a number already read (a field of an object).
fn finite_value(name: &str, v: f64) -> Result<f64, JsError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(JsError::new(&format!("{name}: expected a finite number, got {v}")))
    }
}

/// A number as an error message shows it: in exponent form where plain digits would run long
/// (`1e308` is 309 digits in Rust's `Display`).
fn shown(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-6..1e15).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A string argument.
fn text(name: &str, v: &JsValue) -> Result<String, JsError> {
    v.as_string()
        .ok_or_else(|| JsError::new(&format!("{name}: expected a string, got {}", describe(v))))
}

/// An optional string argument (`undefined` or `null`: `None`).
fn optional_text(name: &str, v: &JsValue) -> Result<Option<String>, JsError> {
    if v.is_undefined() || v.is_null() { Ok(None) } else { text(name, v).map(Some) }
}

/// A scan argument: a `Float32Array` of the sensor's bytes / 255 on `grid` (`shape` names it).
fn polar_scan(v: &JsValue, grid: PolarGrid, shape: &str) -> Result<PolarScan, JsError> {
    Ok(PolarScan::new(grid, floats("scan", v, Some((grid.len(), shape)))?)?)
}

/// An options object (`undefined` or `null`: `None`), read as JSON so that serde's rules hold:
/// wrong types are errors and so is any key the options do not have, at any depth (serde
/// ignores unknown keys of types that do not deny them, such as burn's configs, so the keys
/// are compared with what the parsed options write back).
fn options<T: serde::de::DeserializeOwned + serde::Serialize>(
    what: &str,
    v: &JsValue,
) -> Result<Option<T>, JsError> {
    if v.is_undefined() || v.is_null() {
        return Ok(None);
    }
    // JSON has no NaN or Infinity: `JSON.stringify` writes them as null, which an optional
    // field would read as "not given", so the replacer notes the first one it meets.
    let non_finite = std::rc::Rc::new(std::cell::RefCell::new(None::<(String, f64)>));
    let seen = non_finite.clone();
    let replacer = Closure::<dyn FnMut(JsValue, JsValue) -> JsValue>::new(
        move |key: JsValue, value: JsValue| {
            if let Some(x) = value.as_f64()
                && !x.is_finite()
            {
                seen.borrow_mut().get_or_insert((key.as_string().unwrap_or_default(), x));
            }
            value
        },
    );
    let json = js_sys::JSON::stringify_with_replacer(v, replacer.as_ref())
        .ok()
        .and_then(|s| s.as_string())
        .ok_or_else(|| {
            JsError::new(&format!(
                "{what}: expected a plain object, got {} that JSON cannot represent",
                describe(v)
            ))
        })?;
    drop(replacer);
    if let Some((key, x)) = non_finite.borrow_mut().take() {
        let x = if x.is_nan() {
            "NaN"
        } else if x > 0.0 {
            "Infinity"
        } else {
            "-Infinity"
        };
        return Err(JsError::new(&format!("{what}: {key} is {x}, expected a finite number")));
    }
    let an_array = || JsError::new(&format!("{what}: expected a plain object, got an Array"));
    let given: serde_json::Value =
        serde_json::from_str(&json).map_err(|e| JsError::new(&format!("{what}: {e}")))?;
    let parsed: T = serde_json::from_value(given.clone()).map_err(|e| {
        let why = e.to_string();
        // serde reads a struct from an array too, field by field in order.
        if given.is_array() && why.contains("expected struct") {
            return an_array();
        }
        JsError::new(&format!("{what}: {why}"))
    })?;
    let known = serde_json::to_value(&parsed).map_err(|e| JsError::new(&format!("{what}: {e}")))?;
    // serde reads a struct from an array too, field by field in order.
    if given.is_array() && known.is_object() {
        return Err(an_array());
    }
    let mut unknown = Vec::new();
    unknown_keys(&given, &known, "", &mut unknown);
    if !unknown.is_empty() {
        return Err(JsError::new(&format!(
            "{what}: unknown option {}: expected only the keys of the documented options",
            unknown.join(", ")
        )));
    }
    Ok(Some(parsed))
}

/// Keys of `given` that `known` (the same options written back by serde) lacks.
fn unknown_keys(
    given: &serde_json::Value,
    known: &serde_json::Value,
    path: &str,
    out: &mut Vec<String>,
) {
    use serde_json::Value;
    match (given, known) {
        (Value::Object(g), Value::Object(k)) => {
            for (key, value) in g {
                let here = if path.is_empty() { key.clone() } else { format!("{path}.{key}") };
                match k.get(key) {
                    Some(kv) => unknown_keys(value, kv, &here, out),
                    None => out.push(format!("{here:?}")),
                }
            }
        }
        (Value::Array(g), Value::Array(k)) => {
            for (i, (gv, kv)) in g.iter().zip(k).enumerate() {
                unknown_keys(gv, kv, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

/// The SHA-256 digest of `bytes`, lower-case hex: what `models/index.json` records for each
/// weights file, so that a page can check a cached copy before using it.
#[wasm_bindgen(js_name = sha256Hex)]
pub fn sha256_hex(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] data: JsValue,
) -> Result<String, JsError> {
    Ok(crate::model::weights_sha256(&bytes("bytes", &data, None)?))
}

/// Installs a panic hook that reports the unforeseen on the console (called on module start).
#[wasm_bindgen(start)]
pub fn start() {
    console_error_panic_hook::set_once();
}

/// The analytic probit head `p = sigmoid(mu / sqrt(1 + pi gamma^2 / 8))` per cell.
/// `mu` and `gamma` must have the same length; `gamma >= 0`, all finite.
#[wasm_bindgen(js_name = probitAnalytic)]
pub fn probit_analytic(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] mu: JsValue,
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] gamma: JsValue,
) -> Result<Vec<f32>, JsError> {
    let mu = floats("mu", &mu, None)?;
    let gamma = floats("gamma", &gamma, Some((mu.len(), "one per mu")))?;
    crate::probit::analytic_slice(&mu, &gamma).map_err(JsError::from)
}

/// Monte-Carlo estimate of the occupancy probability with `samples` seeded normal draws.
#[wasm_bindgen(js_name = probitMonteCarlo)]
pub fn probit_monte_carlo(
    #[wasm_bindgen(unchecked_param_type = "number")] mu: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] gamma: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] samples: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] seed: JsValue,
) -> Result<f64, JsError> {
    let samples = whole("samples", &samples, 1, 100_000_000)?;
    let seed = whole("seed", &seed, 0, u32::MAX as u64)?;
    crate::probit::monte_carlo(finite("mu", &mu)?, finite("gamma", &gamma)?, samples, seed as u64)
        .map_err(JsError::from)
}

/// Accurate quadrature of the true integral (the reference the analytic head approximates).
#[wasm_bindgen(js_name = probitQuadrature)]
pub fn probit_quadrature(
    #[wasm_bindgen(unchecked_param_type = "number")] mu: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] gamma: JsValue,
) -> Result<f64, JsError> {
    crate::probit::quadrature(finite("mu", &mu)?, finite("gamma", &gamma)?).map_err(JsError::from)
}

/// Resamples a polar scan (`azimuths x rangeBins`, row-major) onto a `width x width` Cartesian
/// grid of `cellSizeM` metres with the sensor at the centre (Oxford SDK convention: forward up).
/// Cells beyond the radar's range are 0.
#[wasm_bindgen(js_name = polarToCartesian)]
pub fn polar_to_cartesian(
    #[wasm_bindgen(unchecked_param_type = "Float32Array")] scan: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] azimuths: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] range_bins: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] bin_size_m: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] width: JsValue,
    #[wasm_bindgen(unchecked_param_type = "number")] cell_size_m: JsValue,
) -> Result<Vec<f32>, JsError> {
    let side = crate::geometry::MAX_GRID_SIDE as u64;
    let polar = PolarGrid::new(
        whole("azimuths", &azimuths, 4, side)?,
        whole("rangeBins", &range_bins, 1, side)?,
        finite("binSizeM", &bin_size_m)?,
    )?;
    let width = whole("width", &width, 2, 4096)?;
    let cart = CartesianGrid::new(width, width, finite("cellSizeM", &cell_size_m)?)?;
    let scan = floats("scan", &scan, Some((polar.len(), "azimuths x rangeBins")))?;
    crate::error::ensure_finite("scan", &scan)?;
    PolarToCartesian::new(polar, cart).sample(&scan, 0.0).map_err(JsError::from)
}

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

/// The grids the shipped models and the simulator's default frames use: the polar scan the
/// model reads and the Cartesian map it writes. The page and the Node CLI ask for them instead
/// of writing the sizes down again.
#[wasm_bindgen]
pub struct Grids {
    polar: PolarGrid,
    cartesian: CartesianGrid,
}

#[wasm_bindgen]
impl Grids {
    /// Azimuths (rows) of the polar scan.
    #[wasm_bindgen(getter)]
    pub fn azimuths(&self) -> usize {
        self.polar.azimuths
    }
    /// Range bins (columns) of the polar scan.
    #[wasm_bindgen(getter, js_name = rangeBins)]
    pub fn range_bins(&self) -> usize {
        self.polar.range_bins
    }
    /// Metres per range bin.
    #[wasm_bindgen(getter, js_name = rangeBinM)]
    pub fn range_bin_m(&self) -> f64 {
        self.polar.bin_size_m
    }
    /// The radar's reach on the polar grid (m).
    #[wasm_bindgen(getter, js_name = maxRangeM)]
    pub fn max_range_m(&self) -> f64 {
        self.polar.max_range_m()
    }
    /// Rows of the Cartesian map.
    #[wasm_bindgen(getter)]
    pub fn height(&self) -> usize {
        self.cartesian.height
    }
    /// Columns of the Cartesian map.
    #[wasm_bindgen(getter)]
    pub fn width(&self) -> usize {
        self.cartesian.width
    }
    /// Metres per map cell.
    #[wasm_bindgen(getter, js_name = cellSizeM)]
    pub fn cell_size_m(&self) -> f64 {
        self.cartesian.cell_size_m
    }
}

/// The grids of the shipped models (the paper's: 400 x 300 polar bins of 0.3 m to a 600 x 600
/// map of 0.3 m cells).
#[wasm_bindgen(js_name = modelGrids)]
pub fn model_grids() -> Grids {
    Grids { polar: PolarGrid::paper(), cartesian: CartesianGrid::paper() }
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
fn masked_map_image(values: &[f32], m: Colormap, vmin: f32, vmax: f32) -> Result<Vec<u8>, JsError> {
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
/// p_free, later_detections }`, as `radar-ism map-eval` tunes it), p per cell, 0.5 unknown.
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
fn beam_probability(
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

fn sampler() -> &'static PolarToCartesian {
    static S: std::sync::OnceLock<PolarToCartesian> = std::sync::OnceLock::new();
    S.get_or_init(PolarToCartesian::paper)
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
struct FrameTruth {
    labels: CartesianMap<u8>,
    observability: CartesianMap<u8>,
    truth: CartesianMap<u8>,
}

impl FrameTruth {
    /// All three, or none when `labels` is `null` / `undefined` (a real scan has no labels).
    fn read(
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
    fn iou(&self, occupied: &[bool]) -> Result<Vec<f64>, JsError> {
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

/// Milliseconds from the host's clock (`performance.now()` where there is one).
fn now_ms() -> f64 {
    let performance = js_sys::Reflect::get(&js_sys::global(), &"performance".into()).ok();
    performance
        .and_then(|p| {
            let now = js_sys::Reflect::get(&p, &"now".into()).ok()?;
            now.dyn_ref::<js_sys::Function>()?.call0(&p).ok()?.as_f64()
        })
        .unwrap_or_else(js_sys::Date::now)
}

/// Sets `key` of a result object.
fn put(o: &js_sys::Object, key: &str, v: impl Into<JsValue>) -> Result<(), JsError> {
    js_sys::Reflect::set(o, &key.into(), &v.into())
        .map(|_| ())
        .map_err(|_| JsError::new(&format!("could not set {key} on the frame's result")))
}

/// The parts of [`frame_pictures`] that need no model, into `out`; the detections are returned
/// for the caller's own use.
fn classical_pictures(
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
type FrameInput = (PolarScan, Detector, Option<crate::mapping::BeamModel>, Option<FrameTruth>);

/// Reads the arguments every frame call shares, before anything waits (the caller may reuse
/// its buffers).
fn frame_arguments(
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

/// Options of [`Ism::create`].
#[derive(serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct IsmOptions {
    #[serde(default = "auto")]
    backend: String,
    #[serde(default)]
    config: Option<IsmConfig>,
    #[serde(default)]
    variant: Option<String>,
    #[serde(default)]
    sha256: Option<String>,
}

fn auto() -> String {
    "auto".into()
}

/// The deep inverse sensor model in the browser or Node.
///
/// A handle on the model. An inference in flight holds the model too, so `free()` may be
/// called while one is pending: the inference completes and the model is released after it.
#[wasm_bindgen]
pub struct Ism {
    core: std::rc::Rc<IsmCore>,
}

/// What an [`Ism`] handle and its inferences in flight share.
struct IsmCore {
    /// Replaced when WebGPU fails mid-stream and the model moves to the CPU.
    state: std::cell::RefCell<IsmState>,
    /// Kept to rebuild the model on the CPU.
    weights: Vec<u8>,
    config: IsmConfig,
    /// Set by [`Ism::simulate_gpu_loss`]: the next WebGPU run fails as a lost device would.
    fail_next_gpu_run: std::cell::Cell<bool>,
}

struct IsmState {
    model: Network,
    device: Device,
    backend: String,
    fallback_reason: Option<String>,
}

/// One forward pass and the asynchronous readback (WebGPU never blocks).
async fn run_model(
    model: &Network,
    x: burn::tensor::Tensor<4>,
    config: &IsmConfig,
) -> crate::Result<OccupancyMap> {
    let out = model.forward(x);
    let p = out.probability();
    let read = |t: burn::tensor::Tensor<4>| async move {
        t.into_data_async()
            .await
            .map_err(|e| crate::Error::Device(format!("reading the result back: {e:?}")))?
            .try_into_vec::<f32>()
            .map_err(|e| crate::Error::Device(format!("reading the result back: {e:?}")))
    };
    let p = read(p).await?;
    let mu = read(out.mu).await?;
    let gamma = read(out.gamma).await?;
    Ok(OccupancyMap {
        p,
        mu,
        gamma,
        width: config.cartesian.width,
        height: config.cartesian.height,
        resolution: config.cartesian.cell_size_m,
    })
}

/// Poses as JS reads them: `[{ name, x, y, yaw }]`.
fn posed_scans(scans: Vec<crate::mapping::poses::PosedScan>) -> Result<JsValue, JsError> {
    let rows: Vec<serde_json::Value> = scans
        .iter()
        .map(|s| {
            serde_json::json!({ "name": s.name, "x": s.pose.x_m, "y": s.pose.y_m, "yaw": s.pose.heading_rad })
        })
        .collect();
    js_sys::JSON::parse(&serde_json::Value::Array(rows).to_string())
        .map_err(|_| JsError::new("the poses are not JSON"))
}

/// The poses of an Oxford Radar RobotCar `radar_odometry.csv` (its text), chained from the
/// first scan at the origin facing east (x east, y north, yaw counter-clockwise).
#[wasm_bindgen(js_name = posesFromOdometry, unchecked_return_type = "PosedScan[]")]
pub fn poses_from_odometry(
    #[wasm_bindgen(unchecked_param_type = "string")] csv: JsValue,
) -> Result<JsValue, JsError> {
    posed_scans(crate::mapping::poses::from_oxford_odometry(&text("csv", &csv)?)?)
}

/// The poses of the `manifest.json` that `radar-ism simulate` writes (its text).
#[wasm_bindgen(js_name = posesFromManifest, unchecked_return_type = "PosedScan[]")]
pub fn poses_from_manifest(
    #[wasm_bindgen(unchecked_param_type = "string")] json: JsValue,
) -> Result<JsValue, JsError> {
    posed_scans(crate::mapping::poses::from_manifest(text("json", &json)?.as_bytes())?)
}

/// The scans of `posed` (from `posesFromOdometry` / `posesFromManifest`) whose files are among
/// `names` (a folder's listing), in the poses' order, each with its `file`: the scan's name or
/// `<name>.png`, plain file names only, so that no manifest reaches outside the folder.
#[wasm_bindgen(js_name = scansIn, unchecked_return_type = "(PosedScan & { file: string })[]")]
pub fn scans_in(
    #[wasm_bindgen(unchecked_param_type = "PosedScan[]")] posed: JsValue,
    #[wasm_bindgen(unchecked_param_type = "string[]")] names: JsValue,
) -> Result<JsValue, JsError> {
    let rows: Vec<PosedRow> = self::options("posed", &posed)?
        .ok_or_else(|| JsError::new("posed: expected an array of { name, x, y, yaw }"))?;
    let names: Vec<String> = self::options("names", &names)?
        .ok_or_else(|| JsError::new("names: expected an array of file names"))?;
    let present: std::collections::HashSet<&str> = names.iter().map(String::as_str).collect();
    let scans: Vec<crate::mapping::poses::PosedScan> = rows
        .iter()
        .map(|r| crate::mapping::poses::PosedScan {
            name: r.name.clone(),
            pose: crate::sim::Pose { x_m: r.x, y_m: r.y, heading_rad: r.yaw },
        })
        .collect();
    let found: Vec<serde_json::Value> =
        crate::mapping::poses::scans_in(&scans, |f| present.contains(f))
            .into_iter()
            .map(|(file, s)| {
                let p = s.pose;
                serde_json::json!({ "name": s.name, "file": file, "x": p.x_m, "y": p.y_m, "yaw": p.heading_rad })
            })
            .collect();
    js_sys::JSON::parse(&serde_json::Value::Array(found).to_string())
        .map_err(|_| JsError::new("the scans are not JSON"))
}

/// A posed scan as JS writes it.
#[derive(serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct PosedRow {
    name: String,
    x: f64,
    y: f64,
    yaw: f64,
}

/// Options of a [`Mapper`], camelCase as JS writes them.
#[derive(serde::Deserialize, serde::Serialize, Default)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct MapperOptions {
    cell_size_m: Option<f64>,
    width: Option<usize>,
    height: Option<usize>,
    origin_m: Option<[f64; 2]>,
    prior: Option<f32>,
    l_min: Option<f32>,
    l_max: Option<f32>,
    max_range_m: Option<f64>,
    gamma_max: Option<f32>,
    decay: Option<f32>,
    p_bounds: Option<[f32; 2]>,
    hit_p: Option<f32>,
}

/// A sensor pose as JS writes it.
#[derive(serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct PoseOptions {
    x: f64,
    y: f64,
    yaw: f64,
}

/// An occupancy grid map of a drive: the inverse sensor model's maps fused frame by frame
/// with the sensor's poses by the binary Bayes filter (`crate::mapping`, the same code as
/// natively).
#[wasm_bindgen]
pub struct Mapper {
    inner: crate::mapping::Mapper,
}

#[wasm_bindgen]
impl Mapper {
    /// A map at the prior everywhere; `options` as [`MapperOptions`] (TypeScript:
    /// `MapperOptions`), every field optional.
    #[wasm_bindgen(constructor)]
    pub fn new(
        #[wasm_bindgen(unchecked_param_type = "MapperOptions | undefined")] options: JsValue,
    ) -> Result<Mapper, JsError> {
        let o: MapperOptions = self::options("mapper options", &options)?.unwrap_or_default();
        let d = crate::mapping::MapperConfig::default();
        let config = crate::mapping::MapperConfig {
            cell_size_m: o.cell_size_m.unwrap_or(d.cell_size_m),
            width: o.width.unwrap_or(d.width),
            height: o.height.unwrap_or(d.height),
            origin_m: o.origin_m.unwrap_or(d.origin_m),
            prior: o.prior.unwrap_or(d.prior),
            l_min: o.l_min.unwrap_or(d.l_min),
            l_max: o.l_max.unwrap_or(d.l_max),
            max_range_m: o.max_range_m.unwrap_or(d.max_range_m),
            gamma_max: o.gamma_max.or(d.gamma_max),
            decay: o.decay.unwrap_or(d.decay),
            p_bounds: o.p_bounds.or(d.p_bounds),
            hit_p: o.hit_p.or(d.hit_p),
        };
        Ok(Mapper { inner: crate::mapping::Mapper::new(config)? })
    }

    /// A map whose cells of `cellSizeM` cover every point within `reachM` of `poses` (each
    /// `{ x, y, ... }`), the rest of `options` (prior, clamping, gammaMax, decay) as for
    /// `new Mapper`: what `radar-ism map` and `node www/cli.mjs map` build for a drive.
    pub fn covering(
        #[wasm_bindgen(unchecked_param_type = "Pose[]")] poses: JsValue,
        #[wasm_bindgen(unchecked_param_type = "number")] reach_m: JsValue,
        #[wasm_bindgen(unchecked_param_type = "number")] cell_size_m: JsValue,
        #[wasm_bindgen(unchecked_param_type = "MapperOptions | undefined")] options: JsValue,
    ) -> Result<Mapper, JsError> {
        let reach_m = finite("reachM", &reach_m)?;
        let cell_size_m = finite("cellSizeM", &cell_size_m)?;
        // Counted before they are read: each pose costs a few hundred bytes of the module's
        // memory on its way through JSON, which a wasm instance never gives back.
        if js_sys::Array::is_array(&poses) {
            let n = js_sys::Reflect::get(&poses, &"length".into())
                .ok()
                .and_then(|n| n.as_f64())
                .ok_or_else(|| JsError::new("poses: its length cannot be read"))?;
            if n > MAX_POSES as f64 {
                return Err(JsError::new(&format!(
                    "poses: {n} poses, expected at most {MAX_POSES} (map a longer drive in parts)"
                )));
            }
        }
        let rows: Vec<serde_json::Value> = self::options("poses", &poses)?
            .ok_or_else(|| JsError::new("poses: expected an array of { x, y, yaw }"))?;
        let trail = rows
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let n = |k: &str| {
                    r[k].as_f64().ok_or_else(|| {
                        JsError::new(&format!("poses[{i}].{k}: expected a number, got {}", r[k]))
                    })
                };
                Ok(crate::sim::Pose { x_m: n("x")?, y_m: n("y")?, heading_rad: n("yaw")? })
            })
            .collect::<Result<Vec<_>, JsError>>()?;
        let o: MapperOptions = self::options("mapper options", &options)?.unwrap_or_default();
        if o.cell_size_m.is_some()
            || o.width.is_some()
            || o.height.is_some()
            || o.origin_m.is_some()
            || o.max_range_m.is_some()
        {
            return Err(JsError::new(
                "mapper options: covering() sets cellSizeM, width, height, originM and maxRangeM itself; pass only prior, lMin, lMax, gammaMax, decay, pBounds or hitP",
            ));
        }
        let d = crate::mapping::MapperConfig::covering(&trail, reach_m, cell_size_m)?;
        let config = crate::mapping::MapperConfig {
            prior: o.prior.unwrap_or(d.prior),
            l_min: o.l_min.unwrap_or(d.l_min),
            l_max: o.l_max.unwrap_or(d.l_max),
            gamma_max: o.gamma_max.or(d.gamma_max),
            decay: o.decay.unwrap_or(d.decay),
            p_bounds: o.p_bounds.or(d.p_bounds),
            hit_p: o.hit_p.or(d.hit_p),
            ..d
        };
        Ok(Mapper { inner: crate::mapping::Mapper::new(config)? })
    }

    /// Fuses one ISM map seen from `pose` (`{ x, y, yaw }`): either an `OccupancyMap` from
    /// `Ism.infer` (its p, and its gamma for the `gammaMax` cut) or a `Float32Array` of p on
    /// the model's Cartesian grid (`modelGrids()`).
    pub fn update(
        &mut self,
        #[wasm_bindgen(unchecked_param_type = "OccupancyMap | Float32Array")] ism: JsValue,
        #[wasm_bindgen(unchecked_param_type = "Pose")] pose: JsValue,
    ) -> Result<(), JsError> {
        let pose: PoseOptions = self::options("pose", &pose)?
            .ok_or_else(|| JsError::new("pose: expected { x, y, yaw }, got undefined"))?;
        let pose = crate::sim::Pose { x_m: pose.x, y_m: pose.y, heading_rad: pose.yaw };
        let map = if is_typed_array(&ism, "Float32Array")
            || ism.dyn_ref::<js_sys::Float32Array>().is_some()
        {
            let grid = IsmConfig::fast().cartesian;
            let p = floats("p", &ism, Some((grid.len(), "the model's height x width")))?;
            crate::model::IsmMap::from_probability(grid, p)?
        } else if ism.is_object() {
            let field = |name: &str| {
                js_sys::Reflect::get(&ism, &JsValue::from_str(name)).map_err(|_| {
                    JsError::new(&format!("ism: expected an OccupancyMap with {name}"))
                })
            };
            let number = |name: &str| -> Result<f64, JsError> {
                field(name)?.as_f64().ok_or_else(|| {
                    JsError::new(&format!("ism.{name}: expected a number (an OccupancyMap)"))
                })
            };
            let (width, height) = (
                whole_value("ism.width", number("width")?, 2, 1 << 14)?,
                whole_value("ism.height", number("height")?, 2, 1 << 14)?,
            );
            let grid = crate::geometry::CartesianGrid::new(
                height,
                width,
                finite_value("ism.resolution", number("resolution")?)?,
            )?;
            let shape = Some((grid.len(), "ism.height x ism.width"));
            let (p, mu, gamma) = (
                floats("ism.probability", &field("probability")?, shape)?,
                floats("ism.mu", &field("mu")?, shape)?,
                floats("ism.gamma", &field("gamma")?, shape)?,
            );
            crate::model::IsmMap::new(grid, mu, gamma, p)?
        } else {
            return Err(JsError::new(&format!(
                "ism: expected an OccupancyMap or a Float32Array of p, got {}",
                describe(&ism)
            )));
        };
        self.inner.update(&map, pose)?;
        Ok(())
    }

    /// Occupancy probability per map cell (row 0 the northern edge, column 0 the western).
    pub fn probability(&self) -> Vec<f32> {
        self.inner.probability()
    }

    /// Log-odds per map cell, in the layout of [`Mapper::probability`].
    #[wasm_bindgen(js_name = logOdds)]
    pub fn log_odds(&self) -> Vec<f32> {
        self.inner.log_odds().to_vec()
    }

    /// The map as a `nav_msgs/OccupancyGrid` object in `frameId` (default `map`).
    #[wasm_bindgen(js_name = toOccupancyGrid, unchecked_return_type = "OccupancyGrid")]
    pub fn to_occupancy_grid(
        &self,
        #[wasm_bindgen(unchecked_param_type = "string | undefined")] frame_id: JsValue,
    ) -> Result<JsValue, JsError> {
        let frame_id = optional_text("frameId", &frame_id)?;
        let grid = self.inner.to_occupancy_grid(frame_id.as_deref().unwrap_or("map"));
        let json = serde_json::to_string(&grid).map_err(|e| JsError::new(&e.to_string()))?;
        js_sys::JSON::parse(&json).map_err(|_| JsError::new("the occupancy grid is not JSON"))
    }

    /// The map as `map_saver` writes it: `{ pgm: Uint8Array, yaml: string }`, the YAML naming
    /// `image` (default `map.pgm`), thresholds map_server's defaults (0.65 / 0.196).
    #[wasm_bindgen(js_name = toMapServer, unchecked_return_type = "{ pgm: Uint8Array; yaml: string }")]
    pub fn to_map_server(
        &self,
        #[wasm_bindgen(unchecked_param_type = "string | undefined")] image: JsValue,
    ) -> Result<JsValue, JsError> {
        let image = optional_text("image", &image)?;
        let (pgm, yaml) = self.inner.to_map_server(
            image.as_deref().unwrap_or("map.pgm"),
            crate::mapping::ROS_OCCUPIED_THRESH,
            crate::mapping::ROS_FREE_THRESH,
        )?;
        let out = js_sys::Object::new();
        let set = |k: &str, v: JsValue| {
            js_sys::Reflect::set(&out, &JsValue::from_str(k), &v)
                .map_err(|_| JsError::new("cannot build the map_server pair"))
        };
        set("pgm", js_sys::Uint8Array::from(pgm.as_slice()).into())?;
        set("yaml", JsValue::from_str(&yaml))?;
        Ok(out.into())
    }

    /// The map as RGBA (p in grey, white occupied; never updated in blue), `width x height`.
    pub fn rgba(&self) -> Result<Vec<u8>, JsError> {
        let c = self.inner.config();
        let region = vec![true; c.width * c.height];
        Ok(crate::figures::fused_map(
            &c.grid(),
            &self.inner.probability(),
            &self.inner.known(),
            &region,
            &[],
        )?
        .rgba)
    }

    /// Back to the prior everywhere.
    pub fn reset(&mut self) {
        self.inner.reset();
    }

    /// Slides the map's window by whole cells so that its centre comes as near `(x, y)` (m) as
    /// the cells allow (a rolling window round the car): what both windows share is kept,
    /// cells that enter start at the prior. Returns the shift `[east, north]` in cells; read
    /// `originM` again after it.
    pub fn recentre(
        &mut self,
        #[wasm_bindgen(unchecked_param_type = "number")] x: JsValue,
        #[wasm_bindgen(unchecked_param_type = "number")] y: JsValue,
    ) -> Result<Vec<f64>, JsError> {
        // The mapper checks the pose's range itself (finite, within 10,000 km).
        let (x, y) = (number("x", &x)?, number("y", &y)?);
        let (e, n) = self.inner.recentre(x, y)?;
        Ok(vec![e as f64, n as f64])
    }

    /// Frames fused since the start or the last reset.
    #[wasm_bindgen(getter)]
    pub fn frames(&self) -> usize {
        self.inner.frames()
    }

    /// Cells along east.
    #[wasm_bindgen(getter)]
    pub fn width(&self) -> usize {
        self.inner.config().width
    }

    /// Cells along north.
    #[wasm_bindgen(getter)]
    pub fn height(&self) -> usize {
        self.inner.config().height
    }

    /// Metres per cell.
    #[wasm_bindgen(getter, js_name = cellSizeM)]
    pub fn cell_size_m(&self) -> f64 {
        self.inner.config().cell_size_m
    }

    /// The south-west corner `[x, y]` in metres.
    #[wasm_bindgen(getter, js_name = originM)]
    pub fn origin_m(&self) -> Vec<f64> {
        self.inner.config().origin_m.to_vec()
    }
}

/// Occupancy with uncertainty on the Cartesian grid.
#[wasm_bindgen]
pub struct OccupancyMap {
    p: Vec<f32>,
    mu: Vec<f32>,
    gamma: Vec<f32>,
    width: usize,
    height: usize,
    resolution: f64,
}

#[wasm_bindgen]
impl Ism {
    /// Loads weights (burnpack bytes) with `options`: `{ backend: "auto" | "webgpu" | "cpu",
    /// config?: <the variant's JSON config>, variant?: "fast" | "large" }` (`"cpu-ndarray"` picks
    /// burn's ndarray backend instead of flex, for comparison). `auto` tries WebGPU
    /// and falls back to the CPU (burn's flex backend), saying why in `fallbackReason`.
    pub async fn create(
        #[wasm_bindgen(unchecked_param_type = "Uint8Array")] weights: JsValue,
        #[wasm_bindgen(unchecked_param_type = "IsmOptions | undefined")] options: JsValue,
    ) -> Result<Ism, JsError> {
        // Both are read before the first await: the caller may reuse its buffers afterwards.
        let weights = bytes("weights", &weights, None)?;
        let o: IsmOptions = self::options("Ism options", &options)?.unwrap_or(IsmOptions {
            backend: auto(),
            config: None,
            variant: None,
            sha256: None,
        });
        if let Some(d) = &o.sha256 {
            crate::model::check_weights_digest(&weights, d)?;
        }
        let config = match (o.config, o.variant) {
            (Some(_), Some(v)) => {
                return Err(JsError::new(&format!(
                    "Ism options: give config or variant, not both (got variant {v:?} and a config)"
                )));
            }
            (Some(c), None) => c,
            (None, Some(v)) => IsmConfig::variant(&v)?,
            (None, None) => IsmConfig::fast(),
        };
        let (device, backend, fallback_reason) = match o.backend.as_str() {
            "cpu" => (crate::device::cpu(), "cpu".to_string(), None),
            // burn's other CPU backend, kept selectable so that the choice of flex stays
            // measurable (`benches/wasm_cpu_backends.mjs`).
            "cpu-ndarray" => {
                (crate::device::named("ndarray", false)?, "cpu-ndarray".to_string(), None)
            }
            "webgpu" | "auto" => {
                #[cfg(feature = "wgpu")]
                let r = crate::device::webgpu().await;
                #[cfg(not(feature = "wgpu"))]
                let r: crate::Result<Device> = Err(crate::Error::Device(
                    "this build has no WebGPU support (built without the wgpu feature)".into(),
                ));
                match r {
                    Ok(d) => (d, "webgpu".to_string(), None),
                    Err(why) if o.backend == "auto" => {
                        (crate::device::cpu(), "cpu".to_string(), Some(why.to_string()))
                    }
                    Err(why) => {
                        return Err(JsError::new(&format!("backend webgpu unavailable: {why}")));
                    }
                }
            }
            other => {
                return Err(JsError::new(&format!(
                    "unknown backend {other:?}: expected \"auto\", \"webgpu\", \"cpu\" or \"cpu-ndarray\""
                )));
            }
        };
        let model = Network::from_bytes(&config, &weights, &device)?;
        Ok(Ism {
            core: std::rc::Rc::new(IsmCore {
                state: std::cell::RefCell::new(IsmState {
                    model,
                    device,
                    backend,
                    fallback_reason,
                }),
                weights,
                config,
                fail_next_gpu_run: std::cell::Cell::new(false),
            }),
        })
    }

    /// `"webgpu"` or `"cpu"` (`"cpu"` also after WebGPU failed mid-stream).
    #[wasm_bindgen(getter)]
    pub fn backend(&self) -> String {
        self.core.state.borrow().backend.clone()
    }

    /// Why the model runs on the CPU although `auto` or `webgpu` was asked for: WebGPU was
    /// unavailable at creation, or failed later while streaming (undefined if neither).
    #[wasm_bindgen(getter, js_name = fallbackReason)]
    pub fn fallback_reason(&self) -> Option<String> {
        self.core.state.borrow().fallback_reason.clone()
    }

    /// Makes the next WebGPU inference fail as a lost GPU device would (its readback errors),
    /// so that the fallback to the CPU can be exercised; no effect on the CPU backend.
    #[wasm_bindgen(js_name = simulateGpuLoss)]
    pub fn simulate_gpu_loss(&self) {
        self.core.fail_next_gpu_run.set(true);
    }

    /// Runs the model on one scan (`Float32Array` in `[0, 1]` or `Uint8Array` of raw bytes) of
    /// `azimuths x rangeBins`, which must match the model's grid.
    #[wasm_bindgen(js_name = infer, unchecked_return_type = "Promise<OccupancyMap>")]
    pub fn infer_promise(
        &self,
        #[wasm_bindgen(unchecked_param_type = "Float32Array | Uint8Array")] scan: JsValue,
        #[wasm_bindgen(unchecked_param_type = "number")] azimuths: JsValue,
        #[wasm_bindgen(unchecked_param_type = "number")] range_bins: JsValue,
    ) -> js_sys::Promise {
        let (core, input) =
            (self.core.clone(), self.core.infer_input(&scan, &azimuths, &range_bins));
        settle(async move { Ok(core.infer_scan(&input?).await?.into()) })
    }

    /// [`frame_pictures`] and the model's maps of the same scan in one call: adds `p` and
    /// `gamma` (RGBA), `pValues`, `muValues`, `gammaValues`, `timings.model` (ms) and, with
    /// labels, `iouModel` (p > 0.5 occupied).
    #[wasm_bindgen(js_name = framePictures, unchecked_return_type = "Promise<FramePictures>")]
    pub fn frame_pictures_promise(
        &self,
        #[wasm_bindgen(unchecked_param_type = "Float32Array")] scan: JsValue,
        #[wasm_bindgen(unchecked_param_type = "DetectorOptions")] detector: JsValue,
        #[wasm_bindgen(unchecked_param_type = "BeamModel | null | undefined")] beam: JsValue,
        #[wasm_bindgen(unchecked_param_type = "Uint8Array | null | undefined")] labels: JsValue,
        #[wasm_bindgen(unchecked_param_type = "Uint8Array | null | undefined")]
        observability: JsValue,
        #[wasm_bindgen(unchecked_param_type = "Uint8Array | null | undefined")] truth: JsValue,
    ) -> js_sys::Promise {
        let core = self.core.clone();
        let input = frame_arguments(&scan, &detector, &beam, &labels, &observability, &truth);
        settle(async move { Ok(core.frame_maps(input?).await?.into()) })
    }
}

/// A JS promise of a Rust future's result, its error a JS `Error`.
fn settle(
    result: impl std::future::Future<Output = Result<JsValue, JsError>> + 'static,
) -> js_sys::Promise {
    wasm_bindgen_futures::future_to_promise(async move { result.await.map_err(JsValue::from) })
}

/// The model as Rust futures, for Rust callers (the tests among them); JS calls
/// [`Ism::infer_promise`] and [`Ism::frame_pictures_promise`], which hold no borrow of the
/// handle while they wait.
impl Ism {
    /// [`Ism::infer_promise`] as a future.
    pub async fn infer(
        &self,
        scan: JsValue,
        azimuths: JsValue,
        range_bins: JsValue,
    ) -> Result<OccupancyMap, JsError> {
        let input = self.core.infer_input(&scan, &azimuths, &range_bins)?;
        self.core.infer_scan(&input).await
    }

    /// [`Ism::frame_pictures_promise`] as a future.
    pub async fn frame_pictures(
        &self,
        scan: JsValue,
        detector: JsValue,
        beam: JsValue,
        labels: JsValue,
        observability: JsValue,
        truth: JsValue,
    ) -> Result<js_sys::Object, JsError> {
        let input = frame_arguments(&scan, &detector, &beam, &labels, &observability, &truth)?;
        self.core.frame_maps(input).await
    }
}

impl IsmCore {
    /// The scan of an inference, read and checked before anything waits (the caller may
    /// reuse its buffers).
    fn infer_input(
        &self,
        scan: &JsValue,
        azimuths: &JsValue,
        range_bins: &JsValue,
    ) -> Result<PolarScan, JsError> {
        let cfg = self.config.clone();
        let (azimuths, range_bins) = (
            whole("azimuths", azimuths, 1, u32::MAX as u64)?,
            whole("rangeBins", range_bins, 1, u32::MAX as u64)?,
        );
        if azimuths != cfg.polar.azimuths || range_bins != cfg.polar.range_bins {
            return Err(JsError::new(&format!(
                "scan shape {azimuths} x {range_bins} does not match the model's {} x {}",
                cfg.polar.azimuths, cfg.polar.range_bins
            )));
        }
        let shape = Some((cfg.polar.len(), "azimuths x rangeBins"));
        Ok(PolarScan::new(
            cfg.polar,
            if is_typed_array(scan, "Float32Array")
                || scan.dyn_ref::<js_sys::Float32Array>().is_some()
            {
                floats("scan", scan, shape)?
            } else if is_typed_array(scan, "Uint8Array")
                || scan.dyn_ref::<js_sys::Uint8Array>().is_some()
            {
                bytes("scan", scan, shape)?.into_iter().map(|b| b as f32 / 255.0).collect()
            } else {
                return Err(JsError::new(&format!(
                    "scan: expected a Float32Array (values in [0, 1]) or a Uint8Array (raw 8-bit), got {}",
                    describe(scan)
                )));
            },
        )?)
    }

    /// The classical pictures of a frame, then the model's maps of it.
    async fn frame_maps(&self, input: FrameInput) -> Result<js_sys::Object, JsError> {
        if self.config.polar != PolarGrid::paper()
            || self.config.cartesian != CartesianGrid::paper()
        {
            return Err(JsError::new(&format!(
                "framePictures draws the shipped grids (400 x 300 polar, 600 x 600 map); this model reads {} x {} and writes {} x {}: use infer",
                self.config.polar.azimuths,
                self.config.polar.range_bins,
                self.config.cartesian.height,
                self.config.cartesian.width
            )));
        }
        let (scan, detector, beam, frame_truth) = input;
        let out = js_sys::Object::new();
        classical_pictures(&out, &scan, &detector, beam.as_ref(), frame_truth.as_ref())?;
        let t0 = now_ms();
        let map = self.infer_scan(&scan).await?;
        let timings = js_sys::Reflect::get(&out, &"timings".into())
            .map_err(|_| JsError::new("the frame's result lost its timings"))?;
        put(timings.unchecked_ref(), "model", now_ms() - t0)?;
        put(
            &out,
            "p",
            js_sys::Uint8Array::from(&masked_map_image(&map.p, Colormap::Greys, 0.0, 1.0)?[..]),
        )?;
        put(
            &out,
            "gamma",
            js_sys::Uint8Array::from(
                &masked_map_image(&map.gamma, Colormap::Inferno, 0.0, 2.0)?[..],
            ),
        )?;
        put(&out, "pValues", js_sys::Float32Array::from(&map.p[..]))?;
        put(&out, "muValues", js_sys::Float32Array::from(&map.mu[..]))?;
        put(&out, "gammaValues", js_sys::Float32Array::from(&map.gamma[..]))?;
        if let Some(t) = &frame_truth {
            let occupied: Vec<bool> = map.p.iter().map(|&v| v > 0.5).collect();
            put(&out, "iouModel", js_sys::Float64Array::from(&t.iou(&occupied)?[..]))?;
        }
        Ok(out)
    }

    /// The model on a checked scan, falling back to the CPU if WebGPU fails mid-stream.
    async fn infer_scan(&self, values: &PolarScan) -> Result<OccupancyMap, JsError> {
        let cfg = self.config.clone();
        // Clones share the weights; no borrow is held across an await.
        let (model, device, backend) = {
            let s = self.state.borrow();
            (s.model.clone(), s.device.clone(), s.backend.clone())
        };
        // Bad input is the caller's error on any backend, so it is checked before running.
        let x = scans_to_tensor(&[values], &cfg, &device)?;
        let result = if backend == "webgpu" && self.fail_next_gpu_run.replace(false) {
            Err(crate::Error::Device("the GPU device was lost (simulated)".into()))
        } else {
            run_model(&model, x, &cfg).await
        };
        match result {
            Ok(map) => Ok(map),
            // A lost or failing GPU mid-stream: rebuild on the CPU and carry on.
            Err(why) if backend == "webgpu" => {
                let cpu = crate::device::cpu();
                let model = Network::from_bytes(&self.config, &self.weights, &cpu)?;
                *self.state.borrow_mut() = IsmState {
                    model: model.clone(),
                    device: cpu.clone(),
                    backend: "cpu".into(),
                    fallback_reason: Some(format!(
                        "WebGPU failed while streaming ({why}); running on the CPU since"
                    )),
                };
                let x = scans_to_tensor(&[values], &cfg, &cpu)?;
                run_model(&model, x, &cfg).await.map_err(JsError::from)
            }
            Err(why) => Err(why.into()),
        }
    }
}

#[wasm_bindgen]
impl OccupancyMap {
    /// Occupancy probability per cell (row-major, forward up).
    #[wasm_bindgen(getter)]
    pub fn probability(&self) -> Vec<f32> {
        self.p.clone()
    }
    /// Logit mean.
    #[wasm_bindgen(getter)]
    pub fn mu(&self) -> Vec<f32> {
        self.mu.clone()
    }
    /// Logit standard deviation.
    #[wasm_bindgen(getter)]
    pub fn gamma(&self) -> Vec<f32> {
        self.gamma.clone()
    }
    /// Columns.
    #[wasm_bindgen(getter)]
    pub fn width(&self) -> usize {
        self.width
    }
    /// Rows.
    #[wasm_bindgen(getter)]
    pub fn height(&self) -> usize {
        self.height
    }
    /// Metres per cell.
    #[wasm_bindgen(getter)]
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    /// Occupied (1) / free (0) / unknown (2): cells whose gamma exceeds the threshold are unknown.
    pub fn segment(
        &self,
        #[wasm_bindgen(unchecked_param_type = "number")] gamma_threshold: JsValue,
    ) -> Result<Vec<u8>, JsError> {
        let gamma_threshold = finite("gammaThreshold", &gamma_threshold)?;
        if gamma_threshold < 0.0 {
            return Err(JsError::new(&format!(
                "gammaThreshold: expected a finite number >= 0, got {gamma_threshold}"
            )));
        }
        Ok(crate::render::segment::classify(&self.p, &self.gamma, gamma_threshold as f32))
    }
}
