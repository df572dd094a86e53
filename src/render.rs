//! Pictures: colour maps into RGBA bytes (for canvases and PNG files), the paper's label
//! palette (Fig. 2), and PNG encoding. Shared by the CLI, the Node tool and the browser.

use crate::error::{Error, Result};

/// Colour maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Colormap {
    /// Black to white.
    Greys,
    /// Perceptually uniform dark blue - green - yellow (matplotlib's viridis, 9 stops).
    Viridis,
    /// Black - red - yellow - white (for uncertainty).
    Inferno,
}

const VIRIDIS: [[f32; 3]; 9] = [
    [68.0, 1.0, 84.0],
    [71.0, 44.0, 122.0],
    [59.0, 81.0, 139.0],
    [44.0, 113.0, 142.0],
    [33.0, 144.0, 141.0],
    [39.0, 173.0, 129.0],
    [92.0, 200.0, 99.0],
    [170.0, 220.0, 50.0],
    [253.0, 231.0, 37.0],
];
const INFERNO: [[f32; 3]; 9] = [
    [0.0, 0.0, 4.0],
    [31.0, 12.0, 72.0],
    [85.0, 15.0, 109.0],
    [136.0, 34.0, 106.0],
    [186.0, 54.0, 85.0],
    [227.0, 89.0, 51.0],
    [249.0, 140.0, 10.0],
    [249.0, 201.0, 50.0],
    [252.0, 255.0, 164.0],
];

impl Colormap {
    /// RGB of `t` in `[0, 1]`.
    pub fn rgb(self, t: f32) -> [u8; 3] {
        let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
        let stops = match self {
            Colormap::Greys => {
                let v = (t * 255.0).round() as u8;
                return [v, v, v];
            }
            Colormap::Viridis => &VIRIDIS,
            Colormap::Inferno => &INFERNO,
        };
        let x = t * (stops.len() - 1) as f32;
        let i = (x.floor() as usize).min(stops.len() - 2);
        let f = x - i as f32;
        let mut out = [0u8; 3];
        for k in 0..3 {
            out[k] = (stops[i][k] * (1.0 - f) + stops[i + 1][k] * f).round() as u8;
        }
        out
    }
}

impl std::str::FromStr for Colormap {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "greys" | "grey" | "gray" => Ok(Colormap::Greys),
            "viridis" => Ok(Colormap::Viridis),
            "inferno" => Ok(Colormap::Inferno),
            _ => Err(Error::param("colormap", "greys, viridis or inferno", s)),
        }
    }
}

/// Maps `values` linearly from `[vmin, vmax]` to RGBA bytes (NaN drawn transparent).
pub fn colorize(values: &[f32], map: Colormap, vmin: f32, vmax: f32) -> Result<Vec<u8>> {
    if !(vmin.is_finite() && vmax.is_finite() && vmax > vmin) {
        return Err(Error::param(
            "vmin, vmax",
            "finite bounds with vmax > vmin",
            format!("{vmin}, {vmax}"),
        ));
    }
    let scale = 1.0 / (vmax - vmin);
    let mut out = Vec::with_capacity(values.len() * 4);
    for &v in values {
        if v.is_nan() {
            out.extend_from_slice(&[0, 0, 0, 0]);
        } else {
            let [r, g, b] = map.rgb((v - vmin) * scale);
            out.extend_from_slice(&[r, g, b, 255]);
        }
    }
    Ok(out)
}

/// `n` evenly spaced legend entries `(value, [r, g, b])` of a colour map over `[vmin, vmax]`.
pub fn legend(map: Colormap, vmin: f32, vmax: f32, n: usize) -> Vec<(f32, [u8; 3])> {
    let n = n.max(2);
    (0..n)
        .map(|k| {
            let t = k as f32 / (n - 1) as f32;
            (vmin + t * (vmax - vmin), map.rgb(t))
        })
        .collect()
}

/// Colours of the paper's label map (Fig. 2): occupied white, free black, partially observed
/// dark grey, unobserved light grey.
pub const LABEL_COLOURS: [[u8; 3]; 4] = [[255, 255, 255], [0, 0, 0], [90, 90, 90], [185, 185, 185]];

