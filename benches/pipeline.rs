//! One run, one machine: simulator frames/s (one thread), CA-CFAR and OS-CFAR on a
//! full-resolution Navtech scan, Navtech PNG decode + resample, and the paper-grid detectors.
//! `cargo bench --bench pipeline`. Figures go to BENCHMARKS.md with the command and machine.

use radar_ism::cfar::{CaCfar, DEFAULT_SPAN_DB, Detector, OsCfar, StaticThreshold};
use radar_ism::geometry::{PolarGrid, PolarToCartesian};
use radar_ism::navtech::NavtechScan;
use radar_ism::sim::{SimConfig, Simulator};
use std::time::Instant;

fn median_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[runs / 2]
}

fn main() {
    let sim = Simulator::new(SimConfig::default(), 7).unwrap();
    let mut i = 0;
    let frame_ms = median_ms(15, || {
        let _ = sim.frame(i);
        i += 1;
    });
    println!(
        "simulator, default frame (radar 400x300 + lidar + labels + truth 600x600): {frame_ms:.1} ms = {:.1} frames/s on one thread",
        1e3 / frame_ms
    );
    // The CLI runs with the allocator keeping freed memory; the rest of the bench does too.
    let retained = radar_ism::process::retain_freed_memory();
    let retained_ms = median_ms(15, || {
        let _ = sim.frame(i);
        i += 1;
    });
    println!(
        "simulator, the same with process::retain_freed_memory (as the CLI runs; taken: {retained}): {retained_ms:.1} ms = {:.1} frames/s, {:.2}x",
        1e3 / retained_ms,
        frame_ms / retained_ms
    );

    let nav = Simulator::new(SimConfig::navtech(), 7).unwrap();
    let f = nav.frame(0);
    let g = PolarGrid::navtech();
    let cfar = CaCfar { guard: 2, train: 16, pfa: 1e-3 };
    let ca_ms = median_ms(11, || {
        let _ = cfar.detect_polar(&f.scan, DEFAULT_SPAN_DB).unwrap();
    });
    println!("CA-CFAR 1D on a full-resolution Navtech scan (400 x 3768): {ca_ms:.2} ms");
    let os = OsCfar { guard: 2, train: 16, rank: 0.75, pfa: 1e-3 };
    let os_ms = median_ms(5, || {
        let _ = os.detect_polar(&f.scan, DEFAULT_SPAN_DB).unwrap();
    });
    println!("OS-CFAR 1D on the same scan: {os_ms:.2} ms");
    let png = NavtechScan::from_grid(&g, &f.scan_bytes, 0, 250_000).unwrap().encode_png().unwrap();
    let paper = PolarGrid::paper();
    let dec_ms = median_ms(11, || {
        let s = NavtechScan::decode_png(&png, None).unwrap();
        let _ = s.to_polar_grid(&paper).unwrap();
    });
    println!(
        "Navtech PNG decode + resample to 400 x 300 (400 x 3768 source, {} KB PNG): {dec_ms:.2} ms",
        png.len() / 1024
    );

    let f = sim.frame(3);
    let sampler = PolarToCartesian::paper();
    for d in [
        Detector::Cfar1dPolar(CaCfar { guard: 1, train: 32, pfa: 1e-3 }),
        Detector::Cfar2dCartesian(CaCfar { guard: 3, train: 4, pfa: 1e-2 }),
        Detector::StaticThreshold(StaticThreshold { threshold: 0.44 }),
        Detector::OsCfar1d(OsCfar { guard: 1, train: 16, rank: 0.75, pfa: 1e-4 }),
    ] {
        let ms = median_ms(11, || {
            let _ = d.detect(&f.scan, &sampler, DEFAULT_SPAN_DB).unwrap();
        });
        println!("{} on the paper grid, to the 600 x 600 map: {ms:.2} ms", d.id());
    }

    // One 600 x 600 ISM map fused into a 1200 x 1200 drive map (the demo's), at a heading that
    // is not a multiple of 90 degrees.
    use radar_ism::mapping::{Mapper, MapperConfig};
    let p: Vec<f32> = (0..600 * 600).map(|k| 0.5 + 0.45 * (k as f32 * 1e-3).sin()).collect();
    let ism =
        radar_ism::model::IsmMap::from_probability(radar_ism::geometry::CartesianGrid::paper(), p)
            .unwrap();
    let mut mapper = Mapper::new(MapperConfig {
        width: 1200,
        height: 1200,
        origin_m: [-180.0, -180.0],
        ..MapperConfig::default()
    })
    .unwrap();
    let mut k = 0;
    let map_ms = median_ms(21, || {
        k += 1;
        let pose = radar_ism::sim::Pose { x_m: 0.1 * k as f64, y_m: 0.0, heading_rad: 0.37 };
        mapper.update(&ism, pose).unwrap();
    });
    println!(
        "mapping: one 600 x 600 ISM map fused into the drive map (binary Bayes filter): {map_ms:.2} ms"
    );
    let mut hits =
        Mapper::new(MapperConfig { hit_p: Some(0.65), ..mapper.config().clone() }).unwrap();
    let hits_ms = median_ms(21, || {
        k += 1;
        let pose = radar_ism::sim::Pose { x_m: 0.1 * k as f64, y_m: 0.0, heading_rad: 0.37 };
        hits.update(&ism, pose).unwrap();
    });
    println!("mapping: the same with hits winning above p 0.65: {hits_ms:.2} ms");
    // One native inference of the shipped model (CPU backend), for the update's ratio to it.
    let zoo = radar_ism::zoo::Zoo::load(&radar_ism::zoo::default_index()).unwrap();
    let model = zoo.model("deep-ism").unwrap();
    let scan = sim.frame(5).scan;
    let infer_ms = median_ms(7, || {
        let _ = radar_ism::zoo::infer_scans(&model, &[&scan]).unwrap();
    });
    println!(
        "deep ISM inference, one scan, native CPU: {infer_ms:.1} ms; the map update is {:.3} of it ({:.3} with hits winning)",
        map_ms / infer_ms,
        hits_ms / infer_ms
    );

    // The datasets' readers on one frame each (a simulated drive exported in each layout:
    // ~115,000 lidar returns), and the labelling of a Boreas scan from its sweep.
    use radar_ism::datasets::{DatasetKind, Drive, LabelOptions, export, label_scan};
    let dir = std::env::temp_dir().join(format!("radar-ism-bench-{}", std::process::id()));
    for kind in [DatasetKind::Oxford, DatasetKind::Boreas, DatasetKind::Radiate] {
        let ds = radar_ism::sim::Dataset::new(
            export::config_for(kind, &SimConfig::default()),
            radar_ism::sim::Split::Test,
            1,
        )
        .unwrap();
        let folder = export::export(kind, &ds, 0..2, &dir.join(kind.to_string()), &|| {}).unwrap()
            [0]
        .folder
        .clone();
        let drive = Drive::open(kind, &folder).unwrap();
        let mut points = 0;
        let read_ms = median_ms(7, || {
            points = (0..drive.lidars.len()).map(|l| drive.read_sweep(l, 0).unwrap().len()).sum();
        });
        let radar_ms = median_ms(7, || {
            let _ = drive.read_radar(0).unwrap();
        });
        println!(
            "{kind} reader: lidar sweep(s) of one frame ({points} points) {read_ms:.1} ms, radar scan {radar_ms:.2} ms"
        );
        if kind == DatasetKind::Boreas {
            let cfg = SimConfig::default();
            let cells = radar_ism::labels::CellPolar::new(&cfg.cartesian, 720);
            let options = LabelOptions::paper(cfg.polar.max_range_m());
            let label_ms = median_ms(7, || {
                let _ =
                    label_scan(&drive, 0, &cfg.polar, &cfg.cartesian, &cells, &options).unwrap();
            });
            println!(
                "label one Boreas scan (read, motion-compensate, band, ray trace): {label_ms:.1} ms"
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
