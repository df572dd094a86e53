//! Detection: speckle (correlated across range and azimuth), the thermal noise floor and the
//! sensor's 8-bit log compression and its inverse.

use super::beam::Returns;
use super::{Radar, RadarScan, db};
use crate::sim::rng::SimRng;

/// Weight of each neighbouring azimuth in the signal's speckle amplitude (see `Radar::scan`):
/// intensity correlation between neighbours `(2c / (1 + 2c^2))^2 = 0.49` for `c = 0.6`.
const AZIMUTH_SPECKLE_TAP: f64 = 0.6;

/// Whole quantisation levels whose dB value is tabulated.
pub(super) const LEVEL_TABLE: usize = 4096;

impl Radar {
    /// Speckle, thermal noise, log compression and 8-bit quantisation of the signal `r`.
    pub(super) fn detect(&self, r: &Returns, seed: u64) -> RadarScan {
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
pub(super) fn byte_of_db(db_above_floor: f64, span_db: f64) -> u8 {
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
