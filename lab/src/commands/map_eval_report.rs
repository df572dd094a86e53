//! The report of `map-eval` (`map-eval.md`): how the maps were made, the table of every map,
//! each deep map against the CFAR beam map, the same maps against the objects in the lidar's
//! height band, and what the pictures show.

use super::map_eval::{CFAR_ROW, LINE_OF_SIGHT_ROW, MapRow};
use radar_ism::mapping::BeamModel;
use radar_ism::mapping::eval::{MapScores, ScoreIntervals, Thresholds};
use radar_ism::sim::Split;
use radar_ism::sim::lidar::LidarConfig;
use radar_ism_cli::report::{Table, signed_with_interval, today, with_interval};

/// What the report says.
pub(super) struct Summary<'a> {
    pub command: &'a str,
    pub drives: usize,
    pub split: Split,
    pub frames: usize,
    pub cell_m: f64,
    pub tune_drives: usize,
    pub resamples: usize,
    pub thresholds: Thresholds,
    pub beam: BeamModel,
    pub beam_tuned: &'a MapScores,
    pub bounds: Option<[f32; 2]>,
    pub bounds_tuned: &'a MapScores,
    pub rows: &'a [MapRow<'a>],
    pub scores: &'a [MapScores],
    pub intervals: &'a [ScoreIntervals],
    pub against_cfar: &'a [Option<ScoreIntervals>],
    pub scores_in_band: &'a [MapScores],
    pub lidar: &'a LidarConfig,
    /// Scored cells that movers covered.
    pub swept: u64,
    /// The rows whose errors `driveK_errors.png` draws.
    pub errors_drawn: &'a [usize],
}

/// The report as Markdown.
pub(super) fn markdown(s: &Summary<'_>) -> String {
    let mut md = format!(
        "# Maps of whole drives against the true occupancy\n\nCommand: `{}`, {}.\n\n",
        s.command,
        today()
    );
    md.push_str(&how_made(s));
    md.push_str(&format!("Brackets: 95 % intervals over the {} drives (a bootstrap of {} resamples drawing whole drives).\n\n", s.drives, s.resamples));
    let mut table = Table::new(&[
        "map",
        "occupied IoU",
        "free IoU",
        "truly occupied called free",
        "unknown",
        "ECE",
        "movers' cells left occupied",
    ]);
    for (((name, _, _, _), v), i) in s.rows.iter().zip(s.scores).zip(s.intervals) {
        table.push([
            name.clone(),
            with_interval(v.occupied_iou, i.occupied_iou),
            with_interval(v.free_iou, i.free_iou),
            with_interval(v.wrongly_free, i.wrongly_free),
            format!("{:.3}", v.unknown),
            format!("{:.3}", v.ece),
            format!("{:.3}", v.ghosts),
        ]);
    }
    md.push_str(&table.to_string());
    md.push_str(&against_cfar(s));
    md.push_str(&format!(
        "\nThe same maps against the objects that reach into the lidar labels' height band ({:.1} to {:.1} m above the ground: the paper's 0.7 m below to 1 m above the roof), what the ISMs learn to call occupied; lower objects (litter bins, cycle racks, railings, low walls and hedges) count as not occupied here. Same cells scored:\n\n",
        s.lidar.roof_m - s.lidar.band_below_roof_m,
        s.lidar.roof_m + s.lidar.band_above_roof_m
    ));
    let mut band = Table::new(&["map", "occupied IoU", "free IoU", "truly occupied called free"]);
    for ((name, _, _, _), v) in s.rows.iter().zip(s.scores_in_band) {
        let f = |x: f64| format!("{x:.3}");
        band.push([name.clone(), f(v.occupied_iou), f(v.free_iou), f(v.wrongly_free)]);
    }
    md.push_str(&band.to_string());
    md.push_str(&format!(
        "\nMovers' cells: the {} scored cells that traffic or a pedestrian covered in some frame of its drive and no static object covers; the last column is the fraction of them the final map calls occupied (a moving object's ghost). Unclamped: log-odds bounded to [-50, 50] instead.\n",
        s.swept
    ));
    let drawn: Vec<String> =
        s.errors_drawn.iter().map(|&k| format!("\"{}\"", s.rows[k].0)).collect();
    md.push_str(&format!("\n{PICTURES}{}{ERRORS}\n", drawn.join(", then ")));
    md
}

