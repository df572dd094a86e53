//! Figures like the paper's: Fig. 2 (Cartesian radar with the lidar points over it, and the
//! label map), Fig. 3 (raw radar), Fig. 5 (detectors side by side, segmentation by gamma).
//! Each returns RGBA bytes with their size, so the CLI writes PNGs and the browser draws them.
//! Also the plan of a simulated town with its drive's route.

use crate::error::Result;
use crate::geometry::{CartesianGrid, CartesianMap, PolarScan, PolarToCartesian};
use crate::render::{self, Colormap};
use crate::sim::lidar::LidarConfig;
use crate::sim::world::{Object, Vec2, World};

/// Colour of cells beyond the radar's reach (the demo's panel colour).
pub const OUTSIDE_RGBA: [u8; 4] = [27, 30, 35, 255];

/// An RGBA picture.
#[derive(Debug, Clone)]
pub struct Picture {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// RGBA bytes.
    pub rgba: Vec<u8>,
}

impl Picture {
    /// Encodes as PNG.
    pub fn png(&self) -> Result<Vec<u8>> {
        render::png_rgba(self.width, self.height, &self.rgba)
    }

    /// Paints the cells beyond the radar's reach (`inside` false, the map's corners) in the
    /// panel colour: they carry no measurement, and a prediction drawn there would mislead.
    pub fn mask_outside(mut self, inside: &[bool]) -> Self {
        if inside.len() == self.width * self.height {
            for (px, &keep) in self.rgba.chunks_exact_mut(4).zip(inside) {
                if !keep {
                    px.copy_from_slice(&OUTSIDE_RGBA);
                }
            }
        }
        self
    }

    /// Side by side with a 6-pixel gap.
    pub fn row(pictures: &[Picture]) -> Result<Picture> {
        let parts: Vec<(usize, usize, &[u8])> =
            pictures.iter().map(|p| (p.width, p.height, p.rgba.as_slice())).collect();
        let (width, height, rgba) = render::hstack(&parts, 6, [40, 40, 40, 255])?;
        Ok(Picture { width, height, rgba })
    }
}

/// The scan resampled to the Cartesian grid, in grey.
pub fn cartesian_radar(sampler: &PolarToCartesian, scan: &PolarScan) -> Result<Picture> {
    let cart = sampler.sample_scan(scan)?;
    let g = sampler.cartesian;
    Ok(Picture {
        width: g.width,
        height: g.height,
        rgba: render::colorize(&cart, Colormap::Greys, 0.0, 1.0)?,
    }
    .mask_outside(&sampler.inside))
}

/// The polar scan as an image (azimuth down, range right).
pub fn polar_radar(scan: &PolarScan) -> Result<Picture> {
    Ok(Picture {
        width: scan.grid().range_bins,
        height: scan.grid().azimuths,
        rgba: render::colorize(scan.values(), Colormap::Greys, 0.0, 1.0)?,
    })
}

/// Fig. 2, left: the Cartesian radar with the lidar points (red) over it.
pub fn radar_with_lidar(
    sampler: &PolarToCartesian,
    scan: &PolarScan,
    points: &[[f32; 2]],
) -> Result<Picture> {
    let mut p = cartesian_radar(sampler, scan)?;
    let g: CartesianGrid = sampler.cartesian;
    // Lidar points beyond the radar's reach are drawn too: the lidar sees farther.
    for q in points {
        if let Some((r, c)) = g.cell_of(q[0] as f64, q[1] as f64) {
            let k = (r * g.width + c) * 4;
            p.rgba[k..k + 4].copy_from_slice(&[230, 30, 30, 255]);
        }
    }
    Ok(p)
}

/// Fig. 2, right: the partial labels (occupied white, free black, partial dark grey,
/// unobserved light grey).
pub fn label_map(labels: &CartesianMap<u8>, observability: &CartesianMap<u8>) -> Result<Picture> {
    labels.ensure_grid("observability", observability)?;
    let grid = labels.grid();
    Ok(Picture {
        width: grid.width,
        height: grid.height,
        rgba: render::labels_rgba(labels, observability)?,
    })
}

