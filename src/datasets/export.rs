//! Simulated drives written in each dataset's own layout (`radar-ism simulate --export`): the
//! radar scan as the dataset's sensor writes it, the simulator's lidar returns (ground
//! included) as its lidars do, their times, poses and calibration. Read back through
//! [`super::Drive`] and labelled by [`super::label_scan`], a drive must give back the
//! simulator's own labels: the test of the whole real-data path.
//!
//! The simulator freezes the world for a frame, so every azimuth of an exported scan and every
//! point of its sweeps carries the frame's time; the motion compensation then moves nothing,
//! as it should for such a drive (it is tested on moving sweeps in `tests/datasets.rs`).

use super::rigid::{self, Se3};
use super::{DatasetKind, boreas, oxford, radiate};
use crate::error::Result;
use crate::navtech::{Layout, NavtechScan};
use crate::sim::{Dataset, Frame, SimConfig, lidar::Return};
use std::path::{Path, PathBuf};

/// UNIX microseconds of the first frame of drive 0 (2020-09-13, before Boreas' radar was
/// reconfigured, like most of that dataset); each later drive starts 1000 s after.
pub const EPOCH_US: i64 = 1_600_000_000_000_000;

/// The simulator's configuration for exporting to `kind`: its radar drawn as that dataset's.
pub fn config_for(kind: DatasetKind, base: &SimConfig) -> SimConfig {
    let mut c = base.clone();
    c.sensor.layouts = vec![match kind {
        DatasetKind::Oxford => Layout::Oxford,
        DatasetKind::Boreas => Layout::BoreasEarly,
        DatasetKind::Radiate => Layout::Radiate,
    }];
    c
}

/// The Boreas-like mount: the lidar's x axis 46.7 degrees right of forward, z up, on the roof.
fn boreas_radar_from_lidar(lift_m: f64) -> Se3 {
    let (s, c) = 0.815_f64.sin_cos();
    let m = nalgebra::Matrix4::new(
        c, s, 0.0, 0.0, //
        s, -c, 0.0, 0.0, //
        0.0, 0.0, -1.0, -lift_m, //
        0.0, 0.0, 0.0, 1.0,
    );
    rigid::from_matrix(&m, "the export's lidar mount").expect("a proper rotation")
}

/// Where the simulated vehicle carries its sensors.
struct Rig<'a> {
    /// The lidars' lateral offsets (m, to the right).
    offsets: &'a [f64],
    /// The radar's height above the ground (m).
    radar_h: f64,
    /// How far the lidars sit above the radar (m).
    lift: f64,
}

/// Where frame `index` of a drive is written.
pub struct Exported {
    /// The drive's folder.
    pub folder: PathBuf,
    /// The frame's time (UNIX microseconds).
    pub timestamp_us: i64,
}

/// Writes frames `frames` of `ds` (of one drive or several: one folder per drive,
/// `drive-NNN`) under `out` in `kind`'s layout, calling `done` after each; `ds` should come
/// from [`config_for`].
pub fn export(
    kind: DatasetKind,
    ds: &Dataset,
    frames: std::ops::Range<usize>,
    out: &Path,
    done: &(dyn Fn() + Sync),
) -> Result<Vec<Exported>> {
    use rayon::prelude::*;
    let per = ds.config.frames_per_drive;
    let period_us = (1e6 / ds.config.frame_rate_hz).round() as i64;
    let drives: Vec<usize> = {
        let mut d: Vec<usize> = frames.clone().map(|i| i / per).collect();
        d.dedup();
        d
    };
    let mut written = Vec::new();
    for drive in drives {
        let folder = out.join(format!("drive-{drive:03}"));
        let sim = ds.drive(drive)?;
        let indices: Vec<usize> =
            frames.clone().filter(|i| i / per == drive).map(|i| i % per).collect();
        let time = |k: usize| EPOCH_US + drive as i64 * 1_000_000_000 + k as i64 * period_us;
        layout_folders(kind, &folder)?;
        let cfg = &ds.config;
        let rig = Rig {
            offsets: &cfg.lidar.offsets_m,
            radar_h: cfg.radar.height_m,
            lift: cfg.lidar.roof_m - cfg.radar.height_m,
        };
        let poses: Vec<crate::sim::Pose> = indices.iter().map(|&k| sim.pose(k)).collect();
        indices.par_iter().try_for_each(|&k| -> Result<()> {
            let frame = sim.frame(k);
            let returns = sim.lidar_returns(k);
            write_frame(kind, &rig, &folder, k, time(k), &frame, &returns)?;
            done();
            Ok(())
        })?;
        let times: Vec<i64> = indices.iter().map(|&k| time(k)).collect();
        write_drive(kind, &rig, &folder, &indices, &times, &poses)?;
        written.extend(times.iter().map(|&t| Exported { folder: folder.clone(), timestamp_us: t }));
    }
    Ok(written)
}

