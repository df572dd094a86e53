//! Reading the exports' arguments: what a JS value is ([`describe`]), typed arrays copied out
//! after their type and length are checked ([`floats`], [`bytes`]), numbers, whole numbers,
//! times and text that the glue would otherwise coerce, scans, and options objects read through
//! JSON with unknown keys refused ([`options`]); and the limits on them ([`MAX_ARRAY_LEN`],
//! [`MAX_POSES`]). Every message names the argument, what was expected and what came.

use crate::geometry::{PolarGrid, PolarScan};
use wasm_bindgen::prelude::*;

/// The most elements an array argument may have (64 Mi: 256 MiB of `f32`), checked before it
/// is copied into the module's memory.
pub const MAX_ARRAY_LEN: u32 = 1 << 26;

/// The most poses `Mapper.covering` reads: seven hours of a 4 Hz radar.
pub(super) const MAX_POSES: u32 = 100_000;

/// What a JS value is, for error messages (`a number`, `an Array`, `a Float64Array`, ...).
pub(super) fn describe(v: &JsValue) -> String {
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
pub(super) fn is_typed_array(v: &JsValue, kind: &str) -> bool {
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
pub(super) fn floats(
    name: &str,
    v: &JsValue,
    expected: Option<(usize, &str)>,
) -> Result<Vec<f32>, JsError> {
    let a: js_sys::Float32Array = typed_array(name, v, "Float32Array")?.unchecked_into();
    check_len(name, a.length(), expected)?;
    Ok(a.to_vec())
}

/// A `Uint8Array` argument, its length checked before it is copied.
pub(super) fn bytes(
    name: &str,
    v: &JsValue,
    expected: Option<(usize, &str)>,
) -> Result<Vec<u8>, JsError> {
    let a: js_sys::Uint8Array = typed_array(name, v, "Uint8Array")?.unchecked_into();
    check_len(name, a.length(), expected)?;
    Ok(a.to_vec())
}

/// A whole-number argument in `[min, max]`: a JS [`number`], not NaN, a fraction or out of range.
pub(super) fn whole(name: &str, v: &JsValue, min: u64, max: u64) -> Result<usize, JsError> {
    whole_value(name, number(name, v)?, min, max)
}

/// [`whole`] of a number already read (a field of an object).
pub(super) fn whole_value(name: &str, v: f64, min: u64, max: u64) -> Result<usize, JsError> {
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
pub(super) fn microseconds(name: &str, v: &JsValue) -> Result<i64, JsError> {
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
pub(super) fn number(name: &str, v: &JsValue) -> Result<f64, JsError> {
    v.as_f64()
        .ok_or_else(|| JsError::new(&format!("{name}: expected a number, got {}", describe(v))))
}

/// A finite number argument: a JS [`number`], not NaN or an infinity.
pub(super) fn finite(name: &str, v: &JsValue) -> Result<f64, JsError> {
    finite_value(name, number(name, v)?)
}

/// [`finite`] of a number already read (a field of an object).
pub(super) fn finite_value(name: &str, v: f64) -> Result<f64, JsError> {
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
pub(super) fn text(name: &str, v: &JsValue) -> Result<String, JsError> {
    v.as_string()
        .ok_or_else(|| JsError::new(&format!("{name}: expected a string, got {}", describe(v))))
}

/// An optional string argument (`undefined` or `null`: `None`).
pub(super) fn optional_text(name: &str, v: &JsValue) -> Result<Option<String>, JsError> {
    if v.is_undefined() || v.is_null() { Ok(None) } else { text(name, v).map(Some) }
}

/// A scan argument: a `Float32Array` of the sensor's bytes / 255 on `grid` (`shape` names it).
pub(super) fn polar_scan(v: &JsValue, grid: PolarGrid, shape: &str) -> Result<PolarScan, JsError> {
    Ok(PolarScan::new(grid, floats("scan", v, Some((grid.len(), shape)))?)?)
}

/// An options object (`undefined` or `null`: `None`), read as JSON so that serde's rules hold:
/// wrong types are errors and so is any key the options do not have, at any depth (serde
/// ignores unknown keys of types that do not deny them, such as burn's configs, so the keys
/// are compared with what the parsed options write back).
pub(super) fn options<T: serde::de::DeserializeOwned + serde::Serialize>(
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
