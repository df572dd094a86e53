//! `radar-ism eval`: detectors and deep models scored with the paper's IoU protocol over a
//! simulated split or labelled folders, Table I and the calibration reports on standard
//! output (and as JSON, and pictures like Fig. 5).

use radar_ism::cfar::Detector;
use radar_ism::datasets::FrameSource;
use radar_ism::eval::{Interval, Row};
use radar_ism::files::write_atomic;
use radar_ism::geometry::PolarToCartesian;
use radar_ism::scoring::{Evaluation, Method};
use radar_ism::sim::{Dataset, SimConfig, Split};
use radar_ism::{Error, Result};
use radar_ism_cli::args::IndexArg;
use radar_ism_cli::inputs::load_detectors;
use radar_ism_cli::report::Table;
use radar_ism_cli::{plots, progress, report};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// What `eval` scores.
#[derive(clap::Args, Clone)]
pub struct Args {
    /// train, validation, test or ood (towns of the style training never sees).
    #[arg(long, default_value = "test")]
    split: Split,
    /// Number of frames.
    #[arg(long, default_value_t = 1000)]
    count: usize,
    /// Data-set seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Comma-separated method ids (default: every detector of --baselines and every model of
    /// the index: deep-ism and each deep-ism:NAME).
    #[arg(long)]
    methods: Option<String>,
    /// Tuned detector parameters.
    #[arg(long, default_value_os_t = radar_ism::zoo::shipped("results/tuned-baselines.json"))]
    baselines: PathBuf,
    #[command(flatten)]
    index: IndexArg,
    /// Write the numbers as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write side-by-side pictures of the first frames (Fig. 5) into this folder.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Score on labelled folders (`simulate` or `label` output; repeat for several) instead of
    /// a simulated split; `--count` then caps the frames.
    #[arg(long)]
    data: Vec<PathBuf>,
    /// Tune the classical detectors on these labelled folders (grid search, max mean IoU, as
    /// `tune-baselines` does on the training split) instead of reading `--baselines`.
    #[arg(long)]
    tune_data: Vec<PathBuf>,
}

/// Bootstrap resamples of the leads' intervals.
const RESAMPLES: usize = 2000;

/// Runs `eval`.
pub fn run(args: &Args) -> Result<()> {
    if let Some(m) = &args.methods
        && m.split(',').all(|s| s.trim().is_empty())
    {
        return Err(Error::param(
            "methods",
            "a comma-separated list of at least one method id",
            format!("{m:?}"),
        ));
    }
    let detectors = if args.tune_data.is_empty() {
        load_detectors(&args.baselines)?
    } else {
        tune_on_folders(&args.tune_data)?
    };
    let methods = methods(args, &detectors)?;
    if args.count == 0 || args.count > 1_000_000 {
        return Err(Error::param("count", "an integer in [1, 1e6]", args.count));
    }
    let source: Box<dyn FrameSource> = if args.data.is_empty() {
        Box::new(Dataset::new(SimConfig::default(), args.split, args.seed)?)
    } else {
        let folders = radar_ism::datasets::Folders::open(&args.data)?;
        let sim = SimConfig::default();
        folders.expect_grids(&sim.polar, &sim.cartesian)?;
        Box::new(folders)
    };
    let count = source.count().map_or(args.count, |n| n.min(args.count));
    let bar = progress::bar(count, "evaluating");
    let result = radar_ism::scoring::evaluate(
        &methods,
        source.as_ref(),
        count,
        args.png.as_deref(),
        &|| bar.inc(1),
    )?;
    bar.finish();
    if let Some(dir) = &args.png {
        draw_calibration(dir, &result)?;
    }
    report_tables(args, count, source.has_truth(), &result)?;
    let differences = report_leads(args, &methods, &result)?;
    if let Some(path) = &args.json {
        let json = serde_json::json!({
            "split": args.split, "seed": args.seed, "count": args.count,
            "observed": result.observed, "truth": result.truth, "occluded": result.occluded,
            "occluded_calibration": result.occluded_calibration,
            "leads_over_best_classical": differences,
            "note": "IoU counts accumulated over the whole split",
        });
        if let Some(dir) = path.parent() {
            radar_ism::files::create_folder(dir)?;
        }
        write_atomic(path, serde_json::to_string_pretty(&json).expect("json").as_bytes())?;
    }
    Ok(())
}

