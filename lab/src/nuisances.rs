//! Nuisances a scan may be given: the ways real Navtech scans differ from the simulator's that
//! leave the world, and so the labels, as they are. `radar-ism-lab robustness` scores models
//! under them ([`robustness_cases`], [`robustness`]); training with them (`train --augment`,
//! each example given [`Nuisances::draw`]) was tried and removed (below).
//!
//! Why: a model trained on the simulator alone is fragile to small departures from the
//! simulator's look that real scans show. `radar-ism-lab robustness` (48 validation frames) on the
//! model shipped before this module (the fifth stage, on the simulator of its day): a range tail 30 dB below each return, decaying over 8 bins
//! (the simulator's own tails are within the real scans' spread, `radar-ism-lab realism`, so this
//! is a stress, not a correction), cut its occupied IoU from 0.402 to 0.315 and its labelled
//! occupied cells held at p > 0.65 from 0.268 to 0.155, raising gamma there from 0.55 to 0.65;
//! a texture of weak returns (real clutter) held 0.203, all three nuisances together 0.169.
//! Each is drawn per example here, so that the network may learn to read a wall as a wall
//! whatever sits around it, not the simulator's clean floor.
//!
//! Measured (MODEL.md, "Tried, not shipped"): a 78-minute fine-tune with these draws made the
//! model more unsure everywhere instead (validation occupied IoU 0.363 against 0.387, first
//! returns of real scans held 0.072 against 0.105), so `--augment` was off by default, the
//! shipped model was not trained with it, and it left `train` when the lab commands left the
//! user's CLI (CHANGELOG, "Removed"); the draw stays here with its test, for a retrial.
//!
//! Every nuisance acts on the scan on the model's polar grid (values `byte / 255`), in power
//! at the CTS350-X's 2 counts per dB ([`COUNTS_PER_DB`]; other sensors' compressions differ by
//! a factor the random levels cover). Draws are a pure function of a seed (the frame's place in
//! the training stream), so a resumed run sees the same examples.

use radar_ism::geometry::PolarScan;
use radar_ism::realism::COUNTS_PER_DB;
use radar_ism::sim::rng::SimRng;

/// The nuisances of one example (each `None` when not drawn).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nuisances {
    /// A tail behind every return along range: (level relative to the return, in power; decay
    /// length in range bins). Range side lobes of a real chirp and scattering inside a facade.
    pub range_tail: Option<(f64, f64)>,
    /// A texture of weak returns over the whole scan: each cell at least `level x u^3` (values in
    /// `[0, 1]`, `u` uniform per cell). Real streets' clutter (kerbs, railings, the road).
    pub clutter: Option<f64>,
    /// A Gaussian blur across azimuth in power (standard deviation in azimuth rows): a beam
    /// wider than the simulated one, or a scan's azimuths overlapping in time.
    pub azimuth_blur: Option<f64>,
}

impl Nuisances {
    /// No nuisance: the scan as simulated.
    pub const NONE: Self = Self { range_tail: None, clutter: None, azimuth_blur: None };

    /// The nuisances of the example with this seed: each drawn with probability one half, at a
    /// level drawn within what real scans show and somewhat beyond.
    #[cfg_attr(
        not(test),
        expect(dead_code, reason = "the removed `train --augment`'s draw, kept for a retrial")
    )]
    pub fn draw(seed: u64) -> Self {
        let mut rng = SimRng::stream(seed, 0x6e75_6973);
        let range_tail = rng.chance(0.5).then(|| {
            let level_db = rng.range(-40.0, -22.0);
            (libm::pow(10.0, level_db / 10.0), rng.range(2.0, 10.0))
        });
        let clutter = rng.chance(0.5).then(|| rng.range(0.1, 0.35));
        let azimuth_blur = rng.chance(0.5).then(|| rng.range(0.4, 1.5));
        Self { range_tail, clutter, azimuth_blur }
    }

    /// The scan with these nuisances (blur, then tail, then clutter); `seed` draws the clutter's
    /// texture.
    pub fn apply(&self, scan: &PolarScan, seed: u64) -> PolarScan {
        if *self == Self::NONE {
            return scan.clone();
        }
        let grid = *scan.grid();
        let (rows, bins) = (grid.azimuths, grid.range_bins);
        let mut power: Vec<f64> = scan.values().iter().map(|&v| to_power(v)).collect();
        if let Some(sigma) = self.azimuth_blur {
            power = blur_azimuth(&power, rows, bins, sigma);
        }
        if let Some((level, decay_bins)) = self.range_tail {
            let keep = libm::exp(-1.0 / decay_bins);
            for row in power.chunks_exact_mut(bins) {
                let mut tail = 0.0;
                for p in row.iter_mut() {
                    let own = *p;
                    *p = own.max(tail);
                    tail = tail * keep + own * level;
                }
            }
        }
        let mut values: Vec<f32> = power.iter().map(|&p| from_power(p)).collect();
        if let Some(level) = self.clutter {
            let mut rng = SimRng::stream(seed, 0x636c_7574);
            for v in &mut values {
                let u = rng.uniform();
                *v = v.max((level * u * u * u) as f32);
            }
        }
        PolarScan::new(grid, values).expect("the same grid")
    }
}

