//! Charts with axes and labels (plotters, drawn into memory): the reliability diagram of `p` on
//! observed cells, `p` against the truth in occluded cells by deciles of `gamma`, and training
//! curves (`eval --png`, `radar-ism-lab plot-training`). The text uses an embedded DejaVu Sans,
//! so a chart looks the same on every machine and needs no system fonts.

use std::sync::Once;

use plotters::prelude::*;

use radar_ism::eval::{Calibration, GammaBin};
use radar_ism::figures::Picture;
use radar_ism::{Error, Result};

const FONT: &str = "sans-serif";
const BLUE_P: RGBColor = RGBColor(60, 110, 200);
const GREY_TRUTH: RGBColor = RGBColor(130, 130, 130);
const RED_REFERENCE: RGBColor = RGBColor(200, 30, 30);

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a font plotters' own parser accepts (tested below), so a failure here
        // would only leave the text out.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

fn chart_error(e: impl std::fmt::Debug) -> Error {
    Error::data(format!("drawing a chart: {e:?}"))
}

/// The series' legend in the charts' one style, at `position`.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()
        .map_err(chart_error)
}

/// Draws with `draw` on a white `width x height` canvas and returns the picture.
fn canvas(
    width: usize,
    height: usize,
    draw: impl FnOnce(&DrawingArea<BitMapBackend, plotters::coord::Shift>) -> Result<()>,
) -> Result<Picture> {
    register_font();
    let mut rgb = vec![255u8; width * height * 3];
    {
        let root =
            BitMapBackend::with_buffer(&mut rgb, (width as u32, height as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(chart_error)?;
        draw(&root)?;
        root.present().map_err(chart_error)?;
    }
    let mut rgba = Vec::with_capacity(width * height * 4);
    for px in rgb.chunks_exact(3) {
        rgba.extend_from_slice(&[px[0], px[1], px[2], 255]);
    }
    Ok(Picture { width, height, rgba })
}

/// Reliability diagram: per bin of predicted `p`, the fraction of cells labelled occupied (bar)
/// and the bin's mean `p` against that fraction (dot), beside the diagonal of perfect
/// calibration; the caption gives the expected calibration error.
pub fn reliability_diagram(c: &Calibration, title: &str) -> Result<Picture> {
    let n = c.count.len();
    canvas(520, 480, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(format!("{title}: ECE {:.3}", c.ece()), (FONT, 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(52)
            .build_cartesian_2d(0f64..1f64, 0f64..1f64)
            .map_err(chart_error)?;
        chart
            .configure_mesh()
            .x_desc("predicted p")
            .y_desc("fraction labelled occupied")
            .label_style((FONT, 13))
            .draw()
            .map_err(chart_error)?;
        let filled: Vec<usize> = (0..n).filter(|&b| c.count[b] > 0).collect();
        chart
            .draw_series(filled.iter().map(|&b| {
                let (x0, x1) = (b as f64 / n as f64, (b + 1) as f64 / n as f64);
                let freq = c.positives[b] as f64 / c.count[b] as f64;
                Rectangle::new([(x0 + 0.005, 0.0), (x1 - 0.005, freq)], BLUE_P.mix(0.45).filled())
            }))
            .map_err(chart_error)?
            .label("fraction occupied per bin")
            .legend(|(x, y)| {
                Rectangle::new([(x, y - 5), (x + 14, y + 5)], BLUE_P.mix(0.45).filled())
            });
        chart
            .draw_series(filled.iter().map(|&b| {
                let mean_p = c.sum_p[b] / c.count[b] as f64;
                Circle::new((mean_p, c.positives[b] as f64 / c.count[b] as f64), 4, BLUE_P.filled())
            }))
            .map_err(chart_error)?
            .label("mean p of the bin")
            .legend(|(x, y)| Circle::new((x + 7, y), 4, BLUE_P.filled()));
        chart
            .draw_series(LineSeries::new([(0.0, 0.0), (1.0, 1.0)], RED_REFERENCE.stroke_width(2)))
            .map_err(chart_error)?
            .label("perfect calibration")
            .legend(|(x, y)| {
                PathElement::new([(x, y), (x + 14, y)], RED_REFERENCE.stroke_width(2))
            });
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    })
}

/// `p` against the truth in occluded cells by deciles of `gamma` (most certain left): the mean
/// `p` and the fraction truly occupied per decile, with p = 0.5 ("unknown") drawn in red.
pub fn occluded_calibration(bins: &[GammaBin], title: &str) -> Result<Picture> {
    let n = bins.len().max(1) as f64;
    canvas(620, 480, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 18))
            .margin(12)
            .x_label_area_size(58)
            .y_label_area_size(52)
            .build_cartesian_2d(0.5f64..n + 0.5, 0f64..1f64)
            .map_err(chart_error)?;
        let label = |x: &f64| {
            let i = x.round() as usize;
            match bins.get(i.wrapping_sub(1)) {
                Some(b) if (x - i as f64).abs() < 1e-6 => {
                    format!("{:.3}", 0.5 * (b.gamma_lo + b.gamma_hi))
                }
                _ => String::new(),
            }
        };
        chart
            .configure_mesh()
            .x_labels(bins.len().max(1))
            .x_label_formatter(&label)
            .x_desc("decile of gamma among occluded cells (its middle gamma)")
            .y_desc("probability")
            .label_style((FONT, 13))
            .draw()
            .map_err(chart_error)?;
        chart
            .draw_series(LineSeries::new(
                [(0.5, 0.5), (n + 0.5, 0.5)],
                RED_REFERENCE.stroke_width(2),
            ))
            .map_err(chart_error)?
            .label("p = 0.5 (unknown)")
            .legend(|(x, y)| {
                PathElement::new([(x, y), (x + 14, y)], RED_REFERENCE.stroke_width(2))
            });
        let points = |f: fn(&GammaBin) -> f64| -> Vec<(f64, f64)> {
            bins.iter().enumerate().map(|(i, b)| ((i + 1) as f64, f(b))).collect()
        };
        chart
            .draw_series(
                LineSeries::new(points(|b| b.mean_p), BLUE_P.stroke_width(2)).point_size(4),
            )
            .map_err(chart_error)?
            .label("mean p")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], BLUE_P.stroke_width(2)));
        chart
            .draw_series(
                LineSeries::new(points(|b| b.truth_occupied), GREY_TRUTH.stroke_width(2))
                    .point_size(4),
            )
            .map_err(chart_error)?
            .label("fraction truly occupied")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], GREY_TRUTH.stroke_width(2)));
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    })
}

