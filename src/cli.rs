use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use radar_ism::datasets::FrameSource;
use radar_ism::files::{write_atomic, write_set_atomic};
use radar_ism::geometry::{CartesianMap, PolarScan, PolarToCartesian};
use radar_ism::navtech::NavtechScan;
use radar_ism::sim::{Dataset, SimConfig, Split};
use radar_ism::{Error, Result, figures, probit};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `--range-resolution`: metres per range bin in `(0, MAX_RANGE_RESOLUTION_M]`, refused as a
/// bad argument (exit 2) before any scan is read, not blamed on each scan.
fn range_resolution_m(text: &str) -> std::result::Result<f64, String> {
    let max = radar_ism::navtech::MAX_RANGE_RESOLUTION_M;
    match text.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 && r <= max => Ok(r),
        _ => Err(format!("expected metres per range bin in (0, {max}], got {text:?}")),
    }
}

/// A line of a command's report on standard output. A reader that has gone (`| head -1`) is
/// no error: the report is dropped and the run and its files go on (`println!` panicked); any
/// other failure to write (a full disk) is an error of the environment, exit 74.
macro_rules! report {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        match writeln!(std::io::stdout().lock(), $($arg)*) {
            Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                return Err(Error::io("standard output", e));
            }
            _ => {}
        }
    }};
}

/// Deep inverse sensor model for scanning radar (Weston et al., ICRA 2019).
#[derive(Parser)]
#[command(name = "radar-ism", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Occupancy probability of a latent logit N(mu, gamma^2): analytic, Monte-Carlo, quadrature.
    Probit {
        /// Mean logit.
        #[arg(long, allow_hyphen_values = true)]
        mu: f64,
        /// Standard deviation of the logit (>= 0).
        #[arg(long, allow_hyphen_values = true)]
        gamma: f64,
        /// Monte-Carlo samples.
        #[arg(long, default_value_t = 1_000_000)]
        samples: usize,
        /// Seed of the Monte-Carlo draws.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Simulate frames of a split and write them (Navtech PNG + .npy scans, label PNGs, manifest).
    Simulate {
        #[command(flatten)]
        data: DataArgs,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Also write pictures like the paper's Fig. 2 and 3.
        #[arg(long)]
        png: bool,
        /// Write the drives in a dataset's own layout instead (oxford, boreas, radiate: radar
        /// scans, lidar point clouds, times, poses, calibration), one folder per drive, for
        /// `radar-ism label`.
        #[arg(long)]
        export: Option<radar_ism::datasets::DatasetKind>,
    },
    /// Make the paper's labels from a drive's lidar (Oxford Radar RobotCar, Boreas or RADIATE
    /// layout) and write scans and labels in the layout `simulate` writes.
    Label {
        /// The dataset's layout: oxford, boreas or radiate.
        #[arg(long)]
        dataset: radar_ism::datasets::DatasetKind,
        /// A drive's folder (or a folder of drive folders, each labelled into its own).
        src: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Sweeps of each lidar merged per radar scan (the nearest in time).
        #[arg(long, default_value_t = 1)]
        sweeps: usize,
        /// Height band: metres below the lidars (the paper: 0.7).
        #[arg(long, default_value_t = 0.7)]
        band_below: f64,
        /// Height band: metres above the lidars (the paper: 1.0).
        #[arg(long, default_value_t = 1.0)]
        band_above: f64,
        /// Which returns are obstacles: paper (the band above) or map (every return at least
        /// --obstacle-min-height above the local ground, up to the band's top: kerbs and
        /// parked cars occupied, for maps; `src/labels.rs`).
        #[arg(long, default_value = "paper")]
        rule: radar_ism::labels::RuleKind,
        /// The map rule's least obstacle height above the ground (m).
        #[arg(long, default_value_t = 0.25)]
        obstacle_min_height: f64,
        /// Label only shard K of N (scans split by a hash of their file name; `radar-ism
        /// merge OUT` joins the shards' manifests). `env` takes K from JOB_COMPLETION_INDEX or
        /// SLURM_ARRAY_TASK_ID (0-based) and N from --shards.
        #[arg(long, default_value = "1/1")]
        shard: String,
        /// N for `--shard env`.
        #[arg(long, default_value_t = 1)]
        shards: u32,
        /// RADIATE: the SDK's calibration file (config/default-calib.yaml) to place the lidar
        /// by; without it the lidar is taken at the radar, as the SDK does.
        #[arg(long)]
        calib: Option<PathBuf>,
    },
    /// Join the per-shard manifests (manifest.shard-K-of-N.json) of a sharded `label` run, or
    /// summaries (summary.shard-K-of-N.json) of a sharded `infer` run, in DIR (and in each drive
    /// folder under it) into manifest.json / summary.json, as a single run writes them.
    Merge {
        /// The output folder of the sharded runs.
        dir: PathBuf,
    },
    /// Grid-search each detector's parameters on the training split (max mean IoU) and write them.
    TuneBaselines {
        /// Training frames to tune on.
        #[arg(long, default_value_t = 48)]
        count: usize,
        /// Data-set seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Where to write the chosen parameters.
        #[arg(long, default_value = "results/tuned-baselines.json")]
        out: PathBuf,
    },
    /// Score detectors (and deep models) with the paper's IoU protocol and print Table I.
    Eval {
        #[command(flatten)]
        data: EvalArgs,
    },
    /// Compare real Navtech scans with simulated ones imitating the same sensor, statistic by
    /// statistic (table, JSON and pictures in OUT).
    Realism {
        /// Real Navtech polar PNGs: a folder (its STEM.png files), a .txt list of them or one scan.
        #[arg(long, default_value_os_t = radar_ism::zoo::shipped("www/samples/oxford-radar-robotcar"))]
        real: PathBuf,
        /// Simulated scans to compare (one per drive of the training split).
        #[arg(long, default_value_t = 40)]
        sim_count: usize,
        /// Simulator configuration (JSON; missing fields take defaults).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "results/realism")]
        out: PathBuf,
        /// Metres per range bin of the real scans (default: guessed from the bin count).
        #[arg(long, value_parser = range_resolution_m)]
        range_resolution: Option<f64>,
    },
    /// Label-free checks of a model on real Navtech scans (strict CFAR detections held, line of
    /// sight free, silence not occupied), with a picture of every scan, into OUT.
    RealEval {
        /// Real Navtech polar PNGs: a folder (its STEM.png files), a .txt list of them or one scan.
        #[arg(long, default_value_os_t = radar_ism::zoo::shipped("www/samples/oxford-radar-robotcar"))]
        real: PathBuf,
        /// Models to check: deep-ism or deep-ism:NAME, comma-separated.
        #[arg(long, default_value = "deep-ism")]
        models: String,
        /// Shipped models index [default: $RADAR_ISM_MODELS, else www/models/index.json in the
        /// working directory, else in the source tree this binary was built from].
        #[arg(long, default_value_os_t = radar_ism::zoo::default_index(), hide_default_value = true)]
        index: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "results/real")]
        out: PathBuf,
        /// Metres per range bin of the real scans (default: guessed from the bin count).
        #[arg(long, value_parser = range_resolution_m)]
        range_resolution: Option<f64>,
        /// Also check this many simulated test frames of the Oxford sensor, where the truth
        /// and the lidar labels are known and can be put through the same checks: what a model
        /// that knew the world would score (0: none).
        #[arg(long, default_value_t = 24)]
        sim_count: usize,
    },
    /// How the deep ISM holds up when simulated frames are given nuisances real scans show (a
    /// range tail behind returns, weak clutter, a wider beam): Table I's IoUs and the labelled
    /// occupied cells it still calls occupied, per nuisance and model, into OUT
    Robustness {
        /// train, validation, test or ood.
        #[arg(long, default_value = "validation")]
        split: Split,
        /// Data-set seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Frames scored (every tenth frame of the split: four per drive).
        #[arg(long, default_value_t = 48)]
        count: usize,
        /// Models to score: deep-ism or deep-ism:NAME, comma-separated.
        #[arg(long, default_value = "deep-ism")]
        models: String,
        /// Shipped models index [default: $RADAR_ISM_MODELS, else www/models/index.json in the
        /// working directory, else in the source tree this binary was built from].
        #[arg(long, default_value_os_t = radar_ism::zoo::default_index(), hide_default_value = true)]
        index: PathBuf,
        /// Output folder (robustness.md and robustness.json).
        #[arg(long, default_value = "results/robustness")]
        out: PathBuf,
    },
    /// The plan of a simulated drive's town from above (objects, kerbs and islands, the route) as a PNG.
    Town {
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
    },
    /// The Cartesian picture of a Navtech polar PNG (Oxford SDK convention), 8-bit greyscale.
    Cart {
        /// The scan (Navtech polar PNG).
        scan: PathBuf,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        /// Metres per Cartesian pixel.
        #[arg(long, default_value_t = 0.25)]
        resolution: f64,
        /// Image width in pixels.
        #[arg(long, default_value_t = 501)]
        width: usize,
        /// Metres per range bin (default: guessed from the bin count).
        #[arg(long, value_parser = range_resolution_m)]
        range_resolution: Option<f64>,
    },
    /// Run the shipped deep ISM on a Navtech polar PNG: occupancy and uncertainty as PNG and .npy.
    Infer {
        /// Navtech polar PNGs: files, folders (their `STEM.png` files) or lists (`.txt`, one
        /// path a line).
        #[arg(required = true)]
        scans: Vec<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Model: deep-ism or deep-ism:NAME.
        #[arg(long, default_value = "deep-ism")]
        model: String,
        /// Shipped models index [default: $RADAR_ISM_MODELS, else www/models/index.json in the
        /// working directory, else in the source tree this binary was built from].
        #[arg(long = "index", alias = "models", value_name = "INDEX", default_value_os_t = radar_ism::zoo::default_index(), hide_default_value = true)]
        models: PathBuf,
        /// Metres per range bin (default: guessed from the bin count).
        #[arg(long, value_parser = range_resolution_m)]
        range_resolution: Option<f64>,
        /// Only shard K of N of the scans (split by a hash of their file name; `radar-ism merge
        /// OUT` joins the shards' summaries); `env` reads K from JOB_COMPLETION_INDEX or
        /// SLURM_ARRAY_TASK_ID (0-based) and N from --shards.
        #[arg(long, default_value = "1/1")]
        shard: String,
        /// N for `--shard env`.
        #[arg(long, default_value_t = 1)]
        shards: u32,
    },
    /// Fuse a folder of Navtech scans into one occupancy grid map with their poses, written as
    /// ROS users load it: map.pgm + map.yaml (map_server), map.json (nav_msgs/OccupancyGrid)
    /// and map.png, into OUT.
    Map {
        /// Folder of Navtech polar PNGs.
        scans: PathBuf,
        /// Poses: the manifest.json `simulate` writes, or a relative odometry CSV in the Oxford
        /// Radar RobotCar layout (radar_odometry.csv).
        #[arg(long)]
        poses: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Shipped models index.
        #[arg(long = "index", alias = "models", value_name = "INDEX", default_value_os_t = radar_ism::zoo::default_index(), hide_default_value = true)]
        models: PathBuf,
        /// The model: deep-ism or deep-ism:NAME [default: the index's model for maps, `maps`
        /// in index.json, else deep-ism], or cfar-beam (the classical map: Table I's 1D
        /// CA-CFAR through the beam model map-eval tuned, www/models/beam-model.json).
        #[arg(long)]
        model: Option<String>,
        /// Map cell size (m).
        #[arg(long, default_value_t = 0.3)]
        cell: f64,
        /// Drop cells whose gamma exceeds this (the Fig. 5(d) "unknown") [default: the model's
        /// `map_fusion` in index.json, else none].
        #[arg(long)]
        gamma_max: Option<f32>,
        /// Hits win above this p: a map cell one of whose four ISM cells says more takes the
        /// most occupied of them, not their blend [default: the model's `map_fusion`, else
        /// none].
        #[arg(long)]
        hit_p: Option<f32>,
        /// No free evidence within this many metres of a hit (needs a hit p) [default: the
        /// model's `map_fusion`, else 0].
        #[arg(long)]
        free_margin: Option<f64>,
        /// Fuse p as is: no gamma cut, hits win or margin but those the flags ask for (the
        /// model's `map_fusion` is not applied).
        #[arg(long)]
        plain: bool,
        /// Metres per range bin of the scans (default: guessed from the bin count).
        #[arg(long, value_parser = range_resolution_m)]
        range_resolution: Option<f64>,
    },
    /// Fuse whole simulated drives into maps (deep ISM, CFAR beam ISM, lidar labels) with the
    /// binary Bayes filter and score them against the town's true occupancy (table, JSON and
    /// pictures in OUT).
    MapEval {
        #[command(flatten)]
        args: MapEvalArgs,
    },
    /// Print a model's structure as JSON (levels, channels, kernels, paddings, skips, FLOPs):
    /// what `scripts/onnx_twin.py` builds its twin from.
    Plan {
        /// A variant (fast, large, tiny) or a model config JSON (e.g. www/models/fast.json).
        #[arg(default_value = "fast")]
        config: String,
    },
    /// Plot training runs (metrics.csv files written by `train`): loss and validation occupied
    /// IoU against frames seen, one curve per file.
    PlotTraining {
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
    },
    /// Train the deep ISM on frames generated on the fly (resumes from OUT/checkpoint).
    Train {
        /// Model variant: fast, large or tiny (a toy for tests).
        #[arg(long, default_value = "fast")]
        variant: String,
        /// Output folder (weights, config, metrics.csv, checkpoint/).
        #[arg(long)]
        out: PathBuf,
        /// Training budget in minutes of wall time (across resumes).
        #[arg(long, default_value_t = 60.0)]
        minutes: f64,
        /// Frames per step.
        #[arg(long, default_value_t = 4)]
        batch: usize,
        /// Likelihood importance omega.
        #[arg(long, default_value_t = 1.0)]
        omega: f64,
        /// Occupied-class weight alpha.
        #[arg(long, default_value_t = 0.5)]
        alpha: f64,
        /// Reparameterised samples L.
        #[arg(long, default_value_t = 25)]
        samples: usize,
        /// Learning rate.
        #[arg(long, default_value_t = 1e-3)]
        lr: f64,
        /// Frames per epoch.
        #[arg(long, default_value_t = 400)]
        epoch_frames: usize,
        /// CPU backend: flex or ndarray.
        #[arg(long, default_value = "flex")]
        backend: String,
        /// Training stream seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Start from these weights (of the same variant) instead of a fresh initialisation
        /// (ignored when OUT/checkpoint exists, which resumes instead).
        #[arg(long)]
        init: Option<PathBuf>,
        /// Labelled folders to train on (`simulate` or `label` output; repeat for several).
        #[arg(long)]
        data: Vec<PathBuf>,
        /// Fraction of the training frames drawn from `--data` (the rest simulated).
        #[arg(long, default_value_t = 1.0)]
        data_fraction: f64,
        /// Give each training example nuisances real scans show (a range tail behind returns,
        /// weak clutter, a wider beam), the labels unchanged.
        #[arg(long)]
        augment: bool,
        /// How gradients are computed: cpu (written out for the CPU, the default) or
        /// autodiff (burn's, over the tensor path).
        #[arg(long, default_value = "cpu")]
        trainer: radar_ism::train::Trainer,
        /// The simulated frames' labels: paper (Table I's rule) or map (every obstacle above the
        /// ground occupied: a model for maps; `label --rule`).
        #[arg(long, default_value = "paper")]
        label_rule: radar_ism::labels::RuleKind,
        /// Simulated validation frames scored after each epoch (more: a steadier choice of the
        /// best weights, a longer validation).
        #[arg(long, default_value_t = 24)]
        validation_frames: usize,
    },
}

