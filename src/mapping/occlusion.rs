//! Line of sight within one frame's ISM map: what lies beyond the first hit along a bearing
//! from the sensor was not seen, so the frame says nothing of its free space
//! ([`super::MapperConfig::occlusion_p`]).

use crate::geometry::CartesianGrid;
use std::f64::consts::{FRAC_1_SQRT_2, TAU};

/// Bearings of the first-hit table: 0.5 degree each, narrower than a scanning radar's beam
/// (Navtech's 1.8 degrees), so that a hit shadows no wider a wedge than its own cell spans.
const BEARINGS: usize = 720;

/// Hits nearer the sensor than this many ISM cells cast no shadow: every bearing meets at the
/// sensor, where a single cell would blind the whole frame.
const MIN_RANGE_CELLS: f64 = 2.0;

/// Every negative increment (free evidence) of an ISM cell lying more than one cell beyond the
/// nearest hit (an increment above `hit`) on its bearing becomes 0; occupied evidence and NaN
/// (cells the gamma cut drops) stay. The ISM grid is centred on the sensor (row 0 ahead, column
/// 0 to the left, as [`crate::geometry::PolarToCartesian`] lays it out). A hit covers every
/// bearing its cell spans (its centre plus or minus half a diagonal), so a wall's cells leave
/// no gaps between them.
pub(super) fn withhold_free_beyond_hits(increment: &mut [f32], grid: &CartesianGrid, hit: f32) {
    let (h, w, cs) = (grid.height as f64, grid.width, grid.cell_size_m);
    // Range and bearing (clockwise from ahead) of cell k's centre.
    let polar = |k: usize| {
        let (r, c) = ((k / w) as f64, (k % w) as f64);
        let ahead = (0.5 * h - 0.5 - r) * cs;
        let right = (c - 0.5 * w as f64 + 0.5) * cs;
        (ahead.hypot(right), right.atan2(ahead))
    };
    let per_rad = BEARINGS as f64 / TAU;
    let bin = |theta: f64| (theta * per_rad).floor() as i64;
    let wrap = |b: i64| b.rem_euclid(BEARINGS as i64) as usize;
    let mut first = [f64::INFINITY; BEARINGS];
    for (k, _) in increment.iter().enumerate().filter(|&(_, &v)| v > hit) {
        let (range, theta) = polar(k);
        if range < MIN_RANGE_CELLS * cs {
            continue;
        }
        let half = (cs * FRAC_1_SQRT_2 / range).atan();
        for b in bin(theta - half)..=bin(theta + half) {
            let f = &mut first[wrap(b)];
            *f = f.min(range);
        }
    }
    for (k, v) in increment.iter_mut().enumerate() {
        if *v < 0.0 {
            let (range, theta) = polar(k);
            if range > first[wrap(bin(theta))] + cs {
                *v = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 41 x 41 grid of 1 m cells, every cell free (-1) but a hit (+3) 10 m ahead.
    fn frame_with_hit_ahead() -> (Vec<f32>, CartesianGrid) {
        let g = CartesianGrid { height: 41, width: 41, cell_size_m: 1.0 };
        let mut inc = vec![-1.0; 41 * 41];
        inc[10 * 41 + 20] = 3.0;
        (inc, g)
    }

    #[test]
    fn free_evidence_stops_one_cell_beyond_the_first_hit_on_its_bearing() {
        let (mut inc, g) = frame_with_hit_ahead();
        withhold_free_beyond_hits(&mut inc, &g, 1.0);
        // Sensor at (20, 20); the hit at row 10, column 20: straight ahead, 10 m.
        let at = |r: usize, c: usize| inc[r * 41 + c];
        assert_eq!(at(10, 20), 3.0, "the hit itself stays occupied");
        for r in 11..20 {
            assert_eq!(at(r, 20), -1.0, "in front of the hit, row {r}, stays free");
        }
        assert_eq!(at(9, 20), -1.0, "one cell beyond is still the hit's own face");
        for r in 0..9 {
            assert_eq!(at(r, 20), 0.0, "behind the hit, row {r}, says nothing");
        }
        // Other bearings (behind the sensor, and 45 degrees off) are untouched.
        assert_eq!(at(35, 20), -1.0);
        assert_eq!(at(5, 5), -1.0);
        assert_eq!(at(5, 35), -1.0);
    }

    #[test]
    fn the_shadow_is_no_wider_than_the_hit_and_near_hits_cast_none() {
        let (mut inc, g) = frame_with_hit_ahead();
        // A hit next to the sensor would shadow everything: it is ignored.
        inc[21 * 41 + 20] = 3.0;
        withhold_free_beyond_hits(&mut inc, &g, 1.0);
        // The hit at 10 m spans about +-4 degrees; 2 m off the axis at 20 m (5.7 degrees)
        // is outside its shadow.
        assert_eq!(inc[0], -1.0, "row 0, column 0 is far off the axis");
        assert_eq!(inc[2 * 41 + 18], -1.0);
        assert_eq!(inc[2 * 41 + 20], 0.0);
        assert_eq!(inc[30 * 41 + 20], -1.0, "behind the sensor, beyond the near hit, stays free");
    }

    #[test]
    fn nan_and_occupied_evidence_are_left_as_they_are() {
        let (mut inc, g) = frame_with_hit_ahead();
        inc[5 * 41 + 20] = f32::NAN;
        inc[6 * 41 + 20] = 0.5;
        withhold_free_beyond_hits(&mut inc, &g, 1.0);
        assert!(inc[5 * 41 + 20].is_nan());
        assert_eq!(inc[6 * 41 + 20], 0.5);
    }
}
