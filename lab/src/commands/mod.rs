//! The lab's commands, one module each: its arguments (`Args`) and `run`.

pub mod map_eval;
mod map_eval_report;
pub mod plan;
pub mod plot_training;
pub mod probit;
pub mod real_eval;
pub mod realism;
pub mod robustness;
pub mod town;
pub mod tune_baselines;
