//! A Navtech CTS350-X-like spinning FMCW radar (no Doppler) over the 2.5D world.
//!
//! Per azimuth, several sub-rays across the antenna's beam are cast and **every** surface a ray
//! meets contributes, attenuated by the two-way transmission of everything in front of it, so
//! the radar sees past first returns (section III-B of the paper, Fig. 3). The artefacts the
//! paper names are each modelled and each has a switch in [`Artefacts`]:
//!
//! - radar equation: `P = K sigma G^2 / R^4`, with `sigma` the illuminated surface times the
//!   material's reflectivity and an incidence-angle law (diffuse `cos`, specular `cos^20`);
//!   thin objects (poles, bollards, trunks, pedestrians) are point scatterers;
//! - beam pattern: Gaussian main lobe of `beam_width_deg` two-way 3 dB width, plus a flat
//!   side-lobe floor out to +-10 deg;
//! - range spread: the FMCW impulse response (a Gaussian main lobe of `range_resolution_m` and
//!   exponentially decaying range side lobes), so returns bleed along range;
//! - speckle: extended targets are many random scatterers, so their power is exponential
//!   (mean 1, std/mean 1); specular glints fluctuate less (Gamma, shape 4);
//! - thermal noise: an exponential noise floor of mean 1 (all powers are relative to it);
//! - amplifier saturation: a strong return within `saturation_range_m` compresses the receiver
//!   and lifts that whole azimuth into a bright radial line;
//! - phase noise: the local oscillator's phase noise smears strong returns across neighbouring
//!   azimuths and along range;
//! - multipath ghosts: a flat reflector (building face, bus side) bounces the beam onto another
//!   object, whose echo returns the same way and so appears at its mirror image behind the
//!   reflector, where there is nothing;
//! - output like the sensor: power in dB, log-compressed over `[floor_db, floor_db + span_db]`
//!   and quantised to 8 bits.

use super::rng::SimRng;
use super::world::{Crossing, Kind, Object, Scene, Stamp, Vec2};
use crate::error::{Error, Result};
use crate::geometry::PolarGrid;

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
    fn near_response(&self, r_m: f64) -> f64 {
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

fn db(x: f64) -> f64 {
    libm::pow(10.0, x / 10.0)
}

/// Sub-bin offsets at which the range impulse response is tabulated: a return's range is
/// placed to 1/64 of a bin (4.7 mm on the default grid, 0.7 mm on Navtech's), far below the
/// 0.18 m range resolution, and a deposit costs multiply-adds instead of two `exp` per tap.
const RANGE_PHASES: usize = 64;

/// Weight of each neighbouring azimuth in the signal's speckle amplitude (see `Radar::scan`):
/// intensity correlation between neighbours `(2c / (1 + 2c^2))^2 = 0.49` for `c = 0.6`.
const AZIMUTH_SPECKLE_TAP: f64 = 0.6;

/// The range impulse response (a Gaussian main lobe of `range_resolution_m`, exponential side
/// lobes of `range_side_lobe_m` at `range_side_lobe_db`) for every tabulated sub-bin offset.
fn range_kernel(config: &RadarConfig, grid: &PolarGrid, half: usize) -> Vec<f64> {
    let sigma = config.range_resolution_m / grid.bin_size_m;
    let side = if config.artefacts.side_lobes { db(config.range_side_lobe_db) } else { 0.0 };
    let side_len = config.range_side_lobe_m / grid.bin_size_m;
    let h = half as i64;
    let mut kernel = Vec::with_capacity((RANGE_PHASES + 1) * (2 * half + 1));
    for phase in 0..=RANGE_PHASES {
        let offset = phase as f64 / RANGE_PHASES as f64 - 0.5;
        let taps: Vec<f64> = (-h..=h)
            .map(|k| {
                let d = k as f64 - offset;
                libm::exp(-0.5 * d * d / (sigma * sigma).max(0.04))
                    + side * libm::exp(-d.abs() / side_len)
            })
            .collect();
        let total: f64 = taps.iter().sum();
        kernel.extend(taps.into_iter().map(|w| w / total));
    }
    kernel
}

fn is_point_scatterer(kind: Kind) -> bool {
    matches!(kind, Kind::Pole | Kind::Bollard | Kind::Trunk | Kind::Pedestrian)
}

/// Solid, man-made faces, which carry dominant scatterers (corners, frames, fittings).
fn has_glints(kind: Kind) -> bool {
    matches!(
        kind,
        Kind::Building
            | Kind::Wall
            | Kind::Fence
            | Kind::ParkedCar
            | Kind::Car
            | Kind::Van
            | Kind::Bus
    )
}

/// Seed of an object's own properties (its dominant scatterers, its facade's texture): a hash
/// of its footprint and kind, so they stay with the object from frame to frame.
fn object_seed(object: &Object) -> u64 {
    object.footprint.iter().fold(object.kind as u64, |h, v| {
        super::rng::mix(h ^ v[0].to_bits()).wrapping_add(v[1].to_bits())
    })
}

/// The power gain (log-normal, mean 1, `spread_db` one standard deviation) of the piece of a
/// face, `piece_m` long, holding `point`: the face is told apart by its outward `normal`, the
/// piece by its position along the face.
fn facade_gain(seed: u64, point: Vec2, normal: Vec2, spread_db: f64, piece_m: f64) -> f64 {
    let along = point[0] * -normal[1] + point[1] * normal[0];
    let piece = libm::floor(along / piece_m) as i64;
    let face = ((libm::atan2(normal[1], normal[0]) * 64.0 / std::f64::consts::PI).round() as i64)
        .rem_euclid(128);
    let mut rng = SimRng::new(super::rng::mix(seed ^ (face as u64) << 48 ^ piece as u64));
    let s = spread_db * std::f64::consts::LN_10 / 10.0;
    libm::exp(s * rng.normal() - 0.5 * s * s)
}

/// A dominant scatterer on an object's face: where it is and the face's outward normal.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Glint {
    point: Vec2,
    normal: Vec2,
}

/// The dominant scatterers of `object` with their relative cross-sections (log-normal, mean 1):
/// along each edge of the footprint, spaced `spacing_m` apart on average. They are a property
/// of the object, not of the scan: drawn from a seed made of its footprint, so the same facade
/// shows the same bright points from frame to frame as a real one does.
fn glints(object: &Object, spacing_m: f64, spread_db: f64) -> Vec<(Glint, f64)> {
    let n = object.footprint.len();
    let mut out = Vec::new();
    if n < 2 {
        return out;
    }
    let mut rng = SimRng::new(super::rng::mix(object_seed(object)));
    // ln(10)/10 converts dB to nepers; the mean of a log-normal is exp(mu + s^2/2).
    let s = spread_db * std::f64::consts::LN_10 / 10.0;
    for k in 0..n {
        let (a, b) = (object.footprint[k], object.footprint[(k + 1) % n]);
        let e = [b[0] - a[0], b[1] - a[1]];
        let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
        if len < 1e-6 {
            continue;
        }
        let normal = [e[1] / len, -e[0] / len];
        let mut u = rng.range(0.0, spacing_m);
        while u < len {
            let f = u / len;
            let point = [a[0] + f * e[0] + 0.05 * normal[0], a[1] + f * e[1] + 0.05 * normal[1]];
            let rcs = libm::exp(s * rng.normal() - 0.5 * s * s);
            out.push((Glint { point, normal }, rcs));
            u += spacing_m * rng.range(0.5, 1.5);
        }
    }
    out
}

/// Range bins the beam is summed over at a time ([`Radar::beam`]).
const BEAM_BAND: usize = 256;

