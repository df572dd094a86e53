//! The 2.5D world: a procedurally generated town of convex footprints with base and top heights
//! and radar / lidar materials, moving traffic and pedestrians, the ego vehicle's route, and a
//! uniform-grid spatial index for fast 2D ray casting. A town is laid out on blocks and bent
//! by a [`Warp`] of its [`TownStyle`] (straight grid, oblique junctions, curved streets, street
//! canyons, suburbs, or the held-out organic layout), so streets meet at any angle and
//! buildings stand at their road's local angle.
//!
//! Everything is a pure function of the town seed and the time, so any frame of any drive can be
//! generated directly (random access for on-the-fly training).

use super::rng::SimRng;
use crate::error::{Error, Result};

/// What an object is (for materials, pictures and tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Kind {
    /// Building block: tall, strong, opaque; its faces are flat mirrors for multipath.
    Building,
    /// Garden or boundary wall (some below the lidar's height band).
    Wall,
    /// Metal or wooden fence: partial radar transmission.
    Fence,
    /// Glass shop front or bus shelter: partial transmission, flat mirror.
    Glass,
    /// Parked car.
    ParkedCar,
    /// Moving car.
    Car,
    /// Moving van.
    Van,
    /// Moving bus: a long flat metal side, a strong close reflector.
    Bus,
    /// Walking pedestrian.
    Pedestrian,
    /// Street-light pole.
    Pole,
    /// Tree trunk.
    Trunk,
    /// Tree canopy (vegetation, raised above the ground).
    Canopy,
    /// Kerb stone: too low for the lidar band and the truth band.
    Kerb,
    /// Bollard.
    Bollard,
}

/// Radar and lidar properties of a material, with the physical reasoning in [`Kind::material`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Material {
    /// Radar cross-section per metre of illuminated surface (relative units).
    pub reflectivity: f64,
    /// Fraction of the specular (mirror-like) component in the return: flat metal and glass
    /// return mostly near normal incidence, rough surfaces diffusely.
    pub specularity: f64,
    /// One-way radar power transmission through the object (0 opaque, 1 invisible).
    pub radar_transmission: f64,
    /// Probability that a lidar beam passes through (foliage gaps, glass).
    pub lidar_pass: f64,
    /// Whether radar scatters through the object's depth (vegetation) rather than only its face.
    pub volume: bool,
    /// Reflectivity of the face as a multipath mirror (0 = no ghosts from it).
    pub mirror: f64,
}

impl Kind {
    /// Materials. Metal and brick are strong and opaque at 76-77 GHz; foliage is weak and mostly
    /// transparent (volume scattering); fences and glass pass part of the power; vehicles pass a
    /// little through windows and under the body (second returns behind them); poles are
    /// thinner than the beam, so most of it passes.
    pub fn material(self) -> Material {
        let m = |reflectivity, specularity, radar_transmission, lidar_pass, volume, mirror| {
            Material { reflectivity, specularity, radar_transmission, lidar_pass, volume, mirror }
        };
        match self {
            Kind::Building => m(1.0, 0.3, 0.0, 0.0, false, 0.25),
            Kind::Wall => m(0.8, 0.2, 0.0, 0.0, false, 0.1),
            Kind::Fence => m(0.5, 0.2, 0.45, 0.35, false, 0.0),
            Kind::Glass => m(0.6, 0.7, 0.4, 0.7, false, 0.35),
            Kind::ParkedCar | Kind::Car | Kind::Van => m(2.0, 0.5, 0.08, 0.0, false, 0.1),
            Kind::Bus => m(3.0, 0.6, 0.05, 0.0, false, 0.4),
            Kind::Pedestrian => m(0.3, 0.0, 0.5, 0.0, false, 0.0),
            Kind::Pole => m(1.5, 0.3, 0.6, 0.0, false, 0.0),
            Kind::Trunk => m(0.4, 0.0, 0.3, 0.0, false, 0.0),
            Kind::Canopy => m(0.08, 0.0, 0.85, 0.5, true, 0.0),
            Kind::Kerb => m(0.15, 0.0, 0.9, 0.0, false, 0.0),
            Kind::Bollard => m(0.8, 0.2, 0.5, 0.0, false, 0.0),
        }
    }

    /// Whether the object moves.
    pub fn is_dynamic(self) -> bool {
        matches!(self, Kind::Car | Kind::Van | Kind::Bus | Kind::Pedestrian)
    }
}

/// A 2D point or vector in the world frame (metres; X east, Y north).
pub type Vec2 = [f64; 2];

/// An object: a convex footprint (counter-clockwise vertices) with a height band and a kind.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Object {
    /// Footprint vertices, counter-clockwise, convex.
    pub footprint: Vec<Vec2>,
    /// Height of the underside above the ground (m).
    pub base_m: f64,
    /// Height of the top (m).
    pub top_m: f64,
    /// What it is.
    pub kind: Kind,
}

