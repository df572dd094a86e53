//! The deep inverse sensor model: [`Ism`] (loading weights on WebGPU or the CPU, inference and
//! the fallback to the CPU when WebGPU fails mid-stream, its pictures of a frame), the
//! [`OccupancyMap`] it returns, and the pieces a page uses around it: the probit head
//! (`probitAnalytic`, `probitMonteCarlo`, `probitQuadrature`) and `sha256Hex` of weights.

use super::args::{bytes, describe, finite, floats, is_typed_array, options, whole};
#[cfg(doc)]
use super::pictures::frame_pictures;
use super::pictures::{
    FrameInput, classical_pictures, frame_arguments, masked_map_image, now_ms, put,
};
use crate::geometry::{CartesianGrid, PolarGrid, PolarScan};
use crate::model::{Ism as Network, IsmConfig, scans_to_tensor};
use crate::render::Colormap;
use burn::tensor::Device;
use wasm_bindgen::prelude::*;

/// The SHA-256 digest of `bytes`, lower-case hex: what `models/index.json` records for each
/// weights file, so that a page can check a cached copy before using it.
#[wasm_bindgen(js_name = sha256Hex)]
pub fn sha256_hex(
    #[wasm_bindgen(unchecked_param_type = "Uint8Array")] data: JsValue,
) -> Result<String, JsError> {
    Ok(crate::model::weights_sha256(&bytes("bytes", &data, None)?))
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
    /// burn's ndarray backend instead of flex, for comparison, in a build with the `ndarray`
    /// feature). `auto` tries WebGPU and falls back to the CPU (burn's flex backend), saying
    /// why in `fallbackReason`.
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
            // measurable (`benches/wasm_cpu_backends.mjs`); an error without the feature.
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
