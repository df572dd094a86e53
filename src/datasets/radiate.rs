//! RADIATE (the SDK's sequence layout): `Navtech_Polar/NNNNNN.png` (576 range bins of
//! 0.1736 m by 400 azimuths, one azimuth per column, 8-bit, no metadata), `velo_lidar/NNNNNN.csv` (x, y, z,
//! intensity, ring; no header), and the times of both in `Navtech_Polar.txt` /
//! `velo_lidar.txt` (`Frame: 000001 Time: 1574859771.744660272`, seconds to the nanosecond,
//! not always in order).
//!
//! Frames: the SDK treats radar and lidar points as one frame, x right, y forward, z up, and
//! applies no lidar-to-radar transform (its calibration file's lidar offset has no stated
//! sign or frame); so do we, unless `label --calib` names that file ([`read_calibration`]). Rows are azimuths clockwise from forward, row `k` at
//! `k * 360 / rows` degrees (the Navtech default: the SDK never reads the polar images). The
//! dataset has no poses a sweep could be compensated with: sweeps are taken as they are.
//! (Row `k` here means azimuth `k`, whichever image axis holds the azimuths.)

use super::rigid::{self, Se3};
use super::{DatasetKind, Drive, Lidar, LidarPoint, Stamped, read};
use crate::error::{Error, Result};
use crate::navtech::NavtechScan;
use std::path::Path;

/// The SDK's frame (x right, y forward, z up) in the radar frame (x forward, y right, z down).
pub fn radar_from_sdk() -> Se3 {
    let m = nalgebra::Matrix4::new(
        0.0, 1.0, 0.0, 0.0, //
        1.0, 0.0, 0.0, 0.0, //
        0.0, 0.0, -1.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    );
    rigid::from_matrix(&m, "RADIATE's frame").expect("a proper rotation")
}

/// Azimuths of a RADIATE scan.
pub const AZIMUTHS: usize = crate::navtech::RADIATE_AZIMUTHS;

/// Opens a RADIATE sequence folder; `calibration` (the SDK's calibration file) places the lidar,
/// else it is taken at the radar as the SDK takes it.
pub fn open(dir: &Path, calibration: Option<&Path>) -> Result<Drive> {
    let radar = stamped(dir, "Navtech_Polar", "png")?;
    let sweeps = stamped(dir, "velo_lidar", "csv")?;
    let radar_from_lidar = match calibration {
        Some(path) => read_calibration(path)?,
        None => radar_from_sdk(),
    };
    Ok(Drive {
        kind: DatasetKind::Radiate,
        root: dir.to_path_buf(),
        radar,
        lidars: vec![Lidar { name: "velo_lidar".into(), sweeps, radar_from_lidar }],
        radar_poses: None,
    })
}

/// The files of `dir/folder` listed in `dir/folder.txt`, by time.
fn stamped(dir: &Path, folder: &str, extension: &str) -> Result<Vec<Stamped>> {
    let list = dir.join(format!("{folder}.txt"));
    let text = String::from_utf8_lossy(&read(&list)?).into_owned();
    let times = parse_times(&text, &list.display().to_string())?;
    let mut frames: Vec<u32> = times.iter().map(|&(frame, _)| frame).collect();
    frames.sort_unstable();
    if let Some(w) = frames.windows(2).find(|w| w[0] == w[1]) {
        return Err(Error::data(format!(
            "{}: frame {} is listed twice: one of its lines must go",
            list.display(),
            w[0]
        )));
    }
    // Two frames of one time would be written over each other by `label`.
    let files = super::sorted_without_twins(
        times
            .into_iter()
            .map(|(frame, t)| (t, dir.join(folder).join(format!("{frame:06}.{extension}"))))
            .collect(),
    )?;
    Ok(files.into_iter().map(|(timestamp_us, path)| Stamped { timestamp_us, path }).collect())
}

/// Parses a times file: `(frame, UNIX microseconds)` per line.
pub fn parse_times(text: &str, what: &str) -> Result<Vec<(u32, i64)>> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let bad = || {
            Error::data(format!(
                "{what} line {}: expected \"Frame: <number> Time: <seconds>\", got {line:?}",
                n + 1
            ))
        };
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.len() != 4 || words[0] != "Frame:" || words[2] != "Time:" {
            return Err(bad());
        }
        let frame: u32 = words[1].parse().map_err(|_| bad())?;
        let (secs, frac) = words[3].split_once('.').unwrap_or((words[3], "0"));
        let secs: i64 = secs.parse().map_err(|_| bad())?;
        if frac.is_empty() || !frac.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad());
        }
        // Microseconds from the first six fractional digits (the file has nine).
        let micros: i64 = format!("{frac:0<6}")[..6].parse().map_err(|_| bad())?;
        // UNIX seconds: neither negative nor past what microseconds in an i64 hold.
        let t = (secs >= 0)
            .then(|| secs.checked_mul(1_000_000)?.checked_add(micros))
            .flatten()
            .ok_or_else(|| {
                Error::data(format!(
                    "{what} line {}: time {} s is out of range (UNIX seconds, 0 to {})",
                    n + 1,
                    words[3],
                    i64::MAX / 1_000_000 - 1
                ))
            })?;
        out.push((frame, t));
    }
    Ok(out)
}

