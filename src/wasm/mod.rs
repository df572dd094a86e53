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
//!
//! The bindings are in files by role, their exports re-exported here: `args.rs` reads and
//! checks arguments, `grids.rs` holds the shipped grids, `pictures.rs` the pictures and PNG,
//! `drive.rs` the simulated drive, scan decoding, the classical detectors and IoU, `ism.rs` the
//! model and its probit head, `mapper.rs` poses and the fused map of a drive, `batch.rs` the batch contract the Node CLI
//! shares with the native one (scan listing, layout, limits, the model lookup).

mod args;
mod batch;
mod drive;
mod grids;
mod ism;
mod mapper;
mod pictures;

pub use args::MAX_ARRAY_LEN;
pub use batch::{
    batch_layout, check_batch_options, model_in_index, occupied_cells, scans_in_folder,
};
pub use drive::{
    Drive, IouAccumulator, SimFrame, beam_ism, cfar_polar, decode_dataset_scan, decode_navtech_png,
    detect, frame_iou,
};
pub use grids::{Grids, model_grids, polar_to_cartesian};
pub use ism::{
    Ism, OccupancyMap, probit_analytic, probit_monte_carlo, probit_quadrature, sha256_hex,
};
pub use mapper::{Mapper, poses_from_manifest, poses_from_odometry, scans_in};
pub use pictures::{
    GreyImage, colorize, colormap_legend, decode_grey_png, encode_png_grey, encode_png_rgba,
    frame_pictures, labels_rgba, map_image, segmentation_image, segmentation_rgba,
};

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
/** Options of `new Mapper(options)`: the map's layout (cells of `cellSizeM` m, `width` along east, `height` along north, `originM` its south-west corner), the prior, log-odds clamping, the sensor's reach, the gamma cut, per-frame decay, the bounds `[lo, hi]` each frame's p is clamped into before it is fused, and `hitP`: a map cell one of whose four ISM cells has p above it takes the most occupied of them instead of their blend, and `freeMarginM`: within this many metres of such a hit a frame says nothing of free space (needs `hitP`), and `occlusionP`: on each bearing from the sensor, beyond the first ISM cell whose p exceeds it a frame says nothing of free space; `fusion`: a model's `map_fusion` as `models/index.json` gives it (`{ gamma_max, hit_p, free_margin_m, occlusion_p }`), whose parts `gammaMax`, `hitP`, `freeMarginM` and `occlusionP` replace. Defaults: 0.3 m, 1000 x 1000, [-150, -150], 0.5, -2, 3.5, 90 m, none, 0, none, none, 0, none. */
export interface MapperOptions { cellSizeM?: number; width?: number; height?: number; originM?: [number, number]; prior?: number; lMin?: number; lMax?: number; maxRangeM?: number; gammaMax?: number; decay?: number; pBounds?: [number, number]; hitP?: number; freeMarginM?: number; occlusionP?: number; fusion?: { gamma_max?: number; hit_p?: number; free_margin_m?: number; occlusion_p?: number }; }
/** A sensor pose in the map's frame: x east, y north (m), yaw counter-clockwise from east (rad). */
export interface Pose { x: number; y: number; yaw: number; }
/** `nav_msgs/OccupancyGrid` as rosbridge writes it: data row-major from the origin, -1 unknown, else 0..100. */
export interface OccupancyGrid { header: { frame_id: string }; info: { resolution: number; width: number; height: number; origin: { position: [number, number, number]; orientation: [number, number, number, number] } }; data: number[]; }
/** A scan's name (its file, or the timestamp its file is named by) and where it was taken. */
export interface PosedScan { name: string; x: number; y: number; yaw: number; }
/** The beam model of the classical inverse sensor model, as `radar-ism-lab map-eval` tunes it. */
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

/// Installs a panic hook that reports the unforeseen on the console (called on module start).
#[wasm_bindgen(start)]
pub fn start() {
    console_error_panic_hook::set_once();
}
