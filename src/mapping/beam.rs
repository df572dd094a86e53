//! The classical inverse sensor model of detections along a beam ([`BeamModel`]): free up to
//! the first detection, occupied there, unknown beyond; the lidar's map ([`lidar_map`]); and
//! what a perfect range sensor would detect of the true occupancy ([`truth_detections`]).

use crate::error::{Error, Result};
use crate::geometry::{CartesianMap, PolarGrid, PolarToCartesian};
use crate::model::IsmMap;

/// The textbook inverse sensor model of detections along a beam (Thrun et al., table 9.2,
/// for a range sensor): per azimuth, cells short of the first detection free, detection cells
/// occupied, the rest unknown.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamModel {
    /// Occupancy given to a detection cell.
    pub p_occ: f32,
    /// Occupancy given to a cell the beam crossed before its first detection.
    pub p_free: f32,
    /// Whether detections past the first count as occupied too (a radar sees past first
    /// returns; cells between them stay unknown either way).
    pub later_detections: bool,
}

impl BeamModel {
    /// Validates the probabilities.
    pub fn validate(&self) -> Result<()> {
        if !(self.p_occ > 0.5 && self.p_occ < 1.0) {
            return Err(Error::param("p_occ", "a probability in (0.5, 1)", self.p_occ));
        }
        if !(self.p_free > 0.0 && self.p_free < 0.5) {
            return Err(Error::param("p_free", "a probability in (0, 0.5)", self.p_free));
        }
        Ok(())
    }

    /// The polar occupancy of polar detections (`azimuths x range_bins`).
    pub fn polar(&self, detections: &[bool], grid: &PolarGrid) -> Result<Vec<f32>> {
        self.validate()?;
        crate::error::ensure_len(
            "detections",
            detections.len(),
            grid.len(),
            &format!("{} azimuths x {} range bins", grid.azimuths, grid.range_bins),
        )?;
        let mut p = vec![0.5f32; detections.len()];
        for (beam, out) in
            detections.chunks_exact(grid.range_bins).zip(p.chunks_exact_mut(grid.range_bins))
        {
            let first = beam.iter().position(|&d| d).unwrap_or(beam.len());
            out[..first].fill(self.p_free);
            for (o, &d) in out.iter_mut().zip(beam).skip(first) {
                if d {
                    *o = self.p_occ;
                    if !self.later_detections {
                        break;
                    }
                }
            }
        }
        Ok(p)
    }

    /// [`BeamModel::polar`] on the sampler's Cartesian grid, as an ISM map (unknown outside
    /// the range).
    pub fn map(&self, detections: &[bool], sampler: &PolarToCartesian) -> Result<IsmMap> {
        let polar = self.polar(detections, &sampler.polar)?;
        IsmMap::from_probability(sampler.cartesian, sampler.sample(&polar, 0.5)?)
    }
}

/// The lidar's labels as an ISM map (the upper reference): observed occupied `p_occ`, observed
/// free `p_free`, the rest (unobserved, partially observed) unknown.
pub fn lidar_map(
    labels: &CartesianMap<u8>,
    observability: &CartesianMap<u8>,
    model: &BeamModel,
) -> Result<IsmMap> {
    use crate::sim::lidar::observability::OBSERVED;
    model.validate()?;
    labels.ensure_grid("observability", observability)?;
    let grid = *labels.grid();
    let p = labels
        .iter()
        .zip(observability.iter())
        .map(|(&y, &o)| match (o == OBSERVED, y == 1) {
            (true, true) => model.p_occ,
            (true, false) => model.p_free,
            _ => 0.5,
        })
        .collect();
    IsmMap::from_probability(grid, p)
}