/// How the maps are fused, scored and tuned.
fn how_made(s: &Summary<'_>) -> String {
    let t = s.thresholds;
    let later = if s.beam.later_detections {
        ", later detections occupied too"
    } else {
        ", first detection only"
    };
    let bounds = s.bounds.map_or("none".to_string(), |[lo, hi]| format!("[{lo}, {hi}]"));
    let mean = |m: &MapScores| 0.5 * (m.occupied_iou + m.free_iou);
    let fused = format!(
        "{} drives of the {} split, {} frames each, fused with the binary Bayes filter (cells of {} m, {FUSION}",
        s.drives, s.split, s.frames, s.cell_m
    );
    let thresholds =
        format!("Occupied means p > {}, free p < {} (map_server's defaults).", t.occupied, t.free);
    let beam = format!(
        "The CFAR beam ISM is the 1D CA-CFAR of Table I through the textbook beam model, p_occ {} / p_free {}{later}, tuned on {} training drives (mean IoU {:.3})",
        s.beam.p_occ,
        s.beam.p_free,
        s.tune_drives,
        mean(s.beam_tuned)
    );
    let deep = format!(
        "the deep ISM's bounds on each frame's p (the grid of `mapping::eval::bound_candidates`) tuned on the same drives by the same objective: {bounds} (mean IoU {:.3})",
        mean(s.bounds_tuned)
    );
    let lidar = "the lidar map puts p 0.9 on observed occupied and 0.2 on observed free labels";
    let sight = if s.rows.iter().any(|r| r.0 == LINE_OF_SIGHT_ROW) {
        format!("; \"{LINE_OF_SIGHT_ROW}\" {LINE_OF_SIGHT}")
    } else {
        String::new()
    };
    format!("{fused} {thresholds} {SCORED} {beam}; {deep}; {lidar}{sight}.\n\n")
}

/// How a map is fused, after its cell size.
const FUSION: &str = "log-odds clamped to [-2, 3.5], bilinear in the ISM's log-odds, or, in the rows that say hits win, the most occupied of the four ISM cells where one is a hit: `MapperConfig::hit_p`).";

/// Which cells are scored.
const SCORED: &str =
    "Scored: cells within the radar's reach of some pose, less the inside of objects.";

/// Each deep map against the CFAR beam map of the same drives, with the targets.
fn against_cfar(s: &Summary<'_>) -> String {
    let cfar = s.scores[CFAR_ROW];
    let mut table = Table::new(&[
        "map",
        "occupied IoU - CFAR's",
        "truly occupied called free - CFAR's",
        "free IoU / CFAR's",
        "targets met",
    ]);
    for (((name, _, _, _), v), d) in s.rows.iter().zip(s.scores).zip(s.against_cfar) {
        let Some(d) = d else { continue };
        let occupied = v.occupied_iou - cfar.occupied_iou;
        let wrongly_free = v.wrongly_free - cfar.wrongly_free;
        let free_ratio = v.free_iou / cfar.free_iou.max(f64::MIN_POSITIVE);
        let met = occupied >= 0.03 && wrongly_free <= 0.0 && free_ratio >= 2.0;
        table.push([
            name.clone(),
            signed_with_interval(occupied, d.occupied_iou),
            signed_with_interval(wrongly_free, d.wrongly_free),
            format!("{free_ratio:.2}"),
            if met { "yes" } else { "no" }.to_string(),
        ]);
    }
    format!("\n{AGAINST_CFAR}\n\n{table}")
}

/// What the paired table holds.
const AGAINST_CFAR: &str = "Each deep map against the CFAR beam map of the same drives (paired over drives; the targets of issue 37: truly occupied called free at most the CFAR map's, occupied IoU at least the CFAR map's + 0.03, free IoU at least twice the CFAR map's):";

/// What `driveK.png` shows, and how `driveK_errors.png` begins.
const PICTURES: &str = "Pictures: `driveK.png` = truth (occupied white), then the first maps in the order of the table (p in grey, white occupied; never updated in blue; the drive's poses in red). `driveK_errors.png` = ";

/// How `driveK_errors.png` colours the errors.
const ERRORS: &str = " against the truth: truly occupied cells called free in red, called occupied in green, left unknown in amber; free cells called occupied in magenta, called free in dark grey; never updated in blue.";

/// What the `--line-of-sight` row is.
const LINE_OF_SIGHT: &str = "is each frame's true occupancy as a range sensor with a perfect detector at the radar's bins would report it, through the lidar map's beam model (free up to the first truly occupied bin of each azimuth, occupied there): the most free space a map can hold whose free evidence ends at the first object on a bearing, as the lidar labels' and the beam ISMs' does";
