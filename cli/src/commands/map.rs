//! `radar-ism map`: a folder of Navtech scans fused with their poses into one occupancy grid
//! map, written as ROS users load it: map.pgm + map.yaml (map_server), map.json
//! (nav_msgs/OccupancyGrid) and map.png.

use radar_ism::files::write_set_atomic;
use radar_ism::geometry::PolarToCartesian;
use radar_ism::mapping::{
    BeamModel, FusionOverrides, FusionRule, Mapper, MapperConfig, poses as posed,
};
use radar_ism::navtech::NavtechScan;
use radar_ism::sim::{Pose, SimConfig};
use radar_ism::{Error, Result, figures};
use radar_ism_cli::args::{IndexArg, RangeResolutionArg};
use radar_ism_cli::inputs::{load_cfar_1d, scan_files};
use radar_ism_cli::progress;
use std::path::{Path, PathBuf};

/// Which scans, which poses, which model and fusion.
#[derive(clap::Args)]
pub struct Args {
    /// Folder of Navtech polar PNGs.
    scans: PathBuf,
    /// Poses: the manifest.json `simulate` writes, or a relative odometry CSV in the Oxford
    /// Radar RobotCar layout (radar_odometry.csv).
    #[arg(long)]
    poses: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    index: IndexArg,
    /// The model: deep-ism, deep-ism:NAME or a variant's NAME [default: the index's model for maps, `maps`
    /// in index.json, else deep-ism], or cfar-beam (the classical map: Table I's 1D
    /// CA-CFAR through the beam model map-eval tuned, www/models/beam-model.json).
    #[arg(long)]
    model: Option<String>,
    /// Map cell size (m), in [0.05, 10].
    #[arg(long, default_value_t = 0.3, value_parser = cell_m)]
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
    /// Shadows: on each bearing, no free evidence beyond the first ISM cell whose p exceeds
    /// this (what the radar did not see) [default: the model's `map_fusion`, else none].
    #[arg(long)]
    occlusion_p: Option<f32>,
    /// Fuse p as is: no gamma cut, hits win, margin or shadows but those the flags ask for (the
    /// model's `map_fusion` is not applied).
    #[arg(long)]
    plain: bool,
    #[command(flatten)]
    range: RangeResolutionArg,
}

/// `--cell`, refused as a bad argument by the library's rule (the Node CLI's too).
fn cell_m(text: &str) -> std::result::Result<f64, String> {
    let m = text.parse::<f64>().map_err(|_| format!("expected metres, got {text:?}"))?;
    radar_ism::batch::check_cell_m(m).map_err(|e| e.to_string())
}

/// `map --model`'s name of the classical map: CFAR detections through the beam model.
const CFAR_BEAM_MAP: &str = "cfar-beam";

/// What `map` fuses: the deep ISM, or CFAR detections through a beam model.
enum MapIsm {
    Deep(Box<radar_ism::zoo::DeepModel>),
    Cfar(radar_ism::cfar::CaCfar, BeamModel, Box<PolarToCartesian>),
}

/// The scans the poses name that the folder holds, in the poses' order, with their poses.
fn posed_scans(scans: &Path, poses: &Path) -> Result<Vec<(PathBuf, Pose)>> {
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
    let found: Vec<(PathBuf, Pose)> = posed::scans_in(&named, |f| scans.join(f).is_file())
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
    Ok(found)
}

/// The classical map beside the deep one: Table I's 1D CA-CFAR through the beam model that
/// `map-eval` tuned (www/models/beam-model.json), on the shipped model's grids.
fn cfar_beam() -> Result<MapIsm> {
    let cfar = load_cfar_1d(&radar_ism::zoo::shipped("results/tuned-baselines.json"))?;
    let path = radar_ism::zoo::shipped("www/models/beam-model.json");
    let v: serde_json::Value = serde_json::from_slice(&radar_ism::error::read_file(&path)?)
        .map_err(|e| Error::data(format!("{}: {e}", path.display())))?;
    let beam: BeamModel = serde_json::from_value(v["beam_model"].clone())
        .map_err(|e| Error::data(format!("{}: beam_model: {e}", path.display())))?;
    let sim = SimConfig::default();
    Ok(MapIsm::Cfar(cfar, beam, Box::new(PolarToCartesian::new(sim.polar, sim.cartesian))))
}

/// Runs `map`.
pub fn run(a: &Args) -> Result<()> {
    let found = posed_scans(&a.scans, &a.poses)?;
    let zoo = radar_ism::zoo::Zoo::load(&a.index.index)?;
    let id = a.model.clone().unwrap_or_else(|| zoo.map_method_id());
    let ism =
        if id == CFAR_BEAM_MAP { cfar_beam()? } else { MapIsm::Deep(Box::new(zoo.model(&id)?)) };
    let polar = match &ism {
        MapIsm::Deep(m) => m.model.config().polar,
        MapIsm::Cfar(.., sampler) => sampler.polar,
    };
    let trail: Vec<Pose> = found.iter().map(|(_, p)| *p).collect();
    // The model's own fusion (index.json), each part the flags name replaced.
    let rule = match &ism {
        MapIsm::Deep(_) if !a.plain => zoo.map_fusion(&id)?,
        _ => FusionRule::default(),
    }
    .overridden(FusionOverrides {
        gamma_max: a.gamma_max,
        hit_p: a.hit_p,
        free_margin_m: a.free_margin,
        occlusion_p: a.occlusion_p,
    });
    radar_ism::note!(
        "fusing {id}'s maps with {}",
        serde_json::to_string(&rule).unwrap_or_default()
    );
    let mut mapper =
        Mapper::new(rule.apply(MapperConfig::covering(&trail, polar.max_range_m(), a.cell)?)?)?;
    let bar = progress::bar(found.len(), "mapping");
    for (path, pose) in &found {
        let s =
            NavtechScan::decode_png(&radar_ism::error::read_file(path)?, a.range.range_resolution)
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
    write_map(&mapper, &trail, &a.out)
}

/// The map's four files, all encoded before the first is written: a failure leaves nothing.
fn write_map(mapper: &Mapper, trail: &[Pose], out: &Path) -> Result<()> {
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
    let json = serde_json::to_vec(&grid).map_err(|e| Error::data(e.to_string()))?;
    let names = radar_ism::batch::MAP_FILES.map(|n| out.join(n));
    write_set_atomic(&[
        (&names[0], &pgm),
        (&names[1], yaml.as_bytes()),
        (&names[2], &json),
        (&names[3], &png),
    ])?;
    radar_ism::note!(
        "fused {} scans into a {} x {} map of {} m cells: {}/map.pgm, map.yaml, map.json, map.png",
        trail.len(),
        c.width,
        c.height,
        c.cell_size_m,
        out.display()
    );
    Ok(())
}
