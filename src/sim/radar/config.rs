//! The radar's parameters ([`RadarConfig`]) and the switch of each artefact ([`Artefacts`]).

use crate::error::{Error, Result};

/// Switches for each artefact (all on by default), so the demo can show each and tests can
/// isolate it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Artefacts {
    /// Multiplicative speckle and the fluctuating noise floor.
    pub speckle: bool,
    /// Receiver saturation lines from strong close reflectors.
    pub saturation: bool,
    /// Phase-noise smearing of strong returns.
    pub phase_noise: bool,
    /// Multipath ghosts behind flat reflectors.
    pub ghosts: bool,
    /// Returns from behind the first object met (power transmitted through it).
    pub second_returns: bool,
    /// Range and azimuth side lobes of the impulse response and beam.
    pub side_lobes: bool,
}

impl Default for Artefacts {
    fn default() -> Self {
        Self {
            speckle: true,
            saturation: true,
            phase_noise: true,
            ghosts: true,
            second_returns: true,
            side_lobes: true,
        }
    }
}

impl Artefacts {
    /// Every artefact off: the clean, ideal radar.
    pub fn none() -> Self {
        Self {
            speckle: false,
            saturation: false,
            phase_noise: false,
            ghosts: false,
            second_returns: false,
            side_lobes: false,
        }
    }
}