/// RGBA of the partial labels: `labels` (1 occupied / 0 free) where `observability == 1`.
pub fn labels_rgba(labels: &[u8], observability: &[u8]) -> Result<Vec<u8>> {
    crate::error::ensure_len("observability", observability.len(), labels.len(), "one per label")?;
    let mut out = Vec::with_capacity(labels.len() * 4);
    for (&y, &o) in labels.iter().zip(observability) {
        let c = match (o, y) {
            (1, 1) => LABEL_COLOURS[0],
            (1, _) => LABEL_COLOURS[1],
            (2, _) => LABEL_COLOURS[2],
            _ => LABEL_COLOURS[3],
        };
        out.extend_from_slice(&[c[0], c[1], c[2], 255]);
    }
    Ok(out)
}

/// Segmentation classes of a thresholded map.
pub mod segment {
    /// Predicted free.
    pub const FREE: u8 = 0;
    /// Predicted occupied.
    pub const OCCUPIED: u8 = 1;
    /// Too uncertain to say.
    pub const UNKNOWN: u8 = 2;

    /// The paper's Fig. 5(d) rule: a cell whose `gamma` exceeds `gamma_threshold` is unknown,
    /// else occupied where `p > 0.5`, else free. The one place the rule is written.
    pub fn classify(p: &[f32], gamma: &[f32], gamma_threshold: f32) -> Vec<u8> {
        p.iter()
            .zip(gamma)
            .map(|(&p, &g)| {
                if g > gamma_threshold {
                    UNKNOWN
                } else if p > 0.5 {
                    OCCUPIED
                } else {
                    FREE
                }
            })
            .collect()
    }
}

/// RGBA of a segmentation (occupied white, free black, unknown grey), as the paper's Fig. 5(d).
pub fn segmentation_rgba(classes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(classes.len() * 4);
    for &c in classes {
        let v = match c {
            segment::OCCUPIED => 255,
            segment::FREE => 0,
            _ => 128,
        };
        out.extend_from_slice(&[v, v, v, 255]);
    }
    out
}

/// Encodes RGBA bytes as a PNG.
pub fn png_rgba(width: usize, height: usize, rgba: &[u8]) -> Result<Vec<u8>> {
    encode(width, height, rgba, png::ColorType::Rgba, 4)
}

/// Encodes 8-bit grey bytes as a PNG.
pub fn png_grey(width: usize, height: usize, grey: &[u8]) -> Result<Vec<u8>> {
    encode(width, height, grey, png::ColorType::Grayscale, 1)
}

/// The most pixels [`decode_grey_png`] reads (64 Mi: a full Navtech scan has 1.5 Mi).
pub const MAX_PNG_PIXELS: u64 = 64 << 20;

/// Decodes an 8-bit greyscale PNG (label, observability and truth maps as the simulator
/// writes them) into `(width, height, bytes)`, refusing other formats and images over 64 MiB.
pub fn decode_grey_png(bytes: &[u8]) -> Result<(usize, usize, Vec<u8>)> {
    if bytes.is_empty() {
        return Err(Error::data("empty file: expected an 8-bit greyscale PNG"));
    }
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_limits(png::Limits { bytes: 64 << 20 });
    let mut reader =
        decoder.read_info().map_err(|e| Error::data(format!("not a readable PNG: {e}")))?;
    let info = reader.info();
    let (width, height) = (info.width as usize, info.height as usize);
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Eight {
        return Err(Error::Unsupported(format!(
            "expected an 8-bit greyscale PNG, got {:?} at {:?} bits",
            info.color_type, info.bit_depth
        )));
    }
    // The header's size is the file's claim, not a fact: bound it before allocating (a fuzzed
    // header asked for 15 TB; tests/fixtures/fuzz/).
    if width as u64 * height as u64 > MAX_PNG_PIXELS {
        return Err(Error::Limit(format!(
            "a {width} x {height} PNG: at most {MAX_PNG_PIXELS} pixels are read"
        )));
    }
    let mut buf =
        vec![0u8; reader.output_buffer_size().ok_or_else(|| Error::Limit("PNG too large".into()))?];
    let frame =
        reader.next_frame(&mut buf).map_err(|e| Error::data(format!("corrupt PNG data: {e}")))?;
    let line = frame.line_size;
    let mut out = Vec::with_capacity(width * height);
    for row in buf.chunks(line).take(height) {
        out.extend_from_slice(&row[..width]);
    }
    Ok((width, height, out))
}