/// The rays one azimuth's beam sums: its main lobe's, in the order of [`Radar::beam`]'s gains
/// (`beam`), and the runs `start..end` of rays of its side lobes' wide and the main lobe's
/// narrow window.
struct BeamRows {
    main: Vec<usize>,
    wide: Vec<(usize, usize)>,
    narrow: Vec<(usize, usize)>,
}

/// One azimuth's main lobe over a band of bins: `out[b] = sum_t gains[t] rays[rows[t]][b0 + b]`
/// for the diffuse and the specular profiles, summed from `0.0` in the order of `t`.
fn main_lobe(
    gains: &[f64],
    rows: &[usize],
    profiles: [&[f64]; 2],
    b_n: usize,
    b0: usize,
    out: [&mut [f64]; 2],
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX.
        return unsafe { main_lobe_avx(gains, rows, profiles, b_n, b0, out) };
    }
    main_lobe_blocks(gains, rows, profiles, b_n, b0, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn main_lobe_avx(
    gains: &[f64],
    rows: &[usize],
    profiles: [&[f64]; 2],
    b_n: usize,
    b0: usize,
    out: [&mut [f64]; 2],
) {
    main_lobe_blocks(gains, rows, profiles, b_n, b0, out)
}

#[inline(always)]
fn main_lobe_blocks(
    gains: &[f64],
    rows: &[usize],
    [dif, spe]: [&[f64]; 2],
    b_n: usize,
    b0: usize,
    [out_d, out_s]: [&mut [f64]; 2],
) {
    const L: usize = 8;
    let band = out_d.len();
    let mut x = 0;
    while x + L <= band {
        let (mut acc_d, mut acc_s) = ([0.0f64; L], [0.0f64; L]);
        for (&g, &j) in gains.iter().zip(rows) {
            let at = j * b_n + b0 + x;
            let (d, s): (&[f64; L], &[f64; L]) =
                (dif[at..at + L].try_into().unwrap(), spe[at..at + L].try_into().unwrap());
            for l in 0..L {
                acc_d[l] += g * d[l];
                acc_s[l] += g * s[l];
            }
        }
        out_d[x..x + L].copy_from_slice(&acc_d);
        out_s[x..x + L].copy_from_slice(&acc_s);
        x += L;
    }
    for x in x..band {
        let (mut acc_d, mut acc_s) = (0.0f64, 0.0f64);
        for (&g, &j) in gains.iter().zip(rows) {
            acc_d += g * dif[j * b_n + b0 + x];
            acc_s += g * spe[j * b_n + b0 + x];
        }
        out_d[x] = acc_d;
        out_s[x] = acc_s;
    }
}

/// Scratch for casting lines of sight.
#[derive(Default)]
struct LineOfSight<'s> {
    stamp: Stamp,
    crossings: Vec<Crossing<'s>>,
}

/// One sweep's geometry: where the sensor stands, which way is forward, how its rays fan out.
struct Sweep {
    origin: Vec2,
    fwd: Vec2,
    right: Vec2,
    a_n: usize,
    b_n: usize,
    rpa: usize,
    rays: usize,
    ray_step: f64,
    max_m: f64,
    k_sys: f64,
    azimuth0_rad: f64,
}

impl Sweep {
    /// The world direction of sensor azimuth `az` (clockwise from forward).
    fn to_world(&self, az: f64) -> Vec2 {
        let (c, s) = (libm::cos(az), libm::sin(az));
        [c * self.fwd[0] + s * self.right[0], c * self.fwd[1] + s * self.right[1]]
    }

    /// The azimuth of ray `j` (rays spread evenly across each azimuth's sector).
    fn ray_angle(&self, j: usize) -> f64 {
        self.azimuth0_rad + (j as f64 - (self.rpa as f64 - 1.0) * 0.5) * self.ray_step
    }
}

/// A sweep's signal before detection, azimuth-major: diffuse power (which speckles) and
/// specular power (which fluctuates less).
struct Returns {
    dif: Vec<f64>,
    spe: Vec<f64>,
}

/// One scan in every form the pipeline needs.
#[derive(Debug, Clone)]
pub struct RadarScan {
    /// Linear received power (relative to mean noise), `azimuths x range_bins`.
    pub power: Vec<f32>,
    /// The sensor's 8-bit log-compressed output.
    pub bytes: Vec<u8>,
}

/// A radar bound to a polar grid, with its precomputed kernels.
#[derive(Debug, Clone)]
pub struct Radar {
    config: RadarConfig,
    grid: PolarGrid,
    /// Two-way main-lobe gains of the sub-rays around an azimuth, offset -k..=k rays.
    beam: Vec<f64>,
    /// Range impulse response in bins, centred.
    range_kernel_half: usize,
    /// The range impulse response, normalised to carry a deposit's power in total, at
    /// `RANGE_PHASES + 1` sub-bin offsets of the return (`-0.5 ..= 0.5` bin from the
    /// nearest bin centre), `2 range_kernel_half + 1` taps each.
    range_kernel: Vec<f64>,
    /// Per range bin: `(10 m / r)^clutter_exponent`, the ground clutter's fall-off (r at least 2 m).
    clutter_falloff: Vec<f64>,
    /// Per range bin: `exp(-r / 40 m)`, the saturation line's fade.
    saturation_fade: Vec<f64>,
    /// Per range bin: the receiver's range gain `(r / r_ref)^exponent`.
    range_gain: Vec<f64>,
    /// The thermal noise's amplitude per range bin (`sqrt` of its power, see
    /// [`RadarConfig::noise_before_high_pass`]); empty where the noise is flat.
    noise_amplitude: Vec<f64>,
    /// Linear power of one quantisation level, `10^(floor_db / 10)`: `compress` runs per cell.
    level_power: f64,
    /// `10 log10(n)` for the first whole levels `n` (most cells of a scan are near the noise).
    level_db: Vec<f64>,
    /// The 8-bit value of the first whole levels `n` (what [`Radar::compress`] gives for a
    /// power in `[n, n + 1)` levels), so that a cell near the noise costs a division and a
    /// look-up.
    level_byte: Vec<u8>,
}

/// Whole quantisation levels whose dB value is tabulated.
const LEVEL_TABLE: usize = 4096;