/// What `eval` scores.
#[derive(clap::Args, Clone)]
struct EvalArgs {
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
    /// Shipped models index [default: $RADAR_ISM_MODELS, else www/models/index.json in the
    /// working directory, else in the source tree this binary was built from].
    #[arg(long = "index", alias = "models", value_name = "INDEX", default_value_os_t = radar_ism::zoo::default_index(), hide_default_value = true)]
    models: PathBuf,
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

/// Which frames.
#[derive(clap::Args, Clone)]
struct DataArgs {
    /// train, validation, test or ood (towns of the style training never sees).
    #[arg(long, default_value = "test")]
    split: Split,
    /// Number of frames.
    #[arg(long, default_value_t = 100)]
    count: usize,
    /// Data-set seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Simulator configuration (JSON; missing fields take defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Use the native-resolution Navtech profile (400 x 3768 bins of 0.0438 m).
    #[arg(long)]
    navtech: bool,
    /// The labels' rule: paper (Table I's) or map (every obstacle above the ground; see
    /// `label --rule`). Overrides the configuration's `lidar.label_rule`.
    #[arg(long)]
    label_rule: Option<radar_ism::labels::RuleKind>,
}

impl DataArgs {
    fn dataset(&self) -> Result<Dataset> {
        let mut config: SimConfig = match &self.config {
            Some(p) => serde_json::from_slice(&radar_ism::error::read_file(p)?)
                .map_err(|e| Error::data(format!("{}: {e}", p.display())))?,
            None if self.navtech => SimConfig::navtech(),
            None => SimConfig::default(),
        };
        if let Some(rule) = self.label_rule {
            config.lidar.label_rule = rule;
        }
        if self.count == 0 || self.count > 10_000_000 {
            return Err(Error::param("count", "an integer in [1, 1e7]", self.count));
        }
        Dataset::new(config, self.split, self.seed)
    }
}

fn progress(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} {per_sec} eta {eta}")
            .expect("template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

fn simulate(data: &DataArgs, out: &Path, png: bool) -> Result<()> {
    let ds = data.dataset()?;
    radar_ism::files::create_folder(out)?;
    let cfg = ds.config.clone();
    let sampler = PolarToCartesian::new(cfg.polar, cfg.cartesian);
    let bar = progress(data.count, "simulating");
    let entries: Vec<serde_json::Value> = (0..data.count)
        .into_par_iter()
        .map(|i| -> Result<serde_json::Value> {
            let f = ds.frame(i)?;
            let stem = format!("{i:06}");
            let start_us = 1_600_000_000_000_000i64
                + (f.timestamp_s * 1e6) as i64
                + ds.drive_seed(i / cfg.frames_per_drive) as i64 % 1_000_000_000;
            let mut entry = radar_ism::datasets::folder::write_frame(
                out,
                &radar_ism::datasets::folder::FrameFiles {
                    stem: &stem,
                    scan: &f.scan,
                    scan_time_us: (start_us, (1e6 / cfg.frame_rate_hz) as i64),
                    labels: &f.labels,
                    observability: &f.observability,
                    truth: Some(&f.truth),
                    pose: Some(f.pose),
                    timestamp_s: f.timestamp_s,
                },
            )?;
            // The scan as its sensor wrote it (native bins, like a real data set's file).
            let native = f.native.as_ref().map(|n| NavtechScan {
                timestamps_us: n
                    .timestamps_us
                    .iter()
                    .map(|t| t + start_us - (f.timestamp_s * 1e6) as i64)
                    .collect(),
                ..n.clone()
            });
            if let Some(n) = &native {
                write_atomic(&out.join(format!("{stem}.native.png")), &n.encode_png()?)?;
            }
            if png {
                let fig = figures::Picture::row(&[
                    figures::radar_with_lidar(&sampler, &f.scan, &f.lidar_points)?,
                    figures::label_map(&f.labels, &f.observability)?.mask_outside(&sampler.inside),
                    figures::binary_map(&f.truth)?.mask_outside(&sampler.inside),
                ])?;
                write_atomic(&out.join(format!("{stem}.fig2.png")), &fig.png()?)?;
                let fig3 = figures::cartesian_radar(&sampler, &f.scan)?;
                write_atomic(&out.join(format!("{stem}.fig3.png")), &fig3.png()?)?;
            }
            bar.inc(1);
            entry["index"] = i.into();
            entry["native_png"] = native.as_ref().map(|_| format!("{stem}.native.png")).into();
            entry["native_range_resolution_m"] =
                native.as_ref().map(|n| n.range_resolution_m).into();
            entry["native_range_bins"] = native.as_ref().map(|n| n.bins).into();
            entry["drive_seed"] = ds.drive_seed(i / cfg.frames_per_drive).to_string().into();
            Ok(entry)
        })
        .collect::<Result<_>>()?;
    bar.finish();
    let mut header = serde_json::Map::new();
    header.insert("split".into(), serde_json::to_value(ds.split).expect("json"));
    header.insert("seed".into(), ds.seed.into());
    header.insert("config".into(), serde_json::to_value(&cfg).expect("json"));
    radar_ism::datasets::folder::write_manifest(out, header, &cfg.polar, &cfg.cartesian, entries)?;
    radar_ism::note!("wrote {} frames to {}", data.count, out.display());
    Ok(())
}

fn export(data: &DataArgs, kind: radar_ism::datasets::DatasetKind, out: &Path) -> Result<()> {
    use radar_ism::datasets::export;
    let base = data.dataset()?;
    let ds = Dataset::new(export::config_for(kind, &base.config), base.split, base.seed)?;
    let bar = progress(data.count, "exporting");
    let written = export::export(kind, &ds, 0..data.count, out, &|| bar.inc(1))?;
    bar.finish();
    radar_ism::note!("wrote {} frames in the {kind} layout under {}", written.len(), out.display());
    Ok(())
}

fn label(
    kind: radar_ism::datasets::DatasetKind,
    src: &Path,
    out: &Path,
    sweeps: usize,
    rule: radar_ism::labels::LabelRule,
    shard: radar_ism::shards::Shard,
    calib: Option<&Path>,
) -> Result<()> {
    use radar_ism::datasets::{Drive, LabelOptions, label_drive};
    if !(1..=16).contains(&sweeps) {
        return Err(Error::param("sweeps", "an integer in [1, 16]", sweeps));
    }
    rule.validate()?;
    let cfg = SimConfig::default();
    let mut options = LabelOptions::paper(rule.radar_range_m);
    options.sweeps = sweeps;
    options.rule = rule;
    // One drive, or a folder of drives (each into its own folder under `out`).
    let open = |dir: &Path| Drive::open_with(kind, dir, calib);
    let drives: Vec<(PathBuf, PathBuf)> = match open(src) {
        Ok(_) => vec![(src.to_path_buf(), out.to_path_buf())],
        Err(first) => {
            let mut subs: Vec<PathBuf> = std::fs::read_dir(src)
                .map_err(|e| Error::io(src.display(), e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_dir())
                .collect();
            subs.sort();
            // A folder holding the layout's radar folder is a drive: one that does not open is
            // an error, not skipped (a drive missing from the labels would go unnoticed).
            let radar_folder = match kind {
                radar_ism::datasets::DatasetKind::Radiate => "Navtech_Polar",
                _ => "radar",
            };
            let mut found = Vec::new();
            let mut broken = Vec::new();
            for p in subs {
                match open(&p) {
                    Ok(_) => {
                        let name = p.file_name().expect("a folder has a name").to_owned();
                        let target = out.join(name);
                        found.push((p, target));
                    }
                    Err(e) if p.join(radar_folder).is_dir() => {
                        broken.push(format!("{}: {e}", p.display()))
                    }
                    Err(_) => {}
                }
            }
            if !broken.is_empty() {
                return Err(Error::data(format!(
                    "{} of the drives in {} cannot be read (label the others by naming each, or fix these):\n  {}",
                    broken.len(),
                    src.display(),
                    broken.join("\n  ")
                )));
            }
            if found.is_empty() {
                return Err(first);
            }
            found
        }
    };
    for (dir, dest) in drives {
        let drive = open(&dir)?;
        // What the labels will be made of, said before the work: a missing lidar folder or
        // missing poses change the labels without failing.
        let lidars: Vec<&str> = drive.lidars.iter().map(|l| l.name.as_str()).collect();
        radar_ism::note!(
            "{}: {} radar scans, lidars: {}; {}",
            dir.display(),
            drive.radar.len(),
            if lidars.is_empty() { "none".to_string() } else { lidars.join(", ") },
            if drive.radar_poses.is_some() {
                "sweeps motion-compensated with the drive's poses"
            } else {
                "no poses: sweeps taken as they are (no motion compensation)"
            }
        );
        let bar = progress(drive.radar.len(), "labelling");
        let run = label_drive(&drive, &dest, &cfg.polar, &cfg.cartesian, &options, shard, &|| {
            bar.inc(1)
        })?;
        bar.finish();
        radar_ism::note!(
            "shard {shard}: labelled {} scans of {} into {} ({} already done)",
            run.labelled,
            dir.display(),
            dest.display(),
            run.skipped
        );
    }
    Ok(())
}

/// Whether `dir` holds a file whose name starts with `prefix`.
fn has_files(dir: &Path, prefix: &str) -> bool {
    std::fs::read_dir(dir)
        .map(|r| {
            r.filter_map(|e| e.ok()).any(|e| e.file_name().to_string_lossy().starts_with(prefix))
        })
        .unwrap_or(false)
}

fn merge(dir: &Path) -> Result<()> {
    // The folder itself, or each drive folder under it (a folder of drives labelled at once).
    let has_shards = |d: &Path| has_files(d, "manifest.shard-") || has_files(d, "summary.shard-");
    let mut dirs = vec![];
    if has_shards(dir) {
        dirs.push(dir.to_path_buf());
    } else {
        let mut subs: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| Error::io(dir.display(), e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir() && has_shards(p))
            .collect();
        subs.sort();
        dirs = subs;
    }
    if dirs.is_empty() {
        return Err(Error::data(format!(
            "{}: no manifest.shard-K-of-N.json or summary.shard-K-of-N.json here or in its folders",
            dir.display()
        )));
    }
    for d in dirs {
        // A `label` run's manifests, an `infer` run's summaries, or both.
        if has_files(&d, "manifest.shard-") {
            let merged = radar_ism::shards::merge(&d, "manifest.json", "frames", "scan_png")?;
            radar_ism::note!("wrote {}", merged.display());
        }
        if has_files(&d, "summary.shard-") {
            let merged = radar_ism::shards::merge(&d, "summary.json", "scans", "scan")?;
            radar_ism::note!("wrote {}", merged.display());
        }
    }
    Ok(())
}

/// The classical detectors tuned on every frame of labelled folders.
fn tune_on_folders(dirs: &[PathBuf]) -> Result<Vec<radar_ism::cfar::Detector>> {
    let folders = radar_ism::datasets::Folders::open(dirs)?;
    let (polar, cartesian) = folders.grids();
    let n = folders.count().unwrap_or(0);
    radar_ism::note!("reading {n} frames to tune the detectors on");
    let frames = (0..n).into_par_iter().map(|i| folders.frame(i)).collect::<Result<Vec<_>>>()?;
    let sampler = PolarToCartesian::new(polar, cartesian);
    let total: usize = radar_ism::baselines::grid().iter().map(|g| g.1.len()).sum();
    let bar = progress(total, "tuning");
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

/// Prints `line` above the progress bar, or plainly where the bar is hidden (not a terminal).
fn say(bar: &ProgressBar, line: String) {
    if bar.is_hidden() { radar_ism::note!("{line}") } else { bar.println(line) }
}

/// The scans named by `inputs` (files, folders of `STEM.png`, `.txt` lists), by file name.
fn scan_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let entries = std::fs::read_dir(input).map_err(|e| Error::io(input.display(), e))?;
            for e in entries {
                let path = e.map_err(|e| Error::io(input.display(), e))?.path();
                let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
                // `STEM.png` only: a labelled folder's labels.png, truth.png... are not scans.
                if name.to_ascii_lowercase().ends_with(".png") && name.matches('.').count() == 1 {
                    out.push(path);
                }
            }
        } else if input.extension().and_then(|e| e.to_str()) == Some("txt") {
            let text = String::from_utf8_lossy(&radar_ism::error::read_file(input)?).into_owned();
            let base = input.parent().unwrap_or(Path::new("."));
            out.extend(
                text.lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty() && !l.starts_with('#'))
                    .map(|l| base.join(l)),
            );
        } else {
            out.push(input.clone());
        }
    }
    out.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
    if let Some(w) = out.windows(2).find(|w| w[0].file_stem() == w[1].file_stem()) {
        return Err(Error::param(
            "scans",
            "scans with distinct file names (their outputs share one folder)",
            format!("{} and {}", w[0].display(), w[1].display()),
        ));
    }
    if out.is_empty() {
        return Err(Error::param("scans", "at least one Navtech PNG", "none found"));
    }
    Ok(out)
}