impl Object {
    /// A rectangle of `length x width` centred at `centre`, its length along `heading_rad`.
    pub fn rect(
        centre: Vec2,
        heading_rad: f64,
        length: f64,
        width: f64,
        base_m: f64,
        top_m: f64,
        kind: Kind,
    ) -> Self {
        let (s, c) = (libm::sin(heading_rad), libm::cos(heading_rad));
        let (hl, hw) = (0.5 * length, 0.5 * width);
        let corners = [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]];
        let footprint = corners
            .iter()
            .map(|&[a, b]| [centre[0] + a * c - b * s, centre[1] + a * s + b * c])
            .collect();
        Self { footprint, base_m, top_m, kind }
    }

    /// A regular octagon approximating a disc.
    pub fn disc(centre: Vec2, radius: f64, base_m: f64, top_m: f64, kind: Kind) -> Self {
        Self::regular(centre, radius, 8, base_m, top_m, kind)
    }

    /// A regular polygon of `sides` vertices on the circle of `radius` about `centre`.
    pub fn regular(
        centre: Vec2,
        radius: f64,
        sides: usize,
        base_m: f64,
        top_m: f64,
        kind: Kind,
    ) -> Self {
        let footprint = (0..sides)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / sides as f64;
                [centre[0] + radius * libm::cos(a), centre[1] + radius * libm::sin(a)]
            })
            .collect();
        Self { footprint, base_m, top_m, kind }
    }

    /// The footprint's mean vertex.
    pub fn centroid(&self) -> Vec2 {
        let n = self.footprint.len().max(1) as f64;
        let s = self.footprint.iter().fold([0.0, 0.0], |a, v| [a[0] + v[0], a[1] + v[1]]);
        [s[0] / n, s[1] / n]
    }

    /// Axis-aligned bounding box `[min_x, min_y, max_x, max_y]`.
    pub fn bbox(&self) -> [f64; 4] {
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for p in &self.footprint {
            b[0] = b[0].min(p[0]);
            b[1] = b[1].min(p[1]);
            b[2] = b[2].max(p[0]);
            b[3] = b[3].max(p[1]);
        }
        b
    }

    /// Whether the object overlaps the height band `[low, high]`.
    pub fn spans(&self, low: f64, high: f64) -> bool {
        self.base_m < high && self.top_m > low
    }

    /// Intersects the ray `origin + t dir` (`dir` unit) with the footprint (Cyrus-Beck).
    /// Returns the entry and exit distances and the outward normal of the entry face.
    pub fn intersect(&self, origin: Vec2, dir: Vec2) -> Option<RayHit> {
        let n = self.footprint.len();
        let (mut t_in, mut t_out) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut normal = [0.0, 0.0];
        for k in 0..n {
            let a = self.footprint[k];
            // The next vertex, wrapping (without a division per edge: a ray meets every
            // footprint near it).
            let b = self.footprint[if k + 1 < n { k + 1 } else { 0 }];
            // Outward normal of a counter-clockwise edge.
            let nx = b[1] - a[1];
            let ny = a[0] - b[0];
            let num = nx * (a[0] - origin[0]) + ny * (a[1] - origin[1]);
            let den = nx * dir[0] + ny * dir[1];
            if den.abs() < 1e-12 {
                if num < 0.0 {
                    return None;
                }
                continue;
            }
            let t = num / den;
            if den < 0.0 {
                if t > t_in {
                    t_in = t;
                    let len = (nx * nx + ny * ny).sqrt();
                    normal = [nx / len, ny / len];
                }
            } else if t < t_out {
                t_out = t;
            }
            if t_in > t_out {
                return None;
            }
        }
        if t_out < 0.0 || t_in > t_out {
            return None;
        }
        Some(RayHit { enter_m: t_in.max(0.0), exit_m: t_out, normal, inside: t_in < 0.0 })
    }

    /// Whether the footprint overlaps the axis-aligned square `[x0, x0 + s] x [y0, y0 + s]`
    /// (separating axis test), used to rasterise the true occupancy conservatively.
    pub fn overlaps_square(&self, x0: f64, y0: f64, s: f64) -> bool {
        let b = self.bbox();
        if b[0] > x0 + s || b[2] < x0 || b[1] > y0 + s || b[3] < y0 {
            return false;
        }
        let n = self.footprint.len();
        let square = [[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]];
        for k in 0..n {
            let a = self.footprint[k];
            let b = self.footprint[(k + 1) % n];
            let (nx, ny) = (b[1] - a[1], a[0] - b[0]);
            let edge = nx * a[0] + ny * a[1];
            if square.iter().all(|q| nx * q[0] + ny * q[1] > edge) {
                return false;
            }
        }
        true
    }
}

/// A ray meeting an object's footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance along the ray where it enters (0 if the origin is inside).
    pub enter_m: f64,
    /// Distance where it leaves.
    pub exit_m: f64,
    /// Outward unit normal of the entry face.
    pub normal: Vec2,
    /// The ray started inside the footprint.
    pub inside: bool,
}

/// A moving object: it slides along a straight lane segment and wraps at its ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Mover {
    /// Start of its lane.
    pub start: Vec2,
    /// Unit direction of travel.
    pub dir: Vec2,
    /// Lane length before wrapping (m).
    pub lane_m: f64,
    /// Position along the lane at t = 0 (m).
    pub offset_m: f64,
    /// Speed (m/s).
    pub speed_mps: f64,
    /// Footprint length along the travel direction and width.
    pub length_m: f64,
    /// Width (m).
    pub width_m: f64,
    /// Height (m).
    pub height_m: f64,
    /// Car, van, bus or pedestrian.
    pub kind: Kind,
}

impl Mover {
    /// The object at time `t_s`.
    pub fn at(&self, t_s: f64) -> Object {
        let s = (self.offset_m + self.speed_mps * t_s).rem_euclid(self.lane_m);
        let c = [self.start[0] + self.dir[0] * s, self.start[1] + self.dir[1] * s];
        if self.kind == Kind::Pedestrian {
            Object::disc(c, 0.5 * self.width_m, 0.0, self.height_m, self.kind)
        } else {
            let heading = libm::atan2(self.dir[1], self.dir[0]);
            Object::rect(
                c,
                heading,
                self.length_m,
                self.width_m,
                if self.kind == Kind::Bus { 0.3 } else { 0.2 },
                self.height_m,
                self.kind,
            )
        }
    }
}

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
    fn lots(self) -> ([f64; 2], [f64; 2], f64) {
        match self {
            TownStyle::Canyon => ([12.0, 30.0], [0.0, 0.6], 0.95),
            TownStyle::Suburban => ([10.0, 18.0], [3.0, 9.0], 0.55),
            _ => ([10.0, 30.0], [0.5, 5.0], 0.7),
        }
    }

    /// A random bend of this style.
    fn warp(self, rng: &mut SimRng) -> Warp {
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

/// A street: its centre line at `centre` along X (horizontal) or Y, and its road width.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Street {
    horizontal: bool,
    centre: f64,
    road_m: f64,
}

/// A street segment between two neighbouring junctions that is built over: the blocks on
/// either side become one, so both of its junctions keep three arms (T junctions).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Closure {
    /// Whether the closed street runs along X (at `ys[street]`), else along Y (at `xs[street]`).
    pub horizontal: bool,
    /// Index of the street's junction coordinate (`ys` if horizontal, else `xs`).
    pub street: usize,
    /// The segment runs from cross street `from` to `from + 1`.
    pub from: usize,
}

impl Closure {
    /// The two junctions `(i, j)` (indices into `xs`, `ys`) it joins.
    pub fn ends(&self) -> [(usize, usize); 2] {
        if self.horizontal {
            [(self.from, self.street), (self.from + 1, self.street)]
        } else {
            [(self.street, self.from), (self.street, self.from + 1)]
        }
    }
}

/// A roundabout: a kerbed central island at a four-way junction, driven round clockwise
/// (traffic keeps left, as in the UK towns the real scans come from).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roundabout {
    /// The junction `(i, j)` (indices into `xs`, `ys`).
    pub junction: (usize, usize),
    /// Centre in the block layout (before the warp).
    pub centre: Vec2,
    /// Island radius (m).
    pub island_m: f64,
}

