//! What the signal meets between the beam and detection: the receiver's range gain, multipath
//! ghosts behind flat reflectors, phase-noise smearing and receiver saturation lines.

use super::beam::{Returns, Sweep};
use super::scatter::is_point_scatterer;
use super::{Radar, db};
use crate::sim::world::{Crossing, Object, Scene, Stamp, Vec2};

impl Radar {
    /// The receiver's high-pass filter: the range gain (signal only; noise is added later).
    pub(super) fn apply_range_gain(&self, r: &mut Returns) {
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
    pub(super) fn add_ghosts(&self, scene: &Scene<'_>, s: &Sweep, r: &mut Returns) {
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
    pub(super) fn add_phase_noise(&self, r: &mut Returns) {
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
    pub(super) fn add_saturation(&self, r: &mut Returns) {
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
}