/// One curve of [`training_curves`]: a name and its `(x, y)` points.
pub type Curve<'a> = (&'a str, Vec<(f64, f64)>);

/// The exponential moving average of the `y` of `points` (`x` kept), each new value weighted
/// `weight` (0.1: about the last ten points), starting from the first value.
pub fn moving_average(points: &[(f64, f64)], weight: f64) -> Vec<(f64, f64)> {
    let mut ema = f64::NAN;
    points
        .iter()
        .map(|&(x, y)| {
            ema = if ema.is_nan() { y } else { (1.0 - weight) * ema + weight * y };
            (x, ema)
        })
        .collect()
}

/// Curves against a shared x axis (e.g. frames seen), with the y range fitted to the data.
pub fn training_curves(
    curves: &[Curve<'_>],
    title: &str,
    x_desc: &str,
    y_desc: &str,
) -> Result<Picture> {
    let all = curves
        .iter()
        .flat_map(|(_, pts)| pts.iter())
        .filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in all {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if !x0.is_finite() {
        return Err(Error::data(format!("{title}: no finite points to plot")));
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-3);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let palette = [
        BLUE_P,
        RGBColor(230, 120, 30),
        RGBColor(40, 160, 90),
        GREY_TRUTH,
        RGBColor(150, 60, 170),
        RGBColor(200, 30, 30),
    ];
    canvas(640, 420, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(chart_error)?;
        let x_label =
            |x: &f64| if (x1 - x0) >= 10.0 { format!("{x:.0}") } else { format!("{x:.2}") };
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .x_label_formatter(&x_label)
            .label_style((FONT, 13))
            .draw()
            .map_err(chart_error)?;
        for (k, (name, pts)) in curves.iter().enumerate() {
            let colour = palette[k % palette.len()];
            chart
                .draw_series(LineSeries::new(
                    pts.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()),
                    colour.stroke_width(2),
                ))
                .map_err(chart_error)?
                .label(*name)
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 14, y)], colour.stroke_width(2))
                });
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_moving_average_starts_at_the_first_value_and_follows_a_step() {
        let pts: Vec<(f64, f64)> =
            (0..40).map(|k| (k as f64, if k < 20 { 1.0 } else { 0.0 })).collect();
        let m = super::moving_average(&pts, 0.1);
        assert_eq!(m[0], (0.0, 1.0));
        assert!((m[19].1 - 1.0).abs() < 1e-12 && m[20].1 < 1.0 && m[39].1 < 0.2);
        assert!(m.windows(2).skip(20).all(|w| w[1].1 < w[0].1), "falls after the step");
    }

    use super::*;

    fn ink(p: &Picture) -> usize {
        p.rgba.chunks_exact(4).filter(|px| px[..3] != [255, 255, 255]).count()
    }

    #[test]
    fn the_embedded_font_parses() {
        assert!(
            plotters::style::register_font(
                "radar-ism-test",
                FontStyle::Normal,
                dejavu::sans::regular()
            )
            .is_ok()
        );
    }

    #[test]
    fn a_reliability_diagram_draws_bars_where_the_data_are() {
        let mut c = Calibration::new(10);
        for i in 0..100 {
            c.add(0.95, i % 10 != 0);
        }
        let p = reliability_diagram(&c, "test").unwrap();
        assert_eq!((p.width, p.height, p.rgba.len()), (520, 480, 520 * 480 * 4));
        let empty = reliability_diagram(&Calibration::new(10), "test").unwrap();
        // The one filled bin (0.9 tall, a tenth of the width) adds a lot of ink.
        assert!(ink(&p) > ink(&empty) + 5_000, "{} vs {}", ink(&p), ink(&empty));
    }

    #[test]
    fn occluded_calibration_and_training_curves_draw() {
        let bins: Vec<GammaBin> = (0..10)
            .map(|i| GammaBin {
                gamma_lo: i as f64 * 0.1,
                gamma_hi: (i + 1) as f64 * 0.1,
                cells: 10,
                mean_p: 0.5,
                truth_occupied: 0.3,
                mean_gap: 0.0,
            })
            .collect();
        let p = occluded_calibration(&bins, "test").unwrap();
        assert!(ink(&p) > 1_000);
        let curves = [("loss", vec![(0.0, 2.0), (1.0, 1.0), (2.0, 0.8)])];
        assert!(ink(&training_curves(&curves, "t", "frames", "loss").unwrap()) > 1_000);
        assert!(training_curves(&[("nan", vec![(f64::NAN, 1.0)])], "t", "x", "y").is_err());
    }
}