impl Radar {
    /// A radar with `config` on `grid`.
    pub fn new(config: RadarConfig, grid: PolarGrid) -> Result<Self> {
        config.validate()?;
        let rays = grid.azimuths * config.rays_per_azimuth;
        if rays > 65_536 {
            return Err(Error::param(
                "radar.rays_per_azimuth",
                "azimuths x rays_per_azimuth <= 65536",
                rays,
            ));
        }
        let ray_step = std::f64::consts::TAU / rays as f64;
        let theta = config.beam_width_deg.to_radians();
        let k = ((1.5 * theta) / ray_step).ceil() as usize;
        let beam: Vec<f64> = (-(k as i64)..=k as i64)
            .map(|j| {
                let d = j as f64 * ray_step;
                libm::exp(-4.0 * std::f64::consts::LN_2 * d * d / (theta * theta))
            })
            .collect();
        let norm: f64 = beam.iter().sum::<f64>() / config.rays_per_azimuth as f64;
        let beam = beam.into_iter().map(|g| g / norm).collect();
        let reach_m = 3.0 * config.range_resolution_m
            + if config.artefacts.side_lobes { 4.0 * config.range_side_lobe_m } else { 0.0 };
        let range_kernel_half = ((reach_m / grid.bin_size_m).ceil() as usize).clamp(1, 64);
        // Per-bin factors that every ray or azimuth would otherwise recompute with `pow`/`exp`.
        let range_kernel = range_kernel(&config, &grid, range_kernel_half);
        let clutter_falloff = (0..grid.range_bins)
            .map(|b| libm::pow(10.0 / grid.range_m(b).max(2.0), config.clutter_exponent))
            .collect();
        let saturation_fade =
            (0..grid.range_bins).map(|b| libm::exp(-grid.range_m(b) / 40.0)).collect();
        let range_gain = (0..grid.range_bins)
            .map(|b| {
                let r = grid.range_m(b);
                libm::pow(r / config.range_gain_ref_m, config.range_gain_exponent)
                    * config.near_response(r)
            })
            .collect();
        let noise_amplitude = if config.noise_before_high_pass > 0.0 && config.near_rolloff_m > 0.0
        {
            let f = config.noise_before_high_pass;
            (0..grid.range_bins)
                .map(|b| libm::sqrt(1.0 - f + f * config.near_response(grid.range_m(b))))
                .collect()
        } else {
            Vec::new()
        };
        let level_power = db(config.floor_db);
        let level_db: Vec<f64> = (0..LEVEL_TABLE).map(|n| 10.0 * libm::log10(n as f64)).collect();
        let level_byte = (0..LEVEL_TABLE)
            .map(|n| byte_of_db(if n < 1 { 0.0 } else { level_db[n] }, config.span_db))
            .collect();
        Ok(Self {
            config,
            grid,
            beam,
            range_kernel_half,
            range_kernel,
            clutter_falloff,
            saturation_fade,
            range_gain,
            noise_amplitude,
            level_power,
            level_db,
            level_byte,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &RadarConfig {
        &self.config
    }

    /// Deposits power `p` at range `r_m` into one profile with the range impulse response.
    /// Two-way gain of the elevation beam for an object spanning heights `base_m..top_m` at
    /// horizontal range `r_m`: 1 where the band crosses the antenna's height, else the
    /// Gaussian main lobe at its nearest edge's angle, never below the side-lobe floor.
    fn elevation_gain(&self, base_m: f64, top_m: f64, r_m: f64) -> f64 {
        let cfg = &self.config;
        if cfg.elevation_beam_deg <= 0.0 {
            return 1.0;
        }
        let h = cfg.height_m;
        let edge = if top_m < h {
            top_m - h
        } else if base_m > h {
            base_m - h
        } else {
            return 1.0;
        };
        let theta = libm::atan2(edge, r_m.max(0.1)).to_degrees() / cfg.elevation_beam_deg;
        libm::exp(-4.0 * std::f64::consts::LN_2 * theta * theta).max(db(cfg.elevation_side_lobe_db))
    }

    fn deposit(&self, profile: &mut [f64], r_m: f64, p: f64) {
        let u = r_m / self.grid.bin_size_m - 0.5;
        let centre = u.round();
        let phase = (((u - centre) + 0.5) * RANGE_PHASES as f64)
            .round()
            .clamp(0.0, RANGE_PHASES as f64) as usize;
        let h = self.range_kernel_half as i64;
        let taps = 2 * self.range_kernel_half + 1;
        let weights = &self.range_kernel[phase * taps..(phase + 1) * taps];
        let first = centre as i64 - h;
        let bins = self.grid.range_bins as i64;
        let (lo, hi) = (
            (-first).clamp(0, taps as i64) as usize,
            (bins - first).clamp(0, taps as i64) as usize,
        );
        for (k, &w) in weights.iter().enumerate().take(hi).skip(lo) {
            profile[(first + k as i64) as usize] += p * w;
        }
    }

    /// Simulates one scan of `scene` from the sensor at `origin` facing `heading_rad` (world
    /// angle of forward, counter-clockwise from X). Azimuths turn clockwise from forward.
    ///
    /// The stages, in the order the signal meets them, each a method and each but the returns
    /// and the detection switched by [`Artefacts`]: returns along every ray of the fan and from
    /// point scatterers, the beam's main lobe and side lobes across azimuth, the receiver's
    /// range gain, multipath ghosts, phase noise, saturation, then speckle, thermal noise and
    /// the 8-bit compression.
    pub fn scan(&self, scene: &Scene<'_>, origin: Vec2, heading_rad: f64, seed: u64) -> RadarScan {
        let art = self.config.artefacts;
        let s = self.sweep(origin, heading_rad);
        let (diffuse, specular) = self.ray_returns(scene, &s);
        let points = self.point_returns(scene, &s);
        let side = if art.side_lobes { db(self.config.beam_side_lobe_db) } else { 0.0 };
        let mut r = self.beam(&s, &diffuse, &specular, side);
        self.add_points(&s, &points, side, &mut r);
        self.apply_range_gain(&mut r);
        if art.ghosts {
            self.add_ghosts(scene, &s, &mut r);
        }
        if art.phase_noise {
            self.add_phase_noise(&mut r);
        }
        if art.saturation {
            self.add_saturation(&mut r);
        }
        self.detect(&r, seed)
    }

    /// The fan of rays of one sweep from `origin`, forward at `heading_rad`.
    fn sweep(&self, origin: Vec2, heading_rad: f64) -> Sweep {
        let rpa = self.config.rays_per_azimuth;
        let rays = self.grid.azimuths * rpa;
        Sweep {
            origin,
            fwd: [libm::cos(heading_rad), libm::sin(heading_rad)],
            right: [libm::sin(heading_rad), -libm::cos(heading_rad)],
            a_n: self.grid.azimuths,
            b_n: self.grid.range_bins,
            rpa,
            rays,
            ray_step: std::f64::consts::TAU / rays as f64,
            max_m: self.grid.max_range_m(),
            k_sys: db(self.config.system_db),
            azimuth0_rad: self.grid.azimuth0_rad,
        }
    }

    /// Per-ray profiles of diffuse and specular power from extended objects (their faces, or
    /// foliage through its depth, each passing some power on to the next), and ground clutter
    /// up to the first blocking object.
    fn ray_returns(&self, scene: &Scene<'_>, s: &Sweep) -> (Vec<f64>, Vec<f64>) {
        let cfg = &self.config;
        let art = cfg.artefacts;
        let (b_n, rpa, rays, ray_step, max_m, k_sys, origin) =
            (s.b_n, s.rpa, s.rays, s.ray_step, s.max_m, s.k_sys, s.origin);
        let mut diffuse = vec![0.0f64; rays * b_n];
        let mut specular = vec![0.0f64; rays * b_n];
        let mut stamp = Stamp::default();
        let mut crossings: Vec<Crossing<'_>> = Vec::new();
        for j in 0..rays {
            let dir = s.to_world(s.ray_angle(j));
            scene.cast(origin, dir, max_m, &mut stamp, &mut crossings);
            let (dp, sp) =
                (&mut diffuse[j * b_n..(j + 1) * b_n], &mut specular[j * b_n..(j + 1) * b_n]);
            let mut transmission = 1.0f64;
            for c in crossings.iter().filter(|c| !is_point_scatterer(c.object.kind)) {
                if c.hit.inside || c.hit.enter_m < 0.5 {
                    continue;
                }
                let m = c.object.kind.material();
                let r = c.hit.enter_m;
                // Surface seen by this ray's angular sector, and the incidence law.
                let cos_i = -(c.hit.normal[0] * dir[0] + c.hit.normal[1] * dir[1]);
                let cos_i = cos_i.clamp(0.0, 1.0);
                let width = r * ray_step;
                let t2 = transmission
                    * transmission
                    * self.elevation_gain(c.object.base_m, c.object.top_m, r);
                let r4 = r * r * r * r;
                if m.volume {
                    // Foliage scatters through its depth.
                    let depth = (c.hit.exit_m - r).max(0.3);
                    let steps = ((depth / self.grid.bin_size_m).ceil() as usize).clamp(1, 40);
                    for s in 0..steps {
                        let rr = r + (s as f64 + 0.5) * depth / steps as f64;
                        let p = k_sys * m.reflectivity * width * (depth / steps as f64) * t2
                            / (rr * rr * rr * rr);
                        self.deposit(dp, rr, p);
                    }
                } else {
                    let texture = if cfg.facade_texture_db > 0.0 && has_glints(c.object.kind) {
                        let hit = [origin[0] + r * dir[0], origin[1] + r * dir[1]];
                        facade_gain(
                            object_seed(c.object),
                            hit,
                            c.hit.normal,
                            cfg.facade_texture_db,
                            cfg.facade_texture_m,
                        )
                    } else {
                        1.0
                    };
                    let reflectivity = m.reflectivity * texture;
                    let pd = k_sys * reflectivity * (1.0 - m.specularity) * cos_i * width * t2 / r4;
                    let ps = k_sys
                        * reflectivity
                        * m.specularity
                        * 6.0
                        * libm::pow(cos_i, 20.0)
                        * width
                        * t2
                        / r4;
                    self.deposit(dp, r, pd);
                    self.deposit(sp, r, ps);
                    if cfg.surface_depth_m > 0.0 {
                        for (k, w) in [(0.5, 0.35), (1.0, 0.2), (1.6, 0.1)] {
                            self.deposit(dp, r + k * cfg.surface_depth_m, (pd + 0.3 * ps) * w);
                        }
                    }
                }
                if !art.second_returns {
                    break;
                }
                let low = c.object.top_m < cfg.height_m - 0.2;
                let t = if low {
                    m.radar_transmission + (1.0 - m.radar_transmission) * cfg.overpass
                } else {
                    m.radar_transmission
                };
                transmission *= t;
                if transmission < 1e-4 {
                    break;
                }
            }
            // Ground clutter: falls with R^4 (grazing angle and spreading), stops where blocked.
            let first_block = crossings
                .iter()
                .find(|c| {
                    !is_point_scatterer(c.object.kind)
                        && c.object.kind.material().radar_transmission < 0.5
                })
                .map(|c| c.hit.enter_m)
                .unwrap_or(f64::INFINITY);
            let clutter10 = db(cfg.clutter_db_at_10m) / rpa as f64;
            for (b, d) in dp.iter_mut().enumerate() {
                if self.grid.range_m(b).max(2.0) > first_block {
                    break;
                }
                *d += clutter10 * self.clutter_falloff[b] * self.grid.bin_size_m / 0.3;
            }
        }

        (diffuse, specular)
    }

    /// Point scatterers as (azimuth, range, power before the beam's gain), each attenuated by
    /// what lies in its line of sight: thin objects (poles, trunks, bollards, people) and the
    /// dominant scatterers on solid faces ([`RadarConfig::glint_spacing_m`]).
    fn point_returns(&self, scene: &Scene<'_>, s: &Sweep) -> Vec<(f64, f64, f64)> {
        let cfg = &self.config;
        let (max_m, k_sys, origin) = (s.max_m, s.k_sys, s.origin);
        let mut sight = LineOfSight::default();
        let mut points: Vec<(f64, f64, f64)> = Vec::new();
        for o in scene.objects().filter(|o| is_point_scatterer(o.kind)) {
            let c = o.centroid();
            let Some((az, r, t2)) = self.seen(scene, s, c, &mut sight) else { continue };
            let m = o.kind.material();
            let b = o.bbox();
            let size = (b[2] - b[0]).max(b[3] - b[1]);
            let p = k_sys
                * m.reflectivity
                * size
                * 0.5
                * t2
                * self.elevation_gain(o.base_m, o.top_m, r)
                / (r * r * r * r);
            if p > 1e-3 {
                points.push((az, r, p));
            }
        }
        if cfg.glint_spacing_m > 0.0 {
            let mean = db(cfg.glint_db);
            for o in scene.objects().filter(|o| has_glints(o.kind)) {
                for (g, rcs) in glints(o, cfg.glint_spacing_m, cfg.glint_spread_db) {
                    let d = [g.point[0] - origin[0], g.point[1] - origin[1]];
                    // Only faces turned towards the sensor, within reach.
                    if d[0] * g.normal[0] + d[1] * g.normal[1] >= 0.0 {
                        continue;
                    }
                    if d[0].abs() > max_m || d[1].abs() > max_m {
                        continue;
                    }
                    let Some((az, r, t2)) = self.seen(scene, s, g.point, &mut sight) else {
                        continue;
                    };
                    let p = k_sys * mean * rcs * t2 * self.elevation_gain(o.base_m, o.top_m, r)
                        / (r * r * r * r);
                    if p > 1e-3 {
                        points.push((az, r, p));
                    }
                }
            }
        }
        points
    }

    /// Where a point lies for the sensor (azimuth, range) and the two-way transmission of
    /// everything between, or `None` out of reach.
    fn seen<'s>(
        &self,
        scene: &'s Scene<'_>,
        s: &Sweep,
        point: Vec2,
        sight: &mut LineOfSight<'s>,
    ) -> Option<(f64, f64, f64)> {
        let cfg = &self.config;
        let d = [point[0] - s.origin[0], point[1] - s.origin[1]];
        let r = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if !(1.0..s.max_m).contains(&r) {
            return None;
        }
        let dir = [d[0] / r, d[1] / r];
        let x = dir[0] * s.fwd[0] + dir[1] * s.fwd[1];
        let y = dir[0] * s.right[0] + dir[1] * s.right[1];
        let az = libm::atan2(y, x).rem_euclid(std::f64::consts::TAU);
        scene.cast(s.origin, dir, r - 0.3, &mut sight.stamp, &mut sight.crossings);
        let mut blockers =
            sight.crossings.iter().filter(|c| !is_point_scatterer(c.object.kind) && !c.hit.inside);
        let t = if cfg.artefacts.second_returns {
            blockers.fold(1.0, |t, c| {
                let m = c.object.kind.material();
                let low = c.object.top_m < cfg.height_m - 0.2;
                t * if low {
                    m.radar_transmission + (1.0 - m.radar_transmission) * cfg.overpass
                } else {
                    m.radar_transmission
                }
            })
        } else if blockers.next().is_some() {
            0.0
        } else {
            1.0
        };
        Some((az, r, t * t))
    }

    /// The beam across azimuth: per azimuth, its main lobe (the gain-weighted sum of the rays
    /// around it) and, where `side > 0`, its flat side-lobe floor within +-10 degrees, `side`
    /// below the main lobe (a windowed sum over rays by prefix sums, minus the main lobe's rays).
    ///
    /// One pass over the rays' profiles, a band of range bins at a time, so that the rays an
    /// azimuth reads stay in cache for its neighbours; each cell's sums run in the order of
    /// the rays as they did azimuth by azimuth (the same bits).
    fn beam(&self, s: &Sweep, diffuse: &[f64], specular: &[f64], side: f64) -> Returns {
        let (a_n, b_n, rpa, rays, ray_step) = (s.a_n, s.b_n, s.rpa, s.rays, s.ray_step);
        let k = (self.beam.len() / 2) as i64;
        let w = ((10f64.to_radians() / ray_step) as usize).min(rays / 2) as i64;
        // Rays lo..=hi (wrapping) as runs of consecutive rays `start..end`.
        let runs = |lo: i64, hi: i64| {
            let mut out = Vec::new();
            let mut lo = lo;
            while lo <= hi {
                let start = lo.rem_euclid(rays as i64) as usize;
                let len = ((hi - lo + 1) as usize).min(rays - start);
                out.push((start, start + len));
                lo += len as i64;
            }
            out
        };
        let lobes: Vec<BeamRows> = (0..a_n)
            .map(|i| {
                let c = (i * rpa + rpa / 2) as i64;
                BeamRows {
                    main: (-k..=k).map(|t| (c + t).rem_euclid(rays as i64) as usize).collect(),
                    wide: runs(c - w, c + w),
                    narrow: runs(c - k, c + k),
                }
            })
            .collect();
        let mut dif = vec![0.0f64; a_n * b_n];
        let mut spe = vec![0.0f64; a_n * b_n];
        let mut prefix = vec![0.0f64; if side > 0.0 { (rays + 1) * BEAM_BAND } else { 0 }];
        let (mut wide, mut narrow) = ([0.0f64; BEAM_BAND], [0.0f64; BEAM_BAND]);
        for b0 in (0..b_n).step_by(BEAM_BAND) {
            let band = BEAM_BAND.min(b_n - b0);
            let ray = |j: usize| j * b_n + b0..j * b_n + b0 + band;
            if side > 0.0 {
                for j in 0..rays {
                    let (done, next) = prefix.split_at_mut((j + 1) * BEAM_BAND);
                    let before = &done[j * BEAM_BAND..j * BEAM_BAND + band];
                    let terms = before.iter().zip(&diffuse[ray(j)]).zip(&specular[ray(j)]);
                    for (p, ((q, d), s)) in next[..band].iter_mut().zip(terms) {
                        *p = q + d + s;
                    }
                }
            }
            for (i, lobe) in lobes.iter().enumerate() {
                let cells = i * b_n + b0..i * b_n + b0 + band;
                main_lobe(
                    &self.beam,
                    &lobe.main,
                    [diffuse, specular],
                    b_n,
                    b0,
                    [&mut dif[cells.clone()], &mut spe[cells.clone()]],
                );
                if side > 0.0 {
                    for (sum, runs) in [(&mut wide, &lobe.wide), (&mut narrow, &lobe.narrow)] {
                        let sum = &mut sum[..band];
                        sum.fill(0.0);
                        for &(start, end) in runs {
                            let (hi, lo) = (
                                &prefix[end * BEAM_BAND..end * BEAM_BAND + band],
                                &prefix[start * BEAM_BAND..start * BEAM_BAND + band],
                            );
                            for (s, (h, l)) in sum.iter_mut().zip(hi.iter().zip(lo)) {
                                *s += h - l;
                            }
                        }
                    }
                    let sums = wide[..band].iter().zip(&narrow[..band]);
                    for (d, (w, n)) in dif[cells].iter_mut().zip(sums) {
                        *d += side * (w - n);
                    }
                }
            }
        }
        Returns { dif, spe }
    }

    /// Point scatterers through the beam (its Gaussian main lobe, `side` beyond 1.5 widths).
    fn add_points(&self, s: &Sweep, points: &[(f64, f64, f64)], side: f64, r: &mut Returns) {
        let cfg = &self.config;
        let (a_n, b_n) = (s.a_n, s.b_n);
        let spe = &mut r.spe;
        let step = self.grid.azimuth_step_rad();
        let theta = cfg.beam_width_deg.to_radians();
        for &(az, r, p) in points {
            let row = (az - self.grid.azimuth0_rad) / step;
            let reach = ((10f64.to_radians()) / step).ceil() as i64;
            let c = row.round() as i64;
            for t in -reach..=reach {
                let i = (c + t).rem_euclid(a_n as i64) as usize;
                let d = (c + t) as f64 - row;
                let da = d * step;
                let mut g = libm::exp(-4.0 * std::f64::consts::LN_2 * da * da / (theta * theta));
                if da.abs() > 1.5 * theta {
                    g = side;
                }
                if g > 0.0 {
                    self.deposit(&mut spe[i * b_n..(i + 1) * b_n], r, p * g);
                }
            }
        }
    }

    /// The receiver's high-pass filter: the range gain (signal only; noise is added later).
    fn apply_range_gain(&self, r: &mut Returns) {
        let cfg = &self.config;
        let (a_n, b_n) = (self.grid.azimuths, self.grid.range_bins);
        let (dif, spe) = (&mut r.dif, &mut r.spe);
        if cfg.range_gain_exponent > 0.0 || cfg.near_rolloff_m > 0.0 {
            let gain = &self.range_gain;
            for i in 0..a_n {
                for b in 0..b_n {
                    dif[i * b_n + b] *= gain[b];
                    spe[i * b_n + b] *= gain[b];
                }
            }
        }
    }

    /// Multipath ghosts along each azimuth's centre ray: a mirror-like face sends the beam on,
    /// and what it meets there returns at the whole path's length.
    fn add_ghosts(&self, scene: &Scene<'_>, s: &Sweep, r: &mut Returns) {
        let cfg = &self.config;
        let (a_n, b_n, max_m, k_sys, origin) = (s.a_n, s.b_n, s.max_m, s.k_sys, s.origin);
        let step = self.grid.azimuth_step_rad();
        let dif = &mut r.dif;
        let mut stamp = Stamp::default();
        let mut crossings: Vec<Crossing<'_>> = Vec::new();
        let ghost_gain = db(cfg.ghost_db);
        for i in 0..a_n {
            let dir = s.to_world(self.grid.azimuth_rad(i));
            scene.cast(origin, dir, max_m, &mut stamp, &mut crossings);
            let mut t = 1.0;
            let mut mirror: Option<(f64, Vec2, f64, *const Object)> = None;
            for c in
                crossings.iter().filter(|c| !is_point_scatterer(c.object.kind) && !c.hit.inside)
            {
                let m = c.object.kind.material();
                if m.mirror > 0.0 && c.object.top_m >= cfg.height_m {
                    mirror = Some((
                        c.hit.enter_m,
                        c.hit.normal,
                        m.mirror * t * t,
                        c.object as *const Object,
                    ));
                    break;
                }
                t *= m.radar_transmission;
                if t < 1e-3 {
                    break;
                }
            }
            let Some((dw, n, strength, source)) = mirror else { continue };
            let dot = dir[0] * n[0] + dir[1] * n[1];
            let refl = [dir[0] - 2.0 * dot * n[0], dir[1] - 2.0 * dot * n[1]];
            let hit = [
                origin[0] + dir[0] * dw + refl[0] * 1e-3,
                origin[1] + dir[1] * dw + refl[1] * 1e-3,
            ];
            let rest = max_m - dw;
            if rest <= 0.5 {
                continue;
            }
            let mut second: Vec<Crossing<'_>> = Vec::new();
            scene.cast(hit, refl, rest, &mut stamp, &mut second);
            if let Some(c) = second
                .iter()
                .find(|c| !c.hit.inside && !std::ptr::eq(c.object, source) && c.hit.enter_m > 0.3)
            {
                let m = c.object.kind.material();
                let total = dw + c.hit.enter_m;
                let cos_i =
                    (-(c.hit.normal[0] * refl[0] + c.hit.normal[1] * refl[1])).clamp(0.0, 1.0);
                let size = if is_point_scatterer(c.object.kind) { 0.3 } else { total * step };
                let p = ghost_gain * k_sys * m.reflectivity * (0.3 + cos_i) * size * strength
                    / (total * total * total * total)
                    * libm::pow(total / cfg.range_gain_ref_m, cfg.range_gain_exponent);
                for (t, g) in [(-1i64, 0.5), (0, 1.0), (1, 0.5)] {
                    let ii = (i as i64 + t).rem_euclid(a_n as i64) as usize;
                    self.deposit(&mut dif[ii * b_n..(ii + 1) * b_n], total, p * g);
                }
            }
        }
    }

    /// Phase noise: strong returns leak a skirt across azimuth and range.
    fn add_phase_noise(&self, r: &mut Returns) {
        let cfg = &self.config;
        let (a_n, b_n) = (self.grid.azimuths, self.grid.range_bins);
        let (dif, spe) = (&mut r.dif, &r.spe);
        let thr = db(cfg.phase_noise_db);
        let level = db(cfg.phase_noise_level_db);
        let strong: Vec<(usize, usize, f64)> = (0..a_n * b_n)
            .filter_map(|c| {
                let p = dif[c] + spe[c];
                (p > thr).then(|| (c / b_n, c % b_n, p))
            })
            .collect();
        let (ka, kb) = (5i64, ((1.5 / self.grid.bin_size_m).ceil() as i64).clamp(2, 40));
        let skirt: Vec<f64> = (-ka..=ka)
            .flat_map(|da| {
                (-kb..=kb).map(move |dbin| {
                    level
                        * libm::exp(
                            -(da.abs() as f64) / 1.5 - (dbin.abs() as f64) / (kb as f64 * 0.4),
                        )
                })
            })
            .collect();
        let skirt_row = (2 * kb + 1) as usize;
        for (i, b, p) in strong {
            for da in -ka..=ka {
                let ii = (i as i64 + da).rem_euclid(a_n as i64) as usize;
                for dbin in -kb..=kb {
                    if da == 0 && dbin == 0 {
                        continue;
                    }
                    let bb = b as i64 + dbin;
                    if bb < 0 || bb >= b_n as i64 {
                        continue;
                    }
                    let w = skirt[(da + ka) as usize * skirt_row + (dbin + kb) as usize];
                    dif[ii * b_n + bb as usize] += p * w;
                }
            }
        }
    }

    /// Saturation: a strong close return lifts the whole azimuth.
    fn add_saturation(&self, r: &mut Returns) {
        let cfg = &self.config;
        let (a_n, b_n) = (self.grid.azimuths, self.grid.range_bins);
        let (dif, spe) = (&mut r.dif, &r.spe);
        let thr = db(cfg.saturation_db);
        let near_bins = ((cfg.saturation_range_m / self.grid.bin_size_m) as usize).min(b_n);
        for i in 0..a_n {
            let peak =
                (0..near_bins).map(|b| dif[i * b_n + b] + spe[i * b_n + b]).fold(0.0, f64::max);
            if peak > thr {
                let lift = db(cfg.saturation_line_db) * libm::sqrt(peak / thr);
                for b in 0..b_n {
                    dif[i * b_n + b] += lift * (0.35 + self.saturation_fade[b]);
                }
            }
        }
    }

    /// Speckle, thermal noise, log compression and 8-bit quantisation of the signal `r`.
    fn detect(&self, r: &Returns, seed: u64) -> RadarScan {
        let cfg = &self.config;
        let art = cfg.artefacts;
        let (a_n, b_n) = (self.grid.azimuths, self.grid.range_bins);
        let (dif, spe) = (&r.dif, &r.spe);
        let mut rng = SimRng::new(seed);
        let mut power = vec![0.0f32; a_n * b_n];
        let mut bytes = vec![0u8; a_n * b_n];
        let taps = speckle_taps(cfg.speckle_range_m, self.grid.bin_size_m);
        if art.speckle && !taps.is_empty() {
            // Signal and noise as complex amplitudes, each a white complex Gaussian smoothed
            // along range (unit mean power), added before the detector takes |.|^2. The
            // signal's speckle is also shared by neighbouring azimuths, whose beams overlap
            // (amplitude taps [c, 1, c]: Oxford's neighbouring rows correlate ~0.5 in
            // intensity); the thermal noise's by `noise_azimuth_tap` (0: each azimuth its own).
            let taps: Vec<f32> = taps.iter().map(|&t| t as f32).collect();
            let fields = |rng: &mut SimRng| {
                let mut field = ComplexField::zeros(a_n * b_n);
                let mut white = ComplexField::zeros(0);
                for (re, im) in field.re.chunks_exact_mut(b_n).zip(field.im.chunks_exact_mut(b_n)) {
                    correlated_field(rng, &taps, &mut white, re, im);
                }
                field
            };
            let field_s = fields(&mut rng);
            let field_n = fields(&mut rng);
            // Taps of 0 leave a row as it is (x + 0 (y + z) = x exactly), so one loop serves.
            let c = AZIMUTH_SPECKLE_TAP as f32;
            let norm = 1.0 / (1.0 + 2.0 * c * c).sqrt();
            let cn = cfg.noise_azimuth_tap as f32;
            let norm_n = 1.0 / (1.0 + 2.0 * cn * cn).sqrt();
            let gain: Vec<f32> = if self.noise_amplitude.is_empty() {
                vec![1.0; b_n]
            } else {
                self.noise_amplitude.iter().map(|&g| g as f32).collect()
            };
            for i in 0..a_n {
                let (prev, next) = ((i + a_n - 1) % a_n, (i + 1) % a_n);
                fn rows(plane: &[f32], b_n: usize, [i, prev, next]: [usize; 3]) -> [&[f32]; 3] {
                    [i, prev, next].map(|j| &plane[j * b_n..(j + 1) * b_n])
                }
                let ipn = [i, prev, next];
                let cells = i * b_n..(i + 1) * b_n;
                let out = &mut power[cells.clone()];
                let row = SpeckleRow {
                    signal: [rows(&field_s.re, b_n, ipn), rows(&field_s.im, b_n, ipn)],
                    noise: [rows(&field_n.re, b_n, ipn), rows(&field_n.im, b_n, ipn)],
                    taps: [(c, norm), (cn, norm_n)],
                    dif: &dif[cells.clone()],
                    gain: &gain,
                };
                row.detect(out);
                // Specular glints fluctuate as Gamma(4); most cells hold none (no draw).
                for (o, &sp) in out.iter_mut().zip(&spe[cells]) {
                    if sp > 0.0 {
                        *o += (sp * 0.25 * rng.erlang(4)) as f32;
                    }
                }
            }
        } else {
            for c in 0..a_n * b_n {
                let noise = if self.noise_amplitude.is_empty() {
                    1.0
                } else {
                    let g = self.noise_amplitude[c % b_n];
                    g * g
                };
                power[c] = if art.speckle {
                    let gamma4 = 0.25 * rng.erlang(4);
                    dif[c] * rng.exp1() + spe[c] * gamma4 + rng.exp1() * noise
                } else {
                    dif[c] + spe[c] + noise
                } as f32;
            }
        }
        for (b, &p) in bytes.iter_mut().zip(&power) {
            *b = self.compress(p as f64);
        }
        RadarScan { power, bytes }
    }

    /// The sensor's 8-bit value of linear power `p` (relative to the mean noise).
    pub fn compress(&self, p: f64) -> u8 {
        let cfg = &self.config;
        let db_above_floor = if cfg.integer_levels {
            let levels = p / self.level_power;
            if (0.0..LEVEL_TABLE as f64).contains(&levels) {
                // `levels as usize` is `floor(levels)` here; the table holds what follows.
                return self.level_byte[levels as usize];
            }
            let n = libm::floor(levels);
            if n < 1.0 {
                0.0
            } else if n < LEVEL_TABLE as f64 {
                self.level_db[n as usize]
            } else {
                10.0 * libm::log10(n)
            }
        } else {
            10.0 * libm::log10(p) - cfg.floor_db
        };
        byte_of_db(db_above_floor, cfg.span_db)
    }

    /// Linear power of an 8-bit value (the inverse of the log compression, to within a step).
    pub fn byte_to_power(&self, v: u8) -> f64 {
        db(self.config.floor_db + v as f64 / 255.0 * self.config.span_db)
    }
}

/// The 8-bit value of a power `db_above_floor` dB above the floor, over `span_db`.
fn byte_of_db(db_above_floor: f64, span_db: f64) -> u8 {
    libm::round((db_above_floor / span_db).clamp(0.0, 1.0) * 255.0) as u8
}

/// Taps (unit energy) of the Gaussian smoothing that gives speckle a correlation length of
/// `sigma_m` along range (intensity correlation `exp(-d^2 / 2 sigma^2)`); empty when the bins are
/// coarser than the correlation, which then draws bins independently.
fn speckle_taps(sigma_m: f64, bin_m: f64) -> Vec<f64> {
    // The amplitude kernel's sigma is sigma / sqrt(2) so that the intensity's is sigma.
    let s = sigma_m / bin_m / std::f64::consts::SQRT_2;
    if s < 0.5 {
        return Vec::new();
    }
    let half = (3.0 * s).ceil() as i64;
    let taps: Vec<f64> =
        (-half..=half).map(|k| libm::exp(-0.5 * (k * k) as f64 / (s * s))).collect();
    let energy = taps.iter().map(|t| t * t).sum::<f64>().sqrt();
    taps.into_iter().map(|t| t / energy).collect()
}

/// A complex field as two planes, real and imaginary (apart, so that the smoothing and the
/// per-cell sums run four lanes wide).
struct ComplexField {
    re: Vec<f32>,
    im: Vec<f32>,
}

impl ComplexField {
    fn zeros(n: usize) -> Self {
        Self { re: vec![0.0; n], im: vec![0.0; n] }
    }
}

/// Fills `re` + i `im` with a complex Gaussian field of unit mean power, correlated along the
/// row by `taps` (a white field, drawn into `white`, convolved with them).
fn correlated_field(
    rng: &mut SimRng,
    taps: &[f32],
    white: &mut ComplexField,
    re: &mut [f32],
    im: &mut [f32],
) {
    let n = re.len();
    let width = n + taps.len() - 1;
    white.re.resize(width, 0.0);
    white.im.resize(width, 0.0);
    rng.fill_normal_pairs_f32(std::f64::consts::FRAC_1_SQRT_2, &mut white.re, &mut white.im);
    convolve(taps, &white.re, re);
    convolve(taps, &white.im, im);
}

/// Outputs computed at once by [`convolve`]: held in registers while the taps stream past.
const CONVOLVE_BLOCK: usize = 32;

/// `out[k] = sum_j taps[j] src[k + j]`, summed from `0.0` in the order of `j` (each output's
/// additions in the same order however the loop is blocked, so the same bits on every target;
/// Rust never fuses a product and a sum into one `fma`).
fn convolve(taps: &[f32], src: &[f32], out: &mut [f32]) {
    assert!(src.len() + 1 >= out.len() + taps.len());
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX.
        return unsafe { convolve_avx(taps, src, out) };
    }
    convolve_blocks(taps, src, out)
}

/// [`convolve`] compiled with 8-lane vectors (the same operations, in the same order).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn convolve_avx(taps: &[f32], src: &[f32], out: &mut [f32]) {
    convolve_blocks(taps, src, out)
}

