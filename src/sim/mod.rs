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

use crate::error::{Error, Result};
use crate::geometry::{CartesianGrid, CartesianMap, PolarGrid, PolarScan};
use crate::navtech::{Layout, NavtechScan};
use lidar::{CellPolar, LidarConfig};
use radar::{Radar, RadarConfig};
use rng::{SimRng, mix};
use world::{TownConfig, Vec2, World};

/// Everything that defines a simulated drive.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// The radar's polar grid.
    pub polar: PolarGrid,
    /// The label and truth map.
    pub cartesian: CartesianGrid,
    /// The town generator.
    pub town: TownConfig,
    /// The radar (the base that each drive's sensor draw varies).
    pub radar: RadarConfig,
    /// Which real sensors a drive's radar imitates, drawn per drive.
    pub sensor: SensorConfig,
    /// The lidars and labelling.
    pub lidar: LidarConfig,
    /// Range of the ego vehicle's speed (m/s).
    pub ego_speed_mps: [f64; 2],
    /// Frames per second (the radar's rotation rate).
    pub frame_rate_hz: f64,
    /// Frames per drive (a drive is one town and one route).
    pub frames_per_drive: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            polar: PolarGrid::paper(),
            cartesian: CartesianGrid::paper(),
            town: TownConfig::default(),
            radar: RadarConfig::default(),
            sensor: SensorConfig::default(),
            lidar: LidarConfig::default(),
            ego_speed_mps: [4.0, 12.0],
            frame_rate_hz: 4.0,
            frames_per_drive: 40,
        }
    }
}

impl SimConfig {
    /// Validates every field, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
        PolarGrid::with_offset(
            self.polar.azimuths,
            self.polar.range_bins,
            self.polar.bin_size_m,
            self.polar.azimuth0_rad,
        )?;
        CartesianGrid::new(
            self.cartesian.height,
            self.cartesian.width,
            self.cartesian.cell_size_m,
        )?;
        if self.polar.len() > 4096 * 4096 {
            return Err(Error::param("polar", "at most 4096 x 4096 cells", self.polar.len()));
        }
        self.town.validate()?;
        self.radar.validate()?;
        self.sensor.validate()?;
        self.lidar.validate()?;
        let s = self.ego_speed_mps;
        if !(s[0].is_finite() && s[1].is_finite() && s[0] >= 0.0 && s[1] >= s[0] && s[1] <= 40.0) {
            return Err(Error::param(
                "ego_speed_mps",
                "[min, max] within [0, 40] m/s",
                format!("{s:?}"),
            ));
        }
        if !(self.frame_rate_hz.is_finite()
            && self.frame_rate_hz > 0.1
            && self.frame_rate_hz <= 100.0)
        {
            return Err(Error::param(
                "frame_rate_hz",
                "a rate in (0.1, 100] Hz",
                self.frame_rate_hz,
            ));
        }
        if !(1..=100_000).contains(&self.frames_per_drive) {
            return Err(Error::param(
                "frames_per_drive",
                "an integer in [1, 100000]",
                self.frames_per_drive,
            ));
        }
        Ok(())
    }

    /// The native-resolution Navtech profile: 400 x 3768 bins of 0.0438 m, Oxford's own
    /// layout, so that a scan comes at its sensor's bins and in its bytes (a drawn Boreas or
    /// RADIATE drive would be resampled onto Oxford's bins, and its values be bytes no more).
    pub fn navtech() -> Self {
        let sensor = SensorConfig { layouts: vec![Layout::Oxford], ..SensorConfig::default() };
        Self { polar: PolarGrid::navtech(), sensor, ..Self::default() }
    }
}

