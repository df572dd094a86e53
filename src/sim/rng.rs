//! The simulator's random numbers: ChaCha8 streams (from `rand_chacha`) turned into uniform,
//! normal and exponential variates with `libm`'s functions, so that a seed gives the same scan bit
//! for bit natively and in wasm (the platform `exp`/`ln` may differ in the last bit).
//!
//! Normals come from a Ziggurat (Marsaglia and Tsang 2000, in Doornik's 2005 ZIGNOR form: 128
//! layers, one 64-bit draw per normal about 99 % of the time). It is written here rather than taken
//! from `rand_distr` because `rand_distr` evaluates its wedges and tail with the platform's
//! `exp`/`ln` once any crate in the build enables `num-traits/std`, which could let native and
//! wasm frames part; its tables and its rare wedge and tail steps here use `libm` only. The
//! speckle fields draw millions of normals per frame: Box-Muller's `log`, `sqrt` and `sincos`
//! per pair were a fifth of a frame.

use std::sync::OnceLock;

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A seeded generator of the simulator's variates.
#[derive(Debug, Clone)]
pub struct SimRng(ChaCha8Rng);

impl SimRng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Self(ChaCha8Rng::seed_from_u64(seed))
    }

    /// A generator for a named sub-stream of `seed` (independent of the others).
    pub fn stream(seed: u64, stream: u64) -> Self {
        Self::new(mix(seed ^ mix(stream.wrapping_add(0x9E37_79B9_7F4A_7C15))))
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        unit_from_high_bits(self.0.next_u64())
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// Uniform integer in `[0, n)`.
    pub fn below(&mut self, n: u64) -> u64 {
        ((self.uniform() * n as f64) as u64).min(n.saturating_sub(1))
    }

    /// Standard exponential (mean 1): speckle of an extended target's power.
    pub fn exp1(&mut self) -> f64 {
        -libm::log(1.0 - self.uniform())
    }

    /// Gamma(k, 1) for a whole `k`: the sum of `k` standard exponentials, drawn as minus the
    /// log of a product of `k` uniforms in (0, 1] (one `log` instead of `k`).
    pub fn erlang(&mut self, k: u32) -> f64 {
        let product: f64 = (0..k).map(|_| 1.0 - self.uniform()).product();
        -libm::log(product)
    }

    /// Two independent standard normals (the two parts of a complex speckle sample).
    pub fn normal_pair(&mut self) -> (f64, f64) {
        (self.normal(), self.normal())
    }

    /// Standard normal (Ziggurat: see the module doc).
    pub fn normal(&mut self) -> f64 {
        self.normal_with(ziggurat())
    }

    /// Fills `re[k]` and `im[k]` with `(a * scale) as f32` and `(b * scale) as f32` for
    /// `(a, b)` [`SimRng::normal_pair`] after pair: the same draws in the same order, without a
    /// call and a table look-up per normal (the speckle fields draw millions a frame).
    pub fn fill_normal_pairs_f32(&mut self, scale: f64, re: &mut [f32], im: &mut [f32]) {
        let z = ziggurat();
        for (r, i) in re.iter_mut().zip(im.iter_mut()) {
            let a = self.normal_with(z);
            let b = self.normal_with(z);
            *r = (a * scale) as f32;
            *i = (b * scale) as f32;
        }
    }

    /// A normal from the Ziggurat `z`: the rectangle's fast path inline, the rest out of line.
    #[inline(always)]
    fn normal_with(&mut self, z: &Ziggurat) -> f64 {
        // One draw gives the layer (its low 7 bits) and a uniform in (-1, 1) (its high 53).
        let bits = self.0.next_u64();
        let layer = (bits & 0x7F) as usize;
        let u = 2.0 * unit_from_high_bits(bits) - 1.0;
        if u.abs() < z.ratio[layer] {
            return u * z.x[layer];
        }
        self.normal_rejected(z, layer, u)
    }

    /// The Ziggurat's steps after a draw `(layer, u)` fell outside its layer's rectangle (1 %).
    #[cold]
    #[inline(never)]
    fn normal_rejected(&mut self, z: &Ziggurat, mut layer: usize, mut u: f64) -> f64 {
        loop {
            if layer == 0 {
                return self.normal_tail(u < 0.0);
            }
            // The wedge between the layer's rectangle and the density.
            let x = u * z.x[layer];
            let f0 = libm::exp(-0.5 * (z.x[layer] * z.x[layer] - x * x));
            let f1 = libm::exp(-0.5 * (z.x[layer + 1] * z.x[layer + 1] - x * x));
            if f1 + self.uniform() * (f0 - f1) < 1.0 {
                return x;
            }
            let bits = self.0.next_u64();
            layer = (bits & 0x7F) as usize;
            u = 2.0 * unit_from_high_bits(bits) - 1.0;
            if u.abs() < z.ratio[layer] {
                return u * z.x[layer];
            }
        }
    }

    /// The normal's tail beyond the base layer's edge (Marsaglia 1964).
    fn normal_tail(&mut self, negative: bool) -> f64 {
        loop {
            let x = libm::log(1.0 - self.uniform()) / ZIGGURAT_R;
            let y = libm::log(1.0 - self.uniform());
            if -2.0 * y >= x * x {
                return if negative { x - ZIGGURAT_R } else { ZIGGURAT_R - x };
            }
        }
    }
}

