//! The town's configuration ([`TownConfig`]) and layout styles ([`TownStyle`]), and the
//! [`Warp`] that bends a style's block layout into the world.

use super::{Object, Vec2};
use crate::error::{Error, Result};
use crate::sim::rng::SimRng;

/// How a town is laid out, drawn per drive. Every style starts from blocks between streets
/// and is then bent by a smooth [`Warp`], so streets curve, junctions meet at oblique angles
/// and buildings stand at the road's local angle, not the sensor's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TownStyle {
    /// Straight streets at right angles (the first simulator's only town).
    Grid,
    /// Straight streets meeting at oblique angles (48 to 73 degrees).
    Oblique,
    /// Gently curving streets (radius down to ~100 m), junctions off square.
    Curved,
    /// Narrow street canyons lined with continuous tall frontages, like central Oxford.
    Canyon,
    /// Wide blocks of low houses behind fences, walls, hedges and trees, curved roads.
    Suburban,
    /// Strongly curved and sheared streets of mixed density: a layout no other style reaches,
    /// kept for the out-of-distribution split ([`crate::sim::Split::Ood`]).
    Organic,
}

impl TownStyle {
    /// The styles drawn for the training, validation and test splits.
    pub const IN_DISTRIBUTION: [TownStyle; 5] = [
        TownStyle::Grid,
        TownStyle::Oblique,
        TownStyle::Curved,
        TownStyle::Canyon,
        TownStyle::Suburban,
    ];

    /// The town generator's parameters for this style, from `base`.
    pub fn adapt(self, base: &TownConfig) -> TownConfig {
        let mut c = base.clone();
        match self {
            TownStyle::Grid | TownStyle::Oblique | TownStyle::Curved => {}
            TownStyle::Canyon => {
                c.block_pitch_m = [40.0, 70.0];
                c.road_width_m = [6.0, 9.0];
                c.pavement_m = 2.0;
                c.building_height_m = [10.0, 25.0];
                c.traffic_per_100m *= 1.5;
                c.pedestrians_per_100m *= 2.0;
            }
            TownStyle::Suburban => {
                c.block_pitch_m = [80.0, 140.0];
                c.road_width_m = [7.0, 11.0];
                c.pavement_m = 2.5;
                c.building_height_m = [5.0, 9.0];
                c.traffic_per_100m *= 0.5;
                c.pedestrians_per_100m *= 0.3;
            }
            TownStyle::Organic => {
                c.block_pitch_m = [45.0, 110.0];
                c.road_width_m = [7.0, 13.0];
                c.building_height_m = [6.0, 22.0];
            }
        }
        c
    }

    /// Lot parameters: (frontage range, setback range, fraction of lots with a building).
    pub(super) fn lots(self) -> ([f64; 2], [f64; 2], f64) {
        match self {
            TownStyle::Canyon => ([12.0, 30.0], [0.0, 0.6], 0.95),
            TownStyle::Suburban => ([10.0, 18.0], [3.0, 9.0], 0.55),
            _ => ([10.0, 30.0], [0.5, 5.0], 0.7),
        }
    }

    /// A random bend of this style.
    pub(super) fn warp(self, rng: &mut SimRng) -> Warp {
        let sign = if rng.chance(0.5) { 1.0 } else { -1.0 };
        let (shear, amplitude, wavelength) = match self {
            TownStyle::Grid => (0.0, [0.0, 0.0], [200.0, 200.0]),
            TownStyle::Oblique => (sign * rng.range(0.3, 0.9), [0.0, 0.0], [200.0, 200.0]),
            TownStyle::Curved => (
                sign * rng.range(0.0, 0.3),
                [rng.range(5.0, 14.0), rng.range(5.0, 14.0)],
                [rng.range(200.0, 350.0), rng.range(200.0, 350.0)],
            ),
            TownStyle::Canyon => (
                sign * rng.range(0.0, 0.4),
                [rng.range(2.0, 8.0), rng.range(2.0, 8.0)],
                [rng.range(150.0, 300.0), rng.range(150.0, 300.0)],
            ),
            TownStyle::Suburban => (
                sign * rng.range(0.0, 0.5),
                [rng.range(6.0, 15.0), rng.range(6.0, 15.0)],
                [rng.range(220.0, 400.0), rng.range(220.0, 400.0)],
            ),
            TownStyle::Organic => (
                sign * rng.range(0.5, 1.0),
                [rng.range(15.0, 24.0), rng.range(15.0, 24.0)],
                [rng.range(130.0, 190.0), rng.range(130.0, 190.0)],
            ),
        };
        Warp {
            shear,
            amplitude,
            wavelength,
            phase: [rng.range(0.0, std::f64::consts::TAU), rng.range(0.0, std::f64::consts::TAU)],
        }
    }
}