/// Which radars the simulator imitates. Each drive draws one native layout (its range bins and
/// bin size) and, with `vary`, its gain, clutter, range gain and 8-bit compression within what
/// real sensors show; the scan is rendered at the native bins and resampled onto the model's
/// polar grid by [`NavtechScan::to_polar_grid`], exactly as a real scan is.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Native layouts drawn from, uniformly. [`Layout::Simulated`] renders on the model's own
    /// grid with the base radar unchanged (fast; the simulator before issue 15).
    pub layouts: Vec<Layout>,
    /// Whether each drive varies the base radar within real sensors' spread.
    pub vary: bool,
    /// Range of the factor a varied drive draws (uniformly) for its azimuth beam width, a
    /// multiple of the 1.8 degrees two-way of the base real-sensor radar.
    pub beam_scale: [f64; 2],
    /// Range of the factor a varied drive draws (uniformly) for the mean spacing of dominant
    /// scatterers along solid faces (`radar.glint_spacing_m`, 3 m in the base real-sensor radar).
    pub glint_spacing_scale: [f64; 2],
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            layouts: vec![Layout::Oxford, Layout::BoreasEarly, Layout::BoreasLate, Layout::Radiate],
            vary: true,
            beam_scale: [0.85, 1.15],
            glint_spacing_scale: [0.6, 1.6],
        }
    }
}

impl SensorConfig {
    /// The old simulator: the model's grid, the base radar as configured.
    pub fn model_grid() -> Self {
        Self { layouts: vec![Layout::Simulated], vary: false, ..Self::default() }
    }

    /// Validates the fields.
    pub fn validate(&self) -> Result<()> {
        if self.layouts.is_empty() || self.layouts.len() > 16 {
            return Err(Error::param("sensor.layouts", "1 to 16 layouts", self.layouts.len()));
        }
        for (name, [lo, hi]) in [
            ("sensor.beam_scale", self.beam_scale),
            ("sensor.glint_spacing_scale", self.glint_spacing_scale),
        ] {
            if !(0.1..=4.0).contains(&lo) || !(lo..=4.0).contains(&hi) {
                return Err(Error::param(
                    name,
                    "a range [lo, hi] with 0.1 <= lo <= hi <= 4",
                    format!("[{lo}, {hi}]"),
                ));
            }
        }
        Ok(())
    }

