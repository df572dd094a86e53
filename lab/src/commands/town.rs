//! `radar-ism-lab town`: the plan of a simulated drive's town from above (objects, kerbs and
//! islands, the route) as a PNG.

use radar_ism::sim::{Dataset, SimConfig, Split};
use radar_ism::{Error, Result, figures};
use std::path::PathBuf;

/// Which drive, how large a picture.
#[derive(clap::Args)]
pub struct Args {
    /// train, validation, test or ood.
    #[arg(long, default_value = "test")]
    split: Split,
    /// Data-set seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Drive index within the split.
    #[arg(long, default_value_t = 0)]
    drive: usize,
    /// Metres per pixel.
    #[arg(long, default_value_t = 0.5)]
    cell: f64,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `town`.
pub fn run(a: &Args) -> Result<()> {
    let cell = a.cell;
    if !(cell.is_finite() && (0.1..=10.0).contains(&cell)) {
        return Err(Error::param("cell", "metres per pixel in [0.1, 10]", cell));
    }
    let sim = Dataset::new(SimConfig::default(), a.split, a.seed)?.drive(a.drive)?;
    let route: Vec<[f64; 2]> =
        (0..sim.len()).map(|k| sim.pose(k)).map(|p| [p.x_m, p.y_m]).collect();
    let w = sim.world();
    let plan = figures::town_plan(w, &sim.config().lidar, &route, cell)?;
    radar_ism::files::write_atomic(&a.out, &plan.png()?)?;
    radar_ism::note!(
        "wrote {}: {:?} town, {} built-over street segments (T junctions), {} roundabouts, {} frames of route",
        a.out.display(),
        w.style,
        w.closures().len(),
        w.roundabouts().len(),
        route.len()
    );
    Ok(())
}
