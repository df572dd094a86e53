//! What defines a simulated drive ([`SimConfig`]) and the real sensor it imitates, drawn per
//! drive ([`SensorConfig`]).

use super::lidar::LidarConfig;
use super::radar::RadarConfig;
use super::rng::SimRng;
use super::world::TownConfig;
use crate::error::{Error, Result};
use crate::geometry::{CartesianGrid, PolarGrid};
use crate::navtech::Layout;

/// Everything that defines a simulated drive.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// The radar's polar grid.
    pub polar: PolarGrid,
    /// The label and truth map.
    pub cartesian: CartesianGrid,
    /// The town generator.
    pub town: TownConfig,
    /// The radar (the base that each drive's sensor draw varies).
    pub radar: RadarConfig,
    /// Which real sensors a drive's radar imitates, drawn per drive.
    pub sensor: SensorConfig,
    /// The lidars and labelling.
    pub lidar: LidarConfig,
    /// Range of the ego vehicle's speed (m/s).
    pub ego_speed_mps: [f64; 2],
    /// Frames per second (the radar's rotation rate).
    pub frame_rate_hz: f64,
    /// Frames per drive (a drive is one town and one route).
    pub frames_per_drive: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            polar: PolarGrid::paper(),
            cartesian: CartesianGrid::paper(),
            town: TownConfig::default(),
            radar: RadarConfig::default(),
            sensor: SensorConfig::default(),
            lidar: LidarConfig::default(),
            ego_speed_mps: [4.0, 12.0],
            frame_rate_hz: 4.0,
            frames_per_drive: 40,
        }
    }
}

impl SimConfig {
    /// Validates every field, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
        PolarGrid::with_offset(
            self.polar.azimuths,
            self.polar.range_bins,
            self.polar.bin_size_m,
            self.polar.azimuth0_rad,
        )?;
        CartesianGrid::new(
            self.cartesian.height,
            self.cartesian.width,
            self.cartesian.cell_size_m,
        )?;
        if self.polar.len() > 4096 * 4096 {
            return Err(Error::param("polar", "at most 4096 x 4096 cells", self.polar.len()));
        }
        self.town.validate()?;
        self.radar.validate()?;
        self.sensor.validate()?;
        self.lidar.validate()?;
        if self.lidar.label_rule == crate::labels::RuleKind::MapSilent {
            crate::labels::SILENT_BEAM_DETECTOR.validate(self.polar.range_bins).map_err(|e| {
                Error::param(
                    "lidar.label_rule",
                    "a polar grid long enough for the map-silent rule's radar detector",
                    e,
                )
            })?;
        }
        let s = self.ego_speed_mps;
        if !(s[0].is_finite() && s[1].is_finite() && s[0] >= 0.0 && s[1] >= s[0] && s[1] <= 40.0) {
            return Err(Error::param(
                "ego_speed_mps",
                "[min, max] within [0, 40] m/s",
                format!("{s:?}"),
            ));
        }
        if !(self.frame_rate_hz.is_finite()
            && self.frame_rate_hz > 0.1
            && self.frame_rate_hz <= 100.0)
        {
            return Err(Error::param(
                "frame_rate_hz",
                "a rate in (0.1, 100] Hz",
                self.frame_rate_hz,
            ));
        }
        if !(1..=100_000).contains(&self.frames_per_drive) {
            return Err(Error::param(
                "frames_per_drive",
                "an integer in [1, 100000]",
                self.frames_per_drive,
            ));
        }
        Ok(())
    }

    /// The native-resolution Navtech profile: 400 x 3768 bins of 0.0438 m, Oxford's own
    /// layout, so that a scan comes at its sensor's bins and in its bytes (a drawn Boreas or
    /// RADIATE drive would be resampled onto Oxford's bins, and its values be bytes no more).
    pub fn navtech() -> Self {
        let sensor = SensorConfig { layouts: vec![Layout::Oxford], ..SensorConfig::default() };
        Self { polar: PolarGrid::navtech(), sensor, ..Self::default() }
    }
}

