//! The exports robotics users load: ROS `map_server`'s PGM + YAML pair and a
//! `nav_msgs/OccupancyGrid`-shaped JSON ([`OccupancyGrid`]), in ROS's layout (row 0 at the
//! origin, the south-west corner).

use super::Mapper;
use crate::error::{Error, Result};

/// `map_server`'s default thresholds: occupied above 0.65, free below 0.196.
pub const ROS_OCCUPIED_THRESH: f32 = 0.65;

/// See [`ROS_OCCUPIED_THRESH`].
pub const ROS_FREE_THRESH: f32 = 0.196;

impl Mapper {
    /// The map as ROS's `nav_msgs/OccupancyGrid` (row 0 at the origin, the south-west corner;
    /// `-1` unknown, else the occupancy in percent).
    pub fn to_occupancy_grid(&self, frame_id: &str) -> OccupancyGrid {
        let cfg = &self.config;
        let known = self.known();
        let p = self.probability();
        let mut data = Vec::with_capacity(p.len());
        for row in (0..cfg.height).rev() {
            for col in 0..cfg.width {
                let k = row * cfg.width + col;
                data.push(if known[k] { (p[k] * 100.0).round() as i8 } else { -1 });
            }
        }
        OccupancyGrid {
            header: Header { frame_id: frame_id.to_string() },
            info: MapMetaData {
                resolution: cfg.cell_size_m,
                width: cfg.width,
                height: cfg.height,
                origin: RosPose {
                    position: [cfg.origin_m[0], cfg.origin_m[1], 0.0],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                },
            },
            data,
        }
    }

    /// The map as `map_saver` writes it (trinary PGM: occupied 0, free 254, unknown 205) and
    /// the YAML `map_server` reads beside it, naming `image`: a path of letters, digits and
    /// `. _ - /` (written into the YAML as a plain scalar, so that no name can add a key).
    pub fn to_map_server(
        &self,
        image: &str,
        occupied_thresh: f32,
        free_thresh: f32,
    ) -> Result<(Vec<u8>, String)> {
        let plain = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-' | '/');
        let starts_well =
            image.starts_with(|c: char| c.is_ascii_alphanumeric() || "._/".contains(c));
        if image.is_empty() || image.len() > 255 || !starts_well || !image.chars().all(plain) {
            return Err(Error::param(
                "image",
                "1 to 255 of letters, digits and . _ - / (not starting with -)",
                format!("{image:?}"),
            ));
        }
        let cfg = &self.config;
        let known = self.known();
        let pixels: Vec<u8> = self
            .probability()
            .iter()
            .zip(&known)
            .map(|(&p, &k)| match () {
                _ if !k => 205,
                _ if p > occupied_thresh => 0,
                _ if p < free_thresh => 254,
                _ => 205,
            })
            .collect();
        let mut pgm =
            format!("P5\n# radar-ism map\n{} {}\n255\n", cfg.width, cfg.height).into_bytes();
        pgm.extend_from_slice(&pixels);
        let yaml = format!(
            "image: {image}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {occupied_thresh}\nfree_thresh: {free_thresh}\n",
            cfg.cell_size_m, cfg.origin_m[0], cfg.origin_m[1]
        );
        Ok((pgm, yaml))
    }
}

/// `nav_msgs/OccupancyGrid`, as JSON (`rosbridge`'s field names).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OccupancyGrid {
    /// `std_msgs/Header` (the frame only).
    pub header: Header,
    /// `nav_msgs/MapMetaData`.
    pub info: MapMetaData,
    /// Row-major from the origin: -1 unknown, 0..100 occupancy in percent.
    pub data: Vec<i8>,
}

/// `std_msgs/Header`'s frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Header {
    /// The frame the map is in (e.g. `map`).
    pub frame_id: String,
}

/// `nav_msgs/MapMetaData`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MapMetaData {
    /// Metres per cell.
    pub resolution: f64,
    /// Cells along X.
    pub width: usize,
    /// Cells along Y.
    pub height: usize,
    /// The pose of cell (0, 0)'s corner.
    pub origin: RosPose,
}

/// `geometry_msgs/Pose` as position `[x, y, z]` and quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RosPose {
    /// Position (m).
    pub position: [f64; 3],
    /// Orientation (identity: the map is axis-aligned with the world).
    pub orientation: [f64; 4],
}
