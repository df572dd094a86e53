//! What the world is made of: object kinds and their radar / lidar materials, convex
//! footprints with base and top heights and their ray intersection, and moving objects.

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