/// Occupancy and uncertainty of every scan of the shard into `out`, each scan's files written
/// atomically and its summary entry (`STEM.infer.json`) last: a finished scan is skipped.
fn infer(
    inputs: &[PathBuf],
    out: &Path,
    model: &str,
    models: &Path,
    range_resolution: Option<f64>,
    shard: radar_ism::shards::Shard,
) -> Result<()> {
    let zoo = radar_ism::zoo::Zoo::load(models)?;
    let m = zoo.model(model)?;
    let cfg = m.model.config().clone();
    let g = cfg.cartesian;
    let inside = PolarToCartesian::new(cfg.polar, cfg.cartesian).inside;
    let files: Vec<PathBuf> = scan_files(inputs)?
        .into_iter()
        .filter(|f| shard.owns(&f.file_name().unwrap_or_default().to_string_lossy()))
        .collect();
    std::fs::create_dir_all(out).map_err(|e| Error::io(out.display(), e))?;
    let bar = progress(files.len(), "inferring");
    let (mut entries, mut done, mut failed) = (Vec::new(), 0usize, Vec::new());
    for scan in &files {
        let stem = scan.file_stem().and_then(|s| s.to_str()).unwrap_or("scan").to_string();
        let entry_path = out.join(format!("{stem}.infer.json"));
        let names =
            ["p.png", "gamma.png", "p.npy", "gamma.npy"].map(|k| out.join(format!("{stem}.{k}")));
        let result = (|| -> Result<(serde_json::Value, bool)> {
            let bytes = radar_ism::error::read_file(scan)?;
            // A finished scan is skipped only if the same model read the same bytes the same
            // way and its outputs are there as they were written; otherwise it is inferred
            // again (a resumed run with another --model, or a scan replaced under its name,
            // must not keep the old maps).
            let settings = serde_json::json!({
                "model": m.id,
                "range_resolution_m": range_resolution,
                "scan_sha256": radar_ism::model::weights_sha256(&bytes),
            });
            if let Some(entry) = finished_entry(&entry_path, &settings, &names) {
                return Ok((entry, true));
            }
            let s = NavtechScan::decode_png(&bytes, range_resolution)
                .map_err(|e| Error::data(format!("{}: {e}", scan.display())))?;
            let polar = s.to_polar_grid(&cfg.polar)?;
            let maps = radar_ism::zoo::infer_scans(&m, &[&polar])?;
            let map = &maps[0];
            let heat = |v: &[f32], c, hi| -> Result<Vec<u8>> {
                figures::heat_map(&g, v, c, 0.0, hi)?.mask_outside(&inside).png()
            };
            let p_png = heat(map.p(), radar_ism::render::Colormap::Greys, 1.0)?;
            let gamma_png = heat(map.gamma(), radar_ism::render::Colormap::Inferno, 2.0)?;
            let shape = [g.height as u64, g.width as u64];
            let p_npy = radar_ism::files::npy_f32(&shape, map.p())?;
            let gamma_npy = radar_ism::files::npy_f32(&shape, map.gamma())?;
            let cells: Vec<usize> = (0..g.len()).filter(|&c| inside[c]).collect();
            let n = cells.len().max(1) as f64;
            let frac = |f: &dyn Fn(f32) -> bool| {
                cells.iter().filter(|&&c| f(map.p()[c])).count() as f64 / n
            };
            let entry = serde_json::json!({
                "scan": scan.file_name().map(|n| n.to_string_lossy().into_owned()),
                "outputs": stem,
                "output_bytes": [p_png.len(), gamma_png.len(), p_npy.len(), gamma_npy.len()],
                "settings": settings,
                "occupied_fraction": frac(&|p| p > 0.65),
                "free_fraction": frac(&|p| p < 0.196),
                "mean_gamma": cells.iter().map(|&c| map.gamma()[c] as f64).sum::<f64>() / n,
            });
            // One set, the entry last: a scan is done when its entry is there, and a failure
            // leaves none of its files.
            let entry_json = serde_json::to_string_pretty(&entry).expect("json");
            radar_ism::files::write_set_atomic(&[
                (&names[0], &p_png),
                (&names[1], &gamma_png),
                (&names[2], &p_npy),
                (&names[3], &gamma_npy),
                (&entry_path, entry_json.as_bytes()),
            ])?;
            Ok((entry, false))
        })();
        match result {
            Ok((entry, skipped)) => {
                done += skipped as usize;
                entries.push(entry);
            }
            Err(e) => {
                say(&bar, format!("{}: {e}", scan.display()));
                failed.push(e);
            }
        }
        bar.inc(1);
    }
    bar.finish();
    radar_ism::shards::sort_entries(&mut entries, "scan");
    let summary = serde_json::json!({
        "model": m.id,
        "count": entries.len(),
        "scans": entries,
    });
    let name = shard.summary_name("summary.json");
    write_atomic(
        &out.join(&name),
        serde_json::to_string_pretty(&summary).expect("json").as_bytes(),
    )?;
    radar_ism::note!(
        "shard {shard}: {} scans into {} ({done} already done, {} failed); {name}",
        files.len() - failed.len(),
        out.display(),
        failed.len()
    );
    match failed.len() {
        0 => Ok(()),
        // One scan asked for and failed: its own error (and exit status).
        1 if files.len() == 1 => Err(failed.remove(0)),
        n => Err(Error::data(format!("{n} of {} scans failed (named above)", files.len()))),
    }
}

/// The entry `infer` wrote for a scan, if it was written with `settings` and its outputs
/// `names` still have the lengths it recorded (a deleted or truncated map is made again).
fn finished_entry(
    entry_path: &Path,
    settings: &serde_json::Value,
    names: &[PathBuf],
) -> Option<serde_json::Value> {
    let entry: serde_json::Value =
        serde_json::from_slice(&radar_ism::error::read_file(entry_path).ok()?).ok()?;
    let lengths = entry["output_bytes"].as_array()?;
    let intact = lengths.len() == names.len()
        && names.iter().zip(lengths).all(|(name, want)| {
            std::fs::symlink_metadata(name)
                .is_ok_and(|m| m.is_file() && Some(m.len()) == want.as_u64())
        });
    (entry["settings"] == *settings && intact).then_some(entry)
}

fn tune_baselines(count: usize, seed: u64, out: &Path) -> Result<()> {
    // The frames are held together while the grid search runs over them.
    if !(1..=10_000).contains(&count) {
        return Err(Error::param("count", "1 to 10000 training frames", count));
    }
    let ds = Dataset::new(SimConfig::default(), Split::Train, seed)?;
    let sampler = PolarToCartesian::new(ds.config.polar, ds.config.cartesian);
    radar_ism::note!("generating {count} training frames");
    let frames = radar_ism::baselines::frames(&ds, count)?;
    let total: usize = radar_ism::baselines::grid().iter().map(|g| g.1.len()).sum();
    let bar = progress(total, "tuning");
    let span = radar_ism::cfar::DEFAULT_SPAN_DB;
    let tuned = radar_ism::baselines::tune(&frames, &sampler, span, &|| bar.inc(1))?;
    let (mut chosen, mut report) = (Vec::new(), Vec::new());
    for t in &tuned {
        let c = &t.observed;
        let line = format!(
            "{}: best mean IoU {:.3} (occupied {:.3}, free {:.3}) with {}",
            t.id,
            c.iou_mean(),
            c.iou_occupied(),
            c.iou_free(),
            serde_json::to_string(&t.detector).expect("json")
        );
        say(&bar, line);
        chosen.push(t.detector);
        report.push(serde_json::json!({"method": t.id, "train_mean_iou": c.iou_mean(), "train_occupied_iou": c.iou_occupied(), "train_free_iou": c.iou_free(), "candidates": t.candidates}));
    }
    bar.finish();
    if let Some(dir) = out.parent() {
        radar_ism::files::create_folder(dir)?;
    }
    let json = serde_json::json!({
        "command": format!("radar-ism tune-baselines --count {count} --seed {seed}"),
        "split": "train", "seed": seed, "count": count, "span_db": span,
        "detectors": chosen, "search": report,
    });
    write_atomic(out, serde_json::to_string_pretty(&json).expect("json").as_bytes())?;
    radar_ism::note!("wrote {}", out.display());
    Ok(())
}

/// `map --model`'s name of the classical map: CFAR detections through the beam model.
const CFAR_BEAM_MAP: &str = "cfar-beam";