/// Which radars the simulator imitates. Each drive draws one native layout (its range bins and
/// bin size) and, with `vary`, its gain, clutter, range gain and 8-bit compression within what
/// real sensors show; the scan is rendered at the native bins and resampled onto the model's
/// polar grid by [`NavtechScan::to_polar_grid`](crate::navtech::NavtechScan::to_polar_grid), exactly as a real scan is.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Native layouts drawn from, uniformly. [`Layout::Simulated`] renders on the model's own
    /// grid with the base radar unchanged (fast; the simulator before issue 15).
    pub layouts: Vec<Layout>,
    /// Whether each drive varies the base radar within real sensors' spread.
    pub vary: bool,
    /// Range of the factor a varied drive draws (uniformly) for its azimuth beam width, a
    /// multiple of the 1.8 degrees two-way of the base real-sensor radar.
    pub beam_scale: [f64; 2],
    /// Range of the factor a varied drive draws (uniformly) for the mean spacing of dominant
    /// scatterers along solid faces (`radar.glint_spacing_m`, 3 m in the base real-sensor radar).
    pub glint_spacing_scale: [f64; 2],
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            layouts: vec![Layout::Oxford, Layout::BoreasEarly, Layout::BoreasLate, Layout::Radiate],
            vary: true,
            beam_scale: [0.85, 1.15],
            glint_spacing_scale: [0.6, 1.6],
        }
    }
}

impl SensorConfig {
    /// The old simulator: the model's grid, the base radar as configured.
    pub fn model_grid() -> Self {
        Self { layouts: vec![Layout::Simulated], vary: false, ..Self::default() }
    }

    /// Validates the fields.
    pub fn validate(&self) -> Result<()> {
        if self.layouts.is_empty() || self.layouts.len() > 16 {
            return Err(Error::param("sensor.layouts", "1 to 16 layouts", self.layouts.len()));
        }
        for (name, [lo, hi]) in [
            ("sensor.beam_scale", self.beam_scale),
            ("sensor.glint_spacing_scale", self.glint_spacing_scale),
        ] {
            if !(0.1..=4.0).contains(&lo) || !(lo..=4.0).contains(&hi) {
                return Err(Error::param(
                    name,
                    "a range [lo, hi] with 0.1 <= lo <= hi <= 4",
                    format!("[{lo}, {hi}]"),
                ));
            }
        }
        Ok(())
    }

