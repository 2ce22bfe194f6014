//! Arguments from JS, checked. wasm-bindgen's own conversions do not check: a number where a
//! string is expected reaches the string copy and traps (`addImage(42, …)`), and a `usize`
//! parameter takes `x >>> 0`, so `2³² + 16`, `16.9` and `"16"` all become 16. The exported
//! functions take `JsValue`s and read them here, each failure a sentence naming the argument.

use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;

use super::bad;

/// What a JS value is, in words (for "… got null").
fn kind(v: &JsValue) -> String {
    if v.is_null() {
        "null".into()
    } else if v.is_undefined() {
        "nothing (undefined)".into()
    } else if let Some(s) = v.as_string() {
        format!("the text {s:?}")
    } else if let Some(x) = v.as_f64() {
        format!("the number {x}")
    } else if js_sys::Array::is_array(v) {
        "an array".into()
    } else {
        // "an object", "a function", "a bigint", …
        let t = v.js_typeof().as_string().unwrap_or_default();
        let article = if t.starts_with(['a', 'e', 'i', 'o', 'u']) {
            "an"
        } else {
            "a"
        };
        format!("{article} {t}")
    }
}

/// A string argument.
pub(super) fn string(v: &JsValue, what: &str) -> Result<String, JsError> {
    v.as_string()
        .ok_or_else(|| bad(format!("{what} must be a string, got {}", kind(v))))
}

/// A finite number argument.
pub(super) fn number(v: &JsValue, what: &str) -> Result<f64, JsError> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(bad(format!(
            "{what} must be a finite number, got {}",
            kind(v)
        ))),
    }
}

/// A whole-number argument from `lo` to `hi`.
pub(super) fn whole(v: &JsValue, what: &str, lo: usize, hi: usize) -> Result<usize, JsError> {
    match v.as_f64() {
        Some(x) if x.fract() == 0.0 && x >= lo as f64 && x <= hi as f64 => Ok(x as usize),
        _ => Err(bad(format!(
            "{what} must be a whole number from {lo} to {hi}, got {}",
            kind(v)
        ))),
    }
}

/// A byte-array argument (`Uint8Array`, `Uint8ClampedArray` as in `ImageData`, or an
/// `ArrayBuffer`), copied into wasm memory.
pub(super) fn bytes(v: &JsValue, what: &str) -> Result<Vec<u8>, JsError> {
    if v.is_instance_of::<js_sys::Uint8Array>()
        || v.is_instance_of::<js_sys::Uint8ClampedArray>()
        || v.is_instance_of::<js_sys::ArrayBuffer>()
    {
        return Ok(js_sys::Uint8Array::new(v).to_vec());
    }
    Err(bad(format!(
        "{what} must be a Uint8Array (or Uint8ClampedArray, ArrayBuffer) of bytes, got {}",
        kind(v)
    )))
}

/// A `Uint8Array` argument the result is written into.
pub(super) fn out_bytes(v: &JsValue, what: &str) -> Result<js_sys::Uint8Array, JsError> {
    v.dyn_ref::<js_sys::Uint8Array>()
        .cloned()
        .ok_or_else(|| bad(format!("{what} must be a Uint8Array, got {}", kind(v))))
}

/// A function argument.
pub(super) fn function(v: &JsValue, what: &str) -> Result<js_sys::Function, JsError> {
    v.dyn_ref::<js_sys::Function>()
        .cloned()
        .ok_or_else(|| bad(format!("{what} must be a function, got {}", kind(v))))
}

/// The own keys of an object argument (a plain object: not an array, not a function).
pub(super) fn object_keys(v: &JsValue, what: &str) -> Result<Vec<String>, JsError> {
    if !v.is_object() || js_sys::Array::is_array(v) || v.is_function() {
        return Err(bad(format!("{what} must be an object, got {}", kind(v))));
    }
    let obj: &js_sys::Object = v.unchecked_ref();
    Ok(js_sys::Object::keys(obj)
        .iter()
        .filter_map(|k| k.as_string())
        .collect())
}

/// `obj[key]` (undefined when absent).
pub(super) fn field(obj: &JsValue, key: &str) -> JsValue {
    js_sys::Reflect::get(obj, &JsValue::from_str(key)).unwrap_or(JsValue::UNDEFINED)
}
