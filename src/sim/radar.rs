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
//!
//! The stages live in submodules: `config` (the parameters and switches), `beam` (the fan of
//! rays, the antenna's beam and the range impulse response), `scatter` (what the world returns
//! along each ray and from point scatterers), `artefacts` (range gain, ghosts, phase noise,
//! saturation) and `noise` (speckle, thermal noise and the 8-bit output); this file owns the
//! [`Radar`] and its [`Radar::scan`] pipeline.

mod artefacts;
mod beam;
mod config;
mod noise;
mod scatter;

pub use config::{Artefacts, RadarConfig};

use self::beam::range_kernel;
use self::noise::{LEVEL_TABLE, byte_of_db};
use super::world::{Scene, Vec2};
use crate::error::{Error, Result};
use crate::geometry::PolarGrid;

fn db(x: f64) -> f64 {
    libm::pow(10.0, x / 10.0)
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
}

#[cfg(test)]
mod tests {
    use super::beam::Returns;
    use super::scatter::{facade_gain, glints};
    use super::*;
    use crate::sim::world::{Kind, Object, World};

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