    /// The sensor of one drive: its native grid (covering `polar`'s reach) and radar.
    ///
    /// The spreads are what real Navtech scans show (`radar-ism-lab realism`): Oxford's CTS350-X
    /// quantises whole power levels at 2 counts per dB with a third of its noise at 0, and its
    /// bins are correlated over ~0.2 m; gains and clutter differ by several dB between units,
    /// mounts and streets.
    pub fn draw(
        &self,
        base: &RadarConfig,
        polar: &PolarGrid,
        rng: &mut SimRng,
    ) -> Result<(PolarGrid, RadarConfig)> {
        let layout = self.layouts[rng.below(self.layouts.len() as u64) as usize];
        let mut radar = base.clone();
        if layout == Layout::Simulated {
            return Ok((*polar, radar));
        }
        let bin = layout.range_resolution_m();
        // Render only as far as the model reads (and a few bins more for the pooling's edge).
        let bins = ((polar.max_range_m() / bin).ceil() as usize + 4).min(layout.bins());
        let native = PolarGrid::with_offset(polar.azimuths, bins, bin, polar.azimuth0_rad)?;
        radar.integer_levels = true;
        radar.span_db = 127.5;
        radar.floor_db = -6.0;
        let radiate = layout == Layout::Radiate;
        // A real scan's speckle decorrelates over ~0.35 m along range (`radar-ism-lab realism`):
        // the impulse response and the speckle's correlation are shorter than they first were.
        radar.range_resolution_m = if radiate { 0.21 } else { 0.14 };
        radar.speckle_range_m = if radiate { 0.245 } else { 0.21 };
        // Real streets are brighter than the first simulator's, relative to the noise, and their
        // clutter falls more slowly with range (`radar-ism-lab realism`).
        radar.system_db += 12.0;
        radar.saturation_db += 12.0;
        radar.phase_noise_db += 12.0;
        radar.clutter_db_at_10m -= 10.0;
        radar.clutter_exponent = 2.0;
        // The beat signal's high-pass filter darkens the near range more steeply than R^2.
        radar.range_gain_exponent = 2.8;
        radar.near_rolloff_m = 10.0;
        // The data sheet's 1.8 degrees: with the facade texture below, the neighbouring azimuths'
        // correlation (0.5) and the bright peaks' width across azimuth (~9 rows above half
        // their height) match the real scans' (`radar-ism-lab realism`).
        radar.beam_width_deg = 1.8;
        // A fan beam a few degrees tall: what is low and close (parked cars, kerbs within
        // ~10 m) is below it (real scans: dark at 2-10 m, `radar-ism-lab realism`).
        radar.elevation_beam_deg = 5.0;
        radar.elevation_side_lobe_db = -35.0;
        // A real antenna's side lobes sit lower than the first simulator's: its floor between
        // walls is thermal noise, not smeared wall power.
        // Lower still (-42 dB, and the phase-noise skirt 10 dB below the first simulator's): at
        // -34 dB every strong return stood above half its height in noise spreads over a dozen
        // azimuths, where a real scan's fall within ~9.
        radar.beam_side_lobe_db = -42.0;
        radar.range_side_lobe_db = -30.0;
        radar.phase_noise_level_db -= 10.0;
        // Rough faces, recesses and what stands behind a facade: a real return's tail 2-4 m
        // behind it stands half a noise spread above the floor in front (`realism`: tail).
        radar.surface_depth_m = 1.4;
        // Windows, doors and pilasters: a facade's return varies by several dB metre by metre.
        radar.facade_texture_db = 8.0;
        radar.facade_texture_m = 1.5;
        // Real facades are chains of bright points (corners, frames, fittings) that the beam
        // spreads into arcs, and a real scan's noise is correlated across azimuth as its signal
        // is (`radar-ism-lab realism`: both raise the correlation between azimuths, the saturated
        // azimuths and the input's upper quantiles towards the real scans').
        radar.glint_spacing_m = 3.0;
        radar.glint_db = 6.0;
        radar.noise_azimuth_tap = 0.3;
        // Half of the receiver's noise enters before its high-pass filter and is darkened at
        // near range as the returns are: real Oxford scans' floor at 2-10 m is below the
        // simulator's flat noise (`radar-ism-lab realism`: 21 of 37 statistics within the real
        // spread at 0.5 against 18 with flat noise, 22 drawn per drive in [0.35, 0.65] as
        // below; 0.6 overshoots the zero fraction there).
        radar.noise_before_high_pass = 0.5;
        if self.vary {
            radar.system_db += rng.range(-6.0, 6.0);
            radar.clutter_db_at_10m += rng.range(-4.0, 4.0);
            radar.clutter_exponent += rng.range(-0.5, 0.5);
            radar.range_gain_exponent = rng.range(2.4, 3.2);
            radar.span_db = 255.0 / rng.range(1.6, 3.2);
            radar.floor_db = rng.range(-7.8, -4.3);
            radar.speckle_range_m *= rng.range(0.8, 1.25);
            radar.range_resolution_m *= rng.range(0.8, 1.25);
            radar.saturation_db += rng.range(-4.0, 4.0);
            radar.beam_width_deg *= rng.range(self.beam_scale[0], self.beam_scale[1]);
            radar.near_rolloff_m *= rng.range(0.7, 1.3);
            radar.beam_side_lobe_db += rng.range(-4.0, 4.0);
            radar.elevation_beam_deg *= rng.range(0.6, 1.6);
            radar.elevation_side_lobe_db += rng.range(-5.0, 5.0);
            radar.range_side_lobe_db += rng.range(-4.0, 4.0);
            radar.glint_spacing_m *=
                rng.range(self.glint_spacing_scale[0], self.glint_spacing_scale[1]);
            radar.glint_db += rng.range(-4.0, 4.0);
            radar.noise_azimuth_tap = rng.range(0.0, 0.5);
            radar.noise_before_high_pass = rng.range(0.35, 0.65);
        }
        // A configured value near the edge of its range can be pushed past it by the layout's
        // offset or the drive's draw: say so, or the caller reads a value they never gave.
        radar.validate().map_err(|e| match e {
            Error::InvalidParameter { name, expected, got } => Error::InvalidParameter {
                name: format!(
                    "{name} of a drive's {layout:?} sensor (drawn around the configured value)"
                ),
                expected: format!("{expected}: move the configured value further inside"),
                got,
            },
            other => other,
        })?;
        Ok((native, radar))
    }
}
