//! The scene of one moment and its ray casting: a uniform-grid spatial index over the static
//! objects, the crossings of a ray with every object it meets, and the per-cast stamp that
//! visits each object once.

use super::{Object, RayHit, Vec2, World};

const CELL_M: f64 = 8.0;

/// A uniform grid over the town listing the static objects touching each cell.
#[derive(Debug, Clone)]
pub(super) struct GridIndex {
    origin: Vec2,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<u32>>,
}

impl GridIndex {
    pub(super) fn new(objects: &[Object], extent: [f64; 4]) -> Self {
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
    pub(super) world: &'a World,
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
