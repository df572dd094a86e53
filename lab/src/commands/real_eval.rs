//! `radar-ism-lab real-eval`: label-free checks of models on real Navtech scans (strict CFAR
//! detections held, line of sight free, silence not occupied), the same checks on simulated
//! frames where the world is known, and a picture of every scan, into OUT.

use crate::real::{ModelsArg, RealArg, read_real_scans};
use radar_ism::files::write_atomic;
use radar_ism::geometry::{CartesianMap, PolarScan, PolarToCartesian};
use radar_ism::model::IsmMap;
use radar_ism::proxy::{ProxyCounts, ProxyMasks, meets_targets};
use radar_ism::render::Colormap;
use radar_ism::sim::{Dataset, Frame, SimConfig, Split};
use radar_ism::zoo::Zoo;
use radar_ism::{Error, Result, figures};
use radar_ism_cli::args::{IndexArg, RangeResolutionArg};
use radar_ism_cli::report::{self, Table};
use std::path::{Path, PathBuf};

/// Which scans and models.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    real: RealArg,
    #[command(flatten)]
    models: ModelsArg,
    #[command(flatten)]
    index: IndexArg,
    /// Output folder.
    #[arg(long, default_value = "results/real")]
    out: PathBuf,
    #[command(flatten)]
    range: RangeResolutionArg,
    /// Also check this many simulated test frames of the Oxford sensor, where the truth
    /// and the lidar labels are known and can be put through the same checks: what a model
    /// that knew the world would score (0: none).
    #[arg(long, default_value_t = 24)]
    sim_count: usize,
}

/// Proxy counts by the map they score.
type NamedCounts = Vec<(String, ProxyCounts)>;

/// `0.123`, or `**0.123**` for a table's total row.
fn number(v: f64, bold: bool) -> String {
    if bold { format!("**{v:.3}**") } else { format!("{v:.3}") }
}

/// Runs `real-eval`.
pub fn run(a: &Args) -> Result<()> {
    let (real_dir, out, sim_count, models) = (&a.real.real, &a.out, a.sim_count, &a.models.models);
    if sim_count > 10_000 {
        return Err(Error::param("sim-count", "0 to 10000 frames", sim_count));
    }
    let ids = a.models.ids()?;
    let real = read_real_scans(real_dir, a.range.range_resolution)?;
    let zoo = Zoo::load(&a.index.index)?;
    radar_ism::files::create_folder(out)?;
    let mut md = format!(
        "# Label-free checks on {} real scans ({})\n\nCommand: `radar-ism-lab real-eval --real {} --models {models} --out {} --sim-count {sim_count}`, {}. {TARGETS}\n\n",
        real.len(),
        real_dir.display(),
        real_dir.display(),
        out.display(),
        report::today()
    );
    let mut table = Table::new(&[
        "model",
        "scan",
        "strict-CFAR cells occupied",
        "first returns occupied",
        "line of sight not occupied",
        "silent cells occupied",
        "mean p",
        "targets met",
    ]);
    let mut json = Vec::new();
    let mut by_zone: NamedCounts = Vec::new();
    for id in &ids {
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
            table.push([
                id.to_string(),
                stem.clone(),
                number(f.0, false),
                number(counts.first_returns_held(), false),
                number(f.1, false),
                number(f.2, false),
                number(mean_p, false),
                if meets_targets(f) { "yes" } else { "no" }.to_string(),
            ]);
            per_scan.push(serde_json::json!({"scan": stem, "detections_held": f.0, "first_returns_held": counts.first_returns_held(), "line_of_sight_free": f.1, "silence_occupied": f.2, "mean_p": mean_p, "counts": counts}));
            let picture = out.join(format!("{}_{stem}.png", id.replace(':', "_")));
            scan_picture(&picture, &sampler, &polar, &maps[0], &masks)?;
        }
        let f = total.fractions();
        table.push([
            format!("**{id}**"),
            format!("**all {} scans**", real.len()),
            number(f.0, true),
            number(total.first_returns_held(), true),
            number(f.1, true),
            number(f.2, true),
            String::new(),
            format!("**{}**", if meets_targets(f) { "yes" } else { "no" }),
        ]);
        json.push(serde_json::json!({"model": id, "detections_held": f.0, "first_returns_held": total.first_returns_held(), "line_of_sight_free": f.1, "silence_occupied": f.2, "meets_targets": meets_targets(f), "counts": total, "scans": per_scan}));
        by_zone.push((format!("{id}, real scans"), total));
    }
    md.push_str(&table.to_string());
    md.push_str("\nPictures: `MODEL_SCAN.png` = scan (Cartesian, 0.3 m), p, gamma (0 to 2), segmentation at the median gamma (occupied / free / unknown), strict CA-CFAR detections.\n");
    if sim_count > 0 {
        let (table, sim_json, sim_rows) = proxies_on_simulated_frames(&zoo, &ids, sim_count)?;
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
    report::text(&md)
}

/// What the columns mean and the targets they are held to.
const TARGETS: &str = "Occupied means p > 0.65. Targets (issue 15): strict-CFAR cells called occupied >= 0.70, line-of-sight cells not occupied >= 0.80, silent cells occupied < 0.10. First returns: the strict-CFAR cells of the first detection on each azimuth, the surfaces a lidar beside the radar would mostly see (no target; further detections lie behind a first return, where a model trained on lidar labels answers unknown).";