impl Roundabout {
    /// Distance (m) from the centre at which the route enters and leaves the circle.
    pub fn drive_radius_m(&self) -> f64 {
        self.island_m + 3.5
    }

    /// Radius (m) about the centre cleared of other objects.
    fn clear_radius_m(&self) -> f64 {
        self.island_m + 7.0
    }
}

/// The generated town: static objects, movers, streets, and the spatial index.
#[derive(Debug, Clone)]
pub struct World {
    /// Static objects (buildings, walls, parked cars, furniture).
    pub statics: Vec<Object>,
    /// Moving objects.
    pub movers: Vec<Mover>,
    /// Town extent `[min_x, min_y, max_x, max_y]`.
    pub extent: [f64; 4],
    streets: Vec<Street>,
    /// Junction coordinates along X (vertical streets) and Y (horizontal streets).
    xs: Vec<f64>,
    ys: Vec<f64>,
    closures: Vec<Closure>,
    roundabouts: Vec<Roundabout>,
    index: GridIndex,
    /// The layout style of this town.
    pub style: TownStyle,
    /// The bend from the block layout (in which streets, junctions and movers' lanes are
    /// defined) to the world.
    pub warp: Warp,
}

const CELL_M: f64 = 8.0;

impl World {
    /// Generates the town of `seed`.
    pub fn generate(config: &TownConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let mut rng = SimRng::new(seed);
        let style = config.styles[rng.below(config.styles.len() as u64) as usize];
        let warp = style.warp(&mut rng);
        let config = &style.adapt(config);
        let mut xs = vec![0.0];
        let mut ys = vec![0.0];
        for _ in 0..config.blocks {
            let px = rng.range(config.block_pitch_m[0], config.block_pitch_m[1]);
            let py = rng.range(config.block_pitch_m[0], config.block_pitch_m[1]);
            xs.push(xs.last().unwrap() + px);
            ys.push(ys.last().unwrap() + py);
        }
        let mut streets = Vec::new();
        for &x in &xs {
            streets.push(Street {
                horizontal: false,
                centre: x,
                road_m: rng.range(config.road_width_m[0], config.road_width_m[1]),
            });
        }
        for &y in &ys {
            streets.push(Street {
                horizontal: true,
                centre: y,
                road_m: rng.range(config.road_width_m[0], config.road_width_m[1]),
            });
        }
        let half_road = |horizontal: bool, c: f64| {
            streets
                .iter()
                .find(|s| s.horizontal == horizontal && s.centre == c)
                .map(|s| 0.5 * s.road_m)
                .unwrap_or(5.0)
        };
        // Junction types beyond the four-way cross, from their own stream so that the rest of
        // the town does not depend on them.
        let mut junction_rng = SimRng::stream(seed, 0x4a55_4e43);
        let closures = draw_closures(&mut junction_rng, config, xs.len());
        let roundabouts = draw_roundabouts(&mut junction_rng, config, &xs, &ys, &closures);
        let mut detail_rng = SimRng::stream(seed, 0x4445_5441);
        let mut statics = Vec::new();
        let pave = config.pavement_m;
        // Blocks between consecutive streets; a closed segment joins the blocks on its sides.
        for bx in 0..config.blocks {
            for by in 0..config.blocks {
                let joined = |c: &&Closure| {
                    if c.horizontal {
                        c.from == bx && (c.street == by || c.street == by + 1)
                    } else {
                        c.from == by && (c.street == bx || c.street == bx + 1)
                    }
                };
                let (mut bx1, mut by1) = (bx + 1, by + 1);
                if let Some(c) = closures.iter().find(joined) {
                    // Generated once, from its lower-left block.
                    if (c.horizontal && c.street == by) || (!c.horizontal && c.street == bx) {
                        continue;
                    }
                    if c.horizontal { by1 += 1 } else { bx1 += 1 }
                }
                let x0 = xs[bx] + half_road(false, xs[bx]) + pave;
                let x1 = xs[bx1] - half_road(false, xs[bx1]) - pave;
                let y0 = ys[by] + half_road(true, ys[by]) + pave;
                let y1 = ys[by1] - half_road(true, ys[by1]) - pave;
                generate_block(&mut rng, config, style, [x0, y0, x1, y1], &mut statics);
            }
        }
        // Kerbside: parked cars, poles, trees, bollards, kerbs along every street.
        let (lo_x, hi_x) = (xs[0], *xs.last().unwrap());
        let (lo_y, hi_y) = (ys[0], *ys.last().unwrap());
        let mut movers = Vec::new();
        for s in &streets {
            let (lo, hi) = if s.horizontal { (lo_x, hi_x) } else { (lo_y, hi_y) };
            let cross: &[f64] = if s.horizontal { &xs } else { &ys };
            let street = if s.horizontal {
                ys.iter().position(|&y| y == s.centre)
            } else {
                xs.iter().position(|&x| x == s.centre)
            };
            let closed: Vec<[f64; 2]> = closures
                .iter()
                .filter(|c| c.horizontal == s.horizontal && Some(c.street) == street)
                .map(|c| [cross[c.from], cross[c.from + 1]])
                .collect();
            let built_over = |along: f64| closed.iter().any(|&[a, b]| along > a && along < b);
            for side in [-1.0, 1.0] {
                let kerb = s.centre + side * 0.5 * s.road_m;
                let place = |along: f64, across: f64| {
                    if s.horizontal { [along, across] } else { [across, along] }
                };
                let heading = if s.horizontal { 0.0 } else { std::f64::consts::FRAC_PI_2 };
                // Kerb stones, one per block side, 0.15 m high.
                for w in cross.windows(2) {
                    let (a, b) = (w[0] + 8.0, w[1] - 8.0);
                    if b > a && !built_over(0.5 * (a + b)) {
                        statics.push(Object::rect(
                            place(0.5 * (a + b), kerb + side * 0.15),
                            heading,
                            b - a,
                            0.3,
                            0.0,
                            0.15,
                            Kind::Kerb,
                        ));
                    }
                }
                let mut along = lo + rng.range(2.0, 8.0);
                while along < hi {
                    let near_junction = cross.iter().any(|&c| (along - c).abs() < 10.0);
                    if !near_junction && rng.chance(config.parked_fraction) && !built_over(along) {
                        statics.push(Object::rect(
                            place(along, kerb - side * 1.1),
                            heading,
                            rng.range(4.0, 4.8),
                            rng.range(1.7, 1.9),
                            0.2,
                            rng.range(1.4, 1.6),
                            Kind::ParkedCar,
                        ));
                    }
                    along += rng.range(5.5, 7.5);
                }
                let mut along = lo + rng.range(5.0, 20.0);
                while along < hi {
                    if !cross.iter().any(|&c| (along - c).abs() < 6.0) && !built_over(along) {
                        let p = place(along, kerb + side * 0.6);
                        match rng.below(10) {
                            0..=3 => statics.push(Object::disc(p, 0.12, 0.0, 7.0, Kind::Pole)),
                            4..=6 => {
                                statics.push(Object::disc(p, 0.2, 0.0, 3.0, Kind::Trunk));
                                let r = rng.range(1.5, 3.0);
                                statics.push(Object::disc(
                                    place(along, kerb + side * (0.6 + 0.5 * r)),
                                    r,
                                    2.5,
                                    2.5 + 2.0 * r + rng.range(0.0, 4.0),
                                    Kind::Canopy,
                                ));
                            }
                            7 => {
                                for k in 0..3 {
                                    statics.push(Object::disc(
                                        place(along + 1.5 * k as f64, kerb + side * 0.4),
                                        0.1,
                                        0.0,
                                        1.0,
                                        Kind::Bollard,
                                    ));
                                }
                            }
                            _ => {}
                        }
                    }
                    along += rng.range(config.furniture_gap_m[0], config.furniture_gap_m[1]);
                }
                let mut along = lo + detail_rng.range(2.0, 10.0);
                while along < hi {
                    if !cross.iter().any(|&c| (along - c).abs() < 6.0) && !built_over(along) {
                        let at = |d: f64| place(along, kerb + side * d);
                        street_detail(&mut detail_rng, at, heading, pave, &mut statics);
                    }
                    along += detail_rng.range(config.detail_gap_m[0], config.detail_gap_m[1]);
                }
                // Traffic: one lane per side, travelling on the right-hand side of the road.
                let lane = s.centre + side * 0.25 * s.road_m;
                let dir_sign = if side > 0.0 { 1.0 } else { -1.0 };
                let start = if dir_sign > 0.0 { place(lo, lane) } else { place(hi, lane) };
                let dir = if s.horizontal { [dir_sign, 0.0] } else { [0.0, dir_sign] };
                let lane_m = hi - lo;
                let count = (lane_m / 100.0 * config.traffic_per_100m * 0.5 * rng.range(0.5, 1.5))
                    .round() as usize;
                for k in 0..count {
                    let (kind, length, width, height) = match rng.below(10) {
                        0 | 1 => (Kind::Bus, 12.0, 2.5, 3.2),
                        2 | 3 => (Kind::Van, 5.5, 2.1, 2.4),
                        _ => (Kind::Car, rng.range(4.0, 4.8), 1.8, 1.5),
                    };
                    movers.push(Mover {
                        start,
                        dir,
                        lane_m,
                        offset_m: (k as f64 + rng.range(0.0, 0.6)) * lane_m / count as f64,
                        speed_mps: rng.range(4.0, 12.0),
                        length_m: length,
                        width_m: width,
                        height_m: height,
                        kind,
                    });
                }
                let walk = s.centre + side * (0.5 * s.road_m + 0.5 * pave + 0.3);
                let count = (lane_m / 100.0 * config.pedestrians_per_100m * rng.range(0.5, 1.5))
                    .round() as usize;
                for _ in 0..count {
                    let forward = rng.chance(0.5);
                    movers.push(Mover {
                        start: if forward { place(lo, walk) } else { place(hi, walk) },
                        dir: if s.horizontal {
                            [if forward { 1.0 } else { -1.0 }, 0.0]
                        } else {
                            [0.0, if forward { 1.0 } else { -1.0 }]
                        },
                        lane_m,
                        offset_m: rng.range(0.0, lane_m),
                        speed_mps: rng.range(0.8, 1.6),
                        length_m: 0.6,
                        width_m: 0.6,
                        height_m: rng.range(1.5, 1.9),
                        kind: Kind::Pedestrian,
                    });
                }
            }
        }
        for r in &roundabouts {
            let clear = r.clear_radius_m();
            statics.retain(|o| {
                o.footprint.iter().all(|v| (v[0] - r.centre[0]).hypot(v[1] - r.centre[1]) >= clear)
            });
            roundabout_island(&mut junction_rng, r, &mut statics);
        }
        let mut bent = Vec::with_capacity(statics.len() * 2);
        for o in &statics {
            warp.object(o, &mut bent);
        }
        let statics = bent;
        let corners = [
            [lo_x - 20.0, lo_y - 20.0],
            [hi_x + 20.0, lo_y - 20.0],
            [hi_x + 20.0, hi_y + 20.0],
            [lo_x - 20.0, hi_y + 20.0],
        ];
        let margin =
            warp.amplitude[0].abs().max(warp.amplitude[1].abs()) * (1.0 + warp.shear.abs());
        let moved: Vec<Vec2> = corners.iter().map(|&c| warp.apply(c)).collect();
        let extent = [
            moved.iter().map(|c| c[0]).fold(f64::INFINITY, f64::min) - margin,
            moved.iter().map(|c| c[1]).fold(f64::INFINITY, f64::min) - margin,
            moved.iter().map(|c| c[0]).fold(f64::NEG_INFINITY, f64::max) + margin,
            moved.iter().map(|c| c[1]).fold(f64::NEG_INFINITY, f64::max) + margin,
        ];
        let index = GridIndex::new(&statics, extent);
        Ok(Self {
            statics,
            movers,
            extent,
            streets,
            xs,
            ys,
            closures,
            roundabouts,
            index,
            style,
            warp,
        })
    }