/// What `map` fuses: the deep ISM, or CFAR detections through a beam model.
enum MapIsm {
    Deep(Box<radar_ism::zoo::DeepModel>),
    Cfar(radar_ism::cfar::CaCfar, radar_ism::mapping::BeamModel, Box<PolarToCartesian>),
}

#[allow(clippy::too_many_arguments)]
fn map_drive(
    scans: &Path,
    poses: &Path,
    out: &Path,
    models: &Path,
    model: Option<&str>,
    cell: f64,
    (gamma_max, hit_p, free_margin, plain): (Option<f32>, Option<f32>, Option<f64>, bool),
    range_resolution: Option<f64>,
) -> Result<()> {
    use radar_ism::mapping::{Mapper, MapperConfig, poses as posed};
    if !scans.is_dir() {
        return Err(Error::io(
            scans.display(),
            std::io::Error::new(std::io::ErrorKind::NotFound, "expected a folder of radar scans"),
        ));
    }
    let text = radar_ism::error::read_file(poses)?;
    let named = if poses.extension().is_some_and(|e| e.eq_ignore_ascii_case("json")) {
        posed::from_manifest(&text)
    } else {
        posed::from_oxford_odometry(&String::from_utf8_lossy(&text))
    }
    .map_err(|e| Error::data(format!("{}: {e}", poses.display())))?;
    // The scans the poses name that the folder holds, in the poses' order.
    let found: Vec<(PathBuf, radar_ism::sim::Pose)> =
        posed::scans_in(&named, |f| scans.join(f).is_file())
            .into_iter()
            .map(|(f, s)| (scans.join(f), s.pose))
            .collect();
    if found.is_empty() {
        return Err(Error::data(format!(
            "none of the {} scans {} names is in {}",
            named.len(),
            poses.display(),
            scans.display()
        )));
    }
    // Said, not silent: scans the poses name that are not here, and scans here with no pose.
    let in_folder = scan_files(&[scans.to_path_buf()]).map(|f| f.len()).unwrap_or(0);
    radar_ism::note!(
        "mapping {} scans: {} of the poses' {} are not in {}, {} of its {in_folder} scans have no pose",
        found.len(),
        named.len().saturating_sub(found.len()),
        named.len(),
        scans.display(),
        in_folder.saturating_sub(found.len())
    );
    let zoo = radar_ism::zoo::Zoo::load(models)?;
    let id = model.map_or_else(|| zoo.map_method_id(), str::to_string);
    // The classical map beside the deep one: Table I's 1D CA-CFAR through the beam model that
    // `map-eval` tuned (www/models/beam-model.json), on the shipped model's grids.
    let ism: MapIsm = if id == CFAR_BEAM_MAP {
        let cfar = load_detectors(&radar_ism::zoo::shipped("results/tuned-baselines.json"))?
            .into_iter()
            .find_map(|d| match d {
                radar_ism::cfar::Detector::Cfar1dPolar(c) => Some(c),
                _ => None,
            })
            .ok_or_else(|| {
                Error::data("results/tuned-baselines.json: no cfar-1d-polar detector")
            })?;
        let path = radar_ism::zoo::shipped("www/models/beam-model.json");
        let v: serde_json::Value = serde_json::from_slice(&radar_ism::error::read_file(&path)?)
            .map_err(|e| Error::data(format!("{}: {e}", path.display())))?;
        let beam: radar_ism::mapping::BeamModel =
            serde_json::from_value(v["beam_model"].clone())
                .map_err(|e| Error::data(format!("{}: beam_model: {e}", path.display())))?;
        let sim = SimConfig::default();
        MapIsm::Cfar(cfar, beam, Box::new(PolarToCartesian::new(sim.polar, sim.cartesian)))
    } else {
        MapIsm::Deep(Box::new(zoo.model(&id)?))
    };
    let polar = match &ism {
        MapIsm::Deep(m) => m.model.config().polar,
        MapIsm::Cfar(.., sampler) => sampler.polar,
    };
    let trail: Vec<radar_ism::sim::Pose> = found.iter().map(|(_, p)| *p).collect();
    // The model's own fusion (index.json), each part the flags name replaced.
    let rule = match &ism {
        MapIsm::Deep(_) if !plain => zoo.map_fusion(&id)?,
        _ => radar_ism::mapping::FusionRule::default(),
    }
    .overridden(gamma_max, hit_p, free_margin);
    radar_ism::note!(
        "fusing {id}'s maps with {}",
        serde_json::to_string(&rule).unwrap_or_default()
    );
    let mut mapper =
        Mapper::new(rule.apply(MapperConfig::covering(&trail, polar.max_range_m(), cell)?)?)?;
    let bar = progress(found.len(), "mapping");
    for (path, pose) in &found {
        let s = NavtechScan::decode_png(&radar_ism::error::read_file(path)?, range_resolution)
            .map_err(|e| Error::data(format!("{}: {e}", path.display())))?;
        let scan = s.to_polar_grid(&polar)?;
        let map = match &ism {
            MapIsm::Deep(m) => radar_ism::zoo::infer_scans(m, &[&scan])?.remove(0),
            MapIsm::Cfar(cfar, beam, sampler) => {
                beam.map(&cfar.detect_polar(&scan, radar_ism::cfar::DEFAULT_SPAN_DB)?, sampler)?
            }
        };
        mapper.update(&map, *pose)?;
        bar.inc(1);
    }
    bar.finish();
    radar_ism::files::create_folder(out)?;
    let (pgm, yaml) = mapper.to_map_server(
        "map.pgm",
        radar_ism::mapping::ROS_OCCUPIED_THRESH,
        radar_ism::mapping::ROS_FREE_THRESH,
    )?;
    let grid = mapper.to_occupancy_grid("map");
    let c = mapper.config();
    let picture_trail: Vec<(usize, usize)> =
        trail.iter().filter_map(|p| c.cell_of(p.x_m, p.y_m)).collect();
    let png = figures::fused_map(
        &c.grid(),
        &mapper.probability(),
        &mapper.known(),
        &vec![true; c.width * c.height],
        &picture_trail,
    )?
    .png()?;
    // Everything is encoded before the first file is written: a failure leaves nothing.
    let json = serde_json::to_vec(&grid).map_err(|e| Error::data(e.to_string()))?;
    let names = ["map.pgm", "map.yaml", "map.json", "map.png"].map(|n| out.join(n));
    write_set_atomic(&[
        (&names[0], &pgm),
        (&names[1], yaml.as_bytes()),
        (&names[2], &json),
        (&names[3], &png),
    ])?;
    radar_ism::note!(
        "fused {} scans into a {} x {} map of {} m cells: {}/map.pgm, map.yaml, map.json, map.png",
        found.len(),
        c.width,
        c.height,
        c.cell_size_m,
        out.display()
    );
    Ok(())
}

/// Which drives `map-eval` fuses and how.
#[derive(clap::Args, Clone)]
struct MapEvalArgs {
    /// train, validation, test or ood (towns of the style training never sees).
    #[arg(long, default_value = "test")]
    split: Split,
    /// Data-set seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Drives to fuse.
    #[arg(long, default_value_t = 20)]
    drives: usize,
    /// Frames per drive (at most the simulator's 40).
    #[arg(long, default_value_t = 40)]
    frames: usize,
    /// Training drives on which the CFAR beam model's p_occ / p_free are tuned.
    #[arg(long, default_value_t = 4)]
    tune_drives: usize,
    /// Map cell size (m).
    #[arg(long, default_value_t = 0.3)]
    cell: f64,
    /// Tuned detector parameters (the 1D CA-CFAR's are used).
    #[arg(long, default_value_os_t = radar_ism::zoo::shipped("results/tuned-baselines.json"))]
    baselines: PathBuf,
    /// Shipped models index.
    #[arg(long = "index", alias = "models", value_name = "INDEX", default_value_os_t = radar_ism::zoo::default_index(), hide_default_value = true)]
    models: PathBuf,
    /// The deep model: deep-ism or deep-ism:NAME [default: the index's model for maps, `maps`
    /// in index.json, else deep-ism].
    #[arg(long)]
    model: Option<String>,
    /// Also fuse the deep ISM dropping cells whose gamma exceeds each of these (Fig. 5(d);
    /// comma-separated).
    #[arg(long, value_delimiter = ',')]
    gamma_max: Vec<f32>,
    /// Also fuse the CFAR beam ISM and the deep ISM with hits winning above this p
    /// (`MapperConfig::hit_p`), with each `--gamma-max` too.
    #[arg(long)]
    hit_p: Option<f32>,
    /// Also fuse the hits-win rows with no free evidence within each of these distances (m) of
    /// a hit (`MapperConfig::free_margin_m`; comma-separated; needs `--hit-p`).
    #[arg(long, value_delimiter = ',')]
    free_margin: Vec<f64>,
    /// Also fuse each map fading towards the prior by these amounts per frame (comma-separated,
    /// e.g. 0.05): what decay does to moving objects' trails.
    #[arg(long, value_delimiter = ',')]
    decay: Vec<f32>,
    /// Also fuse each map with the log-odds unclamped ([-50, 50]).
    #[arg(long)]
    unclamped: bool,
    /// Also fuse each map with odometry-like pose errors: drift as a fraction of the distance
    /// driven, heading drift (deg per 100 m), jitter (m) and heading jitter (deg), e.g.
    /// 0.01,1,0.2,0.5.
    #[arg(long, value_delimiter = ',', num_args = 4)]
    pose_noise: Vec<f64>,
    /// The lidar labels' rule (the "lidar labels" map; what the truth is, is the simulator's).
    #[arg(long, default_value = "paper")]
    label_rule: radar_ism::labels::RuleKind,
    /// Bootstrap resamples of the drives for the 95 % intervals.
    #[arg(long, default_value_t = 1000)]
    resamples: usize,
    /// Pictures of the first drives.
    #[arg(long, default_value_t = 3)]
    pictures: usize,
    /// Output folder.
    #[arg(long, default_value = "results/mapping")]
    out: PathBuf,
}

