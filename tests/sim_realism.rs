//! The simulator's physics, each effect isolated in a hand-made scene, and the labelling rules
//! checked on generated towns. Every test compares against a condition that a broken effect
//! would fail.

#![cfg(not(target_arch = "wasm32"))]

use radar_ism::geometry::{CartesianGrid, PolarGrid, to_polar};
use radar_ism::navtech::Layout;
use radar_ism::sim::radar::Artefacts;
use radar_ism::sim::world::TownStyle;
use radar_ism::sim::world::{Kind, Object, Scene, World};
use radar_ism::sim::{Dataset, Frame, Pose, SensorConfig, SimConfig, Simulator, Split};

const EXTENT: [f64; 4] = [-200.0, -200.0, 200.0, 200.0];
const ORIGIN: Pose = Pose { x_m: 0.0, y_m: 0.0, heading_rad: 0.0 };

/// A simulator whose radar/lidar configs are `config`, run on hand-made objects at the origin
/// facing +X (so sensor x = world X, sensor y (right) = world -Y).
fn frame_of(config: SimConfig, objects: Vec<Object>) -> Frame {
    let sim = Simulator::new(config, 1).unwrap();
    let world = World::from_objects(objects, EXTENT);
    let scene = Scene::of(&world, vec![]);
    sim.frame_of_scene(&scene, ORIGIN, 0.0, 42)
}

/// The base radar on the model's own grid, no sensor drawn: the physics of each artefact alone.
fn physics() -> SimConfig {
    SimConfig { sensor: SensorConfig::model_grid(), ..SimConfig::default() }
}

fn row_of(grid: &PolarGrid, x: f64, y_right: f64) -> (usize, usize) {
    let (r, a) = to_polar(x, y_right);
    let (row, bin) = grid.fractional_index(r, a);
    (row.round() as usize % grid.azimuths, bin.round() as usize)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0);
    for x in v {
        s += x;
        n += 1;
    }
    s / n as f64
}

#[test]
fn speckle_of_a_homogeneous_patch_has_unit_contrast() {
    let cfg = physics();
    let g = cfg.polar;
    let f = frame_of(cfg.clone(), vec![]);
    let patch: Vec<f64> = (0..g.azimuths)
        .flat_map(|i| (250..300).map(move |j| (i, j)))
        .map(|(i, j)| f.power[i * g.range_bins + j] as f64)
        .collect();
    let m = mean(patch.iter().copied());
    let sd = mean(patch.iter().map(|p| (p - m) * (p - m))).sqrt();
    assert!((sd / m - 1.0).abs() < 0.1, "speckle std/mean {}", sd / m);
    // The same from the 8-bit output, decoded back to power.
    let sim = Simulator::new(cfg.clone(), 1).unwrap();
    let dec: Vec<f64> = (0..g.azimuths)
        .flat_map(|i| (250..300).map(move |j| (i, j)))
        .map(|(i, j)| sim.radar().byte_to_power(f.scan_bytes[i * g.range_bins + j]))
        .collect();
    let m = mean(dec.iter().copied());
    let sd = mean(dec.iter().map(|p| (p - m) * (p - m))).sqrt();
    assert!((sd / m - 1.0).abs() < 0.15, "decoded speckle std/mean {}", sd / m);
    // Without speckle the patch is flat.
    let mut quiet = cfg;
    quiet.radar.artefacts.speckle = false;
    let f = frame_of(quiet, vec![]);
    let patch: Vec<f64> = (0..g.azimuths)
        .flat_map(|i| (250..300).map(move |j| (i, j)))
        .map(|(i, j)| f.power[i * g.range_bins + j] as f64)
        .collect();
    let m = mean(patch.iter().copied());
    let sd = mean(patch.iter().map(|p| (p - m) * (p - m))).sqrt();
    assert!(sd / m < 0.1);
}

fn bus_broadside(x: f64, y_world: f64) -> Object {
    Object::rect([x, y_world], std::f64::consts::FRAC_PI_2, 12.0, 2.5, 0.3, 3.2, Kind::Bus)
}