    /// A world of the given static objects and no town (for hand-made scenes and tests).
    pub fn from_objects(statics: Vec<Object>, extent: [f64; 4]) -> Self {
        let index = GridIndex::new(&statics, extent);
        Self {
            statics,
            movers: Vec::new(),
            extent,
            streets: Vec::new(),
            xs: vec![extent[0], extent[2]],
            ys: vec![extent[1], extent[3]],
            closures: Vec::new(),
            roundabouts: Vec::new(),
            index,
            style: TownStyle::Grid,
            warp: Warp::none(),
        }
    }

    /// The junction coordinates `(xs, ys)`: vertical streets at `x in xs`, horizontal at `y in ys`.
    pub fn junctions(&self) -> (&[f64], &[f64]) {
        (&self.xs, &self.ys)
    }

    /// Whether the street between the neighbouring junctions `a` and `b` (indices into the
    /// junction coordinates) is open to traffic (not built over).
    pub fn is_open(&self, a: (usize, usize), b: (usize, usize)) -> bool {
        !self.closures.iter().any(|c| {
            let [p, q] = c.ends();
            (p == a && q == b) || (p == b && q == a)
        })
    }

    /// The street segments built over (T junctions at their ends).
    pub fn closures(&self) -> &[Closure] {
        &self.closures
    }

