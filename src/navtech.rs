//! Real Navtech scans: the polar PNG layout of Oxford Radar RobotCar and Boreas.
//!
//! A scan is an 8-bit greyscale PNG with one row per azimuth (usually 400). Each row holds:
//! - bytes 0-7: the azimuth's UNIX timestamp in microseconds, `int64`, **little-endian** (the
//!   Oxford SDK's `load_radar` reads them with numpy's native `view(np.int64)` on x86, and Boreas'
//!   `pyboreas` does the same);
//! - bytes 8-9: the encoder value, `uint16`, little-endian; azimuth = value / 5600 * 2 pi;
//! - byte 10: valid flag (255 = valid) in Oxford; unused in Boreas (we read it the same way and
//!   treat Boreas rows as valid unless the byte is 0 on every row);
//! - bytes 11..: the power of each range bin, 0-255.
//!
//! Range resolution is not stored in the file, so it is a parameter: Oxford's CTS350-X uses
//! 0.0438 m per bin (the documented figure; the SDK's code hard-codes 0.0432 m, which we do not
//! follow because the data set's documentation and the sensor's configuration say 0.0438 m);
//! Boreas uses 0.0596 m before 2021-09-21 and 0.04381 m after.

use crate::error::{Error, Result};
use crate::geometry::{PolarGrid, PolarScan};

/// Columns of metadata before the power bins.
pub const META_COLUMNS: usize = 11;
/// Encoder counts per revolution.
pub const ENCODER_SIZE: f64 = 5600.0;
/// Upper bounds so no file allocates without bound.
pub const MAX_ROWS: usize = 8192;
/// Upper bound on range bins per row.
pub const MAX_BINS: usize = 16_384;

/// The coarsest range bin a scan may declare (m): every reader and the JS API share it.
pub const MAX_RANGE_RESOLUTION_M: f64 = 10.0;

/// The widest part of the turn a scan may leave without a valid row (Navtech sensors write 400
/// azimuths of 0.9 degrees; the Oxford data marks a few of them invalid now and then).
pub const MAX_AZIMUTH_GAP_DEG: f64 = 30.0;
/// 2021-09-21 00:00 UTC in UNIX microseconds: Boreas scans from then on have 0.04381 m bins.
pub const BOREAS_RECONFIGURED_US: i64 = 1_632_182_400_000_000;
/// 2015-01-01 in UNIX microseconds: row timestamps before it are not real times.
const PLAUSIBLE_SINCE_US: i64 = 1_420_070_400_000_000;
/// 2100-01-01 in UNIX microseconds: times after it are another unit (nanoseconds) misread.
const PLAUSIBLE_UNTIL_US: i64 = 4_102_444_800_000_000;

/// Whether `t_us` can be the time of a real drive (2015 to 2100): Boreas' bin size follows it.
fn is_real_time_us(t_us: i64) -> bool {
    (PLAUSIBLE_SINCE_US..PLAUSIBLE_UNTIL_US).contains(&t_us)
}

/// The datasets whose layouts radar-ism reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DatasetKind {
    /// Oxford Radar RobotCar.
    Oxford,
    /// Boreas.
    Boreas,
    /// RADIATE.
    Radiate,
}

impl std::str::FromStr for DatasetKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "oxford" => Ok(Self::Oxford),
            "boreas" => Ok(Self::Boreas),
            "radiate" => Ok(Self::Radiate),
            _ => Err(Error::param("dataset", "oxford, boreas or radiate", s)),
        }
    }
}

impl std::fmt::Display for DatasetKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Oxford => "oxford",
            Self::Boreas => "boreas",
            Self::Radiate => "radiate",
        })
    }
}

/// Azimuths of a RADIATE scan.
pub const RADIATE_AZIMUTHS: usize = 400;

/// Known data-set layouts (bins and bin size).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// Oxford Radar RobotCar: 3768 bins of 0.0438 m.
    Oxford,
    /// Boreas before 2021-09-21: 3360 bins of 0.0596 m.
    BoreasEarly,
    /// Boreas from 2021-09-21: 3360 bins of 0.04381 m.
    BoreasLate,
    /// RADIATE's Navtech CTS350-X: 576 bins of 0.1736 m (100 m).
    Radiate,
    /// The simulator's default profile (`PolarGrid::paper`): 300 bins of 0.3 m.
    Simulated,
}

impl Layout {
    /// Metres per range bin.
    pub fn range_resolution_m(self) -> f64 {
        match self {
            Layout::Oxford => 0.0438,
            Layout::BoreasEarly => 0.0596,
            Layout::BoreasLate => 0.04381,
            Layout::Radiate => 0.1736,
            Layout::Simulated => 0.3,
        }
    }

