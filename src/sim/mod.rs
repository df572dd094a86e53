//! The simulator that is this project's data set: procedurally generated towns
//! ([`world`]: six layout styles, one held out for the out-of-distribution split), a spinning
//! FMCW radar ([`radar`]) imitating a real sensor drawn per drive ([`SensorConfig`]: Oxford,
//! Boreas or RADIATE bins, gains and compression), rendered at that sensor's native range bins
//! and resampled onto the model's grid exactly as a real scan is, and two roof lidars with the
//! paper's partial labels and the true occupancy ([`lidar`]).
//!
//! A frame is a pure function of `(config, town seed, frame index)`, and a data set of
//! `(split, seed, index)`: training generates frames on the fly, on any number of threads, and the
//! same seed gives the same frame bit for bit natively and in wasm (all randomness through
//! [`rng::SimRng`], all transcendental functions through `libm`). The core has no threads and no
//! file system, so it runs in the browser too.

pub mod lidar;
pub mod radar;
pub mod rng;
pub mod world;

mod config;
mod dataset;
mod route;

pub use config::{SensorConfig, SimConfig};
pub use dataset::{Dataset, Split};

use crate::error::Result;
use crate::geometry::{CartesianMap, PolarGrid, PolarScan};
use crate::navtech::NavtechScan;
use lidar::CellPolar;
use radar::Radar;
use rng::{SimRng, mix};
use route::Route;
use world::World;

/// The ego vehicle's pose in the town frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// East (m).
    pub x_m: f64,
    /// North (m).
    pub y_m: f64,
    /// Heading of forward, counter-clockwise from east (rad).
    pub heading_rad: f64,
}

/// One frame: the radar scan, the lidar labels and the truth, all at one timestamp.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Scan in `[0, 1]` (the 8-bit value / 255) on the model's polar grid.
    pub scan: PolarScan,
    /// The 8-bit scan on the model's polar grid (`scan` x 255, rounded).
    pub scan_bytes: Vec<u8>,
    /// Linear received power before compression (relative to mean noise), on the model's polar
    /// grid (the mean over the native bins pooled into each).
    pub power: Vec<f32>,
    /// The scan as the sensor wrote it, at its native range bins (what a real data set holds).
    pub native: Option<NavtechScan>,
    /// Lidar labels `y` on the Cartesian grid (1 occupied, 0 free).
    pub labels: CartesianMap<u8>,
    /// Observability `o` (0 unobserved, 1 observed, 2 partially observed).
    pub observability: CartesianMap<u8>,
    /// True occupancy (1 where an object spans the truth band).
    pub truth: CartesianMap<u8>,
    /// The lidar returns the labels count as obstacles (the rule's: in-band for the paper's),
    /// sensor frame (x forward, y right).
    pub lidar_points: Vec<[f32; 2]>,
    /// Ego pose.
    pub pose: Pose,
    /// Seconds since the drive began (radar and lidar share it).
    pub timestamp_s: f64,
}

/// One simulated drive: a town, a route, the sensors.
#[derive(Debug, Clone)]
pub struct Simulator {
    config: SimConfig,
    seed: u64,
    world: World,
    route: Route,
    radar: Radar,
    native: PolarGrid,
    cells: CellPolar,
}