    /// The roundabouts.
    pub fn roundabouts(&self) -> &[Roundabout] {
        &self.roundabouts
    }

    /// The roundabout at junction `(i, j)`, if there is one.
    pub fn roundabout_at(&self, junction: (usize, usize)) -> Option<&Roundabout> {
        self.roundabouts.iter().find(|r| r.junction == junction)
    }

    /// Whether a mover at `p` (block layout) would be inside a built-over segment or an island,
    /// where its straight lane cannot take it: it is not drawn there.
    fn mover_hidden(&self, p: Vec2) -> bool {
        let in_closure = self.closures.iter().any(|c| {
            let (along, across, cross, centre) = if c.horizontal {
                (p[0], p[1], &self.xs, self.ys[c.street])
            } else {
                (p[1], p[0], &self.ys, self.xs[c.street])
            };
            along > cross[c.from] + 8.0
                && along < cross[c.from + 1] - 8.0
                && (across - centre).abs() < 12.0
        });
        in_closure
            || self
                .roundabouts
                .iter()
                .any(|r| (p[0] - r.centre[0]).hypot(p[1] - r.centre[1]) < r.island_m + 2.5)
    }

    /// Half the road width of the street through `centre`.
    pub fn half_road_m(&self, horizontal: bool, centre: f64) -> f64 {
        self.streets
            .iter()
            .find(|s| s.horizontal == horizontal && s.centre == centre)
            .map(|s| 0.5 * s.road_m)
            .unwrap_or(5.0)
    }

    /// The scene at time `t_s` around `centre` within `radius_m`: the statics index plus the
    /// movers of that instant (those within `clear_m` of `centre`, where the ego drives, left out).
    pub fn scene(&self, t_s: f64, centre: Vec2, radius_m: f64, clear_m: f64) -> Scene<'_> {
        let mut bent = Vec::new();
        for m in &self.movers {
            let o = m.at(t_s);
            if !self.mover_hidden(o.centroid()) {
                self.warp.object(&o, &mut bent);
            }
        }
        let dynamics = bent
            .into_iter()
            .filter(|o| {
                let b = o.bbox();
                let dx = (centre[0] - centre[0].clamp(b[0], b[2])).abs();
                let dy = (centre[1] - centre[1].clamp(b[1], b[3])).abs();
                let d2 = dx * dx + dy * dy;
                d2 < radius_m * radius_m && d2 > clear_m * clear_m
            })
            .collect();
        Scene { world: self, dynamics }
    }
}

/// Street segments to build over, up to `config.max_closures`: interior segments only, at
/// most one per junction and per block, so that every junction keeps three arms or more and
/// the route (which never drives a closed segment) is never trapped.
fn draw_closures(rng: &mut SimRng, config: &TownConfig, junctions: usize) -> Vec<Closure> {
    let wanted = rng.below(config.max_closures as u64 + 1) as usize;
    let mut out: Vec<Closure> = Vec::new();
    if junctions < 4 {
        return out;
    }
    // The two blocks (bx, by) a closure joins.
    let blocks = |c: &Closure| {
        if c.horizontal {
            [(c.from, c.street - 1), (c.from, c.street)]
        } else {
            [(c.street - 1, c.from), (c.street, c.from)]
        }
    };
    for _ in 0..wanted * 8 {
        if out.len() == wanted {
            break;
        }
        let c = Closure {
            horizontal: rng.chance(0.5),
            street: 1 + rng.below(junctions as u64 - 2) as usize,
            from: 1 + rng.below(junctions as u64 - 3) as usize,
        };
        let clash = out.iter().any(|o| {
            o.ends().iter().any(|e| c.ends().contains(e))
                || blocks(o).iter().any(|b| blocks(&c).contains(b))
        });
        if !clash {
            out.push(c);
        }
    }
    out
}

/// Roundabouts at interior four-way junctions (none at a closure's ends), up to
/// `config.max_roundabouts`.
fn draw_roundabouts(
    rng: &mut SimRng,
    config: &TownConfig,
    xs: &[f64],
    ys: &[f64],
    closures: &[Closure],
) -> Vec<Roundabout> {
    let wanted = rng.below(config.max_roundabouts as u64 + 1) as usize;
    let mut out: Vec<Roundabout> = Vec::new();
    if xs.len() < 3 || ys.len() < 3 {
        return out;
    }
    for _ in 0..wanted * 8 {
        if out.len() == wanted {
            break;
        }
        let junction = (
            1 + rng.below(xs.len() as u64 - 2) as usize,
            1 + rng.below(ys.len() as u64 - 2) as usize,
        );
        let island_m = rng.range(config.island_m[0], config.island_m[1]);
        let taken = out.iter().any(|r| r.junction == junction)
            || closures.iter().any(|c| c.ends().contains(&junction));
        if !taken {
            out.push(Roundabout { junction, centre: [xs[junction.0], ys[junction.1]], island_m });
        }
    }
    out
}

/// A roundabout's island: a kerb ring, then grass, a hedge, or a hedge round a tree, and
/// usually a sign post facing the traffic.
fn roundabout_island(rng: &mut SimRng, r: &Roundabout, out: &mut Vec<Object>) {
    let (c, island) = (r.centre, r.island_m);
    out.push(Object::regular(c, island, 16, 0.0, 0.15, Kind::Kerb));
    let planting = rng.below(3);
    if planting >= 1 && island > 2.5 {
        out.push(Object::regular(c, island - 0.8, 16, 0.0, rng.range(0.8, 1.8), Kind::Canopy));
    }
    if planting == 2 && island > 4.0 {
        out.push(Object::disc(c, 0.3, 0.0, 3.0, Kind::Trunk));
        out.push(Object::regular(
            c,
            rng.range(2.0, (island - 1.0).min(4.0)),
            12,
            2.5,
            rng.range(6.0, 10.0),
            Kind::Canopy,
        ));
    }
    if rng.chance(0.7) {
        let a = rng.range(0.0, std::f64::consts::TAU);
        out.push(Object::disc(
            [c[0] + (island - 0.5) * libm::cos(a), c[1] + (island - 0.5) * libm::sin(a)],
            0.08,
            0.0,
            2.5,
            Kind::Pole,
        ));
    }
}