/// The methods `--methods` names (by default every detector and every model of the index).
fn methods(args: &Args, detectors: &[Detector]) -> Result<Vec<Method>> {
    let models = radar_ism::zoo::Zoo::load(&args.index.index).ok();
    let wanted: Vec<String> = match &args.methods {
        Some(m) => m.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect(),
        None => {
            let mut v: Vec<String> = detectors.iter().map(|d| d.id().to_string()).collect();
            if let Some(z) = &models {
                v.extend(z.method_ids());
            }
            v
        }
    };
    let mut methods: Vec<Method> = Vec::new();
    for id in &wanted {
        if let Some(d) = detectors.iter().find(|d| d.id() == id) {
            methods.push(Method::Detector(*d));
        } else if id == "deep-ism" || id.starts_with("deep-ism:") {
            let z = models.as_ref().ok_or_else(|| {
                Error::data(format!(
                    "method {id} needs shipped models: {} is missing or unreadable",
                    args.index.index.display()
                ))
            })?;
            methods.push(Method::Deep(Box::new(z.model(id)?)));
        } else if Detector::IDS.contains(&id.as_str()) {
            return Err(Error::data(format!(
                "{}: holds no parameters for {id} (run `radar-ism-lab tune-baselines`, or leave {id} out of --methods)",
                args.baselines.display()
            )));
        } else {
            return Err(Error::param(
                "methods",
                format!("ids among {}, deep-ism, deep-ism:NAME", Detector::IDS.join(", ")),
                id,
            ));
        }
    }
    Ok(methods)
}

/// The classical detectors tuned on every frame of labelled folders.
fn tune_on_folders(dirs: &[PathBuf]) -> Result<Vec<Detector>> {
    let folders = radar_ism::datasets::Folders::open(dirs)?;
    let (polar, cartesian) = folders.grids();
    let n = folders.count().unwrap_or(0);
    radar_ism::note!("reading {n} frames to tune the detectors on");
    let frames = (0..n).into_par_iter().map(|i| folders.frame(i)).collect::<Result<Vec<_>>>()?;
    let sampler = PolarToCartesian::new(polar, cartesian);
    let total: usize = radar_ism::baselines::grid().iter().map(|g| g.1.len()).sum();
    let bar = progress::bar(total, "tuning");
    let tuned =
        radar_ism::baselines::tune(&frames, &sampler, radar_ism::cfar::DEFAULT_SPAN_DB, &|| {
            bar.inc(1)
        })?;
    bar.finish();
    for t in &tuned {
        radar_ism::note!(
            "{}: tuned mean IoU {:.3} with {}",
            t.id,
            t.observed.iou_mean(),
            serde_json::to_string(&t.detector).expect("json")
        );
    }
    Ok(tuned.into_iter().map(|t| t.detector).collect())
}

/// Each deep model's charts: the reliability diagram on observed cells and, where the truth
/// is known, p against it in occluded cells by deciles of gamma.
fn draw_calibration(dir: &Path, result: &Evaluation) -> Result<()> {
    for (id, calibration) in &result.observed_calibration {
        let chart = plots::reliability_diagram(calibration, &format!("{id}, observed cells"))?;
        write_atomic(
            &dir.join(format!("{}_reliability.png", id.replace(':', "_"))),
            &chart.png()?,
        )?;
    }
    for r in &result.occluded_calibration {
        let id = &r.method;
        let title = format!("{id}: p against the truth in occluded cells");
        let chart = plots::occluded_calibration(&r.bins, &title)?;
        let name = format!("{}_occluded_calibration.png", id.replace(':', "_"));
        write_atomic(&dir.join(name), &chart.png()?)?;
    }
    Ok(())
}