#[test]
fn a_car_behind_a_bus_is_unobserved_but_the_radar_sees_a_second_return() {
    // Isolate the effect: the close bus would also saturate the receiver.
    let mut cfg = physics();
    cfg.radar.artefacts.saturation = false;
    cfg.radar.artefacts.phase_noise = false;
    let car = Object::rect([20.0, 0.0], std::f64::consts::FRAC_PI_2, 4.5, 1.8, 0.2, 1.5, Kind::Car);
    let with_car = frame_of(cfg.clone(), vec![bus_broadside(10.0, 0.0), car]);
    let without = frame_of(cfg.clone(), vec![bus_broadside(10.0, 0.0)]);
    // Lidar: the car's cells carry no label.
    let grid = cfg.cartesian;
    let (row, col) = grid.cell_of(20.0, 0.0).unwrap();
    let c = row * grid.width + col;
    assert_eq!(with_car.truth[c], 1, "the car is there");
    assert_eq!(with_car.observability[c], 0, "but hidden from the lidar");
    let (brow, bcol) = grid.cell_of(8.75, 0.0).unwrap();
    assert_eq!(with_car.labels[brow * grid.width + bcol], 1, "the bus is seen");
    // Radar: a return at the car's range, weaker than the bus.
    let g = cfg.polar;
    let (i, j) = row_of(&g, 19.1, 0.0);
    let a = g.azimuths;
    let around = |f: &Frame, j: usize| {
        mean(
            [a - 1, 0, 1]
                .into_iter()
                .map(|d| (i + d) % a)
                .flat_map(|ii| (j - 2..=j + 2).map(move |jj| (ii, jj)))
                .map(|(ii, jj)| f.power[ii * g.range_bins + jj] as f64),
        )
    };
    let second = around(&with_car, j);
    let empty = around(&without, j);
    let (_, jb) = row_of(&g, 8.75, 0.0);
    let first = around(&with_car, jb);
    assert!(second > 5.0 * empty, "second return {second} vs {empty} without the car");
    assert!(second < first, "the second return is weaker than the bus ({second} vs {first})");
    // Switching second returns off removes it.
    let mut first_only = cfg;
    first_only.radar.artefacts.second_returns = false;
    let f = frame_of(
        first_only,
        vec![
            bus_broadside(10.0, 0.0),
            Object::rect([20.0, 0.0], std::f64::consts::FRAC_PI_2, 4.5, 1.8, 0.2, 1.5, Kind::Car),
        ],
    );
    assert!(around(&f, j) < 2.0 * empty);
}

#[test]
fn a_close_bus_draws_a_saturation_line_on_its_azimuth_only() {
    let cfg = physics();
    // A bus 5 m to the right (world -Y), broadside.
    let bus = Object::rect([0.0, -5.0], 0.0, 12.0, 2.5, 0.3, 3.2, Kind::Bus);
    let on = frame_of(cfg.clone(), vec![bus.clone()]);
    let mut off_cfg = cfg.clone();
    off_cfg.radar.artefacts.saturation = false;
    let off = frame_of(off_cfg, vec![bus]);
    let g = cfg.polar;
    let far = |f: &Frame, i: usize| mean((200..300).map(|j| f.power[i * g.range_bins + j] as f64));
    let right = 100; // azimuth 90 deg
    assert!(
        far(&on, right) > 10.0 * far(&off, right),
        "line {} vs {}",
        far(&on, right),
        far(&off, right)
    );
    assert!(far(&on, 300) < 1.5 * far(&off, 300), "no line on the far side");
}

#[test]
fn a_ghost_appears_at_the_mirror_image_behind_a_building_face() {
    let cfg = physics();
    // Building face at x = 30 facing the radar, a car at (20, 10 m right) in front of it.
    let building = Object::rect([40.0, 0.0], 0.0, 20.0, 80.0, 0.0, 15.0, Kind::Building);
    let car = Object::rect([20.0, -10.0], 0.0, 4.5, 1.8, 0.2, 1.5, Kind::Car);
    let on = frame_of(cfg.clone(), vec![building.clone(), car.clone()]);
    let mut off_cfg = cfg.clone();
    off_cfg.radar.artefacts.ghosts = false;
    let off = frame_of(off_cfg, vec![building, car]);
    let g = cfg.polar;
    // The mirror image of the car's near face lies at (39, 10 right): behind the wall.
    let (i, j) = row_of(&g, 39.0, 10.0);
    let patch = |f: &Frame| {
        (i - 1..=i + 1)
            .flat_map(|ii| (j - 6..=j + 6).map(move |jj| (ii, jj)))
            .map(|(ii, jj)| f.power[ii * g.range_bins + jj] as f64)
            .fold(0.0, f64::max)
    };
    assert!(patch(&on) > 10.0 * patch(&off), "ghost {} vs {}", patch(&on), patch(&off));
    let grid = cfg.cartesian;
    let (r, c) = grid.cell_of(39.0, 10.0).unwrap();
    assert_eq!(
        on.truth[r * grid.width + c],
        1,
        "behind the face is the building itself, not a car"
    );
}