fn map_eval(a: &MapEvalArgs) -> Result<()> {
    use radar_ism::mapping::eval::{
        Drive, Fusion, MapCounts, PoseNoise, Source, Thresholds, tune_beam,
    };
    for (name, n) in [("drives", a.drives), ("tune-drives", a.tune_drives)] {
        if !(1..=1000).contains(&n) {
            return Err(Error::param(name, "1 to 1000", n));
        }
    }
    // Said now, not after the drives are simulated: a margin is kept round hits.
    for &m in &a.free_margin {
        let Some(h) = a.hit_p else {
            return Err(Error::param(
                "free-margin",
                "--hit-p as well (a margin is kept round hits)",
                format!("{:?}", a.free_margin),
            ));
        };
        let rule = radar_ism::mapping::FusionRule {
            hit_p: Some(h),
            free_margin_m: m,
            ..Default::default()
        };
        rule.apply(radar_ism::mapping::MapperConfig::default())?;
    }
    // A drive of the simulator holds its `frames_per_drive`: more would be reported, not fused.
    let per_drive = SimConfig::default().frames_per_drive;
    if !(1..=per_drive).contains(&a.frames) {
        return Err(Error::param(
            "frames",
            format!("1 to {per_drive} (a drive's frames)"),
            a.frames,
        ));
    }
    let cfar = load_detectors(&a.baselines)?
        .into_iter()
        .find_map(|d| match d {
            radar_ism::cfar::Detector::Cfar1dPolar(c) => Some(c),
            _ => None,
        })
        .ok_or_else(|| {
            Error::data(format!("{}: no cfar-1d-polar detector", a.baselines.display()))
        })?;
    let zoo = radar_ism::zoo::Zoo::load(&a.models)?;
    let model_id = a.model.clone().unwrap_or_else(|| zoo.map_method_id());
    let deep = zoo.model(&model_id)?;
    let mut cfg = SimConfig::default();
    cfg.lidar.label_rule = a.label_rule;
    let sampler = PolarToCartesian::new(cfg.polar, cfg.cartesian);
    let t = Thresholds::default();
    radar_ism::files::create_folder(&a.out)?;
    // The CFAR beam model, tuned on training drives as the detectors were.
    let train = Dataset::new(cfg.clone(), Split::Train, 0)?;
    let bar = progress(a.tune_drives, "simulating training drives");
    let tuning: Vec<Drive> = (0..a.tune_drives)
        .map(|d| {
            let drive = Drive::simulate(&train.drive(d)?, a.frames.min(20), a.cell);
            bar.inc(1);
            drive
        })
        .collect::<Result<_>>()?;
    bar.finish();
    let candidates = radar_ism::mapping::eval::beam_candidates().len();
    let bar = progress(candidates, "tuning the CFAR beam model");
    let (beam, tuned) = tune_beam(&tuning, cfar, &sampler, t, &|| bar.inc(1))?;
    bar.finish();
    // The deep ISM's bounds on p, tuned on the same drives by the same objective.
    let tuning_isms: Vec<_> =
        tuning.iter().map(|d| d.isms(&Source::Deep(&deep), &sampler)).collect::<Result<_>>()?;
    let bar = progress(
        radar_ism::mapping::eval::bound_candidates().len(),
        "tuning the deep ISM's bounds",
    );
    let (bounds, bounds_tuned) =
        radar_ism::mapping::eval::tune_bounds(&tuning, &tuning_isms, t, &|| bar.inc(1))?;
    bar.finish();
    drop((tuning, tuning_isms));
    let lidar = radar_ism::mapping::BeamModel { p_occ: 0.9, p_free: 0.2, later_detections: false };
    // Each map: its name, source, how it is fused, and whether it is drawn.
    let plain = Fusion::default();
    let mut sources: Vec<(String, Source<'_>, Fusion, bool)> = vec![
        ("lidar labels".into(), Source::Lidar(lidar), plain, true),
        ("CFAR beam ISM".into(), Source::Beam { detector: cfar, model: beam }, plain, true),
        (model_id.clone(), Source::Deep(&deep), plain, true),
    ];
    // The map `radar-ism map` writes with this model: its own fusion from index.json.
    let own = Fusion::from(zoo.map_fusion(&model_id)?);
    if own != plain {
        sources.push((
            format!("{model_id} as `radar-ism map` fuses it ({})", describe_fusion(&own)),
            Source::Deep(&deep),
            own,
            true,
        ));
    }
    for &g in &a.gamma_max {
        sources.push((
            format!("{} (gamma <= {g})", model_id),
            Source::Deep(&deep),
            Fusion { gamma_max: Some(g), ..plain },
            true,
        ));
    }
    if let Some([lo, hi]) = bounds {
        let bounded = Fusion { p_bounds: bounds, ..plain };
        sources.push((
            format!("{}, p bounded to [{lo}, {hi}]", model_id),
            Source::Deep(&deep),
            bounded,
            true,
        ));
        for &g in &a.gamma_max {
            sources.push((
                format!("{}, p bounded to [{lo}, {hi}], gamma <= {g}", model_id),
                Source::Deep(&deep),
                Fusion { gamma_max: Some(g), ..bounded },
                false,
            ));
        }
    }
    // Fusions asked for by option, each given a CFAR row and a deep row.
    let mut experiments: Vec<(String, Fusion)> = Vec::new();
    if let Some(h) = a.hit_p {
        let hits = Fusion { hit_p: Some(h), ..plain };
        sources.push((
            format!("CFAR beam ISM, hits win above p {h}"),
            Source::Beam { detector: cfar, model: beam },
            hits,
            false,
        ));
        sources.push((
            format!("{}, hits win above p {h}", model_id),
            Source::Deep(&deep),
            hits,
            true,
        ));
        for &g in &a.gamma_max {
            sources.push((
                format!("{}, hits win above p {h}, gamma <= {g}", model_id),
                Source::Deep(&deep),
                Fusion { gamma_max: Some(g), ..hits },
                false,
            ));
        }
        for &m in &a.free_margin {
            let margin = Fusion { free_margin_m: m, ..hits };
            let said = format!("hits win above p {h}, no free within {m} m of a hit");
            for &g in &a.gamma_max {
                sources.push((
                    format!("{model_id}, {said}, gamma <= {g}"),
                    Source::Deep(&deep),
                    Fusion { gamma_max: Some(g), ..margin },
                    false,
                ));
            }
            // (Its CFAR and plain deep rows with the experiments below.)
            experiments.push((said, margin));
        }
    }
    // What clamping, decay and pose errors do, to moving objects' trails (the ghosts column)
    // above all: rows asked for by option.
    if a.unclamped {
        experiments
            .push(("log-odds unclamped".into(), Fusion { clamp: Some([-50.0, 50.0]), ..plain }));
    }
    for &d in &a.decay {
        if !(d.is_finite() && (0.0..1.0).contains(&d)) {
            return Err(Error::param("decay", "fractions in [0, 1) per frame", d));
        }
        experiments.push((format!("decay {d} per frame"), Fusion { decay: d, ..plain }));
    }
    if let [drift, heading, jitter_m, jitter_deg] = a.pose_noise[..] {
        if ![drift, heading, jitter_m, jitter_deg]
            .iter()
            .all(|v| v.is_finite() && (0.0..=10.0).contains(v))
        {
            return Err(Error::param(
                "pose-noise",
                "four numbers in [0, 10]: drift, deg per 100 m, jitter m, jitter deg",
                format!("{:?}", a.pose_noise),
            ));
        }
        let noise = PoseNoise {
            drift,
            heading_drift_deg_per_100m: heading,
            jitter_m,
            jitter_deg,
            seed: a.seed,
        };
        experiments.push((
            format!("poses with {} % drift, {heading} deg / 100 m, jitter {jitter_m} m / {jitter_deg} deg", drift * 100.0),
            Fusion { pose_noise: Some(noise), ..plain },
        ));
    }
    for (name, how) in experiments {
        sources.push((
            format!("CFAR beam ISM, {name}"),
            Source::Beam { detector: cfar, model: beam },
            how,
            false,
        ));
        sources.push((format!("{model_id}, {name}"), Source::Deep(&deep), how, false));
    }
    // The maps whose errors are drawn (`driveK_errors.png`): the CFAR beam map and the deep
    // map of the issue's best fusion asked for (hits win, the first gamma cut).
    // (The model's own fusion where it has one and no hits-win rows were asked for.)
    let best_deep = if own != plain && a.hit_p.is_none() {
        own
    } else {
        Fusion { hit_p: a.hit_p, gamma_max: a.gamma_max.first().copied(), ..plain }
    };
    let errors_drawn: Vec<usize> = sources
        .iter()
        .enumerate()
        .filter(|(_, (_, source, how, _))| match source {
            Source::Beam { .. } => *how == plain,
            Source::Deep(_) => *how == best_deep,
            Source::Lidar(_) => false,
        })
        .map(|(k, _)| k)
        .collect();
    let ds = Dataset::new(cfg.clone(), a.split, a.seed)?;
    let mut totals = vec![MapCounts::default(); sources.len()];
    let mut drive_counts: Vec<Vec<MapCounts>> = vec![Vec::new(); sources.len()];
    let mut totals_in_band = vec![MapCounts::default(); sources.len()];
    let bar = progress(a.drives, "fusing drives");
    for d in 0..a.drives {
        let drive = Drive::simulate(&ds.drive(d)?, a.frames, a.cell)?;
        let (mut row, mut errors) = (Vec::new(), Vec::new());
        let grid = drive.map.grid();
        let trail: Vec<(usize, usize)> =
            drive.poses().iter().filter_map(|p| drive.map.cell_of(p.x_m, p.y_m)).collect();
        if d < a.pictures {
            row.push(figures::binary_map(&drive.truth)?.mask_outside(&drive.region));
        }
        // Each source's ISM maps once per drive, whatever the fusions of them.
        let (mut deep_isms, mut beam_isms) = (None, None);
        for (k, (_, source, how, drawn)) in sources.iter().enumerate() {
            let isms = match source {
                Source::Deep(_) => &*deep_isms.get_or_insert(drive.isms(source, &sampler)?),
                Source::Beam { .. } => &*beam_isms.get_or_insert(drive.isms(source, &sampler)?),
                Source::Lidar(_) => &drive.isms(source, &sampler)?,
            };
            let map = drive.fuse(isms, how)?;
            let counts = drive.score(&map, t);
            totals[k].merge(&counts);
            drive_counts[k].push(counts);
            totals_in_band[k].merge(&drive.score_against(&drive.truth_in_label_band, &map, t));
            if d < a.pictures && errors_drawn.contains(&k) {
                let (p, known) = (map.probability(), map.known());
                errors.push(figures::map_errors(
                    &drive.truth,
                    &p,
                    &known,
                    &drive.region,
                    (t.occupied, t.free),
                )?);
            }
            if d < a.pictures && *drawn {
                row.push(figures::fused_map(
                    &grid,
                    &map.probability(),
                    &map.known(),
                    &drive.region,
                    &trail,
                )?);
            }
        }
        if d < a.pictures {
            write_atomic(
                &a.out.join(format!("drive{d}.png")),
                &figures::Picture::row(&row)?.png()?,
            )?;
            write_atomic(
                &a.out.join(format!("drive{d}_errors.png")),
                &figures::Picture::row(&errors)?.png()?,
            )?;
        }
        bar.inc(1);
    }
    bar.finish();
    let command = format!(
        "radar-ism map-eval --split {} --seed {} --drives {} --frames {} --tune-drives {} --cell {} --model {model_id}{}{}{}{}{}{}{}{} --out {}",
        a.split,
        a.seed,
        a.drives,
        a.frames,
        a.tune_drives,
        a.cell,
        list_flag("gamma-max", &a.gamma_max),
        list_flag("hit-p", a.hit_p.as_slice()),
        list_flag("free-margin", &a.free_margin),
        if a.label_rule == radar_ism::labels::RuleKind::Paper {
            String::new()
        } else {
            format!(" --label-rule {}", a.label_rule)
        },
        list_flag("decay", &a.decay),
        if a.unclamped { " --unclamped" } else { "" },
        list_flag("pose-noise", &a.pose_noise),
        list_flag("resamples", &[a.resamples]),
        a.out.display()
    );
    let scores: Vec<_> = totals.iter().map(MapCounts::scores).collect();
    let intervals: Vec<_> = drive_counts
        .iter()
        .map(|c| radar_ism::mapping::eval::drive_intervals(c, None, a.resamples, a.seed))
        .collect::<Result<_>>()?;
    // Each deep map against the CFAR beam map of the same drives (the issue's targets).
    const CFAR_ROW: usize = 1;
    let against_cfar: Vec<Option<radar_ism::mapping::eval::ScoreIntervals>> = sources
        .iter()
        .zip(&drive_counts)
        .map(|((_, source, _, _), c)| match source {
            Source::Deep(_) => radar_ism::mapping::eval::drive_intervals(
                c,
                Some(&drive_counts[CFAR_ROW]),
                a.resamples,
                a.seed,
            )
            .map(Some),
            _ => Ok(None),
        })
        .collect::<Result<_>>()?;
    let mut md = format!(
        "# Maps of whole drives against the true occupancy\n\nCommand: `{command}`, {}.\n\n{} drives of the {} split, {} frames each, fused with the binary Bayes filter (cells of {} m, log-odds clamped to [-2, 3.5], bilinear in the ISM's log-odds, or, in the rows that say hits win, the most occupied of the four ISM cells where one is a hit: `MapperConfig::hit_p`). Occupied means p > {}, free p < {} (map_server's defaults). Scored: cells within the radar's reach of some pose, less the inside of objects. The CFAR beam ISM is the 1D CA-CFAR of Table I through the textbook beam model, p_occ {} / p_free {}{}, tuned on {} training drives (mean IoU {:.3}); the deep ISM's bounds on each frame's p (the grid of `mapping::eval::bound_candidates`) tuned on the same drives by the same objective: {} (mean IoU {:.3}); the lidar map puts p 0.9 on observed occupied and 0.2 on observed free labels.\n\n",
        today(),
        a.drives,
        a.split,
        a.frames,
        a.cell,
        t.occupied,
        t.free,
        beam.p_occ,
        beam.p_free,
        if beam.later_detections {
            ", later detections occupied too"
        } else {
            ", first detection only"
        },
        a.tune_drives,
        0.5 * (tuned.occupied_iou + tuned.free_iou),
        bounds.map_or("none".to_string(), |[lo, hi]| format!("[{lo}, {hi}]")),
        0.5 * (bounds_tuned.occupied_iou + bounds_tuned.free_iou),
    );
    md.push_str(&format!("Brackets: 95 % intervals over the {} drives (a bootstrap of {} resamples drawing whole drives).\n\n", a.drives, a.resamples));
    md.push_str("| map | occupied IoU | free IoU | truly occupied called free | unknown | ECE | movers' cells left occupied |\n|---|---|---|---|---|---|---|\n");
    let ci = |v: f64, i: [f64; 2]| format!("{v:.3} [{:.3}, {:.3}]", i[0], i[1]);
    for (((name, _, _, _), s), i) in sources.iter().zip(&scores).zip(&intervals) {
        md.push_str(&format!(
            "| {name} | {} | {} | {} | {:.3} | {:.3} | {:.3} |\n",
            ci(s.occupied_iou, i.occupied_iou),
            ci(s.free_iou, i.free_iou),
            ci(s.wrongly_free, i.wrongly_free),
            s.unknown,
            s.ece,
            s.ghosts
        ));
    }
    let cfar_scores = scores[CFAR_ROW];
    md.push_str("\nEach deep map against the CFAR beam map of the same drives (paired over drives; the targets of issue 37: truly occupied called free at most the CFAR map's, occupied IoU at least the CFAR map's + 0.03, free IoU at least twice the CFAR map's):\n\n| map | occupied IoU - CFAR's | truly occupied called free - CFAR's | free IoU / CFAR's | targets met |\n|---|---|---|---|---|\n");
    let signed = |v: f64, i: [f64; 2]| format!("{v:+.3} [{:+.3}, {:+.3}]", i[0], i[1]);
    for (((name, _, _, _), s), d) in sources.iter().zip(&scores).zip(&against_cfar) {
        let Some(d) = d else { continue };
        let occupied = s.occupied_iou - cfar_scores.occupied_iou;
        let wrongly_free = s.wrongly_free - cfar_scores.wrongly_free;
        let free_ratio = s.free_iou / cfar_scores.free_iou.max(f64::MIN_POSITIVE);
        let met = occupied >= 0.03 && wrongly_free <= 0.0 && free_ratio >= 2.0;
        md.push_str(&format!(
            "| {name} | {} | {} | {free_ratio:.2} | {} |\n",
            signed(occupied, d.occupied_iou),
            signed(wrongly_free, d.wrongly_free),
            if met { "yes" } else { "no" }
        ));
    }
    let lidar_cfg = &cfg.lidar;
    md.push_str(&format!(
        "\nThe same maps against the objects that reach into the lidar labels' height band ({:.1} to {:.1} m above the ground: the paper's 0.7 m below to 1 m above the roof), what the ISMs learn to call occupied; lower objects (litter bins, cycle racks, railings, low walls and hedges) count as not occupied here. Same cells scored:\n\n| map | occupied IoU | free IoU | truly occupied called free |\n|---|---|---|---|\n",
        lidar_cfg.roof_m - lidar_cfg.band_below_roof_m,
        lidar_cfg.roof_m + lidar_cfg.band_above_roof_m
    ));
    let scores_in_band: Vec<_> = totals_in_band.iter().map(MapCounts::scores).collect();
    for ((name, _, _, _), s) in sources.iter().zip(&scores_in_band) {
        md.push_str(&format!(
            "| {name} | {:.3} | {:.3} | {:.3} |\n",
            s.occupied_iou, s.free_iou, s.wrongly_free
        ));
    }
    md.push_str(&format!(
        "\nMovers' cells: the {} scored cells that traffic or a pedestrian covered in some frame of its drive and no static object covers; the last column is the fraction of them the final map calls occupied (a moving object's ghost). Unclamped: log-odds bounded to [-50, 50] instead.\n",
        totals.first().map_or(0, |c| c.swept)
    ));
    md.push_str("\nPictures: `driveK.png` = truth (occupied white), then the first maps in the order of the table (p in grey, white occupied; never updated in blue; the drive's poses in red). `driveK_errors.png` = ");
    md.push_str(
        &errors_drawn
            .iter()
            .map(|&k| format!("\"{}\"", sources[k].0))
            .collect::<Vec<_>>()
            .join(", then "),
    );
    md.push_str(" against the truth: truly occupied cells called free in red, called occupied in green, left unknown in amber; free cells called occupied in magenta, called free in dark grey; never updated in blue.\n");
    print!("{md}");
    write_atomic(&a.out.join("map-eval.md"), md.as_bytes())?;
    let json = serde_json::json!({
        "command": command,
        "thresholds": t,
        "beam_model": beam,
        "beam_model_training_scores": tuned,
        "deep_p_bounds": bounds,
        "deep_p_bounds_training_scores": bounds_tuned,
        "maps": sources.iter().zip(&scores).zip(&scores_in_band).zip(&intervals).zip(&against_cfar).map(|((((( name, _, how, _), s), b), i), d)| serde_json::json!({"map": name, "fusion": how, "scores": s, "intervals_95": i, "minus_cfar_intervals_95": d, "scores_in_label_band": b})).collect::<Vec<_>>(),
    });
    // The tuned beam model on its own, for the demo's map panel (www/models/beam-model.json).
    let beam_json =
        serde_json::json!({ "command": command, "beam_model": beam, "training_scores": tuned });
    write_atomic(
        &a.out.join("beam-model.json"),
        serde_json::to_string_pretty(&beam_json).expect("json").as_bytes(),
    )?;
    write_atomic(
        &a.out.join("map-eval.json"),
        serde_json::to_string_pretty(&json).expect("json").as_bytes(),
    )?;
    Ok(())
}