/// A smooth bend of the plane applied to a town laid out on blocks: first a sinusoidal
/// displacement of each axis by the other (curving streets), then a shear (oblique junctions).
/// Objects are bent at their vertices, after long ones are cut into short pieces
/// ([`Warp::MAX_PIECE_M`]), so they stay convex and follow the curve of their street.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Warp {
    /// `x += shear * y` after the bend.
    pub shear: f64,
    /// Amplitude (m) of the displacement of x by y, and of y by x.
    pub amplitude: [f64; 2],
    /// Wavelength (m) of each displacement.
    pub wavelength: [f64; 2],
    /// Phase of each displacement.
    pub phase: [f64; 2],
}

impl Warp {
    /// Longest side (m) an object keeps through the bend before it is cut.
    pub const MAX_PIECE_M: f64 = 6.0;

    /// The identity.
    pub fn none() -> Self {
        Self { shear: 0.0, amplitude: [0.0, 0.0], wavelength: [1.0, 1.0], phase: [0.0, 0.0] }
    }

    /// Whether this warp moves nothing.
    pub fn is_identity(&self) -> bool {
        self.shear == 0.0 && self.amplitude == [0.0, 0.0]
    }

    /// Where the point `p` of the block layout lands.
    pub fn apply(&self, p: Vec2) -> Vec2 {
        let tau = std::f64::consts::TAU;
        let x =
            p[0] + self.amplitude[0] * libm::sin(tau * p[1] / self.wavelength[0] + self.phase[0]);
        let y =
            p[1] + self.amplitude[1] * libm::sin(tau * p[0] / self.wavelength[1] + self.phase[1]);
        [x + self.shear * y, y]
    }

    /// `o` bent, as one or more objects (rectangles longer than [`Warp::MAX_PIECE_M`] are
    /// cut along their length first).
    pub fn object(&self, o: &Object, out: &mut Vec<Object>) {
        if self.is_identity() {
            out.push(o.clone());
            return;
        }
        let f = &o.footprint;
        if f.len() == 4 {
            let len = |a: Vec2, b: Vec2| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            // Rotate the corners so that edge 0-1 (and 3-2) is the long side.
            let (c0, c1, c2, c3) = if len(f[0], f[1]) >= len(f[1], f[2]) {
                (f[0], f[1], f[2], f[3])
            } else {
                (f[1], f[2], f[3], f[0])
            };
            let pieces = ((len(c0, c1) / Self::MAX_PIECE_M).ceil() as usize).max(1);
            let lerp =
                |a: Vec2, b: Vec2, t: f64| [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
            for k in 0..pieces {
                let (t0, t1) = (k as f64 / pieces as f64, (k + 1) as f64 / pieces as f64);
                // c0 -> c1 runs along one long side, c3 -> c2 along the other (counter-clockwise order kept).
                let quad = [lerp(c0, c1, t0), lerp(c0, c1, t1), lerp(c3, c2, t1), lerp(c3, c2, t0)];
                out.push(Object {
                    footprint: quad.iter().map(|&p| self.apply(p)).collect(),
                    ..o.clone()
                });
            }
        } else {
            out.push(Object { footprint: f.iter().map(|&p| self.apply(p)).collect(), ..o.clone() });
        }
    }
}

/// Parameters of the town generator.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TownConfig {
    /// Number of blocks along each axis.
    pub blocks: usize,
    /// Range of block pitch (street centre to street centre), metres.
    pub block_pitch_m: [f64; 2],
    /// Range of road width (kerb to kerb), metres.
    pub road_width_m: [f64; 2],
    /// Pavement width between kerb and block edge, metres.
    pub pavement_m: f64,
    /// Range of building heights, metres.
    pub building_height_m: [f64; 2],
    /// Moving vehicles per 100 m of road.
    pub traffic_per_100m: f64,
    /// Pedestrians per 100 m of pavement.
    pub pedestrians_per_100m: f64,
    /// Probability that a kerbside slot holds a parked car.
    pub parked_fraction: f64,
    /// Range of the gap between pieces of street furniture along a kerb (poles, trees,
    /// bollards), metres.
    pub furniture_gap_m: [f64; 2],
    /// Range of the gap between small street details along a pavement (sign posts, litter
    /// bins, cycle racks, guard railings, street cabinets), metres: the small strong
    /// scatterers that fill a real street's radar scan (`radar-ism-lab realism`: bright peaks per
    /// azimuth). Drawn from their own stream, so the rest of a town does not depend on them.
    pub detail_gap_m: [f64; 2],
    /// Layout styles, one drawn per town (uniformly).
    pub styles: Vec<TownStyle>,
    /// Most street segments built over per town (drawn uniformly from 0 to this): each turns
    /// its two junctions into T junctions (Y junctions where the town's warp shears them).
    pub max_closures: usize,
    /// Most roundabouts per town (drawn uniformly from 0 to this), at four-way junctions.
    pub max_roundabouts: usize,
    /// Range of a roundabout's central island radius, metres (mini-roundabouts to small
    /// roundabouts; the corners of the junction are cleared to make room for the larger ones).
    pub island_m: [f64; 2],
}

