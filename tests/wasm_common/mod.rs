//! JS values for the wasm tests: typed arrays and plain objects as a page would pass them.

/// A `Float32Array` of `v`.
pub fn f32a(v: &[f32]) -> wasm_bindgen::JsValue {
    js_sys::Float32Array::from(v).into()
}

/// A `Uint8Array` of `v`.
#[allow(dead_code)]
pub fn u8a(v: &[u8]) -> wasm_bindgen::JsValue {
    js_sys::Uint8Array::from(v).into()
}

/// A plain JS object (or any JSON value).
#[allow(dead_code)]
pub fn obj(v: serde_json::Value) -> wasm_bindgen::JsValue {
    js_sys::JSON::parse(&v.to_string()).unwrap()
}

/// A JS number (the exports take numbers as `JsValue`, to refuse what is not one).
#[allow(dead_code)]
pub fn num(v: f64) -> wasm_bindgen::JsValue {
    wasm_bindgen::JsValue::from_f64(v)
}
