//! What the world sends back: per-ray profiles of diffuse and specular power from extended
//! objects and ground clutter, point scatterers (thin objects and the dominant glints on solid
//! faces) with their facade texture, each attenuated by what lies in its line of sight.

use super::beam::Sweep;
use super::{Radar, db};
use crate::sim::rng::{self, SimRng};
use crate::sim::world::{Crossing, Kind, Object, Scene, Stamp, Vec2};

pub(super) fn is_point_scatterer(kind: Kind) -> bool {
    matches!(kind, Kind::Pole | Kind::Bollard | Kind::Trunk | Kind::Pedestrian)
}

/// Solid, man-made faces, which carry dominant scatterers (corners, frames, fittings).
fn has_glints(kind: Kind) -> bool {
    matches!(
        kind,
        Kind::Building
            | Kind::Wall
            | Kind::Fence
            | Kind::ParkedCar
            | Kind::Car
            | Kind::Van
            | Kind::Bus
    )
}

/// Seed of an object's own properties (its dominant scatterers, its facade's texture): a hash
/// of its footprint and kind, so they stay with the object from frame to frame.
fn object_seed(object: &Object) -> u64 {
    object
        .footprint
        .iter()
        .fold(object.kind as u64, |h, v| rng::mix(h ^ v[0].to_bits()).wrapping_add(v[1].to_bits()))
}

/// The power gain (log-normal, mean 1, `spread_db` one standard deviation) of the piece of a
/// face, `piece_m` long, holding `point`: the face is told apart by its outward `normal`, the
/// piece by its position along the face.
pub(super) fn facade_gain(
    seed: u64,
    point: Vec2,
    normal: Vec2,
    spread_db: f64,
    piece_m: f64,
) -> f64 {
    let along = point[0] * -normal[1] + point[1] * normal[0];
    let piece = libm::floor(along / piece_m) as i64;
    let face = ((libm::atan2(normal[1], normal[0]) * 64.0 / std::f64::consts::PI).round() as i64)
        .rem_euclid(128);
    let mut rng = SimRng::new(rng::mix(seed ^ (face as u64) << 48 ^ piece as u64));
    let s = spread_db * std::f64::consts::LN_10 / 10.0;
    libm::exp(s * rng.normal() - 0.5 * s * s)
}

/// A dominant scatterer on an object's face: where it is and the face's outward normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Glint {
    pub(super) point: Vec2,
    pub(super) normal: Vec2,
}

/// The dominant scatterers of `object` with their relative cross-sections (log-normal, mean 1):
/// along each edge of the footprint, spaced `spacing_m` apart on average. They are a property
/// of the object, not of the scan: drawn from a seed made of its footprint, so the same facade
/// shows the same bright points from frame to frame as a real one does.
pub(super) fn glints(object: &Object, spacing_m: f64, spread_db: f64) -> Vec<(Glint, f64)> {
    let n = object.footprint.len();
    let mut out = Vec::new();
    if n < 2 {
        return out;
    }
    let mut rng = SimRng::new(rng::mix(object_seed(object)));
    // ln(10)/10 converts dB to nepers; the mean of a log-normal is exp(mu + s^2/2).
    let s = spread_db * std::f64::consts::LN_10 / 10.0;
    for k in 0..n {
        let (a, b) = (object.footprint[k], object.footprint[(k + 1) % n]);
        let e = [b[0] - a[0], b[1] - a[1]];
        let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
        if len < 1e-6 {
            continue;
        }
        let normal = [e[1] / len, -e[0] / len];
        let mut u = rng.range(0.0, spacing_m);
        while u < len {
            let f = u / len;
            let point = [a[0] + f * e[0] + 0.05 * normal[0], a[1] + f * e[1] + 0.05 * normal[1]];
            let rcs = libm::exp(s * rng.normal() - 0.5 * s * s);
            out.push((Glint { point, normal }, rcs));
            u += spacing_m * rng.range(0.5, 1.5);
        }
    }
    out
}

/// Scratch for casting lines of sight.
#[derive(Default)]
struct LineOfSight<'s> {
    stamp: Stamp,
    crossings: Vec<Crossing<'s>>,
}