/// Adds buildings, walls, fences and glass fronts to one block `[x0, y0, x1, y1]`.
/// One small street detail on a pavement, `at(d)` being the point `d` metres in from the kerb
/// (the pavement `pave` metres wide) and `heading` the street's direction: a sign post with its
/// plate, a litter bin, a cycle rack with bicycles, a length of guard railing or a street
/// cabinet. Metal and close to the kerb, each is a strong small scatterer a lidar sees too.
fn street_detail(
    rng: &mut SimRng,
    at: impl Fn(f64) -> Vec2,
    heading: f64,
    pave: f64,
    out: &mut Vec<Object>,
) {
    let (c, s) = (libm::cos(heading), libm::sin(heading));
    let shift = |p: Vec2, along: f64| [p[0] + along * c, p[1] + along * s];
    match rng.below(10) {
        0..=2 => {
            let p = at(0.4);
            out.push(Object::disc(p, 0.05, 0.0, rng.range(2.2, 3.0), Kind::Pole));
            // The plate faces along the street or across it.
            let turn = if rng.chance(0.5) { 0.0 } else { std::f64::consts::FRAC_PI_2 };
            out.push(Object::rect(p, heading + turn, 0.6, 0.04, 1.8, 2.5, Kind::Fence));
        }
        3 | 4 => out.push(Object::disc(at(0.5), 0.3, 0.0, 1.0, Kind::Bollard)),
        5 => {
            let p = at((pave - 0.8).max(0.5));
            for k in 0..2 + rng.below(5) {
                out.push(Object::disc(shift(p, 0.8 * k as f64), 0.25, 0.0, 1.0, Kind::Bollard));
            }
        }
        6 | 7 => {
            let length = rng.range(4.0, 15.0);
            let p = shift(at(0.3), 0.5 * length);
            out.push(Object::rect(p, heading, length, 0.05, 0.0, 1.1, Kind::Fence));
        }
        8 => {
            let p = at((pave - 0.5).max(0.5));
            out.push(Object::rect(p, heading, 0.8, 0.5, 0.0, 1.3, Kind::Wall));
        }
        _ => {}
    }
}

fn generate_block(
    rng: &mut SimRng,
    config: &TownConfig,
    town: TownStyle,
    b: [f64; 4],
    out: &mut Vec<Object>,
) {
    let [x0, y0, x1, y1] = b;
    let (w, h) = (x1 - x0, y1 - y0);
    if w < 8.0 || h < 8.0 {
        return;
    }
    let style = rng.below(10);
    if style == 1 && town != TownStyle::Canyon && w > 20.0 && h > 20.0 {
        // A car park: rows of parked cars across the block behind a low wall on one side.
        let top = rng.range(0.5, 1.0);
        out.push(Object::rect([0.5 * (x0 + x1), y0 + 0.25], 0.0, w, 0.5, 0.0, top, Kind::Wall));
        let mut y = y0 + 4.0;
        while y + 2.5 < y1 - 2.0 {
            let mut x = x0 + 2.0;
            while x + 2.5 < x1 - 2.0 {
                if rng.chance(0.7) {
                    out.push(Object::rect(
                        [x + 1.2, y + rng.range(-0.2, 0.2)],
                        std::f64::consts::FRAC_PI_2,
                        rng.range(4.0, 4.8),
                        rng.range(1.7, 1.9),
                        0.2,
                        rng.range(1.4, 1.9),
                        Kind::ParkedCar,
                    ));
                }
                x += 2.6;
            }
            // Two rows nose to nose, then an aisle.
            y += if ((y - y0) / 5.0) as i64 % 2 == 0 { 5.0 } else { 7.5 };
        }
        return;
    }
    if style == 0 || (town == TownStyle::Suburban && style == 2) {
        // A park: trees and a fence or low wall around it.
        let kind = if rng.chance(0.5) { Kind::Fence } else { Kind::Wall };
        let top = if kind == Kind::Wall { rng.range(0.6, 1.1) } else { rng.range(1.2, 2.0) };
        let t = 0.25;
        out.push(Object::rect([0.5 * (x0 + x1), y0 + t], 0.0, w, 2.0 * t, 0.0, top, kind));
        out.push(Object::rect([0.5 * (x0 + x1), y1 - t], 0.0, w, 2.0 * t, 0.0, top, kind));
        out.push(Object::rect(
            [x0 + t, 0.5 * (y0 + y1)],
            0.0,
            2.0 * t,
            h - 4.0 * t,
            0.0,
            top,
            kind,
        ));
        out.push(Object::rect(
            [x1 - t, 0.5 * (y0 + y1)],
            0.0,
            2.0 * t,
            h - 4.0 * t,
            0.0,
            top,
            kind,
        ));
        let trees = (w * h / 250.0) as usize;
        for _ in 0..trees {
            let p = [rng.range(x0 + 4.0, x1 - 4.0), rng.range(y0 + 4.0, y1 - 4.0)];
            out.push(Object::disc(p, 0.25, 0.0, 3.0, Kind::Trunk));
            let r = rng.range(2.0, 4.0);
            out.push(Object::disc(p, r, 2.2, 2.2 + 2.0 * r + rng.range(1.0, 5.0), Kind::Canopy));
        }
        return;
    }
    // Lots along each of the four block sides, facing the street, set back from the kerb.
    let sides: [(Vec2, Vec2, f64); 4] = [
        ([x0, y0], [1.0, 0.0], w),
        ([x1, y0], [0.0, 1.0], h),
        ([x1, y1], [-1.0, 0.0], w),
        ([x0, y1], [0.0, -1.0], h),
    ];
    let max_depth = 0.5 * w.min(h) - 1.0;
    let (frontage_m, setback_m, built) = town.lots();
    for (corner, dir, length) in sides {
        let inward = [-dir[1], dir[0]];
        let mut s = 0.0;
        while s < length - 6.0 {
            let frontage = rng.range(frontage_m[0], frontage_m[1]).min(length - s);
            let setback = rng.range(setback_m[0], setback_m[1]);
            let depth = rng.range(10.0, 25.0).min(max_depth - setback);
            if depth < 4.0 {
                break;
            }
            let along = s + 0.5 * frontage;
            let c = [
                corner[0] + dir[0] * along + inward[0] * (setback + 0.5 * depth),
                corner[1] + dir[1] * along + inward[1] * (setback + 0.5 * depth),
            ];
            let heading = libm::atan2(dir[1], dir[0]);
            let roll = rng.below(10);
            let roll = if rng.uniform() < built { roll % 7 } else { 7 + roll % 3 };
            if roll < 7 {
                let height = rng.range(config.building_height_m[0], config.building_height_m[1]);
                out.push(Object::rect(
                    c,
                    heading,
                    frontage - rng.range(0.0, 2.0),
                    depth,
                    0.0,
                    height,
                    Kind::Building,
                ));
                if roll == 0 {
                    // A glass shop front on the street side.
                    let g = [
                        corner[0] + dir[0] * along + inward[0] * (setback - 0.3),
                        corner[1] + dir[1] * along + inward[1] * (setback - 0.3),
                    ];
                    out.push(Object::rect(g, heading, 0.7 * frontage, 0.2, 0.0, 3.0, Kind::Glass));
                }
            } else {
                // A front yard with a wall or fence on the lot line (walls may be below the lidar band).
                let kind = if roll == 7 {
                    Kind::Wall
                } else if town == TownStyle::Suburban && roll == 9 {
                    Kind::Canopy
                } else {
                    Kind::Fence
                };
                let top =
                    if kind == Kind::Wall { rng.range(0.5, 2.0) } else { rng.range(1.0, 2.0) };
                let f = [
                    corner[0] + dir[0] * along + inward[0] * 0.6,
                    corner[1] + dir[1] * along + inward[1] * 0.6,
                ];
                // A hedge is a metre-thick band of foliage, a wall or fence a thin line.
                let thickness = if kind == Kind::Canopy { rng.range(0.8, 1.4) } else { 0.25 };
                out.push(Object::rect(f, heading, frontage, thickness, 0.0, top, kind));
                if depth > 8.0 {
                    let back = [c[0] + inward[0] * 0.25 * depth, c[1] + inward[1] * 0.25 * depth];
                    out.push(Object::rect(
                        back,
                        heading,
                        frontage * 0.8,
                        0.5 * depth,
                        0.0,
                        rng.range(config.building_height_m[0], 12.0),
                        Kind::Building,
                    ));
                }
            }
            s += frontage + rng.range(0.0, 3.0);
        }
    }
}