fn layout_folders(kind: DatasetKind, folder: &Path) -> Result<()> {
    let subs: &[&str] = match kind {
        DatasetKind::Oxford => &["radar", "velodyne_left", "velodyne_right", "extrinsics", "gt"],
        DatasetKind::Boreas => &["radar", "lidar", "calib", "applanix"],
        DatasetKind::Radiate => &["Navtech_Polar", "velo_lidar"],
    };
    for s in subs {
        let d = folder.join(s);
        std::fs::create_dir_all(&d).map_err(|e| crate::Error::io(d.display(), e))?;
    }
    Ok(())
}

/// The frame's scan as its sensor wrote it, every azimuth at the frame's time (the scan itself
/// where the model's grid is the sensor's own, as with `simulate --navtech`).
fn native_scan(frame: &Frame, t_us: i64) -> Result<NavtechScan> {
    let mut scan = match &frame.native {
        Some(native) => native.clone(),
        None => NavtechScan::from_grid(frame.scan.grid(), &frame.scan_bytes, t_us, 0)?,
    };
    scan.timestamps_us.iter_mut().for_each(|t| *t = t_us);
    Ok(scan)
}

/// A simulated return in the radar frame (x forward, y right, z down).
fn in_radar_frame(r: &Return, radar_h: f64) -> [f64; 3] {
    [r.x_m, r.y_m, radar_h - r.z_m]
}

fn write_frame(
    kind: DatasetKind,
    rig: &Rig<'_>,
    folder: &Path,
    index: usize,
    t_us: i64,
    frame: &Frame,
    returns: &[Return],
) -> Result<()> {
    let (offsets, radar_h, lift) = (rig.offsets, rig.radar_h, rig.lift);
    let scan = native_scan(frame, t_us)?;
    let write = crate::files::write_atomic;
    match kind {
        DatasetKind::Boreas => {
            write(&folder.join("radar").join(format!("{t_us}.png")), &scan.encode_png()?)?;
            let lidar_from_radar = boreas_radar_from_lidar(lift).inverse();
            let points: Vec<_> = returns
                .iter()
                .map(|r| (rigid::apply(&lidar_from_radar, in_radar_frame(r, radar_h)), 0.0, 0, 0.0))
                .collect();
            boreas::write_sweep(&folder.join("lidar").join(format!("{t_us}.bin")), &points)
        }
        DatasetKind::Oxford => {
            write(&folder.join("radar").join(format!("{t_us}.png")), &scan.encode_png()?)?;
            for (lidar, name) in oxford::LIDARS.iter().enumerate() {
                let Some(&offset) = offsets.get(lidar) else { continue };
                let sensor_from_radar = oxford_vehicle_from_lidar(offset, radar_h, lift).inverse()
                    * oxford_vehicle_from_radar(radar_h);
                let points: Vec<[f64; 3]> = returns
                    .iter()
                    .filter(|r| r.lidar == lidar)
                    .map(|r| rigid::apply(&sensor_from_radar, in_radar_frame(r, radar_h)))
                    .collect();
                oxford::write_sweep(&folder.join(name).join(format!("{t_us}.bin")), &points)?;
            }
            Ok(())
        }
        DatasetKind::Radiate => {
            let stem = format!("{:06}", index + 1);
            radiate::write_radar(&folder.join("Navtech_Polar").join(format!("{stem}.png")), &scan)?;
            // Points about the lidar, in the SDK's frame (no lidar-to-radar transform, as its
            // own code has it).
            let sdk_from_radar = radiate::radar_from_sdk().inverse();
            let points: Vec<([f64; 3], u16)> = returns
                .iter()
                .map(|r| {
                    let p = in_radar_frame(r, radar_h);
                    (rigid::apply(&sdk_from_radar, [p[0], p[1], p[2] + lift]), 0)
                })
                .collect();
            radiate::write_sweep(&folder.join("velo_lidar").join(format!("{stem}.csv")), &points)
        }
    }
}