fn to_power(v: f32) -> f64 {
    libm::pow(10.0, v as f64 * 255.0 / COUNTS_PER_DB / 10.0)
}

fn from_power(p: f64) -> f32 {
    ((10.0 * libm::log10(p) * COUNTS_PER_DB / 255.0).clamp(0.0, 1.0)) as f32
}

fn blur_azimuth(power: &[f64], rows: usize, bins: usize, sigma: f64) -> Vec<f64> {
    let reach = (3.0 * sigma).ceil() as i64;
    let weights: Vec<f64> =
        (-reach..=reach).map(|k| libm::exp(-((k * k) as f64) / (2.0 * sigma * sigma))).collect();
    let total: f64 = weights.iter().sum();
    let mut out = vec![0.0; power.len()];
    for i in 0..rows {
        let dst = &mut out[i * bins..(i + 1) * bins];
        for (w, k) in weights.iter().zip(-reach..=reach) {
            let src = (i as i64 + k).rem_euclid(rows as i64) as usize;
            for (d, s) in dst.iter_mut().zip(&power[src * bins..(src + 1) * bins]) {
                *d += w / total * s;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_ism::geometry::PolarGrid;

    /// A dark scan with one bright cell at row 10, bin 20.
    fn point() -> PolarScan {
        let grid = PolarGrid::new(40, 60, 0.3).unwrap();
        let mut v = vec![10.0 / 255.0; 40 * 60];
        v[10 * 60 + 20] = 100.0 / 255.0;
        PolarScan::new(grid, v).unwrap()
    }

    #[test]
    fn no_nuisance_leaves_the_scan_as_it_is() {
        let s = point();
        assert_eq!(Nuisances::NONE.apply(&s, 1).values(), s.values());
    }

    #[test]
    fn a_range_tail_brightens_only_what_lies_behind_a_return() {
        let s = point();
        let tailed = Nuisances { range_tail: Some((0.01, 4.0)), ..Nuisances::NONE }.apply(&s, 1);
        let (v, t) = (s.values(), tailed.values());
        assert!(t[10 * 60 + 21] > v[10 * 60 + 21] + 0.05, "just behind the return");
        assert!(t[10 * 60 + 21] < v[10 * 60 + 20], "the tail is below the return itself");
        assert!(t[10 * 60 + 22] < t[10 * 60 + 21], "the tail decays");
        assert!((t[10 * 60 + 19] - v[10 * 60 + 19]).abs() < 1e-6, "nothing in front");
        assert!((t[11 * 60 + 21] - v[11 * 60 + 21]).abs() < 1e-6, "nor on other azimuths");
    }

    #[test]
    fn an_azimuth_blur_spreads_a_return_across_azimuth_not_range() {
        let s = point();
        let blurred = Nuisances { azimuth_blur: Some(1.0), ..Nuisances::NONE }.apply(&s, 1);
        let b = blurred.values();
        assert!(b[11 * 60 + 20] > s.values()[11 * 60 + 20] + 0.05);
        assert!(b[10 * 60 + 20] < s.values()[10 * 60 + 20]);
        assert!((b[10 * 60 + 21] - s.values()[10 * 60 + 21]).abs() < 1e-5);
        // Across the azimuth seam too (the scan is circular).
        let mut v = vec![10.0 / 255.0; 40 * 60];
        v[20] = 100.0 / 255.0;
        let seam = PolarScan::new(*s.grid(), v).unwrap();
        let b = Nuisances { azimuth_blur: Some(1.0), ..Nuisances::NONE }.apply(&seam, 1);
        assert!(b.values()[39 * 60 + 20] > 20.0 / 255.0);
    }

    #[test]
    fn clutter_only_raises_values_and_draws_are_repeatable() {
        let s = point();
        let n = Nuisances { clutter: Some(0.3), ..Nuisances::NONE };
        let (a, b) = (n.apply(&s, 7), n.apply(&s, 7));
        assert_eq!(a.values(), b.values());
        assert!(a.values().iter().zip(s.values()).all(|(x, y)| x >= y));
        assert!(a.values().iter().zip(s.values()).filter(|(x, y)| x > y).count() > 100);
        assert_eq!(Nuisances::draw(3), Nuisances::draw(3));
        let drawn: Vec<_> = (0..64).map(Nuisances::draw).collect();
        assert!(drawn.contains(&Nuisances::NONE) && drawn.iter().any(|d| d.clutter.is_some()));
    }
}

/// The nuisance cases `radar-ism-lab robustness` scores a model under, each at one fixed level
/// (name, nuisances): none, then each nuisance alone, then all three.
pub fn robustness_cases() -> Vec<(&'static str, Nuisances)> {
    let tail = |db: f64| Some((libm::pow(10.0, db / 10.0), 8.0));
    vec![
        ("none", Nuisances::NONE),
        ("range tail -30 dB", Nuisances { range_tail: tail(-30.0), ..Nuisances::NONE }),
        ("range tail -22 dB", Nuisances { range_tail: tail(-22.0), ..Nuisances::NONE }),
        ("clutter 0.25", Nuisances { clutter: Some(0.25), ..Nuisances::NONE }),
        ("azimuth blur 1.0", Nuisances { azimuth_blur: Some(1.0), ..Nuisances::NONE }),
        (
            "all three",
            Nuisances { range_tail: tail(-30.0), clutter: Some(0.25), azimuth_blur: Some(1.0) },
        ),
    ]
}

/// How a model fares on frames given one nuisance: the paper's IoUs on observed cells (p > 0.5
/// occupied), the fraction of labelled occupied cells it calls occupied at the map threshold
/// p > 0.65, and its mean gamma there.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Robustness {
    /// The case's name.
    pub case: String,
    /// Occupied IoU against the lidar labels.
    pub occupied_iou: f64,
    /// Free IoU against the lidar labels.
    pub free_iou: f64,
    /// Labelled occupied cells with p > 0.65.
    pub occupied_held: f64,
    /// Mean gamma on labelled occupied cells.
    pub occupied_gamma: f64,
}

/// Scores `model` on `frames` under each case of [`robustness_cases`] (the same clutter texture
/// per frame for every model).
pub fn robustness(
    model: &radar_ism::zoo::DeepModel,
    frames: &[radar_ism::sim::Frame],
) -> radar_ism::Result<Vec<Robustness>> {
    use radar_ism::labels::observability::OBSERVED;
    let cfg = model.model.config();
    let masks = radar_ism::eval::Masks::new(&cfg.cartesian, cfg.polar.max_range_m());
    let mut rows = Vec::new();
    for (name, nuisances) in robustness_cases() {
        let scans: Vec<PolarScan> =
            frames.iter().enumerate().map(|(k, f)| nuisances.apply(&f.scan, k as u64)).collect();
        let maps = radar_ism::zoo::infer_scans(model, &scans.iter().collect::<Vec<_>>())?;
        let mut scores = radar_ism::eval::Scores::default();
        let (mut occupied, mut held, mut gamma) = (0u64, 0u64, 0.0f64);
        for (f, map) in frames.iter().zip(&maps) {
            let predicted: Vec<bool> = map.p().iter().map(|&p| p > 0.5).collect();
            scores.merge(&radar_ism::eval::score_frame(
                &predicted,
                &f.labels,
                &f.observability,
                &f.truth,
                &masks,
            )?);
            for c in 0..predicted.len() {
                if masks.vehicle[c] || !masks.in_range[c] || f.observability[c] != OBSERVED {
                    continue;
                }
                if f.labels[c] == 1 {
                    occupied += 1;
                    held += (map.p()[c] > 0.65) as u64;
                    gamma += map.gamma()[c] as f64;
                }
            }
        }
        let n = occupied.max(1) as f64;
        rows.push(Robustness {
            case: name.to_string(),
            occupied_iou: scores.observed.iou_occupied(),
            free_iou: scores.observed.iou_free(),
            occupied_held: held as f64 / n,
            occupied_gamma: gamma / n,
        });
    }
    Ok(rows)
}
