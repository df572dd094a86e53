//! `radar-ism cart`: the Cartesian picture of a Navtech polar PNG (Oxford SDK convention).

use radar_ism::navtech::NavtechScan;
use radar_ism::{Error, Result};
use radar_ism_cli::args::RangeResolutionArg;
use std::path::PathBuf;

/// Which scan, how large a picture.
#[derive(clap::Args)]
pub struct Args {
    /// The scan (Navtech polar PNG).
    scan: PathBuf,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Metres per Cartesian pixel.
    #[arg(long, default_value_t = 0.25)]
    resolution: f64,
    /// Image width in pixels.
    #[arg(long, default_value_t = 501)]
    width: usize,
    #[command(flatten)]
    range: RangeResolutionArg,
}

/// Runs `cart`.
pub fn run(a: &Args) -> Result<()> {
    let (resolution, width) = (a.resolution, a.width);
    let s =
        NavtechScan::decode_png(&radar_ism::error::read_file(&a.scan)?, a.range.range_resolution)
            .map_err(|e| Error::data(format!("{}: {e}", a.scan.display())))?;
    let img = s.to_cartesian(resolution, width, true)?;
    let bytes: Vec<u8> = img.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
    radar_ism::files::write_atomic(&a.out, &radar_ism::render::png_grey(width, width, &bytes)?)?;
    radar_ism::note!("wrote {} ({width} x {width} px of {resolution} m)", a.out.display());
    Ok(())
}
