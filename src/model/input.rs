//! What the network sees of a scan: the power above the **local noise floor**, in units of the
//! scan's noise spread, instead of the raw 8-bit value.
//!
//! Why: radars of one model differ in gain, noise floor and log compression, and radars of
//! different models differ more (an Oxford CTS350-X scan pooled to 0.3 m bins has its floor at
//! ~10 / 255 and its brightest walls near 130 / 255; the simulator's old compression put walls
//! near 220). A network fed raw values learns one sensor's thresholds and answers "unknown" to
//! another (issue 15: the first shipped model gave p ~ 0.5 on every real scan). CFAR does not
//! have this problem because it thresholds a cell against its neighbourhood; this module gives
//! the network the same footing:
//!
//! - `floor[b]`: the median over all azimuths of range bins `b - 2 ..= b + 2` (the range-varying
//!   floor of a real receiver: its range gain and near-range leakage), robust to the walls that
//!   fill a minority of azimuths at any range;
//! - `spread`: 1.4826 x the median absolute deviation from the floor over the whole scan (the
//!   noise's standard deviation for a Gaussian; at least [`MIN_SPREAD`]);
//! - `x = clamp((v - floor[b]) / spread, -CLIP_LOW, CLIP_HIGH) / SCALE`.
//!
//! The map is invariant to any affine change of the 8-bit values (gain and floor offset in dB,
//! the compression's dB per count) and to the azimuth rotation used in training, so the model
//! takes Oxford, Boreas, RADIATE and simulated scans alike. It is the same function in training,
//! native inference, Node and the browser (called by [`super::scans_to_tensor`]).

use crate::geometry::PolarScan;

/// Smallest noise spread (in `[0, 1]` units: half a count of 8 bits), so a blank or constant
/// scan does not divide by zero.
pub const MIN_SPREAD: f32 = 0.5 / 255.0;
/// Half-width (range bins) of the window over which the floor's median is taken.
pub const FLOOR_HALF_WINDOW: usize = 2;
/// Lowest normalised value kept (noise below the floor carries no information past this).
pub const CLIP_LOW: f32 = 4.0;
/// Highest normalised value kept (brighter returns are saturated anyway).
pub const CLIP_HIGH: f32 = 40.0;
/// Divisor bringing typical returns (a few to ~20 noise spreads) to order one.
pub const SCALE: f32 = 8.0;

/// The floor per range bin and the noise spread of one scan (`azimuths x range_bins`,
/// row-major, values in `[0, 1]`).
pub fn noise_floor(scan: &[f32], azimuths: usize, range_bins: usize) -> (Vec<f32>, f32) {
    debug_assert_eq!(scan.len(), azimuths * range_bins);
    let mut floor = vec![0f32; range_bins];
    let mut window = Vec::with_capacity(azimuths * (2 * FLOOR_HALF_WINDOW + 1));
    for (b, f) in floor.iter_mut().enumerate() {
        window.clear();
        let (lo, hi) =
            (b.saturating_sub(FLOOR_HALF_WINDOW), (b + FLOOR_HALF_WINDOW).min(range_bins - 1));
        for row in scan.chunks_exact(range_bins) {
            window.extend_from_slice(&row[lo..=hi]);
        }
        *f = median(&mut window);
    }
    let mut deviations: Vec<f32> = scan
        .chunks_exact(range_bins)
        .flat_map(|row| row.iter().zip(&floor).map(|(v, f)| (v - f).abs()))
        .collect();
    let spread = (1.4826 * median(&mut deviations)).max(MIN_SPREAD);
    (floor, spread)
}

/// The network's input for one scan (see the module doc), on the scan's grid.
pub fn normalise(scan: &PolarScan) -> Vec<f32> {
    let g = scan.grid();
    normalise_values(scan.values(), g.azimuths, g.range_bins)
}

fn normalise_values(scan: &[f32], azimuths: usize, range_bins: usize) -> Vec<f32> {
    let (floor, spread) = noise_floor(scan, azimuths, range_bins);
    let mut out = Vec::with_capacity(scan.len());
    for row in scan.chunks_exact(range_bins) {
        out.extend(
            row.iter()
                .zip(&floor)
                .map(|(v, f)| ((v - f) / spread).clamp(-CLIP_LOW, CLIP_HIGH) / SCALE),
        );
    }
    out
}

fn median(values: &mut [f32]) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f32::total_cmp);
    *m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(azimuths: usize, bins: usize, seed: u32) -> Vec<f32> {
        // A noisy floor that falls with range, and a bright wall at bin 20 on a quarter of the rows.
        let mut s = seed;
        let mut noise = move || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 8) as f32 / (1u32 << 24) as f32
        };
        (0..azimuths * bins)
            .map(|c| {
                let (i, b) = (c / bins, c % bins);
                let floor = 0.1 - 0.05 * b as f32 / bins as f32;
                floor + 0.04 * noise() + if b == 20 && i < azimuths / 4 { 0.5 } else { 0.0 }
            })
            .collect()
    }

    #[test]
    fn an_affine_change_of_the_values_leaves_the_input_unchanged() {
        let (a, b) = (64, 40);
        let s = scan(a, b, 7);
        let x = normalise_values(&s, a, b);
        // Another gain (offset) and another compression (counts per dB).
        let t: Vec<f32> = s.iter().map(|v| 0.03 + 0.6 * v).collect();
        let y = normalise_values(&t, a, b);
        for (u, v) in x.iter().zip(&y) {
            assert!((u - v).abs() < 1e-4, "{u} vs {v}");
        }
    }

    #[test]
    fn the_floor_follows_range_and_a_wall_stands_out() {
        let (a, b) = (64, 40);
        let s = scan(a, b, 3);
        let (floor, spread) = noise_floor(&s, a, b);
        assert!(floor[2] > floor[37] + 0.03, "floor near {} far {}", floor[2], floor[37]);
        assert!(spread > 0.005 && spread < 0.03, "spread {spread}");
        let x = normalise_values(&s, a, b);
        assert!(x[20] > 2.0, "wall {}", x[20]);
        let quiet = x[(a - 1) * b + 20];
        assert!(quiet.abs() < 0.5, "floor cell {quiet}");
    }

    #[test]
    fn a_constant_scan_is_all_zero_not_nan() {
        let x = normalise_values(&vec![0.3; 24 * 10], 24, 10);
        assert!(x.iter().all(|v| *v == 0.0));
        let x = normalise_values(&vec![0.0; 24 * 10], 24, 10);
        assert!(x.iter().all(|v| v.is_finite()));
    }
}