fn check_label_rules(f: &Frame, grid: &CartesianGrid, bins: usize) {
    // Per label azimuth: the nearest and farthest occupied cell (lidar returns).
    let mut first = vec![f64::INFINITY; bins];
    let mut last = vec![f64::NEG_INFINITY; bins];
    let polar = |c: usize| {
        let (x, y) = grid.cell_centre_m(c / grid.width, c % grid.width);
        let (r, a) = to_polar(x, y);
        (r, (a / std::f64::consts::TAU * bins as f64) as usize % bins)
    };
    for p in &f.lidar_points {
        let (r, a) = to_polar(p[0] as f64, p[1] as f64);
        let b = (a / std::f64::consts::TAU * bins as f64) as usize % bins;
        first[b] = first[b].min(r);
        last[b] = last[b].max(r);
    }
    let slack = grid.cell_size_m * 1.5;
    let (mut free, mut partial) = (0, 0);
    for c in 0..grid.len() {
        let (r, b) = polar(c);
        match (f.observability[c], f.labels[c]) {
            (1, 0) => {
                free += 1;
                assert!(
                    r <= last[b] + slack,
                    "free cell at {r:.1} m behind the last return {:.1} m",
                    last[b]
                );
            }
            (2, _) => {
                partial += 1;
                if first[b].is_finite() {
                    assert!(
                        r >= first[b] - slack,
                        "partially observed cell at {r:.1} m before the first return {:.1} m",
                        first[b]
                    );
                }
            }
            (0, 1) => panic!("an unobserved cell carries an occupied label"),
            _ => {}
        }
    }
    assert!(free > 1000 && partial > 100, "free {free} partial {partial}");
}

#[test]
fn labels_obey_the_papers_rules_on_generated_towns() {
    let cfg = SimConfig::default();
    for seed in [3, 8] {
        let sim = Simulator::new(cfg.clone(), seed).unwrap();
        for i in [0, 17] {
            check_label_rules(&sim.frame(i), &cfg.cartesian, cfg.lidar.label_azimuths);
        }
    }
}

/// Truly occupied cells labelled free, and cells labelled free, over a few generated frames.
fn free_labels(rule: radar_ism::labels::RuleKind) -> (usize, usize) {
    let mut cfg = SimConfig::default();
    cfg.lidar.label_rule = rule;
    let (mut occupied_called_free, mut free) = (0, 0);
    for seed in [3, 8] {
        let sim = Simulator::new(cfg.clone(), seed).unwrap();
        for i in [0, 17] {
            let f = sim.frame(i);
            for c in 0..f.labels.len() {
                if f.observability[c] == 1 && f.labels[c] == 0 {
                    free += 1;
                    occupied_called_free += f.truth[c] as usize;
                }
            }
        }
    }
    (occupied_called_free, free)
}

#[test]
fn the_map_rule_calls_far_fewer_obstacles_free_and_keeps_the_open_road() {
    use radar_ism::labels::RuleKind;
    let (paper_wrong, paper_free) = free_labels(RuleKind::Paper);
    let (map_wrong, map_free) = free_labels(RuleKind::Map);
    eprintln!(
        "free labels: paper {paper_free} ({paper_wrong} truly occupied), map {map_free} ({map_wrong})"
    );
    // The paper's band passes over kerbside cars and low walls: their cells come out free.
    assert!(paper_wrong > 200, "paper: {paper_wrong} truly occupied cells free");
    assert!(map_wrong * 3 < paper_wrong, "map {map_wrong} vs paper {paper_wrong} wrongly free");
    // Rays now stop at the first low object too, but the ground the lidar saw beyond it is
    // free: most of the paper's free cells stay, half as often wrongly.
    assert!(map_free * 3 > paper_free * 2, "free cells: map {map_free}, paper {paper_free}");
    assert!(
        map_wrong * paper_free * 2 < paper_wrong * map_free,
        "wrongly free: map {map_wrong} of {map_free}, paper {paper_wrong} of {paper_free}"
    );
}