#[inline(always)]
fn convolve_blocks(taps: &[f32], src: &[f32], out: &mut [f32]) {
    const L: usize = CONVOLVE_BLOCK;
    let blocks = out.len() / L;
    for k in 0..blocks {
        let mut acc = [0.0f32; L];
        for (j, &t) in taps.iter().enumerate() {
            let w: &[f32; L] = src[k * L + j..k * L + j + L].try_into().unwrap();
            for l in 0..L {
                acc[l] += t * w[l];
            }
        }
        out[k * L..(k + 1) * L].copy_from_slice(&acc);
    }
    for k in blocks * L..out.len() {
        let mut acc = 0.0f32;
        for (j, &t) in taps.iter().enumerate() {
            acc += t * src[k + j];
        }
        out[k] = acc;
    }
}

/// One azimuth's detection with speckle: its rows of the signal's and the noise's fields (real
/// and imaginary planes, each as `[this, previous, next]` azimuth), their azimuth taps and
/// norms, the diffuse power and the noise's amplitude per bin.
struct SpeckleRow<'a> {
    signal: [[&'a [f32]; 3]; 2],
    noise: [[&'a [f32]; 3]; 2],
    taps: [(f32, f32); 2],
    dif: &'a [f64],
    gain: &'a [f32],
}

impl SpeckleRow<'_> {
    /// `out[b] = |sqrt(dif) z + g w|^2`, with `z` and `w` the signal's and noise's fields mixed
    /// across azimuth as `(h + tap (p + n)) norm`.
    fn detect(&self, out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX.
            return unsafe { self.detect_avx(out) };
        }
        self.detect_lanes(out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn detect_avx(&self, out: &mut [f32]) {
        self.detect_lanes(out)
    }

    #[inline(always)]
    fn detect_lanes(&self, out: &mut [f32]) {
        let n = out.len();
        let [[sr, sr_p, sr_n], [si, si_p, si_n]] = self.signal.map(|r| r.map(|p| &p[..n]));
        let [[nr, nr_p, nr_n], [ni, ni_p, ni_n]] = self.noise.map(|r| r.map(|p| &p[..n]));
        let [(c, norm), (cn, norm_n)] = self.taps;
        let (dif, gain) = (&self.dif[..n], &self.gain[..n]);
        for b in 0..n {
            let zr = (sr[b] + c * (sr_p[b] + sr_n[b])) * norm;
            let zi = (si[b] + c * (si_p[b] + si_n[b])) * norm;
            let wr = (nr[b] + cn * (nr_p[b] + nr_n[b])) * norm_n;
            let wi = (ni[b] + cn * (ni_p[b] + ni_n[b])) * norm_n;
            let a = (dif[b] as f32).sqrt();
            let (re, im) = (a * zr + gain[b] * wr, a * zi + gain[b] * wi);
            out[b] = re * re + im * im;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::world::World;

    fn radar() -> Radar {
        Radar::new(RadarConfig::default(), PolarGrid::new(16, 64, 0.3).unwrap()).unwrap()
    }

    /// A signal of 1 everywhere but one strong cell at azimuth 3, bin 5 (1.5 m).
    fn strong_near_return(r: &Radar) -> Returns {
        let (a, b) = (r.grid.azimuths, r.grid.range_bins);
        let mut dif = vec![1.0; a * b];
        dif[3 * b + 5] = db(r.config.saturation_db + 10.0);
        Returns { dif, spe: vec![0.0; a * b] }
    }

    #[test]
    fn noise_before_the_high_pass_is_darker_near_and_unchanged_far() {
        let grid = PolarGrid::new(64, 200, 0.3).unwrap();
        let mean_noise = |f: f64, speckle_m: f64| {
            let config = RadarConfig {
                near_rolloff_m: 10.0,
                noise_before_high_pass: f,
                speckle_range_m: speckle_m,
                ..RadarConfig::default()
            };
            let r = Radar::new(config, grid).unwrap();
            let silent = Returns { dif: vec![0.0; grid.len()], spe: vec![0.0; grid.len()] };
            let scan = r.detect(&silent, 5);
            let band = |lo: usize, hi: usize| {
                let v: Vec<f64> = scan
                    .power
                    .chunks_exact(200)
                    .flat_map(|row| row[lo..hi].iter().map(|&p| p as f64))
                    .collect();
                v.iter().sum::<f64>() / v.len() as f64
            };
            (band(0, 10), band(150, 200))
        };
        // Both noise paths: drawn per bin, and correlated along range.
        for speckle_m in [0.0, 0.9] {
            let (near_flat, far_flat) = mean_noise(0.0, speckle_m);
            let (near, far) = mean_noise(0.5, speckle_m);
            assert!((near_flat - 1.0).abs() < 0.1 && (far_flat - 1.0).abs() < 0.1);
            // 0-3 m: 1 - 0.5 exp(-(r/10)^2) is 0.5-0.54 of the flat noise; 45-60 m: all of it.
            assert!((near / near_flat - 0.52).abs() < 0.06, "{speckle_m}: {near} vs {near_flat}");
            assert!((far / far_flat - 1.0).abs() < 0.02, "{speckle_m}: {far} vs {far_flat}");
        }
    }

    #[test]
    fn saturation_lifts_the_whole_azimuth_of_a_strong_near_return_and_no_other() {
        let r = radar();
        let b = r.grid.range_bins;
        let mut s = strong_near_return(&r);
        r.add_saturation(&mut s);
        assert!((0..b).filter(|&k| k != 5).all(|k| s.dif[3 * b + k] > 2.0), "azimuth 3 lifted");
        assert!(s.dif[5 * b..6 * b].iter().all(|&v| v == 1.0), "azimuth 5 untouched");
    }

    #[test]
    fn phase_noise_leaks_a_skirt_around_a_strong_return_only() {
        let r = radar();
        let b = r.grid.range_bins;
        let mut s = strong_near_return(&r);
        r.add_phase_noise(&mut s);
        assert!(s.dif[4 * b + 5] > 1.0 && s.dif[3 * b + 7] > 1.0, "neighbours get the skirt");
        assert!(s.dif[12 * b + 40] == 1.0, "far cells keep their power");
    }

    #[test]
    fn the_elevation_beam_darkens_low_objects_close_by_only() {
        let mut c = RadarConfig { elevation_beam_deg: 5.0, ..RadarConfig::default() };
        c.elevation_side_lobe_db = -35.0;
        let r = Radar::new(c, PolarGrid::new(16, 64, 0.3).unwrap()).unwrap();
        // A building spans the antenna's height: always in the beam.
        assert_eq!(r.elevation_gain(0.0, 20.0, 3.0), 1.0);
        // A parked car's roof 0.5 m below the antenna: out of the beam at 3 m, in it at 60 m.
        assert!(r.elevation_gain(0.2, 1.5, 3.0) < 1e-3);
        assert!(r.elevation_gain(0.2, 1.5, 60.0) > 0.9);
        assert!(r.elevation_gain(0.0, 0.15, 5.0) >= db(-35.0) * 0.999, "the side-lobe floor");
    }

    #[test]
    fn glints_are_fixed_to_their_object_and_spaced_along_its_faces() {
        let wall = Object::rect([10.0, 0.0], 0.0, 40.0, 1.0, 0.0, 8.0, Kind::Building);
        let a = glints(&wall, 3.0, 6.0);
        assert_eq!(a, glints(&wall, 3.0, 6.0), "the same facade, the same bright points");
        // About one per 3 m over the 82 m of perimeter.
        assert!((18..=42).contains(&a.len()), "{} glints", a.len());
        for (g, rcs) in &a {
            assert!(*rcs > 0.0 && rcs.is_finite());
            // On the footprint's outline, 5 cm outside, the normal pointing away from it.
            let out = [g.point[0] - 10.0, g.point[1]];
            assert!(out[0] * g.normal[0] + out[1] * g.normal[1] > 0.0);
            assert!(g.point[0].abs() <= 30.1 && g.point[1].abs() <= 0.56);
        }
        let moved = Object::rect([10.5, 0.0], 0.0, 40.0, 1.0, 0.0, 8.0, Kind::Building);
        assert_ne!(glints(&moved, 3.0, 6.0), a, "another object draws its own");
    }

    /// Each azimuth's peak power at the range of a facade 15 m ahead, square to the sensor,
    /// seen by a radar of `config` (artefacts off).
    fn square_on_wall_peaks(config: RadarConfig) -> Vec<f32> {
        let wall = Object::rect([15.0, 0.0], 0.0, 1.0, 30.0, 0.0, 8.0, Kind::Building);
        let world = World::from_objects(vec![wall], [-50.0, -50.0, 50.0, 50.0]);
        let scene = Scene::of(&world, vec![]);
        let config = RadarConfig { artefacts: Artefacts::none(), ..config };
        let grid = PolarGrid::new(400, 200, 0.2).unwrap();
        let scan = Radar::new(config, grid).unwrap().scan(&scene, [0.0, 0.0], 0.0, 1);
        let peak = |row: &[f32]| row[60..90].iter().fold(0.0f32, |m, &v| m.max(v));
        scan.power.chunks_exact(200).map(peak).collect()
    }

    #[test]
    fn glints_make_a_facade_a_chain_of_bright_arcs_across_azimuth() {
        let peaks = |glint_spacing_m: f64| {
            square_on_wall_peaks(RadarConfig {
                glint_spacing_m,
                glint_db: 10.0,
                ..RadarConfig::default()
            })
        };
        let (plain, glinting) = (peaks(0.0), peaks(3.0));
        let brightest = plain.iter().fold(0.0f32, |m, &v| m.max(v));
        // Runs of azimuths brighter than anything the plain facade returns.
        let mut runs = Vec::new();
        let mut run = 0;
        for &p in &glinting {
            if p > 2.0 * brightest {
                run += 1;
            } else if run > 0 {
                runs.push(run);
                run = 0;
            }
        }
        assert!(runs.len() >= 3, "bright points along the facade: {runs:?}");
        // Spread by the beam over azimuths; a weak point may clear the bar at its peak only.
        let spread = runs.iter().filter(|&&r| r >= 2).count();
        assert!(4 * spread >= 3 * runs.len(), "spread by the beam over azimuths: {runs:?}");
    }

    #[test]
    fn a_facades_texture_is_fixed_per_piece_and_averages_to_one() {
        let (seed, normal) = (42, [0.0, -1.0]);
        let gain = |x: f64| facade_gain(seed, [x, 3.0], normal, 8.0, 1.5);
        // One piece, one gain; the next piece its own; another face or object its own too.
        assert_eq!(gain(0.1), gain(1.4));
        assert_ne!(gain(0.1), gain(1.6));
        assert_ne!(gain(0.1), facade_gain(seed, [0.1, 3.0], [1.0, 0.0], 8.0, 1.5));
        assert_ne!(gain(0.1), facade_gain(seed + 1, [0.1, 3.0], normal, 8.0, 1.5));
        let gains: Vec<f64> = (0..4000).map(|k| gain(1.5 * k as f64 + 0.7)).collect();
        let mean = gains.iter().sum::<f64>() / gains.len() as f64;
        assert!((0.85..1.15).contains(&mean), "log-normal of mean 1: {mean}");
        let spread_db = {
            let l: Vec<f64> = gains.iter().map(|g| 10.0 * g.log10()).collect();
            let m = l.iter().sum::<f64>() / l.len() as f64;
            (l.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / l.len() as f64).sqrt()
        };
        assert!((7.0..9.0).contains(&spread_db), "8 dB asked, {spread_db} dB drawn");
    }

    #[test]
    fn a_textured_facade_seen_square_on_breaks_up_across_azimuth() {
        // The same wall, plain and textured: the azimuths above half the brightest at the
        // wall's range are fewer when its pieces differ.
        let bright_rows = |facade_texture_db: f64| {
            let peaks =
                square_on_wall_peaks(RadarConfig { facade_texture_db, ..RadarConfig::default() });
            let top = peaks.iter().fold(0.0f32, |m, &v| m.max(v));
            peaks.iter().filter(|&&p| p > 0.5 * top).count()
        };
        let (plain, textured) = (bright_rows(0.0), bright_rows(8.0));
        assert!(plain >= 20, "a plain wall square on is bright over many azimuths: {plain}");
        assert!(textured * 2 <= plain, "textured {textured} rows against plain {plain}");
    }
}
