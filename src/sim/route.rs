//! The ego vehicle's route through a town: along open streets, round roundabouts clockwise,
//! never into an island, a building or a closed street, and its pose at any time.

use super::Pose;
use super::rng::SimRng;
use super::world::{Vec2, World};

/// The route of a drive: corner points along streets, driven at constant speed.
#[derive(Debug, Clone)]
pub(super) struct Route {
    points: Vec<Vec2>,
    cumulative_m: Vec<f64>,
    speed_mps: f64,
}

impl Route {
    pub(super) fn new(world: &World, rng: &mut SimRng, speed_mps: f64, length_m: f64) -> Self {
        let (xs, ys) = world.junctions();
        let (nx, ny) = (xs.len() as i64, ys.len() as i64);
        let (mut i, mut j) =
            (1 + rng.below(nx as u64 - 2) as i64, 1 + rng.below(ny as u64 - 2) as i64);
        let dirs = [(1i64, 0i64), (0, 1), (-1, 0), (0, -1)];
        let mut d = rng.below(4) as usize;
        let mut nodes = vec![(i, j, d)];
        let mut travelled = 0.0;
        while travelled < length_m + 200.0 && nodes.len() < 10_000 {
            let roll = rng.uniform();
            let mut nd = if roll < 0.5 {
                d
            } else if roll < 0.75 {
                (d + 1) % 4
            } else {
                (d + 3) % 4
            };
            let drivable = |i: i64, j: i64, nd: usize| {
                let (ti, tj) = (i + dirs[nd].0, j + dirs[nd].1);
                ti >= 0
                    && tj >= 0
                    && ti < nx
                    && tj < ny
                    && world.is_open((i as usize, j as usize), (ti as usize, tj as usize))
            };
            for _ in 0..4 {
                if drivable(i, j, nd) && nd != (d + 2) % 4 {
                    break;
                }
                nd = (nd + 1) % 4;
            }
            if !drivable(i, j, nd) {
                nd = (d + 2) % 4;
            }
            let (ni, nj) = (i + dirs[nd].0, j + dirs[nd].1);
            travelled +=
                (xs[ni as usize] - xs[i as usize]).abs() + (ys[nj as usize] - ys[j as usize]).abs();
            i = ni;
            j = nj;
            d = nd;
            nodes.push((i, j, d));
        }
        // Lane offsets: keep left (UK traffic), a quarter of the road from the centre line, or
        // closer to it where parked cars (their inner side up to 2 m from the kerb) leave less.
        let segments: Vec<(Vec2, Vec2, Vec2)> = nodes
            .windows(2)
            .map(|w| {
                let ((i0, j0, _), (i1, j1, dd)) = (w[0], w[1]);
                let (a, b) =
                    ([xs[i0 as usize], ys[j0 as usize]], [xs[i1 as usize], ys[j1 as usize]]);
                let horizontal = dirs[dd].1 == 0;
                let sign = if horizontal { dirs[dd].0 as f64 } else { dirs[dd].1 as f64 };
                let half = world.half_road_m(horizontal, if horizontal { a[1] } else { a[0] });
                let off = sign * (0.5 * half).min(half - 3.3).max(0.0);
                let shift = if horizontal { [0.0, off] } else { [off, 0.0] };
                let heading = [dirs[dd].0 as f64, dirs[dd].1 as f64];
                ([a[0] + shift[0], a[1] + shift[1]], [b[0] + shift[0], b[1] + shift[1]], heading)
            })
            .collect();
        let roundabout = |k: usize| world.roundabout_at((nodes[k].0 as usize, nodes[k].1 as usize));
        let mut points = Vec::with_capacity(segments.len() * 2);
        for (s, &(a, b, u)) in segments.iter().enumerate() {
            // Segment s runs from node s to node s + 1; at a roundabout it stops on the circle.
            let (mut a, mut b) = (a, b);
            if let Some(r) = roundabout(s) {
                let d = r.drive_radius_m();
                a = [a[0] + u[0] * d, a[1] + u[1] * d];
            }
            points.push(a);
            if let Some(r) = roundabout(s + 1) {
                let d = r.drive_radius_m();
                b = [b[0] - u[0] * d, b[1] - u[1] * d];
                points.push(b);
                if let Some(&(na, _, nu)) = segments.get(s + 1) {
                    circle_clockwise(
                        r.centre,
                        b,
                        [na[0] + nu[0] * d, na[1] + nu[1] * d],
                        &mut points,
                    );
                }
            } else {
                points.push(b);
            }
        }
        // Bend the route with the town: corners densified to 2 m steps first, so it follows
        // the curve of its street.
        let warp = world.warp;
        let points = if warp.is_identity() {
            points
        } else {
            let mut dense = Vec::with_capacity(points.len() * 8);
            for w in points.windows(2) {
                let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
                let n = ((d / 2.0).ceil() as usize).max(1);
                for k in 0..n {
                    let t = k as f64 / n as f64;
                    dense.push(warp.apply([
                        w[0][0] + (w[1][0] - w[0][0]) * t,
                        w[0][1] + (w[1][1] - w[0][1]) * t,
                    ]));
                }
            }
            dense.push(warp.apply(*points.last().expect("a route has points")));
            dense
        };
        let mut cumulative_m = vec![0.0];
        for w in points.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            cumulative_m.push(cumulative_m.last().unwrap() + d);
        }
        Self { points, cumulative_m, speed_mps }
    }

    pub(super) fn pose(&self, t_s: f64) -> Pose {
        let total = *self.cumulative_m.last().unwrap();
        let s = (self.speed_mps * t_s).clamp(0.0, total);
        let k = self.cumulative_m.partition_point(|&c| c <= s).clamp(1, self.points.len() - 1);
        let (a, b) = (self.points[k - 1], self.points[k]);
        let seg = self.cumulative_m[k] - self.cumulative_m[k - 1];
        let f = if seg > 1e-9 { (s - self.cumulative_m[k - 1]) / seg } else { 0.0 };
        // Segments of zero length (lane changes at corners) take the next segment's heading.
        let mut kk = k;
        while kk + 1 < self.points.len()
            && (self.cumulative_m[kk] - self.cumulative_m[kk - 1]) < 1e-9
        {
            kk += 1;
        }
        let (ha, hb) = (self.points[kk - 1], self.points[kk]);
        Pose {
            x_m: a[0] + f * (b[0] - a[0]),
            y_m: a[1] + f * (b[1] - a[1]),
            heading_rad: libm::atan2(hb[1] - ha[1], hb[0] - ha[0]),
        }
    }
}

/// Points every ~2 m along the clockwise arc about `centre` from `entry` to `exit` (both left
/// out), the radius blended between theirs: how a car keeping left goes round a roundabout,
/// a U-turn included (nearly the whole circle).
fn circle_clockwise(centre: Vec2, entry: Vec2, exit: Vec2, out: &mut Vec<Vec2>) {
    let polar = |p: Vec2| {
        (
            (p[0] - centre[0]).hypot(p[1] - centre[1]),
            libm::atan2(p[1] - centre[1], p[0] - centre[0]),
        )
    };
    let ((r0, a0), (r1, a1)) = (polar(entry), polar(exit));
    let sweep = (a0 - a1).rem_euclid(std::f64::consts::TAU);
    let steps = ((sweep * 0.5 * (r0 + r1) / 2.0).ceil() as usize).max(1);
    for k in 1..steps {
        let t = k as f64 / steps as f64;
        let (r, a) = (r0 + (r1 - r0) * t, a0 - sweep * t);
        out.push([centre[0] + r * libm::cos(a), centre[1] + r * libm::sin(a)]);
    }
}
