//! Which compute device runs the network: the one module that names burn's backends. The
//! bins, the wasm API, the benches and the tests' edges ask here; the model takes the
//! [`Device`] it is given and asks only what that device can do ([`host_readable`]).
//!
//! burn 0.22 picks the backend at run time through `Device` (`../shared/TOOLCHAIN.md`):
//! `flex` is the CPU default (native and wasm), `ndarray` burn's other CPU backend with the
//! `ndarray` feature (kept so that the choice of flex stays measurable), `wgpu` WebGPU or
//! Vulkan with the `wgpu` feature.

use crate::error::{Error, Result};
use burn::tensor::Device;

/// The CPU device everything runs on unless asked otherwise (burn's flex backend).
pub fn cpu() -> Device {
    Device::flex()
}

/// The device named `backend` (`flex`; `ndarray` with the `ndarray` feature; `wgpu` with the
/// `wgpu` feature, natively), with autodiff when `train` (native only).
pub fn named(backend: &str, train: bool) -> Result<Device> {
    #[cfg_attr(feature = "ndarray", allow(deprecated))] // `Device::ndarray`: still supported
    let d = match backend {
        "flex" => cpu(),
        #[cfg(feature = "ndarray")]
        "ndarray" => Device::ndarray(),
        #[cfg(not(feature = "ndarray"))]
        "ndarray" => {
            return Err(Error::Device(
                "this build has no ndarray backend (built without the ndarray feature: \
                 cargo build --features ndarray)"
                    .into(),
            ));
        }
        // A GPU (or Mesa's llvmpipe Vulkan on a machine without one), natively.
        #[cfg(all(feature = "wgpu", not(target_arch = "wasm32")))]
        "wgpu" => Device::wgpu_options()
            .init()
            .map_err(|e| Error::Device(format!("wgpu device: {e:?}")))?,
        _ if cfg!(all(feature = "wgpu", not(target_arch = "wasm32"))) => {
            return Err(Error::param("backend", "flex, ndarray or wgpu", backend));
        }
        _ => {
            return Err(Error::param(
                "backend",
                "flex or ndarray (wgpu needs the wgpu feature, natively)",
                backend,
            ));
        }
    };
    #[cfg(not(target_arch = "wasm32"))]
    let d = if train { d.autodiff() } else { d };
    #[cfg(target_arch = "wasm32")]
    if train {
        return Err(Error::Unsupported("training (autodiff) runs in the native build only".into()));
    }
    Ok(d)
}

/// Whether `device` is one of burn's CPU backends, whose tensors can be read synchronously
/// (so the model may run its host kernels on them).
pub fn host_readable(device: &Device) -> bool {
    *device == Device::flex() || is_ndarray(device)
}

#[cfg(feature = "ndarray")]
#[allow(deprecated)] // `Device::ndarray`: still a supported CPU backend
fn is_ndarray(device: &Device) -> bool {
    *device == Device::ndarray()
}

#[cfg(not(feature = "ndarray"))]
fn is_ndarray(_: &Device) -> bool {
    false
}

/// The browser's (or Node's) WebGPU device, created once per thread and shared; an error says
/// why there is none (no `navigator.gpu`, a failed adapter).
#[cfg(all(target_arch = "wasm32", feature = "wgpu"))]
pub async fn webgpu() -> Result<Device> {
    use wasm_bindgen::JsValue;
    thread_local! {
        static DEVICE: std::cell::RefCell<Option<Device>> = const { std::cell::RefCell::new(None) };
    }
    if let Some(d) = DEVICE.with(|d| d.borrow().clone()) {
        return Ok(d);
    }
    let gpu = js_sys::Reflect::get(&js_sys::global(), &JsValue::from_str("navigator"))
        .ok()
        .filter(|n| !n.is_undefined())
        .and_then(|n| js_sys::Reflect::get(&n, &JsValue::from_str("gpu")).ok())
        .filter(|g| !g.is_undefined() && !g.is_null());
    if gpu.is_none() {
        return Err(Error::Device(
            "navigator.gpu is missing (no WebGPU in this browser or runtime)".into(),
        ));
    }
    let d = Device::wgpu_options()
        .init_async()
        .await
        .map_err(|e| Error::Device(format!("WebGPU initialisation failed: {e:?}")))?;
    DEVICE.with(|slot| *slot.borrow_mut() = Some(d.clone()));
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backends_are_named_and_unknown_ones_are_errors() {
        assert!(host_readable(&named("flex", false).unwrap()));
        if cfg!(feature = "ndarray") {
            assert!(host_readable(&named("ndarray", false).unwrap()));
        } else {
            let e = named("ndarray", false).unwrap_err().to_string();
            assert!(e.contains("ndarray feature"), "{e}");
        }
        assert!(named("flex", true).unwrap().is_autodiff());
        let e = named("tpu", false).unwrap_err().to_string();
        assert!(e.contains("backend") && e.contains("flex"), "{e}");
    }
}
