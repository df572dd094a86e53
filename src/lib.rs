//! # radar-ism
//!
//! A deep inverse sensor model for scanning FMCW radar with calibrated uncertainty, after
//! Weston, Cen, Newman and Posner, "Probably Unknown: Deep Inverse Sensor Modelling in Radar"
//! (ICRA 2019). One library, compiled natively and to WebAssembly; the command lines that use
//! it natively are the workspace's `cli/` (`radar-ism`) and `lab/` (`radar-ism-lab`) packages.
//!
//! The data path reads in one direction: world -> scan and labels ([`sim`], [`navtech`]) ->
//! CFAR ([`cfar`]) or the model ([`model`]) -> map -> metric ([`eval`]) or picture, and maps
//! fused over a drive ([`mapping`]).
#![warn(missing_docs)]

#[cfg(not(target_arch = "wasm32"))]
pub mod baselines;
pub mod batch;
pub mod cfar;
#[cfg(not(target_arch = "wasm32"))]
pub mod datasets;
pub mod device;
pub mod error;
pub mod eval;
pub mod figures;
#[cfg(not(target_arch = "wasm32"))]
pub mod files;
pub mod geometry;
pub mod labels;
pub mod loss;
pub mod mapping;
pub mod model;
pub mod navtech;
pub mod probit;
#[cfg(not(target_arch = "wasm32"))]
pub mod process;
pub mod proxy;
pub mod realism;
pub mod render;

#[cfg(target_arch = "wasm32")]
pub mod wasm;

pub use error::{Error, Result};
#[cfg(not(target_arch = "wasm32"))]
pub mod scoring;
#[cfg(not(target_arch = "wasm32"))]
pub mod shards;
pub mod sim;
#[cfg(not(target_arch = "wasm32"))]
pub mod train;
pub mod zoo;

/// The README's Rust snippet, compiled and run by `cargo test` as a doctest so that it cannot
/// drift from the API (its other code blocks are marked `sh`, `js` or `text` and not compiled);
/// natively only, since the snippet reads the shipped models from disk.
#[cfg(all(doctest, not(target_arch = "wasm32")))]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