    /// Range bins per row.
    pub fn bins(self) -> usize {
        match self {
            Layout::Oxford => 3768,
            Layout::BoreasEarly | Layout::BoreasLate => 3360,
            Layout::Radiate => 576,
            Layout::Simulated => 300,
        }
    }

    /// The Boreas layout in use at `timestamp_us` (UNIX microseconds): Boreas' radar was
    /// reconfigured on 2021-09-21 from 0.0596 m to 0.04381 m bins at the same bin count, so the
    /// time decides, as pyboreas' `load_radar` does with the file name's timestamp (the later
    /// bins only strictly after the cutover: its `t > upgrade_time`).
    pub fn boreas_at(timestamp_us: i64) -> Self {
        if timestamp_us <= BOREAS_RECONFIGURED_US {
            Layout::BoreasEarly
        } else {
            Layout::BoreasLate
        }
    }

    /// The layout of a file by its bin count (3360 bins are Boreas, whose resolution needs the
    /// scan's time: [`Layout::boreas_at`]; this returns the later one).
    pub fn guess(bins: usize) -> Option<Self> {
        match bins {
            3768 => Some(Layout::Oxford),
            3360 => Some(Layout::BoreasLate),
            300 => Some(Layout::Simulated),
            _ => None,
        }
    }
}

/// A decoded Navtech scan.
#[derive(Debug, Clone, PartialEq)]
pub struct NavtechScan {
    /// Per-azimuth UNIX timestamps (microseconds).
    pub timestamps_us: Vec<i64>,
    /// Per-azimuth encoder values (0..5600).
    pub encoders: Vec<u16>,
    /// Per-azimuth validity.
    pub valid: Vec<bool>,
    /// Power bytes, `rows x bins`, row-major.
    pub power: Vec<u8>,
    /// Range bins per row.
    pub bins: usize,
    /// Metres per range bin.
    pub range_resolution_m: f64,
}

impl NavtechScan {
    /// Number of azimuth rows.
    pub fn rows(&self) -> usize {
        self.encoders.len()
    }

    /// Azimuth of row `i` in radians (from its encoder value).
    pub fn azimuth_rad(&self, i: usize) -> f64 {
        self.encoders[i] as f64 / ENCODER_SIZE * std::f64::consts::TAU
    }

    /// A scan on a uniform grid from 8-bit powers, e.g. the simulator's output.
    pub fn from_grid(
        grid: &PolarGrid,
        power: &[u8],
        start_us: i64,
        rotation_us: i64,
    ) -> Result<Self> {
        crate::error::ensure_len("power", power.len(), grid.len(), "azimuths x range_bins")?;
        let rows = grid.azimuths;
        Ok(Self {
            timestamps_us: (0..rows)
                .map(|i| start_us + rotation_us * i as i64 / rows as i64)
                .collect(),
            encoders: (0..rows)
                .map(|i| {
                    (libm::round(
                        grid.azimuth_rad(i).rem_euclid(std::f64::consts::TAU)
                            / std::f64::consts::TAU
                            * ENCODER_SIZE,
                    ) as u16)
                        % ENCODER_SIZE as u16
                })
                .collect(),
            valid: vec![true; rows],
            power: power.to_vec(),
            bins: grid.range_bins,
            range_resolution_m: grid.bin_size_m,
        })
    }