/// ` --NAME V1,V2` as a command line repeats a list flag, or nothing for an empty list.
/// A model's own fusion in words, as the table's rows say it.
fn describe_fusion(f: &radar_ism::mapping::eval::Fusion) -> String {
    let mut parts = Vec::new();
    if let Some(h) = f.hit_p {
        parts.push(format!("hits win above p {h}"));
    }
    if f.free_margin_m > 0.0 {
        parts.push(format!("no free within {} m of a hit", f.free_margin_m));
    }
    if let Some(g) = f.gamma_max {
        parts.push(format!("gamma <= {g}"));
    }
    parts.join(", ")
}

fn list_flag<T: std::fmt::Display>(name: &str, values: &[T]) -> String {
    if values.is_empty() {
        return String::new();
    }
    let joined: Vec<String> = values.iter().map(T::to_string).collect();
    format!(" --{name} {}", joined.join(","))
}

fn load_detectors(path: &Path) -> Result<Vec<radar_ism::cfar::Detector>> {
    let text = radar_ism::error::read_file(path).map_err(|e| match e {
        Error::Io { context, source } => Error::Io {
            context: format!("{context} (run `radar-ism tune-baselines` first)"),
            source,
        },
        other => other,
    })?;
    let v: serde_json::Value = serde_json::from_slice(&text)
        .map_err(|e| Error::data(format!("{}: {e}", path.display())))?;
    serde_json::from_value(v["detectors"].clone())
        .map_err(|e| Error::data(format!("{}: detectors: {e}", path.display())))
}

fn eval(args: &EvalArgs) -> Result<()> {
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
    let models = radar_ism::zoo::Zoo::load(&args.models).ok();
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
    let mut methods: Vec<radar_ism::scoring::Method> = Vec::new();
    for id in &wanted {
        if let Some(d) = detectors.iter().find(|d| d.id() == id) {
            methods.push(radar_ism::scoring::Method::Detector(*d));
        } else if id == "deep-ism" || id.starts_with("deep-ism:") {
            let z = models.as_ref().ok_or_else(|| {
                Error::data(format!(
                    "method {id} needs shipped models: {} is missing or unreadable",
                    args.models.display()
                ))
            })?;
            methods.push(radar_ism::scoring::Method::Deep(Box::new(z.model(id)?)));
        } else if radar_ism::cfar::Detector::IDS.contains(&id.as_str()) {
            return Err(Error::data(format!(
                "{}: holds no parameters for {id} (run `radar-ism tune-baselines`, or leave {id} out of --methods)",
                args.baselines.display()
            )));
        } else {
            return Err(Error::param(
                "methods",
                format!(
                    "ids among {}, deep-ism, deep-ism:NAME",
                    radar_ism::cfar::Detector::IDS.join(", ")
                ),
                id,
            ));
        }
    }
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
    let bar = progress(count, "evaluating");
    let result = radar_ism::scoring::evaluate(
        &methods,
        source.as_ref(),
        count,
        args.png.as_deref(),
        &|| bar.inc(1),
    )?;
    bar.finish();
    let table = |rows: &[radar_ism::eval::Row]| radar_ism::eval::markdown(rows);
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
    if source.has_truth() {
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
        report!(
            "| gamma | cells | mean p | truly occupied | mean abs(p - 0.5) |\n|---|---|---|---|---|"
        );
        for b in &r.bins {
            report!(
                "| {:.3} - {:.3} | {} | {:.3} | {:.3} | {:.3} |",
                b.gamma_lo,
                b.gamma_hi,
                b.cells,
                b.mean_p,
                b.truth_occupied,
                b.mean_gap
            );
        }
        report!(
            "\n{}: unobserved cells (o = 0) with p in (0.5, 0.51]: {:.3}",
            r.method,
            r.unobserved_just_above_half
        );
    }
    // Each deep model against the best classical detector (by occupied IoU), with intervals:
    // are the leads more than the drives' luck?
    const RESAMPLES: usize = 2000;
    let best_classical = methods
        .iter()
        .enumerate()
        .filter(|(_, m)| matches!(m, radar_ism::scoring::Method::Detector(_)))
        .max_by(|a, b| result.observed[a.0].occupied.total_cmp(&result.observed[b.0].occupied));
    let mut differences = Vec::new();
    if let Some((bi, _)) = best_classical {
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
        let mut md = format!(
            "\nLeads on observed cells over the best classical detector by occupied IoU ({}), {how}:\n\n| | occupied | free | mean |\n|---|---|---|---|\n",
            result.observed[bi].method
        );
        for (mi, m) in methods.iter().enumerate() {
            if !matches!(m, radar_ism::scoring::Method::Deep(_)) {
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
            let cell = |i: radar_ism::eval::Interval| {
                if drives < 2 {
                    format!("{:+.3} (one drive: no interval)", i.point)
                } else {
                    format!("{:+.3} [{:+.3}, {:+.3}]", i.point, i.lo, i.hi)
                }
            };
            md.push_str(&format!(
                "| {} - {} | {} | {} | {} |\n",
                result.observed[mi].method,
                result.observed[bi].method,
                cell(occ),
                cell(free),
                cell(mean)
            ));
            differences.push(serde_json::json!({
                "method": result.observed[mi].method,
                "against": result.observed[bi].method,
                "occupied": occ, "free": free, "mean": mean,
                "drives": drives, "resamples": RESAMPLES,
            }));
        }
        if !differences.is_empty() {
            print!("{md}");
        }
    }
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

/// What `plot-training` draws its curves against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum PlotAxis {
    /// Frames seen (`frames_seen`).
    Frames,
    /// Seconds of training, across resumes (`elapsed_s`).
    Seconds,
}

fn plot_training(
    metrics: &[PathBuf],
    out: &Path,
    from_frames: f64,
    against: PlotAxis,
) -> Result<()> {
    let mut loss = Vec::new();
    let mut val = Vec::new();
    let (x_column, x_label) = match against {
        PlotAxis::Frames => ("frames_seen", "frames seen"),
        PlotAxis::Seconds => ("elapsed_s", "seconds of training"),
    };
    for path in metrics {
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
        let kept: Vec<usize> = (0..c[0].len()).filter(|&i| c[0][i] >= from_frames).collect();
        let points: Vec<(f64, f64)> = kept.iter().map(|&i| (c[3][i], c[1][i])).collect();
        loss.push((name.clone(), radar_ism::plots::moving_average(&points, 0.1)));
        val.push((
            name,
            kept.iter()
                .filter(|&&i| c[2][i].is_finite())
                .map(|&i| (c[3][i], c[2][i]))
                .collect::<Vec<_>>(),
        ));
    }
    fn as_curves(v: &[(String, Vec<(f64, f64)>)]) -> Vec<radar_ism::plots::Curve<'_>> {
        v.iter().map(|(n, p)| (n.as_str(), p.clone())).collect()
    }
    let left = radar_ism::plots::training_curves(
        &as_curves(&loss),
        "training loss, eq. (final_loss) (moving average)",
        x_label,
        "loss",
    )?;
    // A run's first rows come before its first validation (`train` writes NaN there).
    let picture = if val.iter().any(|(_, points)| !points.is_empty()) {
        let right = radar_ism::plots::training_curves(
            &as_curves(&val),
            "validation occupied IoU",
            x_label,
            "IoU",
        )?;
        figures::Picture::row(&[left, right])?
    } else {
        radar_ism::note!("no validation yet in these rows: the loss alone");
        left
    };
    write_atomic(out, &picture.png()?)?;
    radar_ism::note!("wrote {}", out.display());
    Ok(())
}