impl Radar {
    /// Per-ray profiles of diffuse and specular power from extended objects (their faces, or
    /// foliage through its depth, each passing some power on to the next), and ground clutter
    /// up to the first blocking object.
    pub(super) fn ray_returns(&self, scene: &Scene<'_>, s: &Sweep) -> (Vec<f64>, Vec<f64>) {
        let cfg = &self.config;
        let art = cfg.artefacts;
        let (b_n, rpa, rays, ray_step, max_m, k_sys, origin) =
            (s.b_n, s.rpa, s.rays, s.ray_step, s.max_m, s.k_sys, s.origin);
        let mut diffuse = vec![0.0f64; rays * b_n];
        let mut specular = vec![0.0f64; rays * b_n];
        let mut stamp = Stamp::default();
        let mut crossings: Vec<Crossing<'_>> = Vec::new();
        for j in 0..rays {
            let dir = s.to_world(s.ray_angle(j));
            scene.cast(origin, dir, max_m, &mut stamp, &mut crossings);
            let (dp, sp) =
                (&mut diffuse[j * b_n..(j + 1) * b_n], &mut specular[j * b_n..(j + 1) * b_n]);
            let mut transmission = 1.0f64;
            for c in crossings.iter().filter(|c| !is_point_scatterer(c.object.kind)) {
                if c.hit.inside || c.hit.enter_m < 0.5 {
                    continue;
                }
                let m = c.object.kind.material();
                let r = c.hit.enter_m;
                // Surface seen by this ray's angular sector, and the incidence law.
                let cos_i = -(c.hit.normal[0] * dir[0] + c.hit.normal[1] * dir[1]);
                let cos_i = cos_i.clamp(0.0, 1.0);
                let width = r * ray_step;
                let t2 = transmission
                    * transmission
                    * self.elevation_gain(c.object.base_m, c.object.top_m, r);
                let r4 = r * r * r * r;
                if m.volume {
                    // Foliage scatters through its depth.
                    let depth = (c.hit.exit_m - r).max(0.3);
                    let steps = ((depth / self.grid.bin_size_m).ceil() as usize).clamp(1, 40);
                    for s in 0..steps {
                        let rr = r + (s as f64 + 0.5) * depth / steps as f64;
                        let p = k_sys * m.reflectivity * width * (depth / steps as f64) * t2
                            / (rr * rr * rr * rr);
                        self.deposit(dp, rr, p);
                    }
                } else {
                    let texture = if cfg.facade_texture_db > 0.0 && has_glints(c.object.kind) {
                        let hit = [origin[0] + r * dir[0], origin[1] + r * dir[1]];
                        facade_gain(
                            object_seed(c.object),
                            hit,
                            c.hit.normal,
                            cfg.facade_texture_db,
                            cfg.facade_texture_m,
                        )
                    } else {
                        1.0
                    };
                    let reflectivity = m.reflectivity * texture;
                    let pd = k_sys * reflectivity * (1.0 - m.specularity) * cos_i * width * t2 / r4;
                    let ps = k_sys
                        * reflectivity
                        * m.specularity
                        * 6.0
                        * libm::pow(cos_i, 20.0)
                        * width
                        * t2
                        / r4;
                    self.deposit(dp, r, pd);
                    self.deposit(sp, r, ps);
                    if cfg.surface_depth_m > 0.0 {
                        for (k, w) in [(0.5, 0.35), (1.0, 0.2), (1.6, 0.1)] {
                            self.deposit(dp, r + k * cfg.surface_depth_m, (pd + 0.3 * ps) * w);
                        }
                    }
                }
                if !art.second_returns {
                    break;
                }
                let low = c.object.top_m < cfg.height_m - 0.2;
                let t = if low {
                    m.radar_transmission + (1.0 - m.radar_transmission) * cfg.overpass
                } else {
                    m.radar_transmission
                };
                transmission *= t;
                if transmission < 1e-4 {
                    break;
                }
            }
            // Ground clutter: falls with R^4 (grazing angle and spreading), stops where blocked.
            let first_block = crossings
                .iter()
                .find(|c| {
                    !is_point_scatterer(c.object.kind)
                        && c.object.kind.material().radar_transmission < 0.5
                })
                .map(|c| c.hit.enter_m)
                .unwrap_or(f64::INFINITY);
            let clutter10 = db(cfg.clutter_db_at_10m) / rpa as f64;
            for (b, d) in dp.iter_mut().enumerate() {
                if self.grid.range_m(b).max(2.0) > first_block {
                    break;
                }
                *d += clutter10 * self.clutter_falloff[b] * self.grid.bin_size_m / 0.3;
            }
        }

        (diffuse, specular)
    }

