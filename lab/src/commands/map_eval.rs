//! `radar-ism-lab map-eval`: whole simulated drives fused into maps (deep ISM, CFAR beam ISM,
//! lidar labels) with the binary Bayes filter and scored against the town's true occupancy;
//! the experiment rows (gamma cuts, hits win, margins, decay, unclamped log-odds, pose
//! errors) are options. Table, JSON and pictures in OUT; the report is
//! [`super::map_eval_report`]'s.

use super::map_eval_report::{self, Summary};
use radar_ism::cfar::CaCfar;
use radar_ism::files::write_atomic;
use radar_ism::geometry::PolarToCartesian;
use radar_ism::labels::RuleKind;
use radar_ism::mapping::eval::{
    Drive, Fusion, MapCounts, PoseNoise, ScoreIntervals, Source, Thresholds, drive_intervals,
    tune_beam,
};
use radar_ism::mapping::{BeamModel, FusionRule, MapperConfig};
use radar_ism::sim::{Dataset, SimConfig, Split};
use radar_ism::zoo::DeepModel;
use radar_ism::{Error, Result, figures};
use radar_ism_cli::args::IndexArg;
use radar_ism_cli::inputs::load_cfar_1d;
use radar_ism_cli::progress;
use radar_ism_cli::report::{self, list_flag};
use std::path::PathBuf;

/// Which drives `map-eval` fuses and how.
#[derive(clap::Args, Clone)]
pub struct Args {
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
    #[command(flatten)]
    index: IndexArg,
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
    /// Also fuse the deep ISM with no free evidence beyond the first ISM cell above each of
    /// these p on a bearing (`MapperConfig::occlusion_p`; comma-separated), alone, with each
    /// `--gamma-max`, and with hits winning and each `--free-margin` where `--hit-p` is given.
    #[arg(long, value_delimiter = ',')]
    occlusion_p: Vec<f32>,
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
    #[arg(long, value_delimiter = ',', num_args = 1..=4)]
    pose_noise: Vec<f64>,
    /// The lidar labels' rule (the "lidar labels" map; what the truth is, is the simulator's).
    #[arg(long, default_value = "paper")]
    label_rule: RuleKind,
    /// Also fuse the true occupancy as a perfect range sensor at the radar's bins would see it
    /// (free up to the first object on each bearing, occupied there, p as the lidar map's):
    /// the ceiling of free space for maps that stop their free evidence at the first object.
    #[arg(long)]
    line_of_sight: bool,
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

/// A map of the table: its name, source, how it is fused, and whether it is drawn.
pub(super) type MapRow<'a> = (String, Source<'a>, Fusion, bool);

/// The bound of the log-odds of the "unclamped" rows.
const UNCLAMPED: [f32; 2] = [-50.0, 50.0];

/// The name of the `--line-of-sight` row.
pub(super) const LINE_OF_SIGHT_ROW: &str = "line of sight of the truth (a perfect range sensor)";

/// The row of the CFAR beam map, which the deep maps are paired against.
pub(super) const CFAR_ROW: usize = 1;