/// A draw's high 53 bits as a uniform in `[0, 1)`: every value an `f64` spaces evenly there.
fn unit_from_high_bits(bits: u64) -> f64 {
    (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// The Ziggurat's layer count, the base layer's edge and each layer's area (Doornik 2005).
const ZIGGURAT_LAYERS: usize = 128;
const ZIGGURAT_R: f64 = 3.442619855899;
const ZIGGURAT_AREA: f64 = 9.91256303526217e-3;

/// The Ziggurat's layer edges `x` (`x[0]` the base's equivalent width, `x[128] = 0`) and the
/// share of each layer that lies under the density for sure (`x[i + 1] / x[i]`).
struct Ziggurat {
    x: [f64; ZIGGURAT_LAYERS + 1],
    ratio: [f64; ZIGGURAT_LAYERS],
}

fn ziggurat() -> &'static Ziggurat {
    static TABLES: OnceLock<Ziggurat> = OnceLock::new();
    TABLES.get_or_init(|| {
        let (r, v) = (ZIGGURAT_R, ZIGGURAT_AREA);
        let mut x = [0.0; ZIGGURAT_LAYERS + 1];
        let mut f = libm::exp(-0.5 * r * r);
        x[0] = v / f;
        x[1] = r;
        for i in 2..ZIGGURAT_LAYERS {
            x[i] = libm::sqrt(-2.0 * libm::log(v / x[i - 1] + f));
            f = libm::exp(-0.5 * x[i] * x[i]);
        }
        let ratio = std::array::from_fn(|i| x[i + 1] / x[i]);
        Ziggurat { x, ratio }
    })
}

/// SplitMix64 finaliser: decorrelates seeds derived from one another.
pub fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_are_right() {
        let mut r = SimRng::new(3);
        let n = 200_000;
        let (mut se, mut se2, mut sn, mut sn2) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..n {
            let e = r.exp1();
            let g = r.normal();
            se += e;
            se2 += e * e;
            sn += g;
            sn2 += g * g;
        }
        let n = n as f64;
        assert!((se / n - 1.0).abs() < 0.01 && (se2 / n - 2.0).abs() < 0.05);
        assert!((sn / n).abs() < 0.01 && (sn2 / n - 1.0).abs() < 0.01);
        // The two halves of a pair: each standard normal, and uncorrelated.
        let (mut sa, mut sa2, mut sb2, mut sab) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..n as usize {
            let (a, b) = r.normal_pair();
            sa += a;
            sa2 += a * a;
            sb2 += b * b;
            sab += a * b;
        }
        assert!((sa / n).abs() < 0.01 && (sa2 / n - 1.0).abs() < 0.01);
        assert!((sb2 / n - 1.0).abs() < 0.01 && (sab / n).abs() < 0.01);
    }

    #[test]
    fn normals_follow_the_normal_distribution_into_the_tails() {
        // The share below each point against Phi (via erfc), within 4.5 binomial sigmas; the
        // points straddle the layers, the wedges and the tail beyond 3.44.
        let mut r = SimRng::new(11);
        let n = 2_000_000;
        let draws: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        for t in [-4.0, -3.44, -3.0, -2.0, -1.0, -0.3, 0.0, 0.5, 1.5, 2.5, 3.44, 3.8] {
            let phi = 0.5 * libm::erfc(-t / std::f64::consts::SQRT_2);
            let share = draws.iter().filter(|&&z| z < t).count() as f64 / n as f64;
            let sigma = (phi * (1.0 - phi) / n as f64).sqrt();
            assert!((share - phi).abs() < 4.5 * sigma, "P(z < {t}) = {share}, Phi = {phi}");
        }
        let kurtosis = draws.iter().map(|z| z.powi(4)).sum::<f64>() / n as f64;
        assert!((kurtosis - 3.0).abs() < 0.03, "fourth moment {kurtosis}");
        assert!(draws.iter().all(|z| z.is_finite()) && draws.iter().any(|&z| z.abs() > 4.5));
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        assert_eq!(SimRng::stream(1, 2).uniform(), SimRng::stream(1, 2).uniform());
        assert_ne!(SimRng::stream(1, 2).uniform(), SimRng::stream(1, 3).uniform());
    }
}
