//! Where each scan of a drive was taken, from the files drives come with: the `manifest.json`
//! that `radar-ism simulate` writes (poses in the town frame) or a relative odometry CSV in the
//! Oxford Radar RobotCar layout (`gt/radar_odometry.csv`), chained into poses.

use crate::error::{Error, Result};
use crate::sim::Pose;

/// A scan and where it was taken.
#[derive(Debug, Clone, PartialEq)]
pub struct PosedScan {
    /// The scan's file name (simulate's `scan_png`), or its timestamp's decimal digits (the
    /// Oxford layout names each scan `<timestamp>.png`).
    pub name: String,
    /// The sensor's pose.
    pub pose: Pose,
}

/// The file of a posed scan: its name if that is a `.png`, else `<name>.png` (the Oxford layout
/// names scans by timestamp), and only a plain file name, so that a manifest cannot point
/// outside the scans' folder.
pub fn scan_file(scan: &PosedScan) -> Option<String> {
    let file =
        if scan.name.ends_with(".png") { scan.name.clone() } else { format!("{}.png", scan.name) };
    let plain = std::path::Path::new(&file).file_name().is_some_and(|f| f == file.as_str());
    (plain && file != ".png").then_some(file)
}

/// The scans of `posed` whose file `present` says the folder holds, in the poses' order, with
/// their files.
pub fn scans_in(posed: &[PosedScan], present: impl Fn(&str) -> bool) -> Vec<(String, &PosedScan)> {
    posed.iter().filter_map(|s| scan_file(s).filter(|f| present(f)).map(|f| (f, s))).collect()
}

/// The poses of `radar-ism simulate`'s `manifest.json`: every frame's `scan_png` and `pose`.
pub fn from_manifest(json: &[u8]) -> Result<Vec<PosedScan>> {
    let v: serde_json::Value = serde_json::from_slice(json)
        .map_err(|e| Error::data(format!("manifest.json is not JSON: {e}")))?;
    let frames = v["frames"]
        .as_array()
        .ok_or_else(|| Error::data("manifest.json: expected a \"frames\" array"))?;
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let name = f["scan_png"]
                .as_str()
                .ok_or_else(|| Error::data(format!("manifest.json frames[{i}]: no scan_png")))?;
            let pose: Pose = serde_json::from_value(f["pose"].clone())
                .map_err(|e| Error::data(format!("manifest.json frames[{i}].pose: {e}")))?;
            Ok(PosedScan { name: name.to_string(), pose })
        })
        .collect()
}

/// The longest motion one row of a radar odometry file may hold (the radar turns at 4 Hz: 100 m
/// a row is 400 m/s).
pub const MAX_ODOMETRY_STEP_M: f64 = 100.0;