/// Table I against the labels (and the truth, where known) and the deep models' calibration.
fn report_tables(args: &Args, count: usize, has_truth: bool, result: &Evaluation) -> Result<()> {
    let table = |rows: &[Row]| radar_ism::eval::markdown(rows);
    if args.data.is_empty() {
        report!(
            "Split {} (seed {}), {count} frames. IoU counts are accumulated over the whole split, not averaged per frame.\n",
            args.split,
            args.seed
        );
    } else {
        let names: Vec<String> = args.data.iter().map(|d| d.display().to_string()).collect();
        report!(
            "Labelled folders {}, {count} frames. IoU counts are accumulated over all frames, not averaged per frame.\n",
            names.join(", ")
        );
    }
    report!(
        "Against the lidar labels, observed cells (the paper's Table I):\n\n{}",
        table(&result.observed)
    );
    if has_truth {
        report!(
            "Against the true occupancy, every cell within radar range:\n\n{}",
            table(&result.truth)
        );
        report!(
            "Against the true occupancy, occluded cells only (o = 0 or 2):\n\n{}",
            table(&result.occluded)
        );
    }
    for r in result.observed.iter().filter(|r| r.auroc_occlusion.is_some()) {
        report!(
            "{}: AUROC of gamma for occluded vs observed cells {:.3}, ECE of p on observed cells {:.3}",
            r.method,
            r.auroc_occlusion.unwrap_or(0.0),
            r.ece.unwrap_or(0.0)
        );
    }
    for r in &result.occluded_calibration {
        report!(
            "\n{}: p against the truth in occluded cells ({} cells, {:.3} truly occupied), by deciles of gamma; ECE against the truth {:.3}; mean |p - 0.5| {:.3} in the more uncertain half of them, {:.3} on observed cells:\n",
            r.method,
            r.cells,
            r.truth_occupied,
            r.ece_truth,
            r.uncertain_half_mean_gap,
            r.observed_mean_gap
        );
        let header = ["gamma", "cells", "mean p", "truly occupied", "mean abs(p - 0.5)"];
        let mut bins = Table::new(&header);
        for b in &r.bins {
            bins.push([
                format!("{:.3} - {:.3}", b.gamma_lo, b.gamma_hi),
                b.cells.to_string(),
                format!("{:.3}", b.mean_p),
                format!("{:.3}", b.truth_occupied),
                format!("{:.3}", b.mean_gap),
            ]);
        }
        report::text(&bins.to_string())?;
        report!(
            "\n{}: unobserved cells (o = 0) with p in (0.5, 0.51]: {:.3}",
            r.method,
            r.unobserved_just_above_half
        );
    }
    Ok(())
}

/// Each deep model against the best classical detector (by occupied IoU), with intervals: are
/// the leads more than the drives' luck? Printed, and returned for the JSON.
fn report_leads(
    args: &Args,
    methods: &[Method],
    result: &Evaluation,
) -> Result<Vec<serde_json::Value>> {
    let best_classical = methods
        .iter()
        .enumerate()
        .filter(|(_, m)| matches!(m, Method::Detector(_)))
        .max_by(|a, b| result.observed[a.0].occupied.total_cmp(&result.observed[b.0].occupied));
    let mut differences = Vec::new();
    let Some((bi, _)) = best_classical else { return Ok(differences) };
    let drives = {
        let mut d = result.drives.clone();
        d.sort_unstable();
        d.dedup();
        d.len()
    };
    let how = if drives < 2 {
        "without an interval: the frames come from one drive, which a bootstrap over drives can only redraw as itself".to_string()
    } else {
        format!(
            "with 95 % intervals of a paired bootstrap over the {drives} drives ({RESAMPLES} resamples drawing whole drives with replacement: a drive's frames see the same streets)"
        )
    };
    let mut table = Table::new(&["", "occupied", "free", "mean"]);
    for (mi, m) in methods.iter().enumerate() {
        if !matches!(m, Method::Deep(_)) {
            continue;
        }
        let [occ, free, mean] = radar_ism::eval::paired_bootstrap(
            &result.per_frame_observed[mi],
            &result.per_frame_observed[bi],
            &result.drives,
            RESAMPLES,
            args.seed,
        )?;
        // One drive resamples to itself: no interval, not a zero-width one.
        let cell = |i: Interval| {
            if drives < 2 {
                format!("{:+.3} (one drive: no interval)", i.point)
            } else {
                report::signed_with_interval(i.point, [i.lo, i.hi])
            }
        };
        let pair = format!("{} - {}", result.observed[mi].method, result.observed[bi].method);
        table.push([pair, cell(occ), cell(free), cell(mean)]);
        differences.push(serde_json::json!({
            "method": result.observed[mi].method,
            "against": result.observed[bi].method,
            "occupied": occ, "free": free, "mean": mean,
            "drives": drives, "resamples": RESAMPLES,
        }));
    }
    if !differences.is_empty() {
        report::text(&format!(
            "\nLeads on observed cells over the best classical detector by occupied IoU ({}), {how}:\n\n{table}",
            result.observed[bi].method
        ))?;
    }
    Ok(differences)
}
