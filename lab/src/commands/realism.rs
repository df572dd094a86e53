//! `radar-ism-lab realism`: real Navtech scans against simulated ones imitating the same
//! sensor, statistic by statistic (table, JSON and pictures in OUT).

use crate::real::{RealArg, read_real_scans};
use radar_ism::files::write_atomic;
use radar_ism::geometry::{CartesianGrid, PolarGrid, PolarScan, PolarToCartesian};
use radar_ism::navtech::{Layout, NavtechScan};
use radar_ism::realism::{ScanStats, compare, markdown};
use radar_ism::sim::{Dataset, SimConfig, Split};
use radar_ism::{Error, Result, figures};
use radar_ism_cli::args::RangeResolutionArg;
use radar_ism_cli::{progress, report};
use rayon::prelude::*;
use std::path::PathBuf;

/// Which scans against how many simulated ones.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    real: RealArg,
    /// Simulated scans to compare (one per drive of the training split).
    #[arg(long, default_value_t = 40)]
    sim_count: usize,
    /// Simulator configuration (JSON; missing fields take defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "results/realism")]
    out: PathBuf,
    #[command(flatten)]
    range: RangeResolutionArg,
}

/// Runs `realism`.
pub fn run(a: &Args) -> Result<()> {
    let (real_dir, sim_count, out) = (&a.real.real, a.sim_count, &a.out);
    if !(1..=10_000).contains(&sim_count) {
        return Err(Error::param("sim-count", "1 to 10000 scans", sim_count));
    }
    let real = read_real_scans(real_dir, a.range.range_resolution)?;
    let model_grid = PolarGrid::paper();
    let bin = real[0].1.range_resolution_m;
    let layout = [Layout::Oxford, Layout::BoreasEarly, Layout::BoreasLate, Layout::Radiate]
        .into_iter()
        .min_by(|a, b| {
            (a.range_resolution_m() - bin).abs().total_cmp(&(b.range_resolution_m() - bin).abs())
        })
        .expect("layouts");
    let mut config: SimConfig = match &a.config {
        Some(p) => serde_json::from_slice(&radar_ism::error::read_file(p)?)
            .map_err(|e| Error::data(format!("{}: {e}", p.display())))?,
        None => SimConfig::default(),
    };
    config.sensor.layouts = vec![layout];
    let ds = Dataset::new(config.clone(), Split::Train, 0)?;
    let bar = progress::bar(sim_count, "simulating");
    let sims: Vec<NavtechScan> = (0..sim_count)
        .into_par_iter()
        .map(|k| {
            let f = ds.frame(k * config.frames_per_drive + 10)?;
            bar.inc(1);
            f.native.ok_or_else(|| Error::data("the simulator rendered on the model grid"))
        })
        .collect::<Result<_>>()?;
    bar.finish();
    let real_stats: Vec<ScanStats> =
        real.iter().map(|(_, s)| ScanStats::of(s, &model_grid)).collect::<Result<_>>()?;
    let sim_stats: Vec<ScanStats> =
        sims.par_iter().map(|s| ScanStats::of(s, &model_grid)).collect::<Result<_>>()?;
    let rows = compare(&real_stats, &sim_stats)?;
    radar_ism::files::create_folder(out)?;
    let within = rows.iter().filter(|r| r.within).count();
    let covered = rows.iter().filter(|r| r.covered).count();
    let title = format!(
        "# Realism: {} real scans ({}) against {sim_count} simulated scans imitating {layout:?} ({} bins of {} m)",
        real.len(),
        real_dir.display(),
        sims[0].bins,
        sims[0].range_resolution_m,
    );
    let command = format!(
        "radar-ism-lab realism --real {} --sim-count {sim_count} --out {}",
        real_dir.display(),
        out.display()
    );
    let provenance = format!(
        "Command: `{command}`, commit {}, {}.",
        option_env!("RADAR_ISM_COMMIT").unwrap_or("(see git log)"),
        report::today()
    );
    let summary = format!(
        "{within} of {} statistics of the simulator lie within the real scans' spread (their range widened by one standard deviation); for {covered} the real scans lie within two standard deviations of the simulated ones (the simulator draws a sensor and a town per drive: a model trained on it needs real scans inside what it draws).",
        rows.len()
    );
    let md = format!("{title}\n\n{provenance}\n\n{summary}\n\n{}", markdown(&rows));
    write_atomic(&out.join("realism.md"), md.as_bytes())?;
    let json = serde_json::json!({"real": real_dir, "layout": layout, "sim_count": sim_count, "statistics": rows});
    write_atomic(
        &out.join("realism.json"),
        serde_json::to_string_pretty(&json).expect("json").as_bytes(),
    )?;
    // Side by side: what the sensor wrote (top) and what the network reads (bottom).
    let sampler = PolarToCartesian::new(model_grid, CartesianGrid::paper());
    let picks: Vec<&NavtechScan> =
        [&real[0].1, &real[real.len() / 2].1].into_iter().chain(sims.iter().take(3)).collect();
    let mut top = Vec::new();
    let mut bottom = Vec::new();
    for s in &picks {
        let polar = s.to_polar_grid(&model_grid)?;
        top.push(figures::cartesian_radar(&sampler, &polar)?);
        let x: Vec<f32> = radar_ism::model::input::normalise(&polar)
            .iter()
            .map(|v| (v * 0.5 + 0.1).clamp(0.0, 1.0))
            .collect();
        bottom.push(figures::cartesian_radar(&sampler, &PolarScan::new(model_grid, x)?)?);
    }
    write_atomic(&out.join("real_vs_sim.png"), &figures::Picture::row(&top)?.png()?)?;
    write_atomic(&out.join("real_vs_sim_input.png"), &figures::Picture::row(&bottom)?.png()?)?;
    report::text(&md)?;
    radar_ism::note!(
        "wrote {}/realism.md, realism.json, real_vs_sim.png (2 real, 3 simulated; the 8-bit scans) and real_vs_sim_input.png (what the network reads)",
        out.display()
    );
    Ok(())
}
