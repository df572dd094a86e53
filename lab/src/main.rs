//! `radar-ism-lab`: the commands that reproduce the results under `results/` and the research
//! around them (tuning, realism, robustness, map evaluation, plots), apart from the user's
//! `radar-ism`. Thin: each command's arguments and work are in its own module under
//! `commands/`; what it shares with `radar-ism` is `radar_ism_cli`'s.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod commands;
mod nuisances;
mod real;

/// Reproduction and research commands of radar-ism.
#[derive(Parser)]
#[command(name = "radar-ism-lab", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Occupancy probability of a latent logit N(mu, gamma^2): analytic, Monte-Carlo, quadrature.
    Probit(commands::probit::Args),
    /// Grid-search each detector's parameters on the training split (max mean IoU) and write them.
    TuneBaselines(commands::tune_baselines::Args),
    /// Compare real Navtech scans with simulated ones imitating the same sensor, statistic by
    /// statistic (table, JSON and pictures in OUT).
    Realism(commands::realism::Args),
    /// Label-free checks of a model on real Navtech scans (strict CFAR detections held, line of
    /// sight free, silence not occupied), with a picture of every scan, into OUT.
    RealEval(commands::real_eval::Args),
    /// How the deep ISM holds up when simulated frames are given nuisances real scans show (a
    /// range tail behind returns, weak clutter, a wider beam): Table I's IoUs and the labelled
    /// occupied cells it still calls occupied, per nuisance and model, into OUT
    Robustness(commands::robustness::Args),
    /// The plan of a simulated drive's town from above (objects, kerbs and islands, the route) as a PNG.
    Town(commands::town::Args),
    /// Fuse whole simulated drives into maps (deep ISM, CFAR beam ISM, lidar labels) with the
    /// binary Bayes filter and score them against the town's true occupancy (table, JSON and
    /// pictures in OUT).
    MapEval(commands::map_eval::Args),
    /// Print a model's structure as JSON (levels, channels, kernels, paddings, skips, FLOPs):
    /// what `scripts/onnx_twin.py` builds its twin from.
    Plan(commands::plan::Args),
    /// Plot training runs (metrics.csv files written by `train`): loss and validation occupied
    /// IoU against frames seen, one curve per file.
    PlotTraining(commands::plot_training::Args),
}

fn main() -> ExitCode {
    radar_ism::process::retain_freed_memory();
    let result = match Cli::parse().command {
        Command::Probit(a) => commands::probit::run(&a),
        Command::TuneBaselines(a) => commands::tune_baselines::run(&a),
        Command::Realism(a) => commands::realism::run(&a),
        Command::RealEval(a) => commands::real_eval::run(&a),
        Command::Robustness(a) => commands::robustness::run(&a),
        Command::Town(a) => commands::town::run(&a),
        Command::MapEval(a) => commands::map_eval::run(&a),
        Command::Plan(a) => commands::plan::run(&a),
        Command::PlotTraining(a) => commands::plot_training::run(&a),
    };
    radar_ism_cli::exit_code(result)
}