#[test]
fn every_artefact_can_be_switched_off() {
    let mut cfg = physics();
    cfg.radar.artefacts = Artefacts::none();
    let sim = Simulator::new(cfg, 5).unwrap();
    let f = sim.frame(3);
    // Without speckle, noise or any artefact the scan is the bare returns over a flat floor.
    let v = f.scan.values();
    let floor = v.iter().copied().fold(f32::INFINITY, f32::min);
    let above = v.iter().filter(|&&x| x > floor).count() as f64 / v.len() as f64;
    assert!(above > 0.001 && above < 0.5, "cells above the floor: {above}");
}

fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for b in bytes {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Hash of frame 3 of drive seed 2024 under the default config: the same constant is checked
/// in wasm (`tests/wasm_node.rs`), so native and wasm produce the same frame bit for bit.
/// Refresh with `RADAR_ISM_BLESS=1 cargo test --test sim_realism` after a deliberate change.
#[test]
fn same_seed_same_frame_bit_for_bit() {
    let sim = Simulator::new(SimConfig::default(), 2024).unwrap();
    let a = sim.frame(3);
    let b = Simulator::new(SimConfig::default(), 2024).unwrap().frame(3);
    assert_eq!(a.scan_bytes, b.scan_bytes);
    assert_eq!(a.labels, b.labels);
    let native = a.native.as_ref().map(|n| n.power.clone()).unwrap_or_default();
    let h = fnv1a(
        native
            .iter()
            .copied()
            .chain(a.scan_bytes.iter().copied())
            .chain(a.labels.iter().copied())
            .chain(a.observability.iter().copied())
            .chain(a.truth.iter().copied()),
    );
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/frame_hash.txt");
    if std::env::var("RADAR_ISM_BLESS").is_ok() {
        std::fs::write(path, format!("{h:016x}\n")).unwrap();
    }
    let want = std::fs::read_to_string(path).unwrap();
    assert_eq!(format!("{h:016x}"), want.trim(), "the simulator's output changed");
    assert_ne!(
        Simulator::new(SimConfig::default(), 2025).unwrap().frame(3).scan_bytes,
        a.scan_bytes
    );
}

#[test]
fn a_drive_renders_at_its_sensors_native_bins_and_is_resampled_like_a_real_scan() {
    let cfg = SimConfig::default();
    let mut seen = std::collections::HashSet::new();
    for seed in 0..12 {
        let sim = Simulator::new(cfg.clone(), seed).unwrap();
        let native = *sim.native_grid();
        let layout = cfg
            .sensor
            .layouts
            .iter()
            .find(|l| (l.range_resolution_m() - native.bin_size_m).abs() < 1e-9)
            .expect("a drawn layout");
        seen.insert(format!("{layout:?}"));
        // Only as far as the model reads, never more bins than the sensor has.
        assert!(
            native.max_range_m() >= cfg.polar.max_range_m() && native.range_bins <= layout.bins()
        );
        if seed < 3 {
            let f = sim.frame(2);
            let nav = f.native.as_ref().expect("a native scan");
            assert_eq!((nav.bins, nav.range_resolution_m), (native.range_bins, native.bin_size_m));
            assert_eq!(f.scan, nav.to_polar_grid(&cfg.polar).unwrap());
        }
    }
    assert!(seen.len() >= 3, "12 drives drew only {seen:?}");
}

#[test]
fn the_model_grid_sensor_keeps_the_first_simulator() {
    let sim = Simulator::new(physics(), 5).unwrap();
    assert_eq!(sim.native_grid(), &physics().polar);
    assert!(sim.frame(0).native.is_none());
}

#[test]
fn native_speckle_is_correlated_along_range_like_oxfords() {
    // Noise only (an empty world): neighbouring native bins of a CTS350-X are correlated ~0.95,
    // so the simulator's must be too (the first simulator drew each bin independently).
    let cfg = SimConfig {
        sensor: SensorConfig {
            layouts: vec![Layout::Oxford],
            vary: false,
            ..SensorConfig::default()
        },
        ..SimConfig::default()
    };
    let f = frame_of(cfg, vec![]);
    let nav = f.native.unwrap();
    let (b0, b1) =
        ((60.0 / nav.range_resolution_m) as usize, (88.0 / nav.range_resolution_m) as usize);
    let (mut xy, mut xx) = (0.0, 0.0);
    for i in 0..nav.rows() {
        let row: Vec<f64> =
            nav.power[i * nav.bins + b0..i * nav.bins + b1].iter().map(|&v| v as f64).collect();
        let m = row.iter().sum::<f64>() / row.len() as f64;
        xy += row.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>();
        xx += row.iter().map(|v| (v - m) * (v - m)).sum::<f64>();
    }
    let acf1 = xy / xx;
    assert!(acf1 > 0.8, "lag-1 correlation {acf1}");
    // Whole-level quantisation: a third or so of the noise reads 0, and no value between 0 and 6.
    let zero = nav.power.iter().filter(|&&v| v == 0).count() as f64 / nav.power.len() as f64;
    assert!((0.15..0.6).contains(&zero), "zero fraction {zero}");
    assert!(!nav.power.iter().any(|&v| (1..6).contains(&v)));
}

#[test]
fn the_ego_drives_on_the_road_in_every_town_style() {
    for style in [
        TownStyle::Grid,
        TownStyle::Oblique,
        TownStyle::Curved,
        TownStyle::Canyon,
        TownStyle::Suburban,
        TownStyle::Organic,
    ] {
        let mut cfg = SimConfig::default();
        cfg.town.styles = vec![style];
        for seed in 0..3 {
            let sim = Simulator::new(cfg.clone(), seed).unwrap();
            assert_eq!(sim.world().style, style);
            for k in (0..40).step_by(3) {
                let p = sim.pose(k);
                let inside = sim
                    .world()
                    .statics
                    .iter()
                    .filter(|o| matches!(o.kind, Kind::Building | Kind::Wall))
                    .any(|o| {
                        let n = o.footprint.len();
                        (0..n).all(|i| {
                            let (a, b) = (o.footprint[i], o.footprint[(i + 1) % n]);
                            (b[0] - a[0]) * (p.y_m - a[1]) - (b[1] - a[1]) * (p.x_m - a[0]) >= 0.0
                        })
                    });
                assert!(
                    !inside,
                    "{style:?} town {seed}: frame {k} at ({:.1}, {:.1}) is inside a building",
                    p.x_m, p.y_m
                );
            }
        }
    }
}

#[test]
fn bent_towns_are_not_axis_aligned() {
    // The share of building edges within 5 degrees of the town's axes: all of them on the grid,
    // few once the town is sheared or curved.
    let aligned = |style: TownStyle| {
        let mut cfg = SimConfig::default();
        cfg.town.styles = vec![style];
        let w = Simulator::new(cfg, 3).unwrap().world().clone();
        let (mut n, mut k) = (0, 0);
        for o in w.statics.iter().filter(|o| o.kind == Kind::Building) {
            for i in 0..o.footprint.len() {
                let (a, b) = (o.footprint[i], o.footprint[(i + 1) % o.footprint.len()]);
                let angle = (b[1] - a[1]).atan2(b[0] - a[0]).to_degrees().rem_euclid(90.0);
                n += 1;
                k += !(5.0..=85.0).contains(&angle) as usize;
            }
        }
        k as f64 / n as f64
    };
    assert!(aligned(TownStyle::Grid) > 0.99);
    assert!(aligned(TownStyle::Oblique) < 0.6, "oblique {}", aligned(TownStyle::Oblique));
    assert!(aligned(TownStyle::Organic) < 0.5, "organic {}", aligned(TownStyle::Organic));
}

#[test]
fn the_ood_split_holds_the_only_organic_towns() {
    let cfg = SimConfig::default();
    for split in [Split::Train, Split::Validation, Split::Test] {
        let ds = Dataset::new(cfg.clone(), split, 0).unwrap();
        for d in 0..8 {
            assert_ne!(ds.drive(d).unwrap().world().style, TownStyle::Organic, "{split} drive {d}");
        }
    }
    let ood = Dataset::new(cfg, Split::Ood, 0).unwrap();
    for d in 0..4 {
        assert_eq!(ood.drive(d).unwrap().world().style, TownStyle::Organic);
    }
}

#[test]
fn the_navtech_profile_gives_oxfords_bins_in_bytes() {
    // A scan as a Navtech PNG holds it: at the sensor's own bins, every value a byte's level
    // (no drive drawn with another sensor's bins and resampled onto these).
    for seed in 0..4 {
        let sim = Simulator::new(SimConfig::navtech(), seed).unwrap();
        assert_eq!(sim.native_grid(), &radar_ism::geometry::PolarGrid::navtech());
        let f = sim.frame(0);
        let v = f.scan.values();
        assert!(v.iter().all(|&x| (x * 255.0).round() / 255.0 == x), "seed {seed}");
        assert!(v.iter().zip(&f.scan_bytes).all(|(&x, &b)| x == b as f32 / 255.0), "seed {seed}");
    }
}