fn encode(
    width: usize,
    height: usize,
    data: &[u8],
    color: png::ColorType,
    channels: usize,
) -> Result<Vec<u8>> {
    crate::error::ensure_len(
        "image",
        data.len(),
        width * height * channels,
        &format!("{width} x {height} x {channels}"),
    )?;
    let mut out = Vec::new();
    {
        let mut e = png::Encoder::new(&mut out, width as u32, height as u32);
        e.set_color(color);
        e.set_depth(png::BitDepth::Eight);
        e.set_compression(png::Compression::Fast);
        let mut w = e.write_header().map_err(|e| Error::io_other("PNG encoder", e))?;
        w.write_image_data(data).map_err(|e| Error::io_other("PNG encoder", e))?;
    }
    Ok(out)
}

/// Places images of equal height side by side with a `gap` of `background` pixels (RGBA).
pub fn hstack(
    images: &[(usize, usize, &[u8])],
    gap: usize,
    background: [u8; 4],
) -> Result<(usize, usize, Vec<u8>)> {
    let height = images.iter().map(|i| i.1).max().unwrap_or(0);
    let width = images.iter().map(|i| i.0).sum::<usize>() + gap * images.len().saturating_sub(1);
    let mut out: Vec<u8> = std::iter::repeat_n(background, width * height).flatten().collect();
    let mut x0 = 0;
    for &(w, h, data) in images {
        crate::error::ensure_len("image", data.len(), w * h * 4, "width x height x 4")?;
        for r in 0..h {
            out[(r * width + x0) * 4..(r * width + x0 + w) * 4]
                .copy_from_slice(&data[r * w * 4..(r + 1) * w * 4]);
        }
        x0 += w + gap;
    }
    Ok((width, height, out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_png_round_trips_and_rejects_other_images() {
        let grey: Vec<u8> = (0..35).map(|v| (v * 7) as u8).collect();
        let png = png_grey(7, 5, &grey).unwrap();
        assert_eq!(decode_grey_png(&png).unwrap(), (7, 5, grey));
        let rgba = png_rgba(2, 2, &[9; 16]).unwrap();
        assert!(decode_grey_png(&rgba).unwrap_err().to_string().contains("greyscale"));
        assert!(decode_grey_png(&png[..png.len() / 2]).is_err());
        assert!(decode_grey_png(&[]).is_err());
    }

    #[test]
    fn colour_maps_hit_their_ends() {
        assert_eq!(Colormap::Greys.rgb(0.0), [0, 0, 0]);
        assert_eq!(Colormap::Viridis.rgb(1.0), [253, 231, 37]);
        assert_eq!(Colormap::Viridis.rgb(f32::NAN), Colormap::Viridis.rgb(0.0));
        let rgba = colorize(&[0.0, 0.5, 1.0, f32::NAN], Colormap::Greys, 0.0, 1.0).unwrap();
        assert_eq!(&rgba[4..8], &[128, 128, 128, 255]);
        assert_eq!(rgba[15], 0);
        assert!(colorize(&[0.0], Colormap::Greys, 1.0, 1.0).is_err());
    }

    #[test]
    fn label_palette_is_the_papers() {
        let rgba = labels_rgba(&[1, 0, 0, 0], &[1, 1, 2, 0]).unwrap();
        assert_eq!(&rgba[0..3], &[255, 255, 255]);
        assert_eq!(&rgba[4..7], &[0, 0, 0]);
        assert_eq!(&rgba[8..11], &[90, 90, 90]);
        assert_eq!(&rgba[12..15], &[185, 185, 185]);
    }
}