/// The options' errors, said before any drive is simulated.
fn validate(a: &Args) -> Result<()> {
    for (name, n) in [("drives", a.drives), ("tune-drives", a.tune_drives)] {
        if !(1..=1000).contains(&n) {
            return Err(Error::param(name, "1 to 1000", n));
        }
    }
    for &o in &a.occlusion_p {
        let rule = FusionRule { occlusion_p: Some(o), ..Default::default() };
        rule.apply(MapperConfig::default())?;
    }
    // A margin is kept round hits.
    for &m in &a.free_margin {
        let Some(h) = a.hit_p else {
            return Err(Error::param(
                "free-margin",
                "--hit-p as well (a margin is kept round hits)",
                format!("{:?}", a.free_margin),
            ));
        };
        let rule = FusionRule { hit_p: Some(h), free_margin_m: m, ..Default::default() };
        rule.apply(MapperConfig::default())?;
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
    if let Some(&d) = a.decay.iter().find(|d| !(d.is_finite() && (0.0..1.0).contains(*d))) {
        return Err(Error::param("decay", "fractions in [0, 1) per frame", d));
    }
    let in_range = a.pose_noise.iter().all(|v| v.is_finite() && (0.0..=10.0).contains(v));
    if !in_range || !matches!(a.pose_noise.len(), 0 | 4) {
        return Err(Error::param(
            "pose-noise",
            "four numbers in [0, 10]: drift, deg per 100 m, jitter m, jitter deg",
            format!("{:?}", a.pose_noise),
        ));
    }
    Ok(())
}

/// The maps of the table: the lidar, CFAR and deep maps, the model's own fusion, then the rows
/// the options ask for (each experiment given a CFAR row and a deep row).
fn map_rows<'a>(
    a: &Args,
    model_id: &str,
    deep: &'a DeepModel,
    cfar: CaCfar,
    beam: BeamModel,
    bounds: Option<[f32; 2]>,
    own: Fusion,
) -> Vec<MapRow<'a>> {
    let lidar = BeamModel { p_occ: 0.9, p_free: 0.2, later_detections: false };
    let plain = Fusion::default();
    let cfar_beam = || Source::Beam { detector: cfar, model: beam };
    let mut rows: Vec<MapRow<'a>> = vec![
        ("lidar labels".into(), Source::Lidar(lidar), plain, true),
        ("CFAR beam ISM".into(), cfar_beam(), plain, true),
        (model_id.to_string(), Source::Deep(deep), plain, true),
    ];
    if a.line_of_sight {
        rows.push((LINE_OF_SIGHT_ROW.into(), Source::LineOfSight(lidar), plain, false));
    }
    // The map `radar-ism map` writes with this model: its own fusion from index.json.
    if own != plain {
        let name = format!("{model_id} as `radar-ism map` fuses it ({})", describe_fusion(&own));
        rows.push((name, Source::Deep(deep), own, true));
    }
    for &g in &a.gamma_max {
        let how = Fusion { gamma_max: Some(g), ..plain };
        rows.push((format!("{model_id} (gamma <= {g})"), Source::Deep(deep), how, true));
    }
    if let Some([lo, hi]) = bounds {
        let bounded = Fusion { p_bounds: bounds, ..plain };
        let said = format!("{model_id}, p bounded to [{lo}, {hi}]");
        rows.push((said.clone(), Source::Deep(deep), bounded, true));
        for &g in &a.gamma_max {
            let how = Fusion { gamma_max: Some(g), ..bounded };
            rows.push((format!("{said}, gamma <= {g}"), Source::Deep(deep), how, false));
        }
    }
    let mut experiments: Vec<(String, Fusion)> = Vec::new();
    if let Some(h) = a.hit_p {
        let hits = Fusion { hit_p: Some(h), ..plain };
        let said = format!("hits win above p {h}");
        rows.push((format!("CFAR beam ISM, {said}"), cfar_beam(), hits, false));
        rows.push((format!("{model_id}, {said}"), Source::Deep(deep), hits, true));
        for &g in &a.gamma_max {
            let how = Fusion { gamma_max: Some(g), ..hits };
            rows.push((
                format!("{model_id}, {said}, gamma <= {g}"),
                Source::Deep(deep),
                how,
                false,
            ));
        }
        for &m in &a.free_margin {
            let margin = Fusion { free_margin_m: m, ..hits };
            let said = format!("hits win above p {h}, no free within {m} m of a hit");
            for &g in &a.gamma_max {
                let how = Fusion { gamma_max: Some(g), ..margin };
                let name = format!("{model_id}, {said}, gamma <= {g}");
                rows.push((name, Source::Deep(deep), how, false));
            }
            // (Its CFAR and plain deep rows with the experiments below.)
            experiments.push((said, margin));
        }
    }
    for &o in &a.occlusion_p {
        let shadows = Fusion { occlusion_p: Some(o), ..plain };
        let said = format!("no free beyond the first hit above p {o}");
        rows.push((format!("{model_id}, {said}"), Source::Deep(deep), shadows, true));
        let mut variants = vec![(said.clone(), shadows)];
        if let Some(h) = a.hit_p {
            let hits = Fusion { hit_p: Some(h), ..shadows };
            let said = format!("{said}, hits win above p {h}");
            rows.push((format!("{model_id}, {said}"), Source::Deep(deep), hits, false));
            variants.push((said.clone(), hits));
            for &m in &a.free_margin {
                let margin = Fusion { free_margin_m: m, ..hits };
                let said = format!("{said}, no free within {m} m of a hit");
                rows.push((format!("{model_id}, {said}"), Source::Deep(deep), margin, false));
                variants.push((said, margin));
            }
        }
        for (said, how) in variants {
            for &g in &a.gamma_max {
                let how = Fusion { gamma_max: Some(g), ..how };
                let name = format!("{model_id}, {said}, gamma <= {g}");
                rows.push((name, Source::Deep(deep), how, false));
            }
        }
    }
    // What clamping, decay and pose errors do, to moving objects' trails (the ghosts column)
    // above all.
    if a.unclamped {
        experiments.push(("log-odds unclamped".into(), Fusion { clamp: Some(UNCLAMPED), ..plain }));
    }
    for &d in &a.decay {
        experiments.push((format!("decay {d} per frame"), Fusion { decay: d, ..plain }));
    }
    if let [drift, heading, jitter_m, jitter_deg] = a.pose_noise[..] {
        let noise = PoseNoise {
            drift,
            heading_drift_deg_per_100m: heading,
            jitter_m,
            jitter_deg,
            seed: a.seed,
        };
        let said = format!(
            "poses with {} % drift, {heading} deg / 100 m, jitter {jitter_m} m / {jitter_deg} deg",
            drift * 100.0
        );
        experiments.push((said, Fusion { pose_noise: Some(noise), ..plain }));
    }
    for (name, how) in experiments {
        rows.push((format!("CFAR beam ISM, {name}"), cfar_beam(), how, false));
        rows.push((format!("{model_id}, {name}"), Source::Deep(deep), how, false));
    }
    rows
}

