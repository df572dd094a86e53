//! The user's commands, one module each: its arguments (`Args`) and `run`.

pub mod cart;
pub mod eval;
pub mod infer;
pub mod label;
pub mod map;
pub mod merge;
pub mod simulate;
pub mod train;
