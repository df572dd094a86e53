//! The town's layout and its generation ([`World::generate`]): streets and junctions, closed
//! street segments, roundabouts and their islands, street details and the blocks of buildings,
//! walls, parked cars and furniture between the streets, and the movers on the roads.

use super::scene::GridIndex;
use super::{Kind, Mover, Object, TownConfig, TownStyle, Vec2, World};
use crate::error::Result;
use crate::sim::rng::SimRng;

/// A street: its centre line at `centre` along X (horizontal) or Y, and its road width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Street {
    pub(super) horizontal: bool,
    pub(super) centre: f64,
    pub(super) road_m: f64,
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
