//! The antenna and the pulse: the fan of sub-rays of one sweep ([`Sweep`]), the elevation
//! beam, the range impulse response a return is deposited with, and the azimuth beam's main
//! lobe and side lobes summed over the rays (`Radar::beam`).

use super::{Radar, RadarConfig, db};
use crate::geometry::PolarGrid;
use crate::sim::world::Vec2;

/// Sub-bin offsets at which the range impulse response is tabulated: a return's range is
/// placed to 1/64 of a bin (4.7 mm on the default grid, 0.7 mm on Navtech's), far below the
/// 0.18 m range resolution, and a deposit costs multiply-adds instead of two `exp` per tap.
const RANGE_PHASES: usize = 64;

/// The range impulse response (a Gaussian main lobe of `range_resolution_m`, exponential side
/// lobes of `range_side_lobe_m` at `range_side_lobe_db`) for every tabulated sub-bin offset.
pub(super) fn range_kernel(config: &RadarConfig, grid: &PolarGrid, half: usize) -> Vec<f64> {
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

/// Range bins the beam is summed over at a time (`Radar::beam`).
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

/// One sweep's geometry: where the sensor stands, which way is forward, how its rays fan out.
pub(super) struct Sweep {
    pub(super) origin: Vec2,
    pub(super) fwd: Vec2,
    pub(super) right: Vec2,
    pub(super) a_n: usize,
    pub(super) b_n: usize,
    pub(super) rpa: usize,
    pub(super) rays: usize,
    pub(super) ray_step: f64,
    pub(super) max_m: f64,
    pub(super) k_sys: f64,
    pub(super) azimuth0_rad: f64,
}

impl Sweep {
    /// The world direction of sensor azimuth `az` (clockwise from forward).
    pub(super) fn to_world(&self, az: f64) -> Vec2 {
        let (c, s) = (libm::cos(az), libm::sin(az));
        [c * self.fwd[0] + s * self.right[0], c * self.fwd[1] + s * self.right[1]]
    }

    /// The azimuth of ray `j` (rays spread evenly across each azimuth's sector).
    pub(super) fn ray_angle(&self, j: usize) -> f64 {
        self.azimuth0_rad + (j as f64 - (self.rpa as f64 - 1.0) * 0.5) * self.ray_step
    }
}

/// A sweep's signal before detection, azimuth-major: diffuse power (which speckles) and
/// specular power (which fluctuates less).
pub(super) struct Returns {
    pub(super) dif: Vec<f64>,
    pub(super) spe: Vec<f64>,
}

impl Radar {
    /// Deposits power `p` at range `r_m` into one profile with the range impulse response.
    /// Two-way gain of the elevation beam for an object spanning heights `base_m..top_m` at
    /// horizontal range `r_m`: 1 where the band crosses the antenna's height, else the
    /// Gaussian main lobe at its nearest edge's angle, never below the side-lobe floor.
    pub(super) fn elevation_gain(&self, base_m: f64, top_m: f64, r_m: f64) -> f64 {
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

    pub(super) fn deposit(&self, profile: &mut [f64], r_m: f64, p: f64) {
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

    /// The fan of rays of one sweep from `origin`, forward at `heading_rad`.
    pub(super) fn sweep(&self, origin: Vec2, heading_rad: f64) -> Sweep {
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

    /// The beam across azimuth: per azimuth, its main lobe (the gain-weighted sum of the rays
    /// around it) and, where `side > 0`, its flat side-lobe floor within +-10 degrees, `side`
    /// below the main lobe (a windowed sum over rays by prefix sums, minus the main lobe's rays).
    ///
    /// One pass over the rays' profiles, a band of range bins at a time, so that the rays an
    /// azimuth reads stay in cache for its neighbours; each cell's sums run in the order of
    /// the rays as they did azimuth by azimuth (the same bits).
    pub(super) fn beam(&self, s: &Sweep, diffuse: &[f64], specular: &[f64], side: f64) -> Returns {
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
    pub(super) fn add_points(
        &self,
        s: &Sweep,
        points: &[(f64, f64, f64)],
        side: f64,
        r: &mut Returns,
    ) {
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
}