/// The Navtech PNGs of a folder, sorted by name, decoded.
fn read_real_scans(
    dir: &Path,
    range_resolution: Option<f64>,
) -> Result<Vec<(String, NavtechScan)>> {
    // The scans as `infer` finds them (a folder's `STEM.png`, a `.txt` list, one file); one
    // that cannot be read is named and left out, and the report counts what it read.
    let paths = scan_files(&[dir.to_path_buf()])?;
    let mut scans = Vec::with_capacity(paths.len());
    for p in &paths {
        let read = radar_ism::error::read_file(p).and_then(|bytes| {
            NavtechScan::decode_png(&bytes, range_resolution)
                .map_err(|e| Error::data(format!("{}: {e}", p.display())))
        });
        match read {
            Ok(scan) => scans
                .push((p.file_stem().and_then(|s| s.to_str()).unwrap_or("scan").to_string(), scan)),
            Err(e) => radar_ism::note!("left out: {e}"),
        }
    }
    if scans.is_empty() {
        return Err(Error::data(format!(
            "{}: none of its {} scans could be read (named above)",
            dir.display(),
            paths.len()
        )));
    }
    Ok(scans)
}

fn realism(
    real_dir: &Path,
    sim_count: usize,
    config: Option<&Path>,
    out: &Path,
    range_resolution: Option<f64>,
) -> Result<()> {
    use radar_ism::navtech::Layout;
    use radar_ism::realism::{ScanStats, compare, markdown};
    if !(1..=10_000).contains(&sim_count) {
        return Err(Error::param("sim-count", "1 to 10000 scans", sim_count));
    }
    let real = read_real_scans(real_dir, range_resolution)?;
    let model_grid = radar_ism::geometry::PolarGrid::paper();
    let bin = real[0].1.range_resolution_m;
    let layout = [Layout::Oxford, Layout::BoreasEarly, Layout::BoreasLate, Layout::Radiate]
        .into_iter()
        .min_by(|a, b| {
            (a.range_resolution_m() - bin).abs().total_cmp(&(b.range_resolution_m() - bin).abs())
        })
        .expect("layouts");
    let mut config: SimConfig = match config {
        Some(p) => serde_json::from_slice(&radar_ism::error::read_file(p)?)
            .map_err(|e| Error::data(format!("{}: {e}", p.display())))?,
        None => SimConfig::default(),
    };
    config.sensor.layouts = vec![layout];
    let ds = Dataset::new(config.clone(), Split::Train, 0)?;
    let bar = progress(sim_count, "simulating");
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
    let head = format!(
        "# Realism: {} real scans ({}) against {} simulated scans imitating {:?} ({} bins of {} m)

Command: `radar-ism realism --real {} --sim-count {sim_count} --out {}`, commit {}, {}.

{within} of {} statistics of the simulator lie within the real scans' spread (their range widened by one standard deviation); for {covered} the real scans lie within two standard deviations of the simulated ones (the simulator draws a sensor and a town per drive: a model trained on it needs real scans inside what it draws).

",
        real.len(),
        real_dir.display(),
        sim_count,
        layout,
        sims[0].bins,
        sims[0].range_resolution_m,
        real_dir.display(),
        out.display(),
        option_env!("RADAR_ISM_COMMIT").unwrap_or("(see git log)"),
        today(),
        rows.len()
    );
    let md = format!("{head}{}", markdown(&rows));
    write_atomic(&out.join("realism.md"), md.as_bytes())?;
    write_atomic(&out.join("realism.json"), serde_json::to_string_pretty(&serde_json::json!({"real": real_dir, "layout": layout, "sim_count": sim_count, "statistics": rows})).expect("json").as_bytes())?;
    // Side by side: what the sensor wrote (top) and what the network reads (bottom).
    let sampler = PolarToCartesian::new(model_grid, radar_ism::geometry::CartesianGrid::paper());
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
    print!("{md}");
    radar_ism::note!(
        "wrote {}/realism.md, realism.json, real_vs_sim.png (2 real, 3 simulated; the 8-bit scans) and real_vs_sim_input.png (what the network reads)",
        out.display()
    );
    Ok(())
}

/// The model ids of a `--models` list (at least one).
fn model_ids(models: &str) -> Result<Vec<&str>> {
    let ids: Vec<&str> = models.split(',').map(str::trim).filter(|s| !s.is_empty()).collect();
    if ids.is_empty() {
        return Err(Error::param(
            "models",
            "at least one model id (deep-ism, deep-ism:NAME)",
            models,
        ));
    }
    Ok(ids)
}

fn robustness(
    split: Split,
    seed: u64,
    count: usize,
    models: &str,
    index: &Path,
    out: &Path,
) -> Result<()> {
    // Every frame is held while each model and nuisance runs over it.
    if !(1..=10_000).contains(&count) {
        return Err(Error::param("count", "1 to 10000 frames", count));
    }
    model_ids(models)?;
    let data = radar_ism::sim::Dataset::new(SimConfig::default(), split, seed)?;
    // Every tenth frame: four per 40-frame drive, so few frames still span many towns.
    let frames =
        (0..count).into_par_iter().map(|i| data.frame(i * 10)).collect::<Result<Vec<_>>>()?;
    let zoo = radar_ism::zoo::Zoo::load(index)?;
    radar_ism::files::create_folder(out)?;
    let mut md = format!(
        "# Robustness to nuisances real scans show\n\nCommand: `radar-ism robustness --split {split} --seed {seed} --count {count} --models {models}`, {} ({count} frames of the {split} split: every tenth, so four per drive). Each case gives every frame's scan one nuisance at a fixed level (`radar_ism::augment::robustness_cases`): a range tail behind every return, 30 or 22 dB below it and decaying over 8 bins; weak clutter (each cell at least 0.25 u^3); a Gaussian blur of one azimuth row across azimuth. IoUs on observed cells against the lidar labels (p > 0.5 occupied); held: labelled occupied cells with p > 0.65; gamma: their mean gamma.\n\n| model | case | occupied IoU | free IoU | held | gamma |\n|---|---|---|---|---|---|\n",
        today()
    );
    let mut json = Vec::new();
    for id in model_ids(models)? {
        let m = zoo.model(id)?;
        for row in radar_ism::augment::robustness(&m, &frames)? {
            md.push_str(&format!(
                "| {id} | {} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
                row.case, row.occupied_iou, row.free_iou, row.occupied_held, row.occupied_gamma
            ));
            json.push(serde_json::json!({"model": id, "result": row}));
        }
    }
    radar_ism::files::write_atomic(&out.join("robustness.md"), md.as_bytes())?;
    radar_ism::files::write_atomic(
        &out.join("robustness.json"),
        serde_json::to_string_pretty(&json).map_err(|e| Error::data(e.to_string()))?.as_bytes(),
    )?;
    print!("{md}");
    Ok(())
}