    /// Encodes into the PNG layout.
    pub fn encode_png(&self) -> Result<Vec<u8>> {
        let rows = self.rows();
        if rows == 0 || self.bins == 0 {
            return Err(Error::data("cannot encode an empty scan"));
        }
        crate::error::ensure_len("power", self.power.len(), rows * self.bins, "rows x bins")?;
        let width = META_COLUMNS + self.bins;
        let mut raw = Vec::with_capacity(rows * width);
        for i in 0..rows {
            raw.extend_from_slice(&self.timestamps_us[i].to_le_bytes());
            raw.extend_from_slice(&self.encoders[i].to_le_bytes());
            raw.push(if self.valid[i] { 255 } else { 0 });
            raw.extend_from_slice(&self.power[i * self.bins..(i + 1) * self.bins]);
        }
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, width as u32, rows as u32);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_compression(png::Compression::Fast);
            let mut w = enc.write_header().map_err(|e| Error::io_other("PNG encoder", e))?;
            w.write_image_data(&raw).map_err(|e| Error::io_other("PNG encoder", e))?;
        }
        Ok(out)
    }

    /// A radar file as dataset `kind` stores it, taken at `timestamp_us` (its file name's time
    /// for Oxford and Boreas, the times file's for RADIATE): Oxford's and Boreas' Navtech PNGs
    /// (Boreas' bin size follows the time, as pyboreas' `load_radar` does: [`Layout::boreas_at`]),
    /// RADIATE's grey images of one azimuth per column (576 range bins of 0.1736 m by 400
    /// azimuths; the other orientation, one azimuth per row, is read too: the axis of 400 is the
    /// azimuths'), every azimuth at the scan's time, evenly spaced clockwise from forward.
    pub fn decode_dataset(bytes: &[u8], kind: DatasetKind, timestamp_us: i64) -> Result<Self> {
        match kind {
            DatasetKind::Oxford => {
                Self::decode_png(bytes, Some(Layout::Oxford.range_resolution_m()))
            }
            DatasetKind::Boreas => {
                // The bin size follows the time: a time that is none (a frame number, another
                // unit) would pick one silently.
                if !is_real_time_us(timestamp_us) {
                    return Err(Error::data(format!(
                        "a Boreas scan's bin size (0.0596 m before 2021-09-21, 0.04381 m after) follows its file name's UNIX time, but {timestamp_us} us is no time of a real drive (2015 to 2100)"
                    )));
                }
                Self::decode_png(bytes, Some(Layout::boreas_at(timestamp_us).range_resolution_m()))
            }
            DatasetKind::Radiate => Self::decode_radiate(bytes, timestamp_us),
        }
    }

    fn decode_radiate(bytes: &[u8], timestamp_us: i64) -> Result<Self> {
        let (width, height, pixels) = crate::render::decode_grey_png(bytes)?;
        let bounded = |rows: usize, bins: usize| {
            (1..=MAX_ROWS).contains(&rows) && (1..=MAX_BINS).contains(&bins)
        };
        let columns_are_azimuths = width == RADIATE_AZIMUTHS && height != RADIATE_AZIMUTHS;
        let (rows, bins) = if columns_are_azimuths { (width, height) } else { (height, width) };
        // RADIATE's sensor writes 400 azimuths of 576 bins; a scan cut shorter in range (as
        // `simulate --export radiate` writes, to the model's reach) is read as it is.
        let full = Layout::Radiate.bins();
        if !bounded(rows, bins) || rows != RADIATE_AZIMUTHS || bins > full {
            return Err(Error::data(format!(
                "expected {RADIATE_AZIMUTHS} azimuths of at most {full} range bins (576 x 400 pixels), got {width} x {height} pixels"
            )));
        }
        let power = if columns_are_azimuths {
            (0..rows)
                .flat_map(|a| (0..bins).map(move |r| (a, r)))
                .map(|(a, r)| pixels[r * width + a])
                .collect()
        } else {
            pixels
        };
        Ok(Self {
            timestamps_us: vec![timestamp_us; rows],
            encoders: (0..rows)
                .map(|k| {
                    ((k as f64 * ENCODER_SIZE / rows as f64).round() as u16) % ENCODER_SIZE as u16
                })
                .collect(),
            valid: vec![true; rows],
            power,
            bins,
            range_resolution_m: Layout::Radiate.range_resolution_m(),
        })
    }

    /// Decodes a PNG in the Navtech layout. `range_resolution_m` of `None` guesses it from the
    /// bin count (Oxford 3768, Boreas 3360, the simulator 300) and otherwise errors.
    pub fn decode_png(bytes: &[u8], range_resolution_m: Option<f64>) -> Result<Self> {
        let (width, height, pixels) =
            crate::render::decode_grey_png(bytes).map_err(|e| match e {
                Error::Unsupported(m) => {
                    Error::Unsupported(format!("Navtech scans are 8-bit greyscale PNGs: {m}"))
                }
                other => other,
            })?;
        if height == 0 || height > MAX_ROWS {
            return Err(Error::data(format!(
                "expected 1 to {MAX_ROWS} azimuth rows, got {height}"
            )));
        }
        if width <= META_COLUMNS || width > META_COLUMNS + MAX_BINS {
            return Err(Error::data(format!(
                "expected {META_COLUMNS} metadata columns plus 1 to {MAX_BINS} range bins per row, got a width of {width}"
            )));
        }
        let bins = width - META_COLUMNS;
        let resolution = match range_resolution_m {
            Some(r) if r.is_finite() && r > 0.0 && r <= MAX_RANGE_RESOLUTION_M => r,
            Some(r) => {
                return Err(Error::param(
                    "range_resolution_m",
                    format!("a bin size in (0, {MAX_RANGE_RESOLUTION_M}] m"),
                    r,
                ));
            }
            None if bins == Layout::BoreasLate.bins() => {
                // Boreas: the resolution follows the scan's time (its rows carry it, the same
                // microseconds as the file name pyboreas reads).
                let mut times: Vec<i64> = pixels.chunks_exact(width).map(|row| i64::from_le_bytes(row[0..8].try_into().expect("8 bytes"))).collect();
                times.sort_unstable();
                let t = times[times.len() / 2];
                if !is_real_time_us(t) {
                    return Err(Error::data(format!("a scan of 3360 bins is Boreas, whose bin size (0.0596 m before 2021-09-21, 0.04381 m after) follows its time, but its rows carry no real timestamp (median {t} us): give the range resolution explicitly")));
                }
                Layout::boreas_at(t).range_resolution_m()
            }
            None => Layout::guess(bins)
                .map(Layout::range_resolution_m)
                .ok_or_else(|| Error::data(format!("cannot tell the range resolution of a scan with {bins} bins (Oxford has 3768, Boreas 3360, the simulator 300): give it explicitly")))?,
        };
        let mut scan = NavtechScan {
            timestamps_us: Vec::with_capacity(height),
            encoders: Vec::with_capacity(height),
            valid: Vec::with_capacity(height),
            power: Vec::with_capacity(height * bins),
            bins,
            range_resolution_m: resolution,
        };
        for (i, row) in pixels.chunks_exact(width).enumerate() {
            scan.timestamps_us.push(i64::from_le_bytes(row[0..8].try_into().expect("8 bytes")));
            let enc = u16::from_le_bytes([row[8], row[9]]);
            if enc as f64 >= ENCODER_SIZE {
                return Err(Error::data(format!("row {i}: encoder value {enc} outside [0, 5600)")));
            }
            scan.encoders.push(enc);
            scan.valid.push(row[10] == 255);
            scan.power.extend_from_slice(&row[META_COLUMNS..]);
        }
        // Boreas leaves the valid byte unused (0): then every row counts as valid.
        if scan.valid.iter().all(|v| !v) {
            scan.valid.iter_mut().for_each(|v| *v = true);
        }
        Ok(scan)
    }

    /// Resamples onto a model's polar grid in `[0, 1]`: range bins averaged into the grid's
    /// bins (source bin centres within each target bin), azimuths interpolated linearly from the
    /// encoder angles of the valid rows (not assumed uniform), wrapping at 360 degrees.
    pub fn to_polar_grid(&self, grid: &PolarGrid) -> Result<PolarScan> {
        let rows = self.covering_rows()?;
        // Range pooling: each target bin averages the source bins whose centres fall inside it.
        let mut pooled = vec![0f32; rows.len() * grid.range_bins];
        let mut starts = Vec::with_capacity(grid.range_bins + 1);
        for j in 0..=grid.range_bins {
            let edge = j as f64 * grid.bin_size_m / self.range_resolution_m - 0.5;
            starts.push((edge.ceil().max(0.0) as usize).min(self.bins));
        }
        for (k, &i) in rows.iter().enumerate() {
            let src = &self.power[i * self.bins..(i + 1) * self.bins];
            let dst = &mut pooled[k * grid.range_bins..(k + 1) * grid.range_bins];
            for j in 0..grid.range_bins {
                let (a, b) = (starts[j], starts[j + 1]);
                if b > a {
                    let s: u32 = src[a..b].iter().map(|&v| v as u32).sum();
                    dst[j] = s as f32 / (255.0 * (b - a) as f32);
                } else {
                    // Target bins finer than the source: nearest source bin. Beyond the scan's
                    // last bin nothing was measured: 0, not the last bin stretched outwards.
                    let c = ((j as f64 + 0.5) * grid.bin_size_m / self.range_resolution_m - 0.5)
                        .round()
                        .max(0.0) as usize;
                    dst[j] = src.get(c).map_or(0.0, |&v| v as f32 / 255.0);
                }
            }
        }
        // Azimuth interpolation over the rows sorted by angle.
        let mut order: Vec<(f64, usize)> =
            rows.iter().enumerate().map(|(k, &i)| (self.azimuth_rad(i), k)).collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let tau = std::f64::consts::TAU;
        let mut out = vec![0f32; grid.len()];
        for i in 0..grid.azimuths {
            let a = grid.azimuth_rad(i).rem_euclid(tau);
            let p = order.partition_point(|o| o.0 <= a);
            let (lo, hi) = (
                if p == 0 { order[order.len() - 1] } else { order[p - 1] },
                if p == order.len() { order[0] } else { order[p] },
            );
            let span = (hi.0 - lo.0).rem_euclid(tau);
            let f = if span > 1e-12 { ((a - lo.0).rem_euclid(tau) / span) as f32 } else { 0.0 };
            let (l, h) = (
                &pooled[lo.1 * grid.range_bins..(lo.1 + 1) * grid.range_bins],
                &pooled[hi.1 * grid.range_bins..(hi.1 + 1) * grid.range_bins],
            );
            for j in 0..grid.range_bins {
                out[i * grid.range_bins + j] = l[j] * (1.0 - f) + h[j] * f;
            }
        }
        PolarScan::new(*grid, out)
    }

    /// The valid rows, checked to cover the turn: at least two distinct azimuths and no gap
    /// between neighbours wider than [`MAX_AZIMUTH_GAP_DEG`] (or two of the scan's own steps,
    /// where it has few rows). A scan of one azimuth, of one azimuth repeated or of part of a
    /// turn would otherwise be interpolated round the whole circle into a scan that never was.
    fn covering_rows(&self) -> Result<Vec<usize>> {
        let rows: Vec<usize> = (0..self.rows()).filter(|&i| self.valid[i]).collect();
        if rows.is_empty() {
            return Err(Error::data("the scan has no valid azimuth rows"));
        }
        let mut angles: Vec<u16> = rows.iter().map(|&i| self.encoders[i]).collect();
        angles.sort_unstable();
        angles.dedup();
        if angles.len() < 2 {
            return Err(Error::data(format!(
                "the scan's {} valid rows all lie at one azimuth (encoder {}): expected a sweep round the turn",
                rows.len(),
                angles[0]
            )));
        }
        let turn = ENCODER_SIZE as u32;
        let (gap, after) = angles
            .iter()
            .zip(angles.iter().cycle().skip(1))
            .map(|(&a, &b)| ((b as u32 + turn - a as u32) % turn, a))
            .map(|(g, a)| (if g == 0 { turn } else { g }, a))
            .max()
            .expect("two angles");
        let gap_deg = gap as f64 / ENCODER_SIZE * 360.0;
        let limit_deg = MAX_AZIMUTH_GAP_DEG.max(2.0 * 360.0 / self.rows() as f64);
        if gap_deg > limit_deg + 1e-9 {
            return Err(Error::data(format!(
                "the scan's valid rows leave {gap_deg:.1} degrees of the turn without a measurement (from encoder {after}), expected at most {limit_deg:.1}: a partial sweep or missing rows"
            )));
        }
        Ok(rows)
    }

    /// The scan as the sensor wrote it, on its own grid (its rows and bins, azimuth 0 first):
    /// what the detectors run on at native resolution.
    pub fn native_scan(&self) -> Result<PolarScan> {
        PolarScan::from_bytes(
            PolarGrid::new(self.rows(), self.bins, self.range_resolution_m)?,
            &self.power,
        )
    }

    /// The Oxford SDK's `radar_polar_to_cartesian`: a `width x width` image of `resolution_m`
    /// cells, x forward (up), y right, bilinear in (range, azimuth) with the SDK's
    /// `sample_u = (range - res / 2) / res`, `sample_v = (angle - azimuth[0]) / step`, zero
    /// outside, and with `interpolate_crossover` the seam between the last and first row blended.
    pub fn to_cartesian(
        &self,
        resolution_m: f64,
        width: usize,
        interpolate_crossover: bool,
    ) -> Result<Vec<f32>> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(Error::param("resolution_m", "a positive cell size", resolution_m));
        }
        if width == 0 || width > 8192 {
            return Err(Error::param("width", "an image width in [1, 8192]", width));
        }
        let rows = self.rows();
        if rows < 2 {
            return Err(Error::data(format!("expected at least 2 azimuth rows, got {rows}")));
        }
        self.covering_rows()?;
        let min_range = if width.is_multiple_of(2) {
            (width as f64 / 2.0 - 0.5) * resolution_m
        } else {
            (width / 2) as f64 * resolution_m
        };
        let step = self.azimuth_rad(1) - self.azimuth_rad(0);
        if step.abs() < 1e-12 {
            return Err(Error::data("the first two azimuths are equal: cannot infer the step"));
        }
        let a0 = self.azimuth_rad(0);
        let res = self.range_resolution_m;
        let mut out = vec![0f32; width * width];
        let px = |v: i64, u: i64| -> f32 {
            // Row v of the (optionally padded) polar image, column u; zero outside.
            let (v, u) = if interpolate_crossover { (v - 1, u) } else { (v, u) };
            let v = if interpolate_crossover { v.rem_euclid(rows as i64) } else { v };
            if v < 0 || v >= rows as i64 || u < 0 || u >= self.bins as i64 {
                0.0
            } else {
                self.power[v as usize * self.bins + u as usize] as f32 / 255.0
            }
        };
        for r in 0..width {
            let x = min_range - r as f64 * (2.0 * min_range) / (width.max(2) - 1) as f64;
            for c in 0..width {
                let y = -min_range + c as f64 * (2.0 * min_range) / (width.max(2) - 1) as f64;
                let range = (x * x + y * y).sqrt();
                let mut angle = libm::atan2(y, x);
                if angle < 0.0 {
                    angle += std::f64::consts::TAU;
                }
                let u = (range - res / 2.0) / res;
                let mut v = (angle - a0) / step;
                if interpolate_crossover {
                    v += 1.0;
                }
                let (u0, v0) = (u.floor(), v.floor());
                let (fu, fv) = ((u - u0) as f32, (v - v0) as f32);
                let (u0, v0) = (u0 as i64, v0 as i64);
                out[r * width + c] = px(v0, u0) * (1.0 - fu) * (1.0 - fv)
                    + px(v0, u0 + 1) * fu * (1.0 - fv)
                    + px(v0 + 1, u0) * (1.0 - fu) * fv
                    + px(v0 + 1, u0 + 1) * fu * fv;
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform_scan(rows: usize, bins: usize, res: f64) -> NavtechScan {
        let grid = PolarGrid::new(rows, bins, res).unwrap();
        let power: Vec<u8> = (0..rows * bins).map(|i| ((i * 7) % 256) as u8).collect();
        NavtechScan::from_grid(&grid, &power, 1_500_000_000_000_000, 250_000).unwrap()
    }

    #[test]
    fn a_scan_that_does_not_cover_the_turn_is_refused_by_both_resamplers() {
        let paper = PolarGrid::paper();
        let refused = |s: &NavtechScan, what: &str| {
            let e = s.to_polar_grid(&paper).unwrap_err().to_string();
            assert!(e.contains(what), "to_polar_grid: {e}");
            let e = s.to_cartesian(0.5, 100, true).unwrap_err().to_string();
            assert!(e.contains(what), "to_cartesian: {e}");
        };
        let full = uniform_scan(400, 20, 0.3);
        let mut repeated = full.clone();
        repeated.encoders.fill(1400);
        refused(&repeated, "all lie at one azimuth");
        let mut quarter = full.clone();
        quarter.valid[100..].fill(false);
        refused(&quarter, "270.9 degrees of the turn without a measurement");
        let mut gap = full.clone();
        gap.valid[50..90].fill(false); // 36 degrees
        refused(&gap, "without a measurement");
        // A few missing rows, as real scans have, are interpolated over.
        let mut few = full.clone();
        few.valid[50..80].fill(false); // 27.9 degrees
        assert!(few.to_polar_grid(&paper).is_ok());
        assert!(full.to_cartesian(0.5, 100, true).is_ok());
    }

    #[test]
    fn png_round_trip_is_exact() {
        let s = uniform_scan(400, 3768, 0.0438);
        let png = s.encode_png().unwrap();
        let d = NavtechScan::decode_png(&png, None).unwrap();
        assert_eq!(d, s);
        assert_eq!(d.encoders[100], 1400);
        assert!((d.azimuth_rad(100) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // The simulator's own scans (300 bins of 0.3 m) are recognised too; others need the
        // resolution spelt out.
        let sim = NavtechScan::decode_png(&uniform_scan(4, 300, 0.3).encode_png().unwrap(), None)
            .unwrap();
        assert_eq!(sim.range_resolution_m, 0.3);
        let odd = NavtechScan::decode_png(&uniform_scan(4, 301, 0.3).encode_png().unwrap(), None)
            .unwrap_err();
        assert!(odd.to_string().contains("301 bins"), "{odd}");
    }

    #[test]
    fn metadata_bytes_are_little_endian() {
        let s = uniform_scan(4, 5, 0.3);
        let png = s.encode_png().unwrap();
        let mut dec = png::Decoder::new(std::io::Cursor::new(&png)).read_info().unwrap();
        let mut buf = vec![0; dec.output_buffer_size().unwrap()];
        dec.next_frame(&mut buf).unwrap();
        let t = 1_500_000_000_000_000i64;
        assert_eq!(&buf[0..8], &t.to_le_bytes());
        // Row 1: encoder 1400 = 0x0578, little-endian.
        assert_eq!(&buf[16 + 8..16 + 10], &[0x78, 0x05]);
        assert_eq!(buf[16 + 10], 255);
    }

    #[test]
    fn bad_files_get_errors_not_panics() {
        assert!(NavtechScan::decode_png(&[], None).unwrap_err().to_string().contains("empty"));
        assert!(NavtechScan::decode_png(b"not a png at all", None).is_err());
        let png = uniform_scan(400, 3768, 0.0438).encode_png().unwrap();
        let e = NavtechScan::decode_png(&png[..png.len() / 2], None).unwrap_err().to_string();
        assert!(e.contains("corrupt") || e.contains("PNG"), "{e}");
        // Unknown bin counts need an explicit resolution.
        let png = uniform_scan(8, 100, 0.3).encode_png().unwrap();
        assert!(NavtechScan::decode_png(&png, None).unwrap_err().to_string().contains("100 bins"));
        assert!(NavtechScan::decode_png(&png, Some(0.3)).is_ok());
        // 16-bit PNGs are not Navtech scans.
        let mut out = Vec::new();
        {
            let mut e = png::Encoder::new(&mut out, 20, 2);
            e.set_color(png::ColorType::Grayscale);
            e.set_depth(png::BitDepth::Sixteen);
            e.write_header().unwrap().write_image_data(&[0u8; 80]).unwrap();
        }
        assert!(matches!(NavtechScan::decode_png(&out, Some(0.3)), Err(Error::Unsupported(_))));
        // Too narrow: only metadata.
        let mut out = Vec::new();
        {
            let mut e = png::Encoder::new(&mut out, 11, 2);
            e.set_color(png::ColorType::Grayscale);
            e.write_header().unwrap().write_image_data(&[0u8; 22]).unwrap();
        }
        assert!(
            NavtechScan::decode_png(&out, Some(0.3))
                .unwrap_err()
                .to_string()
                .contains("width of 11")
        );
    }

    #[test]
    fn radiate_scans_must_have_its_azimuths_and_at_most_its_bins() {
        let grey = |w, h| crate::render::png_grey(w, h, &vec![7u8; w * h]).unwrap();
        let read = |png: &[u8]| NavtechScan::decode_dataset(png, DatasetKind::Radiate, 0);
        for (w, h) in [(10, 10), (577, 400), (576, 399)] {
            let e = read(&grey(w, h)).unwrap_err().to_string();
            assert!(
                e.contains("expected 400 azimuths of at most 576 range bins"),
                "{w} x {h}: {e}"
            );
        }
        assert_eq!(read(&grey(576, 400)).unwrap().bins, 576);
        assert_eq!(read(&grey(511, 400)).unwrap().bins, 511, "cut to the model's reach");
    }

    #[test]
    fn nothing_is_read_beyond_a_short_scans_last_bin() {
        // Two bins of 0.3 m onto bins of 0.1 m out to 1 m: the last four lie beyond the scan.
        let grid = PolarGrid::new(4, 2, 0.3).unwrap();
        let s = NavtechScan::from_grid(&grid, &[255u8; 8], 0, 1000).unwrap();
        let p = s.to_polar_grid(&PolarGrid::new(4, 10, 0.1).unwrap()).unwrap();
        assert!(p.values()[..6].iter().all(|&v| v == 1.0), "{:?}", &p.values()[..10]);
        assert!(p.values()[6..10].iter().all(|&v| v == 0.0), "{:?}", &p.values()[..10]);
    }

    #[test]
    fn boreas_resolution_follows_the_scan_time() {
        let mut early = uniform_scan(4, 3360, 0.0596);
        early.timestamps_us = vec![1_606_417_230_036_848; 4]; // 2020-11-26
        let d = NavtechScan::decode_png(&early.encode_png().unwrap(), None).unwrap();
        assert_eq!(d.range_resolution_m, 0.0596);
        let mut late = uniform_scan(4, 3360, 0.04381);
        late.timestamps_us = vec![1_637_161_524_000_000; 4]; // 2021-11-17
        let d = NavtechScan::decode_png(&late.encode_png().unwrap(), None).unwrap();
        assert_eq!(d.range_resolution_m, 0.04381);
        let mut untimed = uniform_scan(4, 3360, 0.04381);
        untimed.timestamps_us = vec![0; 4];
        let e =
            NavtechScan::decode_png(&untimed.encode_png().unwrap(), None).unwrap_err().to_string();
        assert!(e.contains("timestamp"), "{e}");
        assert!(NavtechScan::decode_png(&untimed.encode_png().unwrap(), Some(0.0596)).is_ok());
    }

    #[test]
    fn boreas_takes_the_later_bins_only_strictly_after_the_cutover_as_pyboreas_does() {
        assert_eq!(Layout::boreas_at(BOREAS_RECONFIGURED_US - 1), Layout::BoreasEarly);
        assert_eq!(Layout::boreas_at(BOREAS_RECONFIGURED_US), Layout::BoreasEarly);
        assert_eq!(Layout::boreas_at(BOREAS_RECONFIGURED_US + 1), Layout::BoreasLate);
    }

    #[test]
    fn a_boreas_file_time_that_is_no_time_is_refused_not_guessed() {
        let png = uniform_scan(4, 3360, 0.0596).encode_png().unwrap();
        let read = |t: i64| NavtechScan::decode_dataset(&png, DatasetKind::Boreas, t);
        assert_eq!(read(1_606_417_230_036_848).unwrap().range_resolution_m, 0.0596);
        assert_eq!(read(1_637_161_524_000_000).unwrap().range_resolution_m, 0.04381);
        // A frame number, and a 2020 time in nanoseconds read as microseconds (year ~52,000).
        for t in [123, 1_606_417_230_036_848_000] {
            let e = read(t).unwrap_err().to_string();
            assert!(e.contains("no time of a real drive"), "{t}: {e}");
        }
    }

    #[test]
    fn range_pooling_averages_bins() {
        let grid = PolarGrid::new(4, 6, 0.1).unwrap();
        let power: Vec<u8> = (0..24).map(|i| (i % 6) as u8 * 10).collect();
        let s = NavtechScan::from_grid(&grid, &power, 0, 1000).unwrap();
        let coarse = PolarGrid::new(4, 3, 0.2).unwrap();
        let p = s.to_polar_grid(&coarse).unwrap();
        for (j, want) in [5.0f32, 25.0, 45.0].iter().enumerate() {
            assert!((p[j] * 255.0 - want).abs() < 1e-3, "{j}: {}", p[j] * 255.0);
        }
    }

    #[test]
    fn azimuths_come_from_encoders_and_invalid_rows_are_skipped() {
        let grid = PolarGrid::new(4, 2, 1.0).unwrap();
        let power = vec![0, 0, 100, 100, 200, 200, 50, 50];
        let mut s = NavtechScan::from_grid(&grid, &power, 0, 1000).unwrap();
        // Row 1 invalid: the model row at 90 degrees interpolates rows 0 and 2.
        s.valid[1] = false;
        let p = s.to_polar_grid(&grid).unwrap();
        assert!((p[2] * 255.0 - 100.0).abs() < 1e-3, "{}", p[2] * 255.0);
        // Shuffled rows give the same result: angles come from the encoders, not the order.
        let mut t = s.clone();
        t.encoders.swap(0, 3);
        t.valid.swap(0, 3);
        t.timestamps_us.swap(0, 3);
        let (a, b) = t.power.split_at_mut(6);
        a[0..2].swap_with_slice(&mut b[0..2]);
        assert_eq!(t.to_polar_grid(&grid).unwrap(), p);
    }

    #[test]
    fn cartesian_image_follows_the_sdk() {
        // A bright row at azimuth 90 degrees (right): the right half of the middle row is bright.
        let grid = PolarGrid::new(400, 100, 1.0).unwrap();
        let mut power = vec![0u8; grid.len()];
        for j in 0..100 {
            power[100 * 100 + j] = 255;
        }
        let s = NavtechScan::from_grid(&grid, &power, 0, 1000).unwrap();
        let img = s.to_cartesian(1.0, 101, true).unwrap();
        assert!(img[50 * 101 + 90] > 0.9, "right of centre is bright");
        assert!(img[50 * 101 + 10] < 0.01, "left of centre is dark");
        assert!(img[10 * 101 + 50] < 0.01, "ahead is dark");
        // Bilinear on a range ramp: exact.
        let ramp: Vec<u8> = (0..grid.len()).map(|i| (i % 100) as u8).collect();
        let s = NavtechScan::from_grid(&grid, &ramp, 0, 1000).unwrap();
        let img = s.to_cartesian(0.5, 100, true).unwrap();
        let (r, c) = (20usize, 70usize);
        let min_range = 49.5 * 0.5;
        let x = min_range - r as f64 * 0.5;
        let y = -min_range + c as f64 * 0.5;
        let want = ((x * x + y * y).sqrt() - 0.5) / 255.0;
        assert!((img[r * 100 + c] as f64 - want).abs() < 1e-4);
    }
}