/// A binary map: occupied white, free black.
pub fn binary_map(occupied: &CartesianMap<u8>) -> Result<Picture> {
    let grid = occupied.grid();
    let rgba = occupied
        .iter()
        .flat_map(|&o| if o > 0 { [255, 255, 255, 255] } else { [0, 0, 0, 255] })
        .collect();
    Ok(Picture { width: grid.width, height: grid.height, rgba })
}

/// A continuous map through a colour map.
pub fn heat_map(
    grid: &CartesianGrid,
    values: &[f32],
    map: Colormap,
    vmin: f32,
    vmax: f32,
) -> Result<Picture> {
    crate::error::ensure_len("map", values.len(), grid.len(), "height x width")?;
    Ok(Picture {
        width: grid.width,
        height: grid.height,
        rgba: render::colorize(values, map, vmin, vmax)?,
    })
}

/// Colour of map cells no frame has moved from the prior.
pub const UNKNOWN_RGBA: [u8; 4] = [58, 72, 104, 255];

/// A map fused over a drive, north up: p in grey (white occupied, black free), cells still at
/// the prior in [`UNKNOWN_RGBA`], cells outside `region` in the panel colour, and the drive's
/// `trail` (map cells of its poses) in red.
pub fn fused_map(
    grid: &CartesianGrid,
    p: &[f32],
    known: &[bool],
    region: &[bool],
    trail: &[(usize, usize)],
) -> Result<Picture> {
    crate::error::ensure_len("known", known.len(), p.len(), "one per cell")?;
    let mut picture = heat_map(grid, p, Colormap::Greys, 0.0, 1.0)?;
    for (px, &k) in picture.rgba.chunks_exact_mut(4).zip(known) {
        if !k {
            px.copy_from_slice(&UNKNOWN_RGBA);
        }
    }
    let mut picture = picture.mask_outside(region);
    for &(r, c) in trail {
        if r < grid.height && c < grid.width {
            let k = 4 * (r * grid.width + c);
            picture.rgba[k..k + 4].copy_from_slice(&[230, 60, 50, 255]);
        }
    }
    Ok(picture)
}

/// Where a fused map is right and wrong about the truth, cell by cell (a planner's view):
/// truly occupied cells the map calls free in red (what a planner would drive into), called
/// occupied in green, left unknown in amber; free cells it calls occupied in magenta, free in
/// dark grey; never updated in [`UNKNOWN_RGBA`]; outside `region` in the panel colour.
/// Occupied means `p > occupied`, free `p < free`.
pub fn map_errors(
    truth: &CartesianMap<u8>,
    p: &[f32],
    known: &[bool],
    region: &[bool],
    (occupied, free): (f32, f32),
) -> Result<Picture> {
    let grid = truth.grid();
    crate::error::ensure_len("p", p.len(), grid.len(), "one per cell of the truth's grid")?;
    crate::error::ensure_len("known", known.len(), grid.len(), "one per cell")?;
    let rgba = truth
        .iter()
        .zip(p)
        .zip(known)
        .flat_map(|((&t, &p), &k)| {
            let (occ, fr) = (k && p > occupied, k && p < free);
            match (t > 0, occ, fr) {
                (true, _, true) => [230, 60, 50, 255],
                (true, true, _) => [60, 200, 90, 255],
                (true, ..) => [220, 170, 40, 255],
                (false, true, _) => [200, 80, 200, 255],
                (false, _, true) => [70, 70, 70, 255],
                _ if !k => UNKNOWN_RGBA,
                _ => [120, 120, 120, 255],
            }
        })
        .collect();
    Ok(Picture { width: grid.width, height: grid.height, rgba }.mask_outside(region))
}