/// Writes a times file for `(frame, UNIX microseconds)` pairs.
pub fn write_times(path: &Path, times: &[(u32, i64)]) -> Result<()> {
    let text: String = times
        .iter()
        .map(|(f, t)| format!("Frame: {f:06} Time: {}.{:06}000\n", t / 1_000_000, t % 1_000_000))
        .collect();
    crate::files::write_atomic(path, text.as_bytes())
}

/// Reads a polar scan ([`NavtechScan::decode_dataset`]: the same code reads it in wasm).
pub fn read_radar(scan: &Stamped) -> Result<NavtechScan> {
    NavtechScan::decode_dataset(&read(&scan.path)?, DatasetKind::Radiate, scan.timestamp_us)
        .map_err(|e| Error::data(format!("{}: {e}", scan.path.display())))
}

/// Writes a polar scan as the dataset holds it: one azimuth per column.
pub fn write_radar(path: &Path, scan: &NavtechScan) -> Result<()> {
    let (rows, bins) = (scan.rows(), scan.bins);
    let mut image = vec![0u8; rows * bins];
    for a in 0..rows {
        for r in 0..bins {
            image[r * rows + a] = scan.power[a * bins + r];
        }
    }
    crate::files::write_atomic(path, &crate::render::png_grey(rows, bins, &image)?)
}

/// RADIATE's sensor calibration file (the SDK's `config/default-calib.yaml`): each sensor's
/// translation `T` (m) and rotation `R` (degrees about x, y, z) in the SDK's frame.
#[derive(Debug, Clone, serde::Deserialize)]
struct Calibration {
    radar_calib: SensorCalibration,
    lidar_calib: SensorCalibration,
}

#[derive(Debug, Clone, serde::Deserialize)]
struct SensorCalibration {
    #[serde(rename = "T")]
    t: [f64; 3],
    #[serde(rename = "R")]
    r: [f64; 3],
}

/// The lidar in the radar frame from a calibration file: the lidar's offset from the radar
/// (`lidar_calib - radar_calib`, translation and rotation, `Rz Ry Rx`) in the SDK's frame,
/// then into ours. The SDK itself draws lidar points without it (the identity, our default
/// without `--calib`); its offset's frame is undocumented, so it is an option.
pub fn read_calibration(path: &Path) -> Result<Se3> {
    let what = path.display();
    let c: Calibration = serde_yaml_ng::from_slice(&read(path)?).map_err(|e| {
        Error::data(format!("{what}: expected radar_calib and lidar_calib with T and R: {e}"))
    })?;
    let d = |k: usize| c.lidar_calib.t[k] - c.radar_calib.t[k];
    let a = |k: usize| (c.lidar_calib.r[k] - c.radar_calib.r[k]).to_radians();
    if !(0..3).all(|k| d(k).is_finite() && a(k).is_finite()) {
        return Err(Error::data(format!("{what}: calibration values must be finite")));
    }
    let sdk_from_lidar = rigid::from_xyz_rpy([d(0), d(1), d(2)], a(0), a(1), a(2));
    Ok(radar_from_sdk() * sdk_from_lidar)
}

/// Reads a sweep (every row kept: the SDK's pandas call takes the first for a header).
pub fn read_sweep(sweep: &Stamped) -> Result<Vec<LidarPoint>> {
    parse_sweep(&read(&sweep.path)?, sweep.timestamp_us, &sweep.path.display().to_string())
}

/// Parses a sweep's CSV bytes, every point at `timestamp_us`; `what` names it in errors.
pub fn parse_sweep(bytes: &[u8], timestamp_us: i64, what: &str) -> Result<Vec<LidarPoint>> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(std::io::Cursor::new(bytes));
    let mut out = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.map_err(|e| Error::data(format!("{what}: {e}")))?;
        let line = record.position().map_or(i + 1, |p| p.line() as usize);
        if record.len() < 3 {
            return Err(Error::data(format!(
                "{what} line {line}: expected x,y,z,intensity,ring, got {} columns",
                record.len()
            )));
        }
        let mut p = [0.0; 3];
        for (k, v) in p.iter_mut().enumerate() {
            let text = record[k].trim();
            *v = text.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                Error::data(format!(
                    "{what} line {line} column {}: expected a number, got {text:?}",
                    k + 1
                ))
            })?;
        }
        out.push(LidarPoint { p, t_us: timestamp_us });
    }
    Ok(out)
}