/// A uniform grid over the town listing the static objects touching each cell.
#[derive(Debug, Clone)]
struct GridIndex {
    origin: Vec2,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<u32>>,
}

impl GridIndex {
    fn new(objects: &[Object], extent: [f64; 4]) -> Self {
        let cols = ((extent[2] - extent[0]) / CELL_M).ceil() as usize + 1;
        let rows = ((extent[3] - extent[1]) / CELL_M).ceil() as usize + 1;
        let mut cells = vec![Vec::new(); cols * rows];
        let origin = [extent[0], extent[1]];
        for (i, o) in objects.iter().enumerate() {
            let b = o.bbox();
            let c0 = (((b[0] - origin[0]) / CELL_M).floor().max(0.0) as usize).min(cols - 1);
            let c1 = (((b[2] - origin[0]) / CELL_M).floor().max(0.0) as usize).min(cols - 1);
            let r0 = (((b[1] - origin[1]) / CELL_M).floor().max(0.0) as usize).min(rows - 1);
            let r1 = (((b[3] - origin[1]) / CELL_M).floor().max(0.0) as usize).min(rows - 1);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    cells[r * cols + c].push(i as u32);
                }
            }
        }
        Self { origin, cols, rows, cells }
    }

    /// Calls `visit` with each object id in the cells the ray crosses up to `max_m`
    /// (Amanatides-Woo traversal); ids may repeat across cells.
    fn traverse(&self, origin: Vec2, dir: Vec2, max_m: f64, mut visit: impl FnMut(u32)) {
        let gx = (origin[0] - self.origin[0]) / CELL_M;
        let gy = (origin[1] - self.origin[1]) / CELL_M;
        let (mut cx, mut cy) = (gx.floor() as i64, gy.floor() as i64);
        let step_x = if dir[0] > 0.0 { 1 } else { -1 };
        let step_y = if dir[1] > 0.0 { 1 } else { -1 };
        let t_delta_x = if dir[0] != 0.0 { CELL_M / dir[0].abs() } else { f64::INFINITY };
        let t_delta_y = if dir[1] != 0.0 { CELL_M / dir[1].abs() } else { f64::INFINITY };
        let frac_x = if dir[0] > 0.0 { cx as f64 + 1.0 - gx } else { gx - cx as f64 };
        let frac_y = if dir[1] > 0.0 { cy as f64 + 1.0 - gy } else { gy - cy as f64 };
        let mut t_max_x = if dir[0] != 0.0 { frac_x * t_delta_x } else { f64::INFINITY };
        let mut t_max_y = if dir[1] != 0.0 { frac_y * t_delta_y } else { f64::INFINITY };
        let mut t = 0.0;
        while t <= max_m {
            if cx >= 0 && cy >= 0 && (cx as usize) < self.cols && (cy as usize) < self.rows {
                for &i in &self.cells[cy as usize * self.cols + cx as usize] {
                    visit(i);
                }
            }
            if t_max_x < t_max_y {
                t = t_max_x;
                t_max_x += t_delta_x;
                cx += step_x;
            } else {
                t = t_max_y;
                t_max_y += t_delta_y;
                cy += step_y;
            }
        }
    }
}

/// The world at one instant near the ego: static index plus the movers of that time.
pub struct Scene<'a> {
    world: &'a World,
    /// Moving objects at this instant.
    pub dynamics: Vec<Object>,
}

/// One object met by a ray.
#[derive(Debug, Clone, Copy)]
pub struct Crossing<'a> {
    /// The object.
    pub object: &'a Object,
    /// Where the ray meets it.
    pub hit: RayHit,
}

impl<'a> Scene<'a> {
    /// A scene of explicit objects only (for tests and hand-made set-ups).
    pub fn of(world: &'a World, dynamics: Vec<Object>) -> Self {
        Self { world, dynamics }
    }

