//! The 2.5D world: a procedurally generated town of convex footprints with base and top heights
//! and radar / lidar materials, moving traffic and pedestrians, the ego vehicle's route, and a
//! uniform-grid spatial index for fast 2D ray casting. A town is laid out on blocks and bent
//! by a [`Warp`] of its [`TownStyle`] (straight grid, oblique junctions, curved streets, street
//! canyons, suburbs, or the held-out organic layout), so streets meet at any angle and
//! buildings stand at their road's local angle.
//!
//! Everything is a pure function of the town seed and the time, so any frame of any drive can be
//! generated directly (random access for on-the-fly training).
//!
//! It is split by concept: `objects` (what an object is, its material and
//! shape, movers), the town's configuration and layout styles ([`TownConfig`], [`TownStyle`],
//! [`Warp`]), the layout's generation ([`World::generate`]: streets, closures, roundabouts,
//! blocks) and the scene with its spatial index and ray casting ([`Scene`]).

mod layout;
mod objects;
mod scene;
mod town;

pub use layout::{Closure, Roundabout};
pub use objects::{Kind, Material, Mover, Object, RayHit, Vec2};
pub use scene::{Crossing, Scene, Stamp};
pub use town::{TownConfig, TownStyle, Warp};

use self::layout::Street;
use self::scene::GridIndex;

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

impl World {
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