/// The bins of `polar` that a perfect range sensor would report of `truth` (a Cartesian map on
/// the sensor's frame, 1 occupied): those covering a truly occupied cell. Through
/// [`BeamModel::map`] this is the ceiling of the beam-model maps: free space seen along every
/// line of sight up to the first object, which no ISM whose free evidence stops at its first
/// hit can exceed. Each bin is probed at three ranges (its centre and a third of a bin either
/// side) so that a diagonal wall one cell thick is not stepped over.
pub fn truth_detections(truth: &CartesianMap<u8>, polar: &PolarGrid) -> Vec<bool> {
    let grid = truth.grid();
    let third = polar.bin_size_m / 3.0;
    let occupied = |r: f64, a: f64| {
        let (x, y) = crate::geometry::from_polar(r, a);
        grid.cell_of(x, y).is_some_and(|(row, col)| truth.values()[row * grid.width + col] > 0)
    };
    let mut d = vec![false; polar.len()];
    for (i, beam) in d.chunks_exact_mut(polar.range_bins).enumerate() {
        let a = polar.azimuth_rad(i);
        for (j, bin) in beam.iter_mut().enumerate() {
            let r = polar.range_m(j);
            *bin = [r - third, r, r + third].into_iter().any(|r| r >= 0.0 && occupied(r, a));
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_perfect_sensor_detects_the_nearest_face_of_the_truth_and_nothing_behind_the_sensor() {
        use crate::geometry::CartesianGrid;
        let grid = CartesianGrid::paper();
        let mut truth = CartesianMap::filled(grid, 0u8);
        // A wall across the grid 10 m ahead (x forward): the cells whose centre is 9.9 to 10.2 m.
        let (row, _) = grid.cell_of(10.0, 0.0).unwrap();
        truth.values_mut()[row * grid.width..(row + 1) * grid.width].fill(1);
        let polar = PolarGrid::paper();
        let d = truth_detections(&truth, &polar);
        let ahead = (0..polar.azimuths)
            .min_by(|&a, &b| {
                let off = |i: usize| {
                    polar.azimuth_rad(i).sin().abs()
                        + (polar.azimuth_rad(i).cos() < 0.0) as u8 as f64
                };
                off(a).total_cmp(&off(b))
            })
            .unwrap();
        let beam = &d[ahead * polar.range_bins..(ahead + 1) * polar.range_bins];
        let first = beam.iter().position(|&b| b).expect("the wall ahead is detected");
        let first_m = polar.range_m(first);
        assert!((9.6..=10.3).contains(&first_m), "first detection at {first_m} m");
        let behind = (ahead + polar.azimuths / 2) % polar.azimuths;
        assert!(!d[behind * polar.range_bins..(behind + 1) * polar.range_bins].contains(&true));
        // Through the beam model: free in front of the wall, unknown past it.
        let m = BeamModel { p_occ: 0.9, p_free: 0.2, later_detections: false };
        let p = m.polar(&d, &polar).unwrap();
        let beam_p = &p[ahead * polar.range_bins..(ahead + 1) * polar.range_bins];
        assert!(beam_p[..first].iter().all(|&v| v == 0.2));
        assert_eq!(beam_p[first], 0.9);
        assert!(beam_p[first + 5..].iter().all(|&v| v == 0.5));
    }

    #[test]
    fn the_beam_model_frees_up_to_the_first_detection_and_leaves_the_rest_unknown() {
        let grid = PolarGrid::new(4, 10, 1.0).unwrap();
        let mut d = vec![false; 40];
        d[3] = true;
        d[7] = true;
        let m = BeamModel { p_occ: 0.8, p_free: 0.3, later_detections: false };
        let p = m.polar(&d, &grid).unwrap();
        assert_eq!(&p[..10], &[0.3, 0.3, 0.3, 0.8, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]);
        assert!(p[10..20].iter().all(|&v| v == 0.3), "a beam with no detection is free");
        let later = BeamModel { later_detections: true, ..m }.polar(&d, &grid).unwrap();
        assert_eq!(later[7], 0.8);
        assert!(BeamModel { p_occ: 0.4, ..m }.validate().is_err());
        assert!(m.polar(&d[..39], &grid).is_err());
    }
}