impl Simulator {
    /// The drive of `seed` under `config` (validated; errors name the field).
    pub fn new(config: SimConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let world = World::generate(&config.town, mix(seed ^ 0x7057))?;
        let mut rng = SimRng::stream(seed, 1);
        let speed = rng.range(config.ego_speed_mps[0], config.ego_speed_mps[1]);
        let length = speed * config.frames_per_drive as f64 / config.frame_rate_hz;
        let route = Route::new(&world, &mut rng, speed, length);
        let mut sensor_rng = SimRng::stream(seed, 2);
        let (native, radar_config) =
            config.sensor.draw(&config.radar, &config.polar, &mut sensor_rng)?;
        let radar = Radar::new(radar_config, native)?;
        let cells = CellPolar::new(&config.cartesian, config.lidar.label_azimuths);
        Ok(Self { config, seed, world, route, radar, native, cells })
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The town.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Number of frames in the drive.
    pub fn len(&self) -> usize {
        self.config.frames_per_drive
    }

    /// Whether the drive has no frames (never: validation requires one).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The ego pose of frame `index`.
    pub fn pose(&self, index: usize) -> Pose {
        self.route.pose(index as f64 / self.config.frame_rate_hz)
    }

    /// Frame `index` of the drive (any index; past the route's end the vehicle waits).
    pub fn frame(&self, index: usize) -> Frame {
        let (t, pose, scene, frame_seed) = self.moment(index);
        self.frame_of_scene(&scene, pose, t, frame_seed)
    }

    /// Every lidar return of frame `index` (ground included), the point clouds behind its
    /// labels: the same beams, in the same order, as [`Simulator::frame`] casts.
    pub fn lidar_returns(&self, index: usize) -> Vec<lidar::Return> {
        let (_, pose, scene, frame_seed) = self.moment(index);
        let origin = [pose.x_m, pose.y_m];
        lidar::scan(&self.config.lidar, &scene, origin, pose.heading_rad, lidar_seed(frame_seed))
    }

    /// The moving objects (traffic, pedestrians) around the ego in frame `index`, where its
    /// sensors see them.
    pub fn movers(&self, index: usize) -> Vec<world::Object> {
        self.moment(index).2.dynamics
    }

    /// Frame `index`'s time, pose, scene around the ego and seed.
    fn moment(&self, index: usize) -> (f64, Pose, world::Scene<'_>, u64) {
        let t = index as f64 / self.config.frame_rate_hz;
        let pose = self.pose(index);
        let reach = self.config.lidar.max_range_m.max(self.config.polar.max_range_m()) + 30.0;
        let scene = self.world.scene(t, [pose.x_m, pose.y_m], reach, 3.0);
        (t, pose, scene, mix(self.seed ^ mix(index as u64 + 1)))
    }

    /// A frame of an explicit scene (tests and hand-made set-ups use this).
    pub fn frame_of_scene(
        &self,
        scene: &world::Scene<'_>,
        pose: Pose,
        timestamp_s: f64,
        frame_seed: u64,
    ) -> Frame {
        let origin = [pose.x_m, pose.y_m];
        let radar = self.radar.scan(scene, origin, pose.heading_rad, mix(frame_seed ^ 1));
        let objects: Vec<&world::Object> = scene.objects().collect();
        let mut truth = lidar::truth(
            &self.config.lidar,
            &objects,
            origin,
            pose.heading_rad,
            &self.config.cartesian,
        );
        let reach = self.config.polar.max_range_m() as f32;
        for (t, r) in truth.values_mut().iter_mut().zip(&self.cells_range()) {
            if *r > reach {
                *t = 0;
            }
        }
        let (scan, power, native) = if self.native == self.config.polar {
            let scan = PolarScan::from_bytes(self.native, &radar.bytes)
                .expect("the radar renders its own grid");
            (scan, radar.power, None)
        } else {
            let rotation_us = (1e6 / self.config.frame_rate_hz) as i64;
            let nav = NavtechScan::from_grid(
                &self.native,
                &radar.bytes,
                (timestamp_s * 1e6) as i64,
                rotation_us,
            )
            .expect("the native grid matches the radar's output");
            let scan =
                nav.to_polar_grid(&self.config.polar).expect("a simulated scan has valid rows");
            (scan, pool_power(&radar.power, &self.native, &self.config.polar), Some(nav))
        };
        let scan_bytes = scan.values().iter().map(|&v| libm::roundf(v * 255.0) as u8).collect();
        let labels = lidar::label(
            &self.config.lidar,
            scene,
            origin,
            pose.heading_rad,
            &self.config.cartesian,
            &self.cells,
            &scan,
            lidar_seed(frame_seed),
        )
        .expect("a validated configuration labels its own scans");
        Frame {
            scan,
            scan_bytes,
            power,
            native,
            labels: labels.occupancy,
            observability: labels.observability,
            truth,
            lidar_points: labels.points,
            pose,
            timestamp_s,
        }
    }

    fn cells_range(&self) -> Vec<f32> {
        let g = &self.config.cartesian;
        (0..g.len())
            .map(|c| {
                let (x, y) = g.cell_centre_m(c / g.width, c % g.width);
                (x * x + y * y).sqrt() as f32
            })
            .collect()
    }

    /// The radar model.
    pub fn radar(&self) -> &Radar {
        &self.radar
    }

    /// The grid the radar renders on: the drawn sensor's native bins (or the model's grid).
    pub fn native_grid(&self) -> &PolarGrid {
        &self.native
    }
}

/// Mean linear power of the native bins whose centres fall in each bin of `polar` (same
/// azimuth rows).
fn pool_power(power: &[f32], native: &PolarGrid, polar: &PolarGrid) -> Vec<f32> {
    let mut out = vec![0f32; polar.len()];
    for i in 0..polar.azimuths {
        let src = &power[i * native.range_bins..(i + 1) * native.range_bins];
        for j in 0..polar.range_bins {
            let a = ((j as f64 * polar.bin_size_m / native.bin_size_m - 0.5).ceil().max(0.0)
                as usize)
                .min(native.range_bins);
            let b = (((j + 1) as f64 * polar.bin_size_m / native.bin_size_m - 0.5).ceil().max(0.0)
                as usize)
                .min(native.range_bins);
            out[i * polar.range_bins + j] = if b > a {
                src[a..b].iter().sum::<f32>() / (b - a) as f32
            } else {
                src[a.min(native.range_bins - 1)]
            };
        }
    }
    out
}

/// The seed of a frame's lidar, from the frame's seed.
fn lidar_seed(frame_seed: u64) -> u64 {
    mix(frame_seed ^ 2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::Vec2;

    #[test]
    fn bad_configs_name_the_field() {
        let mut c = SimConfig::default();
        c.lidar.elevations_deg.clear();
        assert!(Simulator::new(c, 1).unwrap_err().to_string().contains("lidar.elevations_deg"));
        let mut c = SimConfig::default();
        c.radar.height_m = -1.0;
        assert!(Simulator::new(c, 1).unwrap_err().to_string().contains("radar.height_m"));
        let mut c = SimConfig::default();
        c.polar.range_bins = 0;
        assert!(Simulator::new(c, 1).unwrap_err().to_string().contains("range_bins"));
        let c = SimConfig { frame_rate_hz: f64::NAN, ..SimConfig::default() };
        assert!(Simulator::new(c, 1).unwrap_err().to_string().contains("frame_rate_hz"));
        let c: std::result::Result<SimConfig, _> = serde_json::from_str(r#"{"bogus": 1}"#);
        assert!(c.is_err());
    }

    #[test]
    fn a_configured_value_the_drives_draw_pushes_out_of_range_is_named_as_drawn() {
        let mut c = SimConfig::default();
        c.radar.clutter_db_at_10m = -100.0; // valid, but the real layouts' offset lowers it
        c.validate().expect("the configuration itself is valid");
        let message = Simulator::new(c, 1).unwrap_err().to_string();
        assert!(
            message.contains("radar.clutter_db_at_10m") && message.contains("drawn around"),
            "{message}"
        );
    }

    #[test]
    fn the_ego_drives_along_streets() {
        let sim = Simulator::new(SimConfig::default(), 11).unwrap();
        let a = sim.pose(0);
        let b = sim.pose(8);
        let d = ((a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2)).sqrt();
        assert!(d > 5.0 && d < 30.0, "moved {d} m in 2 s");
    }

    /// Whether `p` lies inside the convex, counter-clockwise footprint of `o`.
    fn inside(o: &world::Object, p: Vec2) -> bool {
        let f = &o.footprint;
        (0..f.len()).all(|k| {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0.0
        })
    }

    #[test]
    fn the_ego_never_drives_into_an_island_a_building_or_a_closed_street() {
        let mut roundabouts_driven = 0;
        let mut closures_seen = 0;
        for seed in 0..40 {
            let mut c = SimConfig::default();
            // Un-bent towns, so that the block layout's closed segments can be checked directly.
            if seed % 2 == 0 {
                c.town.styles = vec![world::TownStyle::Grid];
            }
            c.frames_per_drive = 120;
            let sim = Simulator::new(c, seed).unwrap();
            let w = sim.world();
            let (xs, ys) = w.junctions();
            closures_seen += w.closures().len();
            let mut near_roundabout = false;
            for k in 0..sim.len() * 2 {
                let p = sim.route.pose(k as f64 * 0.125);
                let p = [p.x_m, p.y_m];
                for o in w.statics.iter().filter(|o| o.top_m > 0.1) {
                    assert!(
                        !inside(o, p),
                        "seed {seed}: the ego at {p:?} (step {k}) is inside a {:?} ({:?}; roundabouts {:?}, closures {:?})",
                        o.kind,
                        w.style,
                        w.roundabouts(),
                        w.closures()
                    );
                }
                if w.warp.is_identity() {
                    for cl in w.closures() {
                        let (along, across, cross, centre) = if cl.horizontal {
                            (p[0], p[1], xs, ys[cl.street])
                        } else {
                            (p[1], p[0], ys, xs[cl.street])
                        };
                        let inside_segment = along > cross[cl.from] + 10.0
                            && along < cross[cl.from + 1] - 10.0
                            && (across - centre).abs() < 4.0;
                        assert!(
                            !inside_segment,
                            "seed {seed}: the ego at {p:?} drives a built-over street"
                        );
                    }
                    near_roundabout |= w.roundabouts().iter().any(|r| {
                        (p[0] - r.centre[0]).hypot(p[1] - r.centre[1]) < r.drive_radius_m() + 1.0
                    });
                }
            }
            roundabouts_driven += near_roundabout as usize;
        }
        assert!(closures_seen > 20, "{closures_seen} closures in 40 towns");
        assert!(roundabouts_driven >= 2, "{roundabouts_driven} drives went round a roundabout");
    }

    #[test]
    fn splits_use_different_towns() {
        let c = SimConfig::default();
        let a = Dataset::new(c.clone(), Split::Train, 0).unwrap();
        let b = Dataset::new(c, Split::Test, 0).unwrap();
        assert_ne!(a.drive_seed(0), b.drive_seed(0));
        assert_ne!(a.drive(0).unwrap().world().statics, b.drive(0).unwrap().world().statics);
    }
}