/// Radar parameters. Powers are in dB relative to the mean thermal noise.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RadarConfig {
    /// Height of the antenna above the ground (m).
    pub height_m: f64,
    /// Two-way 3 dB beam width in azimuth (deg).
    pub beam_width_deg: f64,
    /// Side-lobe level of the two-way beam relative to the main lobe (dB).
    pub beam_side_lobe_db: f64,
    /// Sub-rays cast per azimuth across the beam.
    pub rays_per_azimuth: usize,
    /// Range resolution (standard deviation of the impulse response's main lobe, m).
    pub range_resolution_m: f64,
    /// Range side-lobe level (dB) and decay length (m).
    pub range_side_lobe_db: f64,
    /// Decay length of the range side lobes (m).
    pub range_side_lobe_m: f64,
    /// System constant: the SNR (dB) of a unit-reflectivity surface filling the beam at 1 m.
    pub system_db: f64,
    /// Ground clutter SNR (dB) at 10 m before range gain; it falls as `(10 m / r)^clutter_exponent`.
    pub clutter_db_at_10m: f64,
    /// Fall-off exponent of ground clutter with range (4 for a flat surface at a grazing angle
    /// that shrinks with range; real streets fall more slowly: kerbs, verges, parked cars).
    pub clutter_exponent: f64,
    /// Range gain: FMCW receivers high-pass filter the beat signal, whose frequency grows with
    /// range, which amplifies far returns as `(r / range_gain_ref_m)^range_gain_exponent`.
    pub range_gain_exponent: f64,
    /// Reference range of the range gain (m).
    pub range_gain_ref_m: f64,
    /// Near-range roll-off (m): the antenna's elevation beam looks over what is close, so
    /// returns within a few metres lose `1 - exp(-(r / near_rolloff_m)^2)` of their power
    /// (real scans are darker at 2-10 m than at 10-30 m). 0 turns it off.
    pub near_rolloff_m: f64,
    /// Share `f` of the thermal noise that enters before the receiver's high-pass filter (the
    /// front end's noise, amplified with the beat signal), and so is darkened at near range by
    /// the same roll-off as returns are: the noise power at range `r` is
    /// `1 - f + f (1 - exp(-(r / near_rolloff_m)^2))` (the rest enters after the filter: the
    /// converter's). 0 (the default): the noise is flat in range. Real Oxford scans are darker
    /// at 2-10 m than the simulator's noise alone (`radar-ism-lab realism`).
    pub noise_before_high_pass: f64,
    /// Two-way 3 dB width (deg) of the fan beam in elevation, centred on the horizon: an object
    /// whose height band does not reach the antenna's height is seen at the angle of its
    /// nearest edge, so low objects close by (parked cars, kerbs at a few metres) fall outside
    /// the beam, as in real scans, which are dark at 2-10 m. 0 turns it off.
    pub elevation_beam_deg: f64,
    /// The elevation pattern's floor outside the main lobe (dB).
    pub elevation_side_lobe_db: f64,
    /// Mean spacing (m) of dominant scatterers along the faces of buildings, walls, fences and
    /// vehicles: window frames, drainpipes, sills, a car's corners and wheel arches are
    /// dihedrals and trihedrals that return strongly over a wide range of aspects, so a real
    /// facade reads as a chain of bright points, each spread by the beam into an arc at one
    /// range (real walls run ~2 m across azimuth, `radar-ism-lab realism`). 0 turns them off.
    pub glint_spacing_m: f64,
    /// Mean radar cross-section of one dominant scatterer (dB, in units of a unit-reflectivity
    /// surface of 1 m).
    pub glint_db: f64,
    /// Log-normal spread of the dominant scatterers' cross-sections (dB, one standard deviation).
    pub glint_spread_db: f64,
    /// Log-normal spread (dB, one standard deviation) of a solid face's diffuse and specular
    /// return along the face, in pieces of [`RadarConfig::facade_texture_m`]: windows, doors,
    /// recesses, pilasters and panel joints make a real facade's return rise and fall by
    /// several dB from metre to metre, so a wall seen broadside breaks up across azimuth instead
    /// of staying bright over a dozen rows (`radar-ism-lab realism`: bright peak width). A property
    /// of the face, the same from frame to frame. 0 turns it off.
    pub facade_texture_db: f64,
    /// Length (m) of the pieces of [`RadarConfig::facade_texture_db`] along a face.
    pub facade_texture_m: f64,
    /// Depth (m) of the scattering tail behind a solid face (rough brick, car bodies, the beam's
    /// elevation footprint), which makes returns a few bins thick as in real scans.
    pub surface_depth_m: f64,
    /// Fraction of the elevation beam passing over an object lower than the antenna.
    pub overpass: f64,
    /// Received power (dB) above which a close return saturates the receiver.
    pub saturation_db: f64,
    /// Saturation only arises from returns this close (m).
    pub saturation_range_m: f64,
    /// Level of the saturation line above the noise (dB) at the threshold.
    pub saturation_line_db: f64,
    /// Power (dB) above which phase noise spreads a return.
    pub phase_noise_db: f64,
    /// Relative level of the phase-noise skirt (dB).
    pub phase_noise_level_db: f64,
    /// Multipath: strength multiplier of ghost returns (dB).
    pub ghost_db: f64,
    /// Bottom of the 8-bit output's range (dB).
    pub floor_db: f64,
    /// Span of the 8-bit output (dB): `255 / span_db` counts per dB (Oxford's CTS350-X writes
    /// 2 counts per dB, so its span is 127.5 dB).
    pub span_db: f64,
    /// Whether the receiver quantises power to whole multiples of `floor_db` before the log
    /// (as the CTS350-X does: its values are `2 x 10 log10(n)` for whole `n`, so 0 is followed
    /// by 6, 9, 12, ... and a third of the noise reads 0).
    pub integer_levels: bool,
    /// Correlation length (Gaussian sigma, m) of speckle and noise along range: the range
    /// impulse response spans several bins of a finely sampled sensor (Oxford's bins are
    /// correlated 0.95 at one bin and 0.5 at six), so neighbouring bins do not fluctuate
    /// independently. 0 draws each bin independently.
    pub speckle_range_m: f64,
    /// Amplitude weight of each neighbouring azimuth in the thermal noise (0: every azimuth's
    /// noise its own). A real scan's azimuths overlap in time, so its noise floor is
    /// correlated across azimuth as its signal is (`radar-ism-lab realism`).
    pub noise_azimuth_tap: f64,
    /// Which artefacts are simulated.
    pub artefacts: Artefacts,
}

impl Default for RadarConfig {
    fn default() -> Self {
        Self {
            height_m: 2.0,
            beam_width_deg: 1.8,
            beam_side_lobe_db: -28.0,
            rays_per_azimuth: 3,
            range_resolution_m: 0.18,
            range_side_lobe_db: -25.0,
            range_side_lobe_m: 0.6,
            system_db: 92.0,
            clutter_db_at_10m: 6.0,
            clutter_exponent: 4.0,
            range_gain_exponent: 2.0,
            range_gain_ref_m: 10.0,
            near_rolloff_m: 0.0,
            noise_before_high_pass: 0.0,
            elevation_beam_deg: 0.0,
            elevation_side_lobe_db: -20.0,
            glint_spacing_m: 0.0,
            glint_db: 0.0,
            glint_spread_db: 6.0,
            facade_texture_db: 0.0,
            facade_texture_m: 1.0,
            surface_depth_m: 0.6,
            overpass: 0.3,
            saturation_db: 50.0,
            saturation_range_m: 12.0,
            saturation_line_db: 14.0,
            phase_noise_db: 44.0,
            phase_noise_level_db: -27.0,
            ghost_db: 0.0,
            floor_db: -8.0,
            span_db: 72.0,
            integer_levels: false,
            speckle_range_m: 0.0,
            noise_azimuth_tap: 0.0,
            artefacts: Artefacts::default(),
        }
    }
}

