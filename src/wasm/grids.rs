//! The grids of the shipped models and resampling between them: [`Grids`] / `modelGrids`,
//! `polarToCartesian`, and the one polar-to-Cartesian sampler of the model's grids that the
//! detectors and pictures share ([`sampler`]).

use super::args::{finite, floats, whole};
use crate::geometry::{CartesianGrid, PolarGrid, PolarToCartesian};
use wasm_bindgen::prelude::*;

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

pub(super) fn sampler() -> &'static PolarToCartesian {
    static S: std::sync::OnceLock<PolarToCartesian> = std::sync::OnceLock::new();
    S.get_or_init(PolarToCartesian::paper)
}