    /// The sensor of one drive: its native grid (covering `polar`'s reach) and radar.
    ///
    /// The spreads are what real Navtech scans show (`radar-ism-lab realism`): Oxford's CTS350-X
    /// quantises whole power levels at 2 counts per dB with a third of its noise at 0, and its
    /// bins are correlated over ~0.2 m; gains and clutter differ by several dB between units,
    /// mounts and streets.
    pub fn draw(
        &self,
        base: &RadarConfig,
        polar: &PolarGrid,
        rng: &mut SimRng,
    ) -> Result<(PolarGrid, RadarConfig)> {
        let layout = self.layouts[rng.below(self.layouts.len() as u64) as usize];
        let mut radar = base.clone();
        if layout == Layout::Simulated {
            return Ok((*polar, radar));
        }
        let bin = layout.range_resolution_m();
        // Render only as far as the model reads (and a few bins more for the pooling's edge).
        let bins = ((polar.max_range_m() / bin).ceil() as usize + 4).min(layout.bins());
        let native = PolarGrid::with_offset(polar.azimuths, bins, bin, polar.azimuth0_rad)?;
        radar.integer_levels = true;
        radar.span_db = 127.5;
        radar.floor_db = -6.0;
        let radiate = layout == Layout::Radiate;
        // A real scan's speckle decorrelates over ~0.35 m along range (`radar-ism-lab realism`):
        // the impulse response and the speckle's correlation are shorter than they first were.
        radar.range_resolution_m = if radiate { 0.21 } else { 0.14 };
        radar.speckle_range_m = if radiate { 0.245 } else { 0.21 };
        // Real streets are brighter than the first simulator's, relative to the noise, and their
        // clutter falls more slowly with range (`radar-ism-lab realism`).
        radar.system_db += 12.0;
        radar.saturation_db += 12.0;
        radar.phase_noise_db += 12.0;
        radar.clutter_db_at_10m -= 10.0;
        radar.clutter_exponent = 2.0;
        // The beat signal's high-pass filter darkens the near range more steeply than R^2.
        radar.range_gain_exponent = 2.8;
        radar.near_rolloff_m = 10.0;
        // The data sheet's 1.8 degrees: with the facade texture below, the neighbouring azimuths'
        // correlation (0.5) and the bright peaks' width across azimuth (~9 rows above half
        // their height) match the real scans' (`radar-ism-lab realism`).
        radar.beam_width_deg = 1.8;
        // A fan beam a few degrees tall: what is low and close (parked cars, kerbs within
        // ~10 m) is below it (real scans: dark at 2-10 m, `radar-ism-lab realism`).
        radar.elevation_beam_deg = 5.0;
        radar.elevation_side_lobe_db = -35.0;
        // A real antenna's side lobes sit lower than the first simulator's: its floor between
        // walls is thermal noise, not smeared wall power.
        // Lower still (-42 dB, and the phase-noise skirt 10 dB below the first simulator's): at
        // -34 dB every strong return stood above half its height in noise spreads over a dozen
        // azimuths, where a real scan's fall within ~9.
        radar.beam_side_lobe_db = -42.0;
        radar.range_side_lobe_db = -30.0;
        radar.phase_noise_level_db -= 10.0;
        // Rough faces, recesses and what stands behind a facade: a real return's tail 2-4 m
        // behind it stands half a noise spread above the floor in front (`realism`: tail).
        radar.surface_depth_m = 1.4;
        // Windows, doors and pilasters: a facade's return varies by several dB metre by metre.
        radar.facade_texture_db = 8.0;
        radar.facade_texture_m = 1.5;
        // Real facades are chains of bright points (corners, frames, fittings) that the beam
        // spreads into arcs, and a real scan's noise is correlated across azimuth as its signal
        // is (`radar-ism-lab realism`: both raise the correlation between azimuths, the saturated
        // azimuths and the input's upper quantiles towards the real scans').
        radar.glint_spacing_m = 3.0;
        radar.glint_db = 6.0;
        radar.noise_azimuth_tap = 0.3;
        // Half of the receiver's noise enters before its high-pass filter and is darkened at
        // near range as the returns are: real Oxford scans' floor at 2-10 m is below the
        // simulator's flat noise (`radar-ism-lab realism`: 21 of 37 statistics within the real
        // spread at 0.5 against 18 with flat noise, 22 drawn per drive in [0.35, 0.65] as
        // below; 0.6 overshoots the zero fraction there).
        radar.noise_before_high_pass = 0.5;
        if self.vary {
            radar.system_db += rng.range(-6.0, 6.0);
            radar.clutter_db_at_10m += rng.range(-4.0, 4.0);
            radar.clutter_exponent += rng.range(-0.5, 0.5);
            radar.range_gain_exponent = rng.range(2.4, 3.2);
            radar.span_db = 255.0 / rng.range(1.6, 3.2);
            radar.floor_db = rng.range(-7.8, -4.3);
            radar.speckle_range_m *= rng.range(0.8, 1.25);
            radar.range_resolution_m *= rng.range(0.8, 1.25);
            radar.saturation_db += rng.range(-4.0, 4.0);
            radar.beam_width_deg *= rng.range(self.beam_scale[0], self.beam_scale[1]);
            radar.near_rolloff_m *= rng.range(0.7, 1.3);
            radar.beam_side_lobe_db += rng.range(-4.0, 4.0);
            radar.elevation_beam_deg *= rng.range(0.6, 1.6);
            radar.elevation_side_lobe_db += rng.range(-5.0, 5.0);
            radar.range_side_lobe_db += rng.range(-4.0, 4.0);
            radar.glint_spacing_m *=
                rng.range(self.glint_spacing_scale[0], self.glint_spacing_scale[1]);
            radar.glint_db += rng.range(-4.0, 4.0);
            radar.noise_azimuth_tap = rng.range(0.0, 0.5);
            radar.noise_before_high_pass = rng.range(0.35, 0.65);
        }
        // A configured value near the edge of its range can be pushed past it by the layout's
        // offset or the drive's draw: say so, or the caller reads a value they never gave.
        radar.validate().map_err(|e| match e {
            Error::InvalidParameter { name, expected, got } => Error::InvalidParameter {
                name: format!(
                    "{name} of a drive's {layout:?} sensor (drawn around the configured value)"
                ),
                expected: format!("{expected}: move the configured value further inside"),
                got,
            },
            other => other,
        })?;
        Ok((native, radar))
    }
}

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