/// Chains Oxford Radar RobotCar's relative radar odometry into poses, the first scan's
/// (the first row's destination) at the origin facing east.
///
/// Each row holds the source scan's pose in the destination scan's frame (`x` forward, `y`
/// right, `yaw` clockwise seen from above: the SDK's x-forward, z-down frame), the scans named
/// by `source_radar_timestamp` and `destination_radar_timestamp`; the rows run forward in
/// time, each destination the previous row's source, as the SDK's `interpolate_vo_poses`
/// chains them.
pub fn from_oxford_odometry(csv: &str) -> Result<Vec<PosedScan>> {
    let mut lines = csv.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| Error::data("radar_odometry.csv is empty"))?;
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    let column = |name: &str| {
        columns.iter().position(|c| *c == name).ok_or_else(|| {
            Error::data(format!("radar_odometry.csv: no column {name:?} in its header"))
        })
    };
    let (cx, cy, cyaw, csrc, cdst) = (
        column("x")?,
        column("y")?,
        column("yaw")?,
        column("source_radar_timestamp")?,
        column("destination_radar_timestamp")?,
    );
    let mut out: Vec<PosedScan> = Vec::new();
    let mut pose = Pose { x_m: 0.0, y_m: 0.0, heading_rad: 0.0 };
    for (n, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let field = |k: usize, what: &str| -> Result<&str> {
            cells
                .get(k)
                .copied()
                .ok_or_else(|| Error::data(format!("radar_odometry.csv line {}: no {what}", n + 1)))
        };
        let number = |k: usize, what: &str| -> Result<f64> {
            let text = field(k, what)?;
            text.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                Error::data(format!(
                    "radar_odometry.csv line {}: {what} is {text:?}, expected a finite number",
                    n + 1
                ))
            })
        };
        let (x, y, yaw) = (number(cx, "x")?, number(cy, "y")?, number(cyaw, "yaw")?);
        // One row is the motion between two scans a quarter of a second apart: a step that
        // long is a corrupt row, which would otherwise surface as an absurd map size.
        if x.hypot(y) > MAX_ODOMETRY_STEP_M {
            return Err(Error::data(format!(
                "radar_odometry.csv line {}: a step of ({x}, {y}) m between two scans, expected at most {MAX_ODOMETRY_STEP_M} m",
                n + 1
            )));
        }
        let (src, dst) =
            (field(csrc, "source_radar_timestamp")?, field(cdst, "destination_radar_timestamp")?);
        match out.last() {
            None => out.push(PosedScan { name: dst.to_string(), pose }),
            Some(last) if last.name != dst => {
                return Err(Error::data(format!(
                    "radar_odometry.csv line {}: destination {dst} is not the previous row's source {}",
                    n + 1,
                    last.name
                )));
            }
            Some(_) => {}
        }
        let (fwd, right) = (
            [pose.heading_rad.cos(), pose.heading_rad.sin()],
            [pose.heading_rad.sin(), -pose.heading_rad.cos()],
        );
        pose = Pose {
            x_m: pose.x_m + x * fwd[0] + y * right[0],
            y_m: pose.y_m + x * fwd[1] + y * right[1],
            heading_rad: pose.heading_rad - yaw,
        };
        out.push(PosedScan { name: src.to_string(), pose });
    }
    if out.is_empty() {
        return Err(Error::data("radar_odometry.csv has a header and no rows"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw,source_radar_timestamp,destination_radar_timestamp";

    #[test]
    fn odometry_chains_forward_steps_and_turns() {
        // Two metres forward, then a quarter turn to the right, then two metres forward.
        let csv = format!(
            "{HEADER}\n1,0,2.0,0,0,0,0,0,11,10\n2,1,0,0,0,0,0,{},12,11\n3,2,2.0,0,0,0,0,0,13,12\n",
            std::f64::consts::FRAC_PI_2
        );
        let p = from_oxford_odometry(&csv).unwrap();
        let names: Vec<&str> = p.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["10", "11", "12", "13"]);
        let last = p[3].pose;
        // Facing east, a right turn faces south: the last step goes to (2, -2).
        assert!((last.x_m - 2.0).abs() < 1e-9 && (last.y_m + 2.0).abs() < 1e-9, "{last:?}");
        assert!((last.heading_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }

    #[test]
    fn scan_files_stay_inside_the_folder() {
        let pose = Pose { x_m: 0.0, y_m: 0.0, heading_rad: 0.0 };
        let named = |n: &str| PosedScan { name: n.into(), pose };
        assert_eq!(scan_file(&named("1547131046353776")).as_deref(), Some("1547131046353776.png"));
        assert_eq!(scan_file(&named("000001.png")).as_deref(), Some("000001.png"));
        for bad in ["../x.png", "/etc/passwd", "a/b", "../..", ""] {
            assert_eq!(scan_file(&named(bad)), None, "{bad}");
        }
        let posed = [named("a"), named("b.png"), named("c")];
        let found = scans_in(&posed, |f| f != "c.png");
        assert_eq!(found.iter().map(|f| f.0.as_str()).collect::<Vec<_>>(), ["a.png", "b.png"]);
    }

    #[test]
    fn the_oxford_sample_chains_into_a_drive_along_the_street() {
        let csv = include_str!("../../www/samples/oxford-radar-robotcar/radar_odometry.csv");
        let p = from_oxford_odometry(csv).unwrap();
        assert!(p.len() >= 11);
        assert!(p.iter().any(|s| s.name == "1547131046353776"));
        let end = p.last().unwrap().pose;
        // About 2.3 m per scan, nearly straight ahead.
        assert!(end.x_m > 15.0 && end.y_m.abs() < 0.2 * end.x_m, "{end:?}");
    }

    #[test]
    fn bad_files_name_the_line_and_the_field() {
        let e = from_oxford_odometry(&format!("{HEADER}\n1,0,abc,0,0,0,0,0,11,10\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("x is \"abc\""), "{e}");
        let e = from_oxford_odometry("a,b\n1,2\n").unwrap_err().to_string();
        assert!(e.contains("no column \"x\""), "{e}");
        let gap = format!("{HEADER}\n1,0,1,0,0,0,0,0,11,10\n3,2,1,0,0,0,0,0,13,12\n");
        assert!(from_oxford_odometry(&gap).unwrap_err().to_string().contains("line 3"));
        let leap = format!("{HEADER}\n1,0,2.0,0,0,0,0,0,11,10\n2,1,1e30,0,0,0,0,0,12,11\n");
        let e = from_oxford_odometry(&leap).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("at most 100 m"), "{e}");
        assert!(from_oxford_odometry("").is_err());
        assert!(from_manifest(b"{}").is_err());
        assert!(from_manifest(b"{\"frames\": [{\"scan_png\": \"a.png\"}]}").is_err());
        let ok = br#"{"frames": [{"scan_png": "a.png", "pose": {"x_m": 1, "y_m": 2, "heading_rad": 0.5}}]}"#;
        assert_eq!(from_manifest(ok).unwrap()[0].pose.y_m, 2.0);
    }
}