fn real_eval(
    real_dir: &Path,
    models: &str,
    index: &Path,
    out: &Path,
    range_resolution: Option<f64>,
    sim_count: usize,
) -> Result<()> {
    use radar_ism::proxy::{ProxyCounts, ProxyMasks, meets_targets};
    if sim_count > 10_000 {
        return Err(Error::param("sim-count", "0 to 10000 frames", sim_count));
    }
    model_ids(models)?;
    let real = read_real_scans(real_dir, range_resolution)?;
    let zoo = radar_ism::zoo::Zoo::load(index)?;
    radar_ism::files::create_folder(out)?;
    let mut md = format!(
        "# Label-free checks on {} real scans ({})

Command: `radar-ism real-eval --real {} --models {models} --out {} --sim-count {sim_count}`, {}. Occupied means p > 0.65. Targets (issue 15): strict-CFAR cells called occupied >= 0.70, line-of-sight cells not occupied >= 0.80, silent cells occupied < 0.10. First returns: the strict-CFAR cells of the first detection on each azimuth, the surfaces a lidar beside the radar would mostly see (no target; further detections lie behind a first return, where a model trained on lidar labels answers unknown).

| model | scan | strict-CFAR cells occupied | first returns occupied | line of sight not occupied | silent cells occupied | mean p | targets met |
|---|---|---|---|---|---|---|---|
",
        real.len(),
        real_dir.display(),
        real_dir.display(),
        out.display(),
        today()
    );
    let mut json = Vec::new();
    let mut by_zone: NamedCounts = Vec::new();
    for id in model_ids(models)? {
        let m = zoo.model(id)?;
        let cfg = m.model.config().clone();
        let sampler = PolarToCartesian::new(cfg.polar, cfg.cartesian);
        let mut total = ProxyCounts::default();
        let mut per_scan = Vec::new();
        for (stem, scan) in &real {
            let polar = scan.to_polar_grid(&cfg.polar)?;
            let maps = radar_ism::zoo::infer_scans(&m, &[&polar])?;
            let masks = ProxyMasks::of(scan, &sampler)?;
            let counts = ProxyCounts::of(maps[0].p(), &masks);
            total.merge(&counts);
            let f = counts.fractions();
            let inside: Vec<f32> = maps[0]
                .p()
                .iter()
                .zip(&sampler.inside)
                .filter(|(_, i)| **i)
                .map(|(p, _)| *p)
                .collect();
            let mean_p = inside.iter().sum::<f32>() as f64 / inside.len().max(1) as f64;
            md.push_str(&format!(
                "| {id} | {stem} | {:.3} | {:.3} | {:.3} | {:.3} | {mean_p:.3} | {} |
",
                f.0,
                counts.first_returns_held(),
                f.1,
                f.2,
                if meets_targets(f) { "yes" } else { "no" }
            ));
            per_scan.push(serde_json::json!({"scan": stem, "detections_held": f.0, "first_returns_held": counts.first_returns_held(), "line_of_sight_free": f.1, "silence_occupied": f.2, "mean_p": mean_p, "counts": counts}));
            let g = cfg.cartesian;
            let mut sorted = maps[0].gamma().to_vec();
            sorted.sort_by(f32::total_cmp);
            let seg = radar_ism::render::segmentation_rgba(&radar_ism::render::segment::classify(
                maps[0].p(),
                maps[0].gamma(),
                sorted[sorted.len() / 2],
            ));
            let cfar = CartesianMap::new(g, masks.detected.iter().map(|&d| d as u8).collect())?;
            let row = figures::Picture::row(&[
                figures::cartesian_radar(&sampler, &polar)?,
                figures::heat_map(&g, maps[0].p(), radar_ism::render::Colormap::Greys, 0.0, 1.0)?
                    .mask_outside(&sampler.inside),
                figures::heat_map(
                    &g,
                    maps[0].gamma(),
                    radar_ism::render::Colormap::Inferno,
                    0.0,
                    2.0,
                )?
                .mask_outside(&sampler.inside),
                figures::Picture { width: g.width, height: g.height, rgba: seg }
                    .mask_outside(&sampler.inside),
                figures::binary_map(&cfar)?.mask_outside(&sampler.inside),
            ])?;
            write_atomic(&out.join(format!("{}_{stem}.png", id.replace(':', "_"))), &row.png()?)?;
        }
        let f = total.fractions();
        md.push_str(&format!(
            "| **{id}** | **all {} scans** | **{:.3}** | **{:.3}** | **{:.3}** | **{:.3}** | | **{}** |
",
            real.len(),
            f.0,
            total.first_returns_held(),
            f.1,
            f.2,
            if meets_targets(f) { "yes" } else { "no" }
        ));
        json.push(serde_json::json!({"model": id, "detections_held": f.0, "first_returns_held": total.first_returns_held(), "line_of_sight_free": f.1, "silence_occupied": f.2, "meets_targets": meets_targets(f), "counts": total, "scans": per_scan}));
        by_zone.push((format!("{id}, real scans"), total));
    }
    md.push_str("
Pictures: `MODEL_SCAN.png` = scan (Cartesian, 0.3 m), p, gamma (0 to 2), segmentation at the median gamma (occupied / free / unknown), strict CA-CFAR detections.
");
    if sim_count > 0 {
        let (table, sim_json, sim_rows) = proxies_on_simulated_frames(&zoo, models, sim_count)?;
        md.push_str(&table);
        json.push(sim_json);
        by_zone.extend(sim_rows.into_iter().map(|(id, c)| (format!("{id}, simulated"), c)));
    }
    md.push_str(&first_returns_by_zone_table(&by_zone));
    write_atomic(&out.join("real-eval.md"), md.as_bytes())?;
    write_atomic(
        &out.join("real-eval.json"),
        serde_json::to_string_pretty(&json).expect("json").as_bytes(),
    )?;
    print!("{md}");
    Ok(())
}

/// Proxy counts by the map they score.
type NamedCounts = Vec<(String, radar_ism::proxy::ProxyCounts)>;

/// The same proxies on simulated Oxford frames, for the models and for two maps that know the
/// world: the true occupancy and the lidar's occupied labels (p = 1 there, 0 elsewhere). What
/// the truth scores is what a model that is right about the world can reach on these checks.
fn proxies_on_simulated_frames(
    zoo: &radar_ism::zoo::Zoo,
    models: &str,
    count: usize,
) -> Result<(String, serde_json::Value, NamedCounts)> {
    use radar_ism::proxy::{ProxyCounts, ProxyMasks};
    let mut cfg = SimConfig::default();
    cfg.sensor.layouts = vec![radar_ism::navtech::Layout::Oxford];
    let data = radar_ism::sim::Dataset::new(cfg, radar_ism::sim::Split::Test, 0)?;
    let frames: Vec<radar_ism::sim::Frame> =
        (0..count).map(|i| data.frame(i)).collect::<Result<_>>()?;
    let mut rows: Vec<(String, ProxyCounts)> = vec![
        ("truth".into(), ProxyCounts::default()),
        ("lidar labels".into(), ProxyCounts::default()),
    ];
    let sampler = PolarToCartesian::paper();
    let masks: Vec<ProxyMasks> = frames
        .iter()
        .map(|f| {
            ProxyMasks::of(
                f.native.as_ref().ok_or_else(|| {
                    Error::data("a simulated Oxford frame without its native scan")
                })?,
                &sampler,
            )
        })
        .collect::<Result<_>>()?;
    for (f, m) in frames.iter().zip(&masks) {
        let truth: Vec<f32> = f.truth.iter().map(|&t| t as f32).collect();
        let labels: Vec<f32> = f
            .labels
            .iter()
            .zip(&f.observability)
            .map(|(&l, &o)| {
                (o == radar_ism::sim::lidar::observability::OBSERVED && l == 1) as u8 as f32
            })
            .collect();
        rows[0].1.merge(&ProxyCounts::of(&truth, m));
        rows[1].1.merge(&ProxyCounts::of(&labels, m));
    }
    for id in model_ids(models)? {
        let m = zoo.model(id)?;
        let mut total = ProxyCounts::default();
        for (f, mask) in frames.iter().zip(&masks) {
            let maps = radar_ism::zoo::infer_scans(&m, &[&f.scan])?;
            total.merge(&ProxyCounts::of(maps[0].p(), mask));
        }
        rows.push((id.to_string(), total));
    }
    let mut md = format!(
        "
## The same checks on {count} simulated test frames (Oxford sensor), where the world is known

`truth` is the true occupancy and `lidar labels` the cells the lidar labels occupied, each as a map with p = 1 there: what a map that is right about the world scores on these checks.

| map | strict-CFAR cells occupied | first returns occupied | line of sight not occupied | silent cells occupied |
|---|---|---|---|---|
"
    );
    let mut json = Vec::new();
    for (id, c) in &rows {
        let f = c.fractions();
        md.push_str(&format!(
            "| {id} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
            f.0,
            c.first_returns_held(),
            f.1,
            f.2
        ));
        json.push(serde_json::json!({"map": id, "detections_held": f.0, "first_returns_held": c.first_returns_held(), "line_of_sight_free": f.1, "silence_occupied": f.2, "counts": c}));
    }
    Ok((
        md,
        serde_json::json!({"simulated_reference": {"frames": count, "split": "test", "sensor": "oxford", "rows": json}}),
        rows,
    ))
}

/// Where the first returns lie and how many of each zone (range band, along the vehicle's
/// axis or across it) a map holds, real scans and simulated frames side by side: a model that
/// holds fewer real first returns in every zone transfers worse; one that holds as many per
/// zone but fewer overall meets real first returns where it holds any scan's less.
fn first_returns_by_zone_table(rows: &NamedCounts) -> String {
    use radar_ism::proxy::{ALONG_DEG, FREE_P, OCCUPIED_P, ZONES, zone_name};
    let names: Vec<String> = (0..ZONES).map(zone_name).collect();
    let header = format!("| map, data | {} |\n|---|{}\n", names.join(" | "), "---|".repeat(ZONES));
    let fractions: Vec<_> = rows.iter().map(|(id, c)| (id, c.first_returns_by_zone())).collect();
    let table = |what: &dyn Fn(&radar_ism::proxy::ZoneFractions) -> f64| {
        let mut md = header.clone();
        for (id, zones) in &fractions {
            // A zone without first-return cells has no fraction: a dash, not NaN.
            let cells: Vec<String> = zones
                .iter()
                .map(what)
                .map(|f| if f.is_finite() { format!("{f:.3}") } else { "-".into() })
                .collect();
            md.push_str(&format!("| {id} | {} |\n", cells.join(" | ")));
        }
        md
    };
    format!(
        "\n## First returns by zone\n\nZones: range bands, \"along\" within {ALONG_DEG} degrees of ahead or behind (the street, its facades at a grazing angle), \"across\" the rest. The share of the first-return cells in each zone:\n\n{}\nThe fraction of each zone's first-return cells called occupied (p > {OCCUPIED_P}):\n\n{}\nThe fraction called free (p < {FREE_P}, ROS map_server's `free_thresh`; the truth is free in many first-return cells too, where the beam smears a return across azimuth into the free space beside it):\n\n{}",
        table(&|z| z.share),
        table(&|z| z.occupied),
        table(&|z| z.free)
    )
}

/// Today's date (UTC) as YYYY-MM-DD, for the provenance lines of results.
fn today() -> String {
    let days = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() / 86_400)
        .unwrap_or(0) as i64;
    // Civil-from-days (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    format!("{:04}-{m:02}-{d:02}", era * 400 + yoe + (m <= 2) as i64)
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Probit { mu, gamma, samples, seed } => {
            let q = probit::quadrature(mu, gamma)?;
            let a = probit::analytic(mu, gamma);
            let mc = probit::monte_carlo(mu, gamma, samples, seed)?;
            report!("mu = {mu}, gamma = {gamma}");
            report!(
                "analytic   sigmoid(mu / sqrt(1 + pi gamma^2 / 8)) = {a:.6}  (error {:+.2e})",
                a - q
            );
            report!(
                "monte-carlo ({samples} samples, seed {seed})       = {mc:.6}  (error {:+.2e})",
                mc - q
            );
            report!("quadrature (true integral)                        = {q:.6}");
        }
        Command::Simulate { data, out, png, export: None } => simulate(&data, &out, png)?,
        Command::Simulate { data, out, export: Some(kind), .. } => export(&data, kind, &out)?,
        Command::Label {
            dataset,
            src,
            out,
            sweeps,
            band_below,
            band_above,
            rule,
            obstacle_min_height,
            shard,
            shards,
            calib,
        } => {
            let shard = if shard == "env" {
                radar_ism::shards::from_environment(shards)?
            } else {
                shard.parse()?
            };
            let rule = radar_ism::labels::LabelRule {
                kind: rule,
                obstacle_min_height_m: obstacle_min_height,
                band_below_m: band_below,
                band_above_m: band_above,
                ..radar_ism::labels::LabelRule::paper(SimConfig::default().polar.max_range_m())
            };
            label(dataset, &src, &out, sweeps, rule, shard, calib.as_deref())?
        }
        Command::Merge { dir } => merge(&dir)?,
        Command::TuneBaselines { count, seed, out } => tune_baselines(count, seed, &out)?,
        Command::Eval { data } => eval(&data)?,
        Command::Town { split, seed, drive, cell, out } => {
            if !(cell.is_finite() && (0.1..=10.0).contains(&cell)) {
                return Err(Error::param("cell", "metres per pixel in [0.1, 10]", cell));
            }
            let sim = Dataset::new(SimConfig::default(), split, seed)?.drive(drive)?;
            let route: Vec<[f64; 2]> =
                (0..sim.len()).map(|k| sim.pose(k)).map(|p| [p.x_m, p.y_m]).collect();
            let w = sim.world();
            write_atomic(&out, &figures::town_plan(w, &sim.config().lidar, &route, cell)?.png()?)?;
            radar_ism::note!(
                "wrote {}: {:?} town, {} built-over street segments (T junctions), {} roundabouts, {} frames of route",
                out.display(),
                w.style,
                w.closures().len(),
                w.roundabouts().len(),
                route.len()
            );
        }
        Command::Cart { scan, out, resolution, width, range_resolution } => {
            let s = NavtechScan::decode_png(&radar_ism::error::read_file(&scan)?, range_resolution)
                .map_err(|e| Error::data(format!("{}: {e}", scan.display())))?;
            let img = s.to_cartesian(resolution, width, true)?;
            let bytes: Vec<u8> =
                img.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
            write_atomic(&out, &radar_ism::render::png_grey(width, width, &bytes)?)?;
            radar_ism::note!("wrote {} ({width} x {width} px of {resolution} m)", out.display());
        }
        Command::Infer { scans, out, model, models, range_resolution, shard, shards } => {
            let shard = if shard == "env" {
                radar_ism::shards::from_environment(shards)?
            } else {
                shard.parse()?
            };
            infer(&scans, &out, &model, &models, range_resolution, shard)?
        }
        Command::Realism { real, sim_count, config, out, range_resolution } => {
            realism(&real, sim_count, config.as_deref(), &out, range_resolution)?
        }
        Command::Robustness { split, seed, count, models, index, out } => {
            robustness(split, seed, count, &models, &index, &out)?
        }
        Command::RealEval { real, models, index, out, range_resolution, sim_count } => {
            real_eval(&real, &models, &index, &out, range_resolution, sim_count)?
        }
        Command::Map {
            scans,
            poses,
            out,
            models,
            model,
            cell,
            gamma_max,
            hit_p,
            free_margin,
            plain,
            range_resolution,
        } => map_drive(
            &scans,
            &poses,
            &out,
            &models,
            model.as_deref(),
            cell,
            (gamma_max, hit_p, free_margin, plain),
            range_resolution,
        )?,
        Command::MapEval { args } => map_eval(&args)?,
        Command::Plan { config } => {
            let plan = radar_ism::model::IsmConfig::load(&config)?.plan()?;
            report!(
                "{}",
                serde_json::to_string_pretty(&plan).map_err(|e| Error::data(e.to_string()))?
            );
        }
        Command::PlotTraining { metrics, out, from_frames, against } => {
            plot_training(&metrics, &out, from_frames, against)?
        }
        Command::Train {
            variant,
            out,
            minutes,
            batch,
            omega,
            alpha,
            samples,
            lr,
            epoch_frames,
            backend,
            seed,
            init,
            data,
            data_fraction,
            augment,
            trainer,
            label_rule,
            validation_frames,
        } => {
            let mut cfg =
                radar_ism::train::TrainConfig::new(radar_ism::model::IsmConfig::variant(&variant)?);
            cfg.minutes = minutes;
            cfg.batch = batch;
            cfg.loss = radar_ism::loss::LossConfig { samples, alpha, omega };
            cfg.learning_rate = lr;
            cfg.epoch_frames = epoch_frames;
            cfg.backend = backend;
            cfg.seed = seed;
            cfg.init = init;
            cfg.data = data;
            cfg.data_fraction = data_fraction;
            cfg.augment = augment;
            cfg.trainer = trainer;
            cfg.sim.lidar.label_rule = label_rule;
            cfg.validation_frames = validation_frames;
            let w = radar_ism::train::train(&cfg, &out)?;
            radar_ism::note!("weights written to {}", w.display());
        }
    }
    Ok(())
}

pub fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            radar_ism::note!("error: {e}");
            // sysexits(3): a bad argument is a usage error (as clap's own), bad input is
            // EX_DATAERR, a failed file or stream EX_IOERR.
            ExitCode::from(match e.fault() {
                radar_ism::error::Fault::Caller => 2,
                radar_ism::error::Fault::Data => 65,
                radar_ism::error::Fault::Environment => 74,
            })
        }
    }
}