impl RadarConfig {
    /// The near-range roll-off's response at `r` (1 without one): the share of a return's
    /// power, and of the noise entering before the high-pass filter, left at that range.
    pub(super) fn near_response(&self, r_m: f64) -> f64 {
        if self.near_rolloff_m > 0.0 {
            1.0 - libm::exp(-(r_m / self.near_rolloff_m).powi(2))
        } else {
            1.0
        }
    }

    /// Validates every field, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
        let check = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(Error::param(format!("radar.{name}"), format!("a value in [{lo}, {hi}]"), v))
            }
        };
        check("height_m", self.height_m, 0.1, 10.0)?;
        check("beam_width_deg", self.beam_width_deg, 0.1, 20.0)?;
        check("beam_side_lobe_db", self.beam_side_lobe_db, -80.0, 0.0)?;
        check("range_resolution_m", self.range_resolution_m, 0.01, 5.0)?;
        check("range_side_lobe_db", self.range_side_lobe_db, -80.0, 0.0)?;
        check("range_side_lobe_m", self.range_side_lobe_m, 0.01, 10.0)?;
        check("system_db", self.system_db, 0.0, 200.0)?;
        check("clutter_db_at_10m", self.clutter_db_at_10m, -100.0, 100.0)?;
        check("range_gain_exponent", self.range_gain_exponent, 0.0, 4.0)?;
        check("clutter_exponent", self.clutter_exponent, 0.0, 6.0)?;
        check("range_gain_ref_m", self.range_gain_ref_m, 0.1, 1000.0)?;
        check("near_rolloff_m", self.near_rolloff_m, 0.0, 50.0)?;
        check("noise_before_high_pass", self.noise_before_high_pass, 0.0, 1.0)?;
        check("elevation_beam_deg", self.elevation_beam_deg, 0.0, 90.0)?;
        check("elevation_side_lobe_db", self.elevation_side_lobe_db, -80.0, 0.0)?;
        check("surface_depth_m", self.surface_depth_m, 0.0, 10.0)?;
        check("glint_spacing_m", self.glint_spacing_m, 0.0, 100.0)?;
        if self.glint_spacing_m > 0.0 && self.glint_spacing_m < 0.2 {
            return Err(Error::param(
                "radar.glint_spacing_m",
                "0 (off) or at least 0.2",
                self.glint_spacing_m,
            ));
        }
        check("glint_db", self.glint_db, -60.0, 60.0)?;
        check("glint_spread_db", self.glint_spread_db, 0.0, 30.0)?;
        check("facade_texture_db", self.facade_texture_db, 0.0, 30.0)?;
        check("facade_texture_m", self.facade_texture_m, 0.1, 20.0)?;
        check("overpass", self.overpass, 0.0, 1.0)?;
        check("saturation_db", self.saturation_db, 0.0, 200.0)?;
        check("saturation_range_m", self.saturation_range_m, 0.0, 100.0)?;
        check("saturation_line_db", self.saturation_line_db, 0.0, 100.0)?;
        check("phase_noise_db", self.phase_noise_db, 0.0, 200.0)?;
        check("phase_noise_level_db", self.phase_noise_level_db, -100.0, 0.0)?;
        check("ghost_db", self.ghost_db, -60.0, 30.0)?;
        check("floor_db", self.floor_db, -60.0, 60.0)?;
        check("span_db", self.span_db, 1.0, 200.0)?;
        check("speckle_range_m", self.speckle_range_m, 0.0, 5.0)?;
        check("noise_azimuth_tap", self.noise_azimuth_tap, 0.0, 1.0)?;
        if !(1..=16).contains(&self.rays_per_azimuth) {
            return Err(Error::param(
                "radar.rays_per_azimuth",
                "an integer in [1, 16]",
                self.rays_per_azimuth,
            ));
        }
        Ok(())
    }
}
