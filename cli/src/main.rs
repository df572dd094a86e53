//! `radar-ism`: the user's command line. Thin: each command's arguments and work are in its
//! own module under `commands/`; the library does the rest. The reproduction and research
//! commands are `radar-ism-lab`'s (the `lab/` package).

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod commands;

/// Deep inverse sensor model for scanning radar (Weston et al., ICRA 2019).
#[derive(Parser)]
#[command(name = "radar-ism", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate frames of a split and write them (Navtech PNG + .npy scans, label PNGs, manifest).
    Simulate(commands::simulate::Args),
    /// Make the paper's labels from a drive's lidar (Oxford Radar RobotCar, Boreas or RADIATE
    /// layout) and write scans and labels in the layout `simulate` writes.
    Label(commands::label::Args),
    /// Join the per-shard manifests (manifest.shard-K-of-N.json) of a sharded `label` run, or
    /// summaries (summary.shard-K-of-N.json) of a sharded `infer` run, in DIR (and in each drive
    /// folder under it) into manifest.json / summary.json, as a single run writes them.
    Merge(commands::merge::Args),
    /// Score detectors (and deep models) with the paper's IoU protocol and print Table I.
    Eval(commands::eval::Args),
    /// The Cartesian picture of a Navtech polar PNG (Oxford SDK convention), 8-bit greyscale.
    Cart(commands::cart::Args),
    /// Run the shipped deep ISM on Navtech polar PNGs: per scan OUT/STEM/ with p.npy, gamma.npy,
    /// occupancy.png, uncertainty.png and segmentation.png (the layout the Node CLI writes).
    Infer(commands::infer::Args),
    /// Fuse a folder of Navtech scans into one occupancy grid map with their poses, written as
    /// ROS users load it: map.pgm + map.yaml (map_server), map.json (nav_msgs/OccupancyGrid)
    /// and map.png, into OUT.
    Map(commands::map::Args),
    /// Train the deep ISM on frames generated on the fly (resumes from OUT/checkpoint).
    Train(commands::train::Args),
}

fn main() -> ExitCode {
    radar_ism::process::retain_freed_memory();
    let result = match Cli::parse().command {
        Command::Simulate(a) => commands::simulate::run(&a),
        Command::Label(a) => commands::label::run(&a),
        Command::Merge(a) => commands::merge::run(&a),
        Command::Eval(a) => commands::eval::run(&a),
        Command::Cart(a) => commands::cart::run(&a),
        Command::Infer(a) => commands::infer::run(&a),
        Command::Map(a) => commands::map::run(&a),
        Command::Train(a) => commands::train::run(&a),
    };
    radar_ism_cli::exit_code(result)
}