/// A scan's row of pictures: the scan, p, gamma, segmentation at the median gamma, and the
/// strict CA-CFAR detections.
fn scan_picture(
    path: &Path,
    sampler: &PolarToCartesian,
    polar: &PolarScan,
    map: &IsmMap,
    masks: &ProxyMasks,
) -> Result<()> {
    let g = sampler.cartesian;
    let mut sorted = map.gamma().to_vec();
    sorted.sort_by(f32::total_cmp);
    let seg = radar_ism::render::segmentation_rgba(&radar_ism::render::segment::classify(
        map.p(),
        map.gamma(),
        sorted[sorted.len() / 2],
    ));
    let cfar = CartesianMap::new(g, masks.detected.iter().map(|&d| d as u8).collect())?;
    let inside = &sampler.inside;
    let row = figures::Picture::row(&[
        figures::cartesian_radar(sampler, polar)?,
        figures::heat_map(&g, map.p(), Colormap::Greys, 0.0, 1.0)?.mask_outside(inside),
        figures::heat_map(&g, map.gamma(), Colormap::Inferno, 0.0, 2.0)?.mask_outside(inside),
        figures::Picture { width: g.width, height: g.height, rgba: seg }.mask_outside(inside),
        figures::binary_map(&cfar)?.mask_outside(inside),
    ])?;
    write_atomic(path, &row.png()?)
}

/// The same proxies on simulated Oxford frames, for the models and for two maps that know the
/// world: the true occupancy and the lidar's occupied labels (p = 1 there, 0 elsewhere). What
/// the truth scores is what a model that is right about the world can reach on these checks.
fn proxies_on_simulated_frames(
    zoo: &Zoo,
    ids: &[&str],
    count: usize,
) -> Result<(String, serde_json::Value, NamedCounts)> {
    let mut cfg = SimConfig::default();
    cfg.sensor.layouts = vec![radar_ism::navtech::Layout::Oxford];
    let data = Dataset::new(cfg, Split::Test, 0)?;
    let frames: Vec<Frame> = (0..count).map(|i| data.frame(i)).collect::<Result<_>>()?;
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
    for id in ids {
        let m = zoo.model(id)?;
        let mut total = ProxyCounts::default();
        for (f, mask) in frames.iter().zip(&masks) {
            let maps = radar_ism::zoo::infer_scans(&m, &[&f.scan])?;
            total.merge(&ProxyCounts::of(maps[0].p(), mask));
        }
        rows.push((id.to_string(), total));
    }
    let mut table = Table::new(&[
        "map",
        "strict-CFAR cells occupied",
        "first returns occupied",
        "line of sight not occupied",
        "silent cells occupied",
    ]);
    let mut json = Vec::new();
    for (id, c) in &rows {
        let f = c.fractions();
        let held = c.first_returns_held();
        table.push([
            id.clone(),
            number(f.0, false),
            number(held, false),
            number(f.1, false),
            number(f.2, false),
        ]);
        json.push(serde_json::json!({"map": id, "detections_held": f.0, "first_returns_held": held, "line_of_sight_free": f.1, "silence_occupied": f.2, "counts": c}));
    }
    let md = format!(
        "\n## The same checks on {count} simulated test frames (Oxford sensor), where the world is known\n\n{KNOWN_WORLD}\n\n{table}"
    );
    Ok((
        md,
        serde_json::json!({"simulated_reference": {"frames": count, "split": "test", "sensor": "oxford", "rows": json}}),
        rows,
    ))
}

/// What the simulated table's two reference maps are.
const KNOWN_WORLD: &str = "`truth` is the true occupancy and `lidar labels` the cells the lidar labels occupied, each as a map with p = 1 there: what a map that is right about the world scores on these checks.";

/// Why the truth is free in first-return cells too.
const FREE_NOTE: &str = "ROS map_server's `free_thresh`; the truth is free in many first-return cells too, where the beam smears a return across azimuth into the free space beside it";

/// Where the first returns lie and how many of each zone (range band, along the vehicle's
/// axis or across it) a map holds, real scans and simulated frames side by side: a model that
/// holds fewer real first returns in every zone transfers worse; one that holds as many per
/// zone but fewer overall meets real first returns where it holds any scan's less.
fn first_returns_by_zone_table(rows: &NamedCounts) -> String {
    use radar_ism::proxy::{ALONG_DEG, FREE_P, OCCUPIED_P, ZONES, zone_name};
    let header: Vec<String> =
        std::iter::once("map, data".to_string()).chain((0..ZONES).map(zone_name)).collect();
    let fractions: Vec<_> = rows.iter().map(|(id, c)| (id, c.first_returns_by_zone())).collect();
    let table = |what: &dyn Fn(&radar_ism::proxy::ZoneFractions) -> f64| {
        let mut t = Table::new(&header);
        for (id, zones) in &fractions {
            // A zone without first-return cells has no fraction: a dash, not NaN.
            let cells = zones
                .iter()
                .map(what)
                .map(|f| if f.is_finite() { format!("{f:.3}") } else { "-".into() });
            t.push(std::iter::once(id.to_string()).chain(cells));
        }
        t
    };
    let zones = format!(
        "Zones: range bands, \"along\" within {ALONG_DEG} degrees of ahead or behind (the street, its facades at a grazing angle), \"across\" the rest."
    );
    let share = table(&|z| z.share);
    let mut md = format!(
        "\n## First returns by zone\n\n{zones} The share of the first-return cells in each zone:\n\n{share}\n"
    );
    md.push_str(&format!(
        "The fraction of each zone's first-return cells called occupied (p > {OCCUPIED_P}):\n\n{}\n",
        table(&|z| z.occupied)
    ));
    md.push_str(&format!(
        "The fraction called free (p < {FREE_P}, {FREE_NOTE}):\n\n{}",
        table(&|z| z.free)
    ));
    md
}
