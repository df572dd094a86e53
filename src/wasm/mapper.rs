//! Maps of a drive: the poses of its scans (`posesFromOdometry`, `posesFromManifest`,
//! `scansIn`) and the [`Mapper`] that fuses the inverse sensor model's maps along them
//! (`crate::mapping`), with its ROS and `map_saver` exports.

use super::args::{
    MAX_POSES, describe, finite, finite_value, floats, is_typed_array, number, optional_text,
    options, text, whole_value,
};
use crate::model::IsmConfig;
use wasm_bindgen::prelude::*;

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
    free_margin_m: Option<f64>,
    occlusion_p: Option<f32>,
    /// A model's `map_fusion` as `index.json` gives it (snake_case); `gammaMax`, `hitP`,
    /// `freeMarginM` and `occlusionP` replace its parts.
    fusion: Option<crate::mapping::FusionRule>,
}

impl MapperOptions {
    /// The fusion asked for: `fusion` (a model's `map_fusion`), its parts replaced by
    /// `gammaMax`, `hitP`, `freeMarginM` and `occlusionP` where given.
    fn rule(&self) -> crate::mapping::FusionRule {
        self.fusion.unwrap_or_default().overridden(crate::mapping::FusionOverrides {
            gamma_max: self.gamma_max,
            hit_p: self.hit_p,
            free_margin_m: self.free_margin_m,
            occlusion_p: self.occlusion_p,
        })
    }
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
            decay: o.decay.unwrap_or(d.decay),
            p_bounds: o.p_bounds.or(d.p_bounds),
            ..d
        };
        Ok(Mapper { inner: crate::mapping::Mapper::new(o.rule().apply(config)?)? })
    }

    /// A map whose cells of `cellSizeM` cover every point within `reachM` of `poses` (each
    /// `{ x, y, ... }`), the rest of `options` (prior, clamping, gammaMax, decay, pBounds, hitP, freeMarginM, fusion) as for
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
                "mapper options: covering() sets cellSizeM, width, height, originM and maxRangeM itself; pass only prior, lMin, lMax, gammaMax, decay, pBounds, hitP, freeMarginM or fusion",
            ));
        }
        let d = crate::mapping::MapperConfig::covering(&trail, reach_m, cell_size_m)?;
        let config = crate::mapping::MapperConfig {
            prior: o.prior.unwrap_or(d.prior),
            l_min: o.l_min.unwrap_or(d.l_min),
            l_max: o.l_max.unwrap_or(d.l_max),
            decay: o.decay.unwrap_or(d.decay),
            p_bounds: o.p_bounds.or(d.p_bounds),
            ..d
        };
        Ok(Mapper { inner: crate::mapping::Mapper::new(o.rule().apply(config)?)? })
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
