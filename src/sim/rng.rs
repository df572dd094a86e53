//! The simulator's random numbers: ChaCha8 streams (from `rand_chacha`) turned into uniform,
//! normal and exponential variates with `libm`'s functions, so that a seed gives the same scan bit
//! for bit natively and in wasm (the platform `exp`/`ln` may differ in the last bit).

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
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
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

    /// Two independent standard normals from one Box-Muller draw (one `log`, one `sqrt` and one
    /// `sincos` for both: the simulator draws two per complex speckle sample).
    pub fn normal_pair(&mut self) -> (f64, f64) {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let r = libm::sqrt(-2.0 * libm::log(u1));
        let (s, c) = libm::sincos(std::f64::consts::TAU * u2);
        (r * c, r * s)
    }

    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(std::f64::consts::TAU * u2)
    }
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
    fn streams_are_reproducible_and_distinct() {
        assert_eq!(SimRng::stream(1, 2).uniform(), SimRng::stream(1, 2).uniform());
        assert_ne!(SimRng::stream(1, 2).uniform(), SimRng::stream(1, 3).uniform());
    }
}