/// A model's own fusion in words, as the table's rows say it.
fn describe_fusion(f: &Fusion) -> String {
    let mut parts = Vec::new();
    if let Some(h) = f.hit_p {
        parts.push(format!("hits win above p {h}"));
    }
    if f.free_margin_m > 0.0 {
        parts.push(format!("no free within {} m of a hit", f.free_margin_m));
    }
    if let Some(o) = f.occlusion_p {
        parts.push(format!("no free beyond the first hit above p {o}"));
    }
    if let Some(g) = f.gamma_max {
        parts.push(format!("gamma <= {g}"));
    }
    parts.join(", ")
}

/// The command line that made the result, as its files record it.
fn command_line(a: &Args, model_id: &str) -> String {
    format!(
        "radar-ism-lab map-eval --split {} --seed {} --drives {} --frames {} --tune-drives {} --cell {} --model {model_id}{}{}{}{}{}{}{}{}{}{} --out {}",
        a.split,
        a.seed,
        a.drives,
        a.frames,
        a.tune_drives,
        a.cell,
        list_flag("gamma-max", &a.gamma_max),
        list_flag("hit-p", a.hit_p.as_slice()),
        list_flag("free-margin", &a.free_margin),
        list_flag("occlusion-p", &a.occlusion_p),
        if a.label_rule == RuleKind::Paper {
            String::new()
        } else {
            format!(" --label-rule {}", a.label_rule)
        },
        list_flag("decay", &a.decay),
        if a.unclamped { " --unclamped" } else { "" },
        if a.line_of_sight { " --line-of-sight" } else { "" },
        list_flag("pose-noise", &a.pose_noise),
        list_flag("resamples", &[a.resamples]),
        a.out.display()
    )
}