/// A town from above, north up, `cell_m` metres per pixel: what stands in the truth band in
/// white, what is lower (kerbs, roundabout islands' kerbs) in grey, and the drive's `route`
/// (poses in the town frame) in red, its start marked green.
pub fn town_plan(
    world: &World,
    lidar: &LidarConfig,
    route: &[Vec2],
    cell_m: f64,
) -> Result<Picture> {
    let [x0, y0, x1, y1] = world.extent;
    let (width, height) =
        (((x1 - x0) / cell_m).ceil() as usize, ((y1 - y0) / cell_m).ceil() as usize);
    let grid = CartesianGrid::new(height, width, cell_m)?;
    let centre = [0.5 * (x0 + x1), 0.5 * (y0 + y1)];
    let objects: Vec<&Object> = world.statics.iter().collect();
    // Heading north puts north up and east right (the frame's forward and right).
    let north = std::f64::consts::FRAC_PI_2;
    let tall = crate::sim::lidar::truth(lidar, &objects, centre, north, &grid);
    let low_band = LidarConfig { truth_band_m: [0.0, lidar.truth_band_m[0]], ..lidar.clone() };
    let low = crate::sim::lidar::truth(&low_band, &objects, centre, north, &grid);
    let mut rgba: Vec<u8> = tall
        .iter()
        .zip(&low)
        .flat_map(|(&t, &l)| {
            if t > 0 {
                [235, 235, 235, 255]
            } else if l > 0 {
                [120, 120, 120, 255]
            } else {
                [20, 22, 26, 255]
            }
        })
        .collect();
    let mut dot = |p: Vec2, colour: [u8; 4], radius: i64| {
        let (c, r) = ((p[0] - x0) / cell_m, (y1 - p[1]) / cell_m);
        for dr in -radius..=radius {
            for dc in -radius..=radius {
                let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                if rr >= 0 && cc >= 0 && (rr as usize) < height && (cc as usize) < width {
                    let k = 4 * (rr as usize * width + cc as usize);
                    rgba[k..k + 4].copy_from_slice(&colour);
                }
            }
        }
    };
    for &p in route {
        dot(p, [230, 60, 50, 255], 1);
    }
    if let Some(&start) = route.first() {
        dot(start, [60, 200, 90, 255], 4);
    }
    Ok(Picture { width, height, rgba })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_errors_colour_each_cell_by_what_the_map_says_of_the_truth() {
        // Two rows of three cells: the truth occupied along the first.
        let grid = CartesianGrid::new(2, 3, 1.0).unwrap();
        let truth = CartesianMap::new(grid, vec![1, 1, 1, 0, 0, 0]).unwrap();
        let p = [0.1, 0.9, 0.5, 0.9, 0.1, 0.5];
        let known = [true, true, true, true, true, false];
        let pic = map_errors(&truth, &p, &known, &[true; 6], (0.65, 0.196)).unwrap();
        let px: Vec<&[u8]> = pic.rgba.chunks_exact(4).collect();
        assert_eq!(px[0], [230, 60, 50, 255], "occupied called free: red");
        assert_eq!(px[1], [60, 200, 90, 255], "occupied called occupied: green");
        assert_eq!(px[2], [220, 170, 40, 255], "occupied left unknown: amber");
        assert_eq!(px[3], [200, 80, 200, 255], "free called occupied: magenta");
        assert_eq!(px[4], [70, 70, 70, 255]);
        assert_eq!(px[5], UNKNOWN_RGBA);
        assert!(map_errors(&truth, &p[1..], &known, &[true; 6], (0.65, 0.196)).is_err());
    }

    #[test]
    fn cells_beyond_the_radars_reach_are_painted_as_outside() {
        let sampler = PolarToCartesian::new(
            crate::geometry::PolarGrid::new(16, 10, 1.0).unwrap(),
            CartesianGrid::new(30, 30, 1.0).unwrap(),
        );
        let p = heat_map(&sampler.cartesian, &[1.0; 900], Colormap::Greys, 0.0, 1.0)
            .unwrap()
            .mask_outside(&sampler.inside);
        assert_eq!(&p.rgba[0..4], &OUTSIDE_RGBA, "a corner");
        let centre = (15 * 30 + 15) * 4;
        assert_ne!(&p.rgba[centre..centre + 4], &OUTSIDE_RGBA, "the centre");
    }
}