    /// Every object the ray meets within `max_m`, sorted by entry distance. `stamp` is scratch
    /// space for de-duplication (reused across rays).
    pub fn cast<'s>(
        &'s self,
        origin: Vec2,
        dir: Vec2,
        max_m: f64,
        stamp: &mut Stamp,
        out: &mut Vec<Crossing<'s>>,
    ) {
        out.clear();
        stamp.next(self.world.statics.len());
        let world = self.world;
        world.index.traverse(origin, dir, max_m, |i| {
            if stamp.mark(i as usize) {
                let o = &world.statics[i as usize];
                if let Some(hit) = o.intersect(origin, dir)
                    && hit.enter_m <= max_m
                {
                    out.push(Crossing { object: o, hit });
                }
            }
        });
        for o in &self.dynamics {
            if let Some(hit) = o.intersect(origin, dir)
                && hit.enter_m <= max_m
            {
                out.push(Crossing { object: o, hit });
            }
        }
        out.sort_by(|a, b| a.hit.enter_m.total_cmp(&b.hit.enter_m));
    }

    /// All objects of the scene: statics then movers of this instant.
    pub fn objects(&self) -> impl Iterator<Item = &Object> {
        self.world.statics.iter().chain(self.dynamics.iter())
    }
}

/// Scratch for de-duplicating object ids during a traversal.
#[derive(Debug, Default, Clone)]
pub struct Stamp {
    marks: Vec<u32>,
    current: u32,
}

impl Stamp {
    fn next(&mut self, n: usize) {
        if self.marks.len() < n {
            self.marks.resize(n, 0);
        }
        self.current = self.current.wrapping_add(1);
        if self.current == 0 {
            self.marks.iter_mut().for_each(|m| *m = 0);
            self.current = 1;
        }
    }

    fn mark(&mut self, i: usize) -> bool {
        if self.marks[i] == self.current {
            false
        } else {
            self.marks[i] = self.current;
            true
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_meets_a_square_at_its_faces() {
        let o = Object::rect([10.0, 0.0], 0.0, 2.0, 2.0, 0.0, 1.0, Kind::Wall);
        let h = o.intersect([0.0, 0.0], [1.0, 0.0]).unwrap();
        assert!((h.enter_m - 9.0).abs() < 1e-9 && (h.exit_m - 11.0).abs() < 1e-9);
        assert!((h.normal[0] + 1.0).abs() < 1e-9);
        assert!(o.intersect([0.0, 0.0], [0.0, 1.0]).is_none());
        assert!(o.intersect([0.0, 0.0], [-1.0, 0.0]).is_none());
        assert!(o.intersect([10.0, 0.0], [1.0, 0.0]).unwrap().inside);
    }

    #[test]
    fn square_overlap_is_conservative_for_thin_objects() {
        let pole = Object::disc([0.05, 0.05], 0.1, 0.0, 5.0, Kind::Pole);
        assert!(pole.overlaps_square(0.0, 0.0, 0.3));
        assert!(!pole.overlaps_square(1.0, 1.0, 0.3));
        let diag = Object::rect([0.0, 0.0], 0.785, 10.0, 0.2, 0.0, 1.0, Kind::Fence);
        assert!(!diag.overlaps_square(2.0, -2.5, 0.3));
        assert!(diag.overlaps_square(2.0, 2.0, 0.3));
    }

    #[test]
    fn towns_are_deterministic_and_differ_by_seed() {
        let c = TownConfig::default();
        let a = World::generate(&c, 1).unwrap();
        let b = World::generate(&c, 1).unwrap();
        let d = World::generate(&c, 2).unwrap();
        assert_eq!(a.statics, b.statics);
        assert_ne!(a.statics, d.statics);
        assert!(a.statics.iter().any(|o| o.kind == Kind::Building));
        assert!(a.movers.iter().any(|m| m.kind == Kind::Bus || m.kind == Kind::Car));
    }

    #[test]
    fn index_traversal_finds_what_brute_force_finds() {
        let w = World::generate(&TownConfig::default(), 5).unwrap();
        let scene = Scene::of(&w, vec![]);
        let mut stamp = Stamp::default();
        let mut got = Vec::new();
        for k in 0..50 {
            let a = k as f64 * 0.37;
            let dir = [libm::cos(a), libm::sin(a)];
            let origin = [150.0 + k as f64, 120.0];
            scene.cast(origin, dir, 90.0, &mut stamp, &mut got);
            let mut want: Vec<f64> = w
                .statics
                .iter()
                .filter_map(|o| o.intersect(origin, dir))
                .filter(|h| h.enter_m <= 90.0)
                .map(|h| h.enter_m)
                .collect();
            want.sort_by(f64::total_cmp);
            let got_d: Vec<f64> = got.iter().map(|c| c.hit.enter_m).collect();
            assert_eq!(got_d, want);
        }
    }

    fn plates_in_band(w: &World) -> usize {
        w.statics
            .iter()
            .filter(|o| o.kind == Kind::Fence && o.spans(1.2, 2.9) && o.base_m > 1.0)
            .count()
    }

    #[test]
    fn streets_carry_small_details_a_lidar_sees_too() {
        let config = TownConfig { styles: vec![TownStyle::Grid], ..TownConfig::default() };
        let town = World::generate(&config, 7).unwrap();
        let none = TownConfig { detail_gap_m: [200.0, 200.0], ..config.clone() };
        let bare = World::generate(&none, 7).unwrap();
        let small = |w: &World, kind: Kind, below_m: f64| {
            w.statics.iter().filter(|o| o.kind == kind && o.top_m <= below_m).count()
        };
        // Sign plates (fences of 0.6 m), bins and racks (bollards taller than 0.9 m), railings.
        let plates = town.statics.iter().filter(|o| o.kind == Kind::Fence && o.base_m > 1.0);
        assert!(plates.count() > 10);
        assert!(small(&town, Kind::Bollard, 1.0) > small(&bare, Kind::Bollard, 1.0) + 20);
        assert!(small(&town, Kind::Fence, 1.1) > small(&bare, Kind::Fence, 1.1) + 10);
        // Drawn from their own stream: the rest of the town is the same without them.
        let buildings = |w: &World| w.statics.iter().filter(|o| o.kind == Kind::Building).count();
        assert_eq!(buildings(&town), buildings(&bare));
        // Sign posts and plates reach the lidar's labelling band (1.2-2.9 m above the ground).
        assert!(town.statics.iter().filter(|o| o.kind == Kind::Pole).any(|o| o.top_m < 3.5));
        assert!(plates_in_band(&town) > 10);
    }

    #[test]
    fn bad_town_configs_name_the_field() {
        let c = TownConfig { blocks: 0, ..TownConfig::default() };
        assert!(World::generate(&c, 1).unwrap_err().to_string().contains("town.blocks"));
        let c = TownConfig { road_width_m: [f64::NAN, 3.0], ..TownConfig::default() };
        assert!(c.validate().unwrap_err().to_string().contains("road_width"));
    }
}