/// Runs `map-eval`.
pub fn run(a: &Args) -> Result<()> {
    use radar_ism::mapping::eval::{beam_candidates, bound_candidates, tune_bounds};
    validate(a)?;
    let cfar = load_cfar_1d(&a.baselines)?;
    let zoo = radar_ism::zoo::Zoo::load(&a.index.index)?;
    let model_id = a.model.clone().unwrap_or_else(|| zoo.map_method_id());
    let deep = zoo.model(&model_id)?;
    let mut cfg = SimConfig::default();
    cfg.lidar.label_rule = a.label_rule;
    let sampler = PolarToCartesian::new(cfg.polar, cfg.cartesian);
    let t = Thresholds::default();
    radar_ism::files::create_folder(&a.out)?;
    // The CFAR beam model, tuned on training drives as the detectors were.
    let train = Dataset::new(cfg.clone(), Split::Train, 0)?;
    let bar = progress::bar(a.tune_drives, "simulating training drives");
    let tuning: Vec<Drive> = (0..a.tune_drives)
        .map(|d| {
            let drive = Drive::simulate(&train.drive(d)?, a.frames.min(20), a.cell);
            bar.inc(1);
            drive
        })
        .collect::<Result<_>>()?;
    bar.finish();
    let bar = progress::bar(beam_candidates().len(), "tuning the CFAR beam model");
    let (beam, tuned) = tune_beam(&tuning, cfar, &sampler, t, &|| bar.inc(1))?;
    bar.finish();
    // The deep ISM's bounds on p, tuned on the same drives by the same objective.
    let tuning_isms: Vec<_> =
        tuning.iter().map(|d| d.isms(&Source::Deep(&deep), &sampler)).collect::<Result<_>>()?;
    let bar = progress::bar(bound_candidates().len(), "tuning the deep ISM's bounds");
    let (bounds, bounds_tuned) = tune_bounds(&tuning, &tuning_isms, t, &|| bar.inc(1))?;
    bar.finish();
    drop((tuning, tuning_isms));
    let own = Fusion::from(zoo.map_fusion(&model_id)?);
    let plain = Fusion::default();
    let rows = map_rows(a, &model_id, &deep, cfar, beam, bounds, own);
    // The maps whose errors are drawn (`driveK_errors.png`): the CFAR beam map and the deep
    // map of the best fusion asked for (hits win, the first gamma cut).
    // (The model's own fusion where it has one and no hits-win rows were asked for.)
    let best_deep = if own != plain && a.hit_p.is_none() {
        own
    } else {
        Fusion { hit_p: a.hit_p, gamma_max: a.gamma_max.first().copied(), ..plain }
    };
    // Each once: the model's own fusion may also be an option's row.
    let first_row = |wanted: &dyn Fn(&Source<'_>, &Fusion) -> bool| {
        rows.iter().position(|(_, source, how, _)| wanted(source, how))
    };
    let errors_drawn: Vec<usize> = [
        first_row(&|source, how| matches!(source, Source::Beam { .. }) && *how == plain),
        first_row(&|source, how| matches!(source, Source::Deep(_)) && *how == best_deep),
    ]
    .into_iter()
    .flatten()
    .collect();
    let ds = Dataset::new(cfg.clone(), a.split, a.seed)?;
    let mut totals = vec![MapCounts::default(); rows.len()];
    let mut drive_counts: Vec<Vec<MapCounts>> = vec![Vec::new(); rows.len()];
    let mut totals_in_band = vec![MapCounts::default(); rows.len()];
    let bar = progress::bar(a.drives, "fusing drives");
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
        for (k, (_, source, how, drawn)) in rows.iter().enumerate() {
            let isms = match source {
                Source::Deep(_) => &*deep_isms.get_or_insert(drive.isms(source, &sampler)?),
                Source::Beam { .. } => &*beam_isms.get_or_insert(drive.isms(source, &sampler)?),
                Source::Lidar(_) | Source::LineOfSight(_) => &drive.isms(source, &sampler)?,
            };
            let map = drive.fuse(isms, how)?;
            let counts = drive.score(&map, t);
            totals[k].merge(&counts);
            drive_counts[k].push(counts);
            totals_in_band[k].merge(&drive.score_against(&drive.truth_in_label_band, &map, t));
            if d < a.pictures && errors_drawn.contains(&k) {
                let (p, known) = (map.probability(), map.known());
                let truth = &drive.truth;
                let e =
                    figures::map_errors(truth, &p, &known, &drive.region, (t.occupied, t.free))?;
                errors.push(e);
            }
            if d < a.pictures && *drawn {
                let (p, known) = (map.probability(), map.known());
                row.push(figures::fused_map(&grid, &p, &known, &drive.region, &trail)?);
            }
        }
        if d < a.pictures {
            let (maps, wrong) = (figures::Picture::row(&row)?, figures::Picture::row(&errors)?);
            write_atomic(&a.out.join(format!("drive{d}.png")), &maps.png()?)?;
            write_atomic(&a.out.join(format!("drive{d}_errors.png")), &wrong.png()?)?;
        }
        bar.inc(1);
    }
    bar.finish();
    let command = command_line(a, &model_id);
    let scores: Vec<_> = totals.iter().map(MapCounts::scores).collect();
    let intervals: Vec<ScoreIntervals> = drive_counts
        .iter()
        .map(|c| drive_intervals(c, None, a.resamples, a.seed))
        .collect::<Result<_>>()?;
    // Each deep map against the CFAR beam map of the same drives (the targets).
    let against_cfar: Vec<Option<ScoreIntervals>> = rows
        .iter()
        .zip(&drive_counts)
        .map(|((_, source, _, _), c)| match source {
            Source::Deep(_) => {
                drive_intervals(c, Some(&drive_counts[CFAR_ROW]), a.resamples, a.seed).map(Some)
            }
            _ => Ok(None),
        })
        .collect::<Result<_>>()?;
    let scores_in_band: Vec<_> = totals_in_band.iter().map(MapCounts::scores).collect();
    let md = map_eval_report::markdown(&Summary {
        command: &command,
        drives: a.drives,
        split: a.split,
        frames: a.frames,
        cell_m: a.cell,
        tune_drives: a.tune_drives,
        resamples: a.resamples,
        thresholds: t,
        beam,
        beam_tuned: &tuned,
        bounds,
        bounds_tuned: &bounds_tuned,
        rows: &rows,
        scores: &scores,
        intervals: &intervals,
        against_cfar: &against_cfar,
        scores_in_band: &scores_in_band,
        lidar: &cfg.lidar,
        swept: totals.first().map_or(0, |c| c.swept),
        errors_drawn: &errors_drawn,
    });
    report::text(&md)?;
    write_atomic(&a.out.join("map-eval.md"), md.as_bytes())?;
    let maps: Vec<serde_json::Value> = rows
        .iter()
        .zip(&scores)
        .zip(&scores_in_band)
        .zip(&intervals)
        .zip(&against_cfar)
        .map(|(((((name, _, how, _), s), b), i), d)| {
            serde_json::json!({"map": name, "fusion": how, "scores": s, "intervals_95": i, "minus_cfar_intervals_95": d, "scores_in_label_band": b})
        })
        .collect();
    let json = serde_json::json!({
        "command": command,
        "thresholds": t,
        "beam_model": beam,
        "beam_model_training_scores": tuned,
        "deep_p_bounds": bounds,
        "deep_p_bounds_training_scores": bounds_tuned,
        "maps": maps,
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