/// The route of a drive: corner points along streets, driven at constant speed.
#[derive(Debug, Clone)]
struct Route {
    points: Vec<Vec2>,
    cumulative_m: Vec<f64>,
    speed_mps: f64,
}

impl Route {
    fn new(world: &World, rng: &mut SimRng, speed_mps: f64, length_m: f64) -> Self {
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

    fn pose(&self, t_s: f64) -> Pose {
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
        let labels = lidar::label(
            &self.config.lidar,
            scene,
            origin,
            pose.heading_rad,
            &self.config.cartesian,
            &self.cells,
            self.config.polar.max_range_m(),
            lidar_seed(frame_seed),
        );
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

/// Data-set splits; each draws its towns from its own seed stream, so towns are disjoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training towns.
    Train,
    /// Validation towns.
    Validation,
    /// Test towns.
    Test,
    /// Out-of-distribution test towns: their own seed stream and only
    /// [`world::TownStyle::Organic`], a layout never drawn for training.
    Ood,
}

impl std::str::FromStr for Split {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "train" => Ok(Split::Train),
            "validation" | "val" => Ok(Split::Validation),
            "test" => Ok(Split::Test),
            "ood" => Ok(Split::Ood),
            _ => Err(Error::param("split", "train, validation, test or ood", s)),
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
            Split::Ood => "ood",
        })
    }
}

/// The seed of a frame's lidar, from the frame's seed.
fn lidar_seed(frame_seed: u64) -> u64 {
    mix(frame_seed ^ 2)
}

/// A data set: frame `index` of `(split, seed)` is frame `index % frames_per_drive` of drive
/// `index / frames_per_drive`, whose town and route come from `(split, seed, drive)`.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Configuration of every drive.
    pub config: SimConfig,
    /// Which split.
    pub split: Split,
    /// The data set's seed.
    pub seed: u64,
}

impl Dataset {
    /// A data set (validated).
    pub fn new(config: SimConfig, split: Split, seed: u64) -> Result<Self> {
        config.validate()?;
        Ok(Self { config, split, seed })
    }

    /// The seed of drive `drive`.
    pub fn drive_seed(&self, drive: usize) -> u64 {
        let split = match self.split {
            Split::Train => 0x7261_696e,
            Split::Validation => 0x7661_6c69,
            Split::Test => 0x7465_7374,
            Split::Ood => 0x6f6f_6421,
        };
        mix(mix(split ^ mix(self.seed)) ^ drive as u64)
    }

    /// The simulator of drive `drive`.
    pub fn drive(&self, drive: usize) -> Result<Simulator> {
        let mut config = self.config.clone();
        if self.split == Split::Ood {
            config.town.styles = vec![world::TownStyle::Organic];
        } else {
            // The held-out style never reaches training, validation or the in-distribution test.
            config.town.styles.retain(|s| *s != world::TownStyle::Organic);
            if config.town.styles.is_empty() {
                return Err(Error::param(
                    "town.styles",
                    "at least one style other than organic (kept for the ood split)",
                    "only organic",
                ));
            }
        }
        Simulator::new(config, self.drive_seed(drive))
    }

    /// Frame `index` (a deterministic function of split, seed and index).
    pub fn frame(&self, index: usize) -> Result<Frame> {
        let per = self.config.frames_per_drive;
        Ok(self.drive(index / per)?.frame(index % per))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