    /// Point scatterers as (azimuth, range, power before the beam's gain), each attenuated by
    /// what lies in its line of sight: thin objects (poles, trunks, bollards, people) and the
    /// dominant scatterers on solid faces ([`RadarConfig::glint_spacing_m`]).
    pub(super) fn point_returns(&self, scene: &Scene<'_>, s: &Sweep) -> Vec<(f64, f64, f64)> {
        let cfg = &self.config;
        let (max_m, k_sys, origin) = (s.max_m, s.k_sys, s.origin);
        let mut sight = LineOfSight::default();
        let mut points: Vec<(f64, f64, f64)> = Vec::new();
        for o in scene.objects().filter(|o| is_point_scatterer(o.kind)) {
            let c = o.centroid();
            let Some((az, r, t2)) = self.seen(scene, s, c, &mut sight) else { continue };
            let m = o.kind.material();
            let b = o.bbox();
            let size = (b[2] - b[0]).max(b[3] - b[1]);
            let p = k_sys
                * m.reflectivity
                * size
                * 0.5
                * t2
                * self.elevation_gain(o.base_m, o.top_m, r)
                / (r * r * r * r);
            if p > 1e-3 {
                points.push((az, r, p));
            }
        }
        if cfg.glint_spacing_m > 0.0 {
            let mean = db(cfg.glint_db);
            for o in scene.objects().filter(|o| has_glints(o.kind)) {
                for (g, rcs) in glints(o, cfg.glint_spacing_m, cfg.glint_spread_db) {
                    let d = [g.point[0] - origin[0], g.point[1] - origin[1]];
                    // Only faces turned towards the sensor, within reach.
                    if d[0] * g.normal[0] + d[1] * g.normal[1] >= 0.0 {
                        continue;
                    }
                    if d[0].abs() > max_m || d[1].abs() > max_m {
                        continue;
                    }
                    let Some((az, r, t2)) = self.seen(scene, s, g.point, &mut sight) else {
                        continue;
                    };
                    let p = k_sys * mean * rcs * t2 * self.elevation_gain(o.base_m, o.top_m, r)
                        / (r * r * r * r);
                    if p > 1e-3 {
                        points.push((az, r, p));
                    }
                }
            }
        }
        points
    }

    /// Where a point lies for the sensor (azimuth, range) and the two-way transmission of
    /// everything between, or `None` out of reach.
    fn seen<'s>(
        &self,
        scene: &'s Scene<'_>,
        s: &Sweep,
        point: Vec2,
        sight: &mut LineOfSight<'s>,
    ) -> Option<(f64, f64, f64)> {
        let cfg = &self.config;
        let d = [point[0] - s.origin[0], point[1] - s.origin[1]];
        let r = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if !(1.0..s.max_m).contains(&r) {
            return None;
        }
        let dir = [d[0] / r, d[1] / r];
        let x = dir[0] * s.fwd[0] + dir[1] * s.fwd[1];
        let y = dir[0] * s.right[0] + dir[1] * s.right[1];
        let az = libm::atan2(y, x).rem_euclid(std::f64::consts::TAU);
        scene.cast(s.origin, dir, r - 0.3, &mut sight.stamp, &mut sight.crossings);
        let mut blockers =
            sight.crossings.iter().filter(|c| !is_point_scatterer(c.object.kind) && !c.hit.inside);
        let t = if cfg.artefacts.second_returns {
            blockers.fold(1.0, |t, c| {
                let m = c.object.kind.material();
                let low = c.object.top_m < cfg.height_m - 0.2;
                t * if low {
                    m.radar_transmission + (1.0 - m.radar_transmission) * cfg.overpass
                } else {
                    m.radar_transmission
                }
            })
        } else if blockers.next().is_some() {
            0.0
        } else {
            1.0
        };
        Some((az, r, t * t))
    }
}
