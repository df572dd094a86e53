//! `radar-ism-lab plot-training`: training runs (the metrics.csv files `train` writes) as
//! curves: loss and validation occupied IoU against frames seen or seconds, one per file.

use radar_ism::figures::Picture;
use radar_ism::{Error, Result};
use radar_ism_cli::plots::{self, Curve};
use std::path::{Path, PathBuf};

/// Which runs, against what.
#[derive(clap::Args)]
pub struct Args {
    /// metrics.csv files (each curve is named after its file).
    #[arg(required = true)]
    metrics: Vec<PathBuf>,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Only points at or after this many frames seen (e.g. to look at a fine-tune).
    #[arg(long, default_value_t = 0.0)]
    from_frames: f64,
    /// The horizontal axis: frames seen, or seconds of training (to compare trainers at
    /// equal wall time).
    #[arg(long, value_enum, default_value_t = PlotAxis::Frames)]
    against: PlotAxis,
}

/// What `plot-training` draws its curves against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum PlotAxis {
    /// Frames seen (`frames_seen`).
    Frames,
    /// Seconds of training, across resumes (`elapsed_s`).
    Seconds,
}

/// Columns `names` of a metrics CSV written by `train` (which writes `NaN` where a row has no
/// validation); a missing column or field is an error naming the file and row.
fn read_metrics(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>> {
    let text = String::from_utf8(radar_ism::error::read_file(path)?)
        .map_err(|e| Error::data(format!("{}: not UTF-8 text ({e})", path.display())))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').map(str::trim).collect();
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            header.iter().position(|h| h == n).ok_or_else(|| {
                Error::data(format!(
                    "{}: no column {n} (header: {})",
                    path.display(),
                    header.join(",")
                ))
            })
        })
        .collect::<Result<_>>()?;
    let mut cols = vec![Vec::new(); names.len()];
    for (row, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = line.split(',').collect();
        for (k, &i) in idx.iter().enumerate() {
            let v = fields.get(i).ok_or_else(|| {
                Error::data(format!(
                    "{}: row {} has {} fields, expected at least {}",
                    path.display(),
                    row + 2,
                    fields.len(),
                    i + 1
                ))
            })?;
            cols[k].push(v.trim().parse::<f64>().map_err(|e| {
                Error::data(format!("{}: row {}: {v:?}: {e}", path.display(), row + 2))
            })?);
        }
    }
    Ok(cols)
}

/// Runs `plot-training`.
pub fn run(a: &Args) -> Result<()> {
    let mut loss = Vec::new();
    let mut val = Vec::new();
    let (x_column, x_label) = match a.against {
        PlotAxis::Frames => ("frames_seen", "frames seen"),
        PlotAxis::Seconds => ("elapsed_s", "seconds of training"),
    };
    for path in &a.metrics {
        let c = read_metrics(path, &["frames_seen", "loss", "val_occupied_iou", x_column])?;
        // runs/NAME/metrics.csv is named NAME, www/models/NAME.metrics.csv too.
        let stem =
            path.file_stem().and_then(|s| s.to_str()).unwrap_or("run").trim_end_matches(".metrics");
        let name = match (stem, path.parent().and_then(|d| d.file_name()).and_then(|d| d.to_str()))
        {
            ("metrics", Some(dir)) => dir.to_string(),
            _ => stem.to_string(),
        };
        // Batches of 4 make the logged loss noisy: an exponential moving average over ~10 logs.
        let kept: Vec<usize> = (0..c[0].len()).filter(|&i| c[0][i] >= a.from_frames).collect();
        let points: Vec<(f64, f64)> = kept.iter().map(|&i| (c[3][i], c[1][i])).collect();
        loss.push((name.clone(), plots::moving_average(&points, 0.1)));
        val.push((
            name,
            kept.iter()
                .filter(|&&i| c[2][i].is_finite())
                .map(|&i| (c[3][i], c[2][i]))
                .collect::<Vec<_>>(),
        ));
    }
    fn as_curves(v: &[(String, Vec<(f64, f64)>)]) -> Vec<Curve<'_>> {
        v.iter().map(|(n, p)| (n.as_str(), p.clone())).collect()
    }
    let left = plots::training_curves(
        &as_curves(&loss),
        "training loss, eq. (final_loss) (moving average)",
        x_label,
        "loss",
    )?;
    // A run's first rows come before its first validation (`train` writes NaN there).
    let picture = if val.iter().any(|(_, points)| !points.is_empty()) {
        let right =
            plots::training_curves(&as_curves(&val), "validation occupied IoU", x_label, "IoU")?;
        Picture::row(&[left, right])?
    } else {
        radar_ism::note!("no validation yet in these rows: the loss alone");
        left
    };
    radar_ism::files::write_atomic(&a.out, &picture.png()?)?;
    radar_ism::note!("wrote {}", a.out.display());
    Ok(())
}