/// Writes a sweep (points in the SDK's frame; intensity 0; ring as given).
pub fn write_sweep(path: &Path, points: &[([f64; 3], u16)]) -> Result<()> {
    let mut text = String::with_capacity(points.len() * 32);
    for (p, ring) in points {
        text.push_str(&format!("{:.4},{:.4},{:.4},0,{ring}\n", p[0], p[1], p[2]));
    }
    crate::files::write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_parse_to_the_microsecond_and_bad_lines_are_named() {
        let t = parse_times(
            "Frame: 000001 Time: 1574859771.744660272\nFrame: 2 Time: 1574859772.5\n",
            "t",
        )
        .unwrap();
        assert_eq!(t, vec![(1, 1_574_859_771_744_660), (2, 1_574_859_772_500_000)]);
        let e = parse_times("Frame: 1 Time: 15.1\nFrame 2 Time: 3\n", "t").unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        assert!(parse_times("Frame: 1 Time: 15.-1\n", "t").is_err());
        let dir = std::env::temp_dir().join(format!("radar-ism-radiate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write_times(&dir.join("t.txt"), &t).unwrap();
        let back = parse_times(&std::fs::read_to_string(dir.join("t.txt")).unwrap(), "t").unwrap();
        assert_eq!(back, t);
        // Frames of one time, or one frame listed twice, would overwrite each other's labels.
        write_times(&dir.join("Navtech_Polar.txt"), &[(1, 5), (2, 5)]).unwrap();
        let e = stamped(&dir, "Navtech_Polar", "png").unwrap_err().to_string();
        assert!(e.contains("the same time or number"), "{e}");
        write_times(&dir.join("Navtech_Polar.txt"), &[(1, 5), (1, 6)]).unwrap();
        let e = stamped(&dir, "Navtech_Polar", "png").unwrap_err().to_string();
        assert!(e.contains("frame 1 is listed twice"), "{e}");
        write_times(&dir.join("Navtech_Polar.txt"), &[(2, 6), (1, 5)]).unwrap();
        let files = stamped(&dir, "Navtech_Polar", "png").unwrap();
        assert_eq!(files.iter().map(|s| s.timestamp_us).collect::<Vec<_>>(), [5, 6]);
        assert!(files[0].path.ends_with("Navtech_Polar/000001.png"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn scans_read_either_way_round_and_calibrations_place_the_lidar() {
        let dir =
            std::env::temp_dir().join(format!("radar-ism-radiate-img-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (rows, bins) = (AZIMUTHS, 7);
        let power: Vec<u8> = (0..rows * bins).map(|i| (i % 251) as u8).collect();
        let scan = NavtechScan {
            timestamps_us: vec![5; rows],
            encoders: vec![0; rows],
            valid: vec![true; rows],
            power: power.clone(),
            bins,
            range_resolution_m: 0.1736,
        };
        // One azimuth per column (as written), and one per row: both read back alike.
        let path = dir.join("000001.png");
        write_radar(&path, &scan).unwrap();
        let (w, h, _) = crate::render::decode_grey_png(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!((w, h), (AZIMUTHS, bins));
        let stamped = Stamped { timestamp_us: 5, path: path.clone() };
        assert_eq!(read_radar(&stamped).unwrap().power, power);
        std::fs::write(&path, crate::render::png_grey(bins, rows, &power).unwrap()).unwrap();
        assert_eq!(read_radar(&stamped).unwrap().power, power);
        let calib = dir.join("calib.yaml");
        std::fs::write(
            &calib,
            "radar_calib:\n  T: [0, 0, 0]\n  R: [0, 0, 0]\nlidar_calib:\n  T: [0.6, -0.1, 0.25]\n  R: [0, 0, 90]\n",
        )
        .unwrap();
        let t = read_calibration(&calib).unwrap();
        // The lidar 0.25 m above the radar (z down: -0.25), 0.6 m right and 0.1 m behind it.
        let o = rigid::apply(&t, [0.0; 3]);
        assert!(
            (o[0] + 0.1).abs() < 1e-9 && (o[1] - 0.6).abs() < 1e-9 && (o[2] + 0.25).abs() < 1e-9
        );
        std::fs::write(&calib, "radar_calib: {T: [0, 0]}\n").unwrap();
        assert!(read_calibration(&calib).unwrap_err().to_string().contains("lidar_calib"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn sweeps_keep_the_first_row_and_name_bad_ones() {
        let dir =
            std::env::temp_dir().join(format!("radar-ism-radiate-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("000001.csv");
        std::fs::write(&path, "-0.43844,-0.25764,-0.059469,1,18\n1,2,3,4,5\n").unwrap();
        let sweep = Stamped { timestamp_us: 7, path: path.clone() };
        let points = read_sweep(&sweep).unwrap();
        assert_eq!(points.len(), 2);
        assert_eq!(points[0].p, [-0.43844, -0.25764, -0.059469]);
        std::fs::write(&path, "1,2,3,4,5\n1,x,3,4,5\n").unwrap();
        assert!(read_sweep(&sweep).unwrap_err().to_string().contains("line 2"));
        // A point ahead and to the right in the SDK's frame is ahead and right in ours.
        let p = rigid::apply(&radar_from_sdk(), [2.0, 5.0, 1.0]);
        assert!((0..3).all(|k| (p[k] - [5.0, 2.0, -1.0][k]).abs() < 1e-9), "{p:?}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