impl Default for TownConfig {
    fn default() -> Self {
        Self {
            blocks: 6,
            block_pitch_m: [55.0, 100.0],
            road_width_m: [9.0, 15.0],
            pavement_m: 3.0,
            building_height_m: [6.0, 30.0],
            traffic_per_100m: 1.0,
            pedestrians_per_100m: 1.5,
            parked_fraction: 0.45,
            furniture_gap_m: [12.0, 30.0],
            detail_gap_m: [6.0, 18.0],
            styles: TownStyle::IN_DISTRIBUTION.to_vec(),
            max_closures: 4,
            max_roundabouts: 3,
            island_m: [1.5, 8.0],
        }
    }
}

impl TownConfig {
    /// Validates every field, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
        if !(2..=20).contains(&self.blocks) {
            return Err(Error::param("town.blocks", "an integer in [2, 20]", self.blocks));
        }
        let range = |name: &str, r: [f64; 2], lo: f64, hi: f64| {
            if r.iter().all(|v| v.is_finite()) && r[0] >= lo && r[1] >= r[0] && r[1] <= hi {
                Ok(())
            } else {
                Err(Error::param(name, format!("[min, max] within [{lo}, {hi}]"), format!("{r:?}")))
            }
        };
        range("town.block_pitch_m", self.block_pitch_m, 30.0, 400.0)?;
        range("town.road_width_m", self.road_width_m, 5.0, 30.0)?;
        range("town.building_height_m", self.building_height_m, 2.0, 200.0)?;
        range("town.island_m", self.island_m, 0.5, 12.0)?;
        range("town.furniture_gap_m", self.furniture_gap_m, 1.0, 200.0)?;
        range("town.detail_gap_m", self.detail_gap_m, 1.0, 1000.0)?;
        if self.max_closures > 64 {
            return Err(Error::param(
                "town.max_closures",
                "an integer in [0, 64]",
                self.max_closures,
            ));
        }
        if self.max_roundabouts > 64 {
            return Err(Error::param(
                "town.max_roundabouts",
                "an integer in [0, 64]",
                self.max_roundabouts,
            ));
        }
        let scalar = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(Error::param(name, format!("a value in [{lo}, {hi}]"), v))
            }
        };
        scalar("town.pavement_m", self.pavement_m, 0.5, 10.0)?;
        scalar("town.traffic_per_100m", self.traffic_per_100m, 0.0, 10.0)?;
        scalar("town.pedestrians_per_100m", self.pedestrians_per_100m, 0.0, 20.0)?;
        scalar("town.parked_fraction", self.parked_fraction, 0.0, 1.0)?;
        if self.styles.is_empty() {
            return Err(Error::param("town.styles", "at least one style", "none"));
        }
        if self.max_roundabouts > 0 && self.block_pitch_m[0] < 2.0 * (self.island_m[1] + 7.0) + 2.0
        {
            return Err(Error::param(
                "town.island_m",
                "islands small enough for two roundabouts on one block side (block_pitch_m[0] >= 2 x (island + 7 m) + 2 m)",
                format!("{:?}", self.island_m),
            ));
        }
        if self.block_pitch_m[0] < self.road_width_m[1] + 2.0 * self.pavement_m + 10.0 {
            return Err(Error::param(
                "town.block_pitch_m",
                "a minimum pitch leaving >= 10 m of block beside the widest road",
                format!("{:?}", self.block_pitch_m),
            ));
        }
        Ok(())
    }
}