/// Oxford's vehicle frame: origin on the ground 0.7 m ahead of the radar.
fn oxford_vehicle_from_radar(radar_h: f64) -> Se3 {
    rigid::from_xyz_rpy([-0.7, 0.0, -radar_h], 0.0, 0.0, 0.0)
}

/// Oxford's velodynes face backwards (yaw of about pi, as the dataset's extrinsics have it).
fn oxford_vehicle_from_lidar(offset_m: f64, radar_h: f64, lift: f64) -> Se3 {
    rigid::from_xyz_rpy([-0.7, offset_m, -radar_h - lift], 0.0, 0.0, std::f64::consts::PI)
}

/// The per-drive files: times, poses, calibration.
fn write_drive(
    kind: DatasetKind,
    rig: &Rig<'_>,
    folder: &Path,
    indices: &[usize],
    times: &[i64],
    poses: &[crate::sim::Pose],
) -> Result<()> {
    let (offsets, radar_h, lift) = (rig.offsets, rig.radar_h, rig.lift);
    let write = crate::files::write_atomic;
    match kind {
        DatasetKind::Boreas => {
            let mount = boreas_radar_from_lidar(lift);
            write(
                &folder.join("calib").join("T_radar_lidar.txt"),
                rigid::matrix_text(&mount).as_bytes(),
            )?;
            let radar: Vec<(i64, Se3)> =
                times.iter().zip(poses).map(|(&t, p)| (t, super::radar_in_town(p))).collect();
            let lidar: Vec<(i64, Se3)> = radar.iter().map(|(t, p)| (*t, p * mount)).collect();
            boreas::write_poses(&folder.join("applanix").join("radar_poses.csv"), &radar)?;
            boreas::write_poses(&folder.join("applanix").join("lidar_poses.csv"), &lidar)
        }
        DatasetKind::Oxford => {
            let ext = folder.join("extrinsics");
            oxford::write_extrinsics(&ext.join("radar.txt"), &oxford_vehicle_from_radar(radar_h))?;
            for (name, &offset) in oxford::LIDARS.iter().zip(offsets) {
                oxford::write_extrinsics(
                    &ext.join(format!("{name}.txt")),
                    &oxford_vehicle_from_lidar(offset, radar_h, lift),
                )?;
            }
            let stamps: String = times.iter().map(|t| format!("{t} 1\n")).collect();
            write(&folder.join("radar.timestamps"), stamps.as_bytes())?;
            for name in oxford::LIDARS {
                write(&folder.join(format!("{name}.timestamps")), stamps.as_bytes())?;
            }
            oxford::write_odometry(&folder.join("gt").join("radar_odometry.csv"), times, poses)
        }
        DatasetKind::Radiate => {
            let stamps: Vec<(u32, i64)> =
                indices.iter().zip(times).map(|(&k, &t)| (k as u32 + 1, t)).collect();
            radiate::write_times(&folder.join("Navtech_Polar.txt"), &stamps)?;
            radiate::write_times(&folder.join("velo_lidar.txt"), &stamps)
        }
    }
}
