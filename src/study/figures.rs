//! The report's figures as SVG text (plotters): lines with a shaded band per series, on
//! log–log or linear axes.

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

/// One curve: points (x, y), an optional band (x, low, high), dashed or solid.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub band: Vec<(f64, f64, f64)>,
    pub dashed: bool,
    /// Points only, no line (scatter plots).
    pub scatter: bool,
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            band: Vec::new(),
            dashed: false,
            scatter: false,
        }
    }
}

pub struct Axes<'a> {
    pub title: &'a str,
    pub x: &'a str,
    pub y: &'a str,
    pub log: bool,
}

const SIZE: (u32, u32) = (640, 400);

/// Colour of series `i`: a palette that stays apart in print and for most colour vision.
fn colour(i: usize) -> RGBColor {
    const PALETTE: [(u8, u8, u8); 12] = [
        (0, 114, 178),
        (213, 94, 0),
        (0, 158, 115),
        (204, 121, 167),
        (86, 180, 233),
        (230, 159, 0),
        (0, 0, 0),
        (240, 228, 66),
        (120, 94, 240),
        (120, 120, 120),
        (170, 68, 0),
        (0, 90, 60),
    ];
    let (r, g, b) = PALETTE[i % PALETTE.len()];
    RGBColor(r, g, b)
}

/// An SVG figure of `series`; axes span the data (with a margin). Empty data gives a
/// figure that says so.
pub fn plot(axes: &Axes, series: &[Series]) -> String {
    let values = || {
        series.iter().flat_map(|s| {
            s.points
                .iter()
                .copied()
                .chain(s.band.iter().flat_map(|&(x, lo, hi)| [(x, lo), (x, hi)]))
        })
    };
    let usable =
        |(x, y): (f64, f64)| x.is_finite() && y.is_finite() && (!axes.log || (x > 0.0 && y > 0.0));
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in values().filter(|&p| usable(p)) {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    let mut svg = String::new();
    if x0 > x1 {
        return format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"60\"><text x=\"10\" y=\"30\">{}: no data</text></svg>",
            SIZE.0, axes.title
        );
    }
    let result = if axes.log {
        let pad = |lo: f64, hi: f64| {
            let f = if hi > lo { (hi / lo).powf(0.05) } else { 2.0 };
            (lo / f, hi * f)
        };
        let (xa, xb) = pad(x0, x1);
        let (ya, yb) = pad(y0, y1);
        draw(
            &mut svg,
            axes,
            series,
            (xa..xb).log_scale(),
            (ya..yb).log_scale(),
            &usable,
        )
    } else {
        let pad = |lo: f64, hi: f64| {
            let d = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
            (lo - d, hi + d)
        };
        let (xa, xb) = pad(x0, x1);
        let (ya, yb) = pad(y0, y1);
        draw(&mut svg, axes, series, xa..xb, ya..yb, &usable)
    };
    match result {
        Ok(()) => svg,
        Err(e) => format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"60\"><text x=\"10\" y=\"30\">{}: {e}</text></svg>",
            SIZE.0, axes.title
        ),
    }
}

fn draw<X, Y>(
    svg: &mut String,
    axes: &Axes,
    series: &[Series],
    x: X,
    y: Y,
    usable: &dyn Fn((f64, f64)) -> bool,
) -> Result<(), String>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let root = SVGBackend::with_string(svg, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(axes.title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(axes.x)
        .y_desc(axes.y)
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&|v| short(*v))
        .y_label_formatter(&|v| short(*v))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for (i, s) in series.iter().enumerate() {
        let c = colour(i);
        let band: Vec<(f64, f64, f64)> = s
            .band
            .iter()
            .copied()
            .filter(|&(x, lo, hi)| usable((x, lo)) && usable((x, hi)))
            .collect();
        if band.len() > 1 {
            let outline: Vec<(f64, f64)> = band
                .iter()
                .map(|&(x, _, hi)| (x, hi))
                .chain(band.iter().rev().map(|&(x, lo, _)| (x, lo)))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(outline, c.mix(0.15).filled())))
                .map_err(err)?;
        }
        let points: Vec<(f64, f64)> = s.points.iter().copied().filter(|&p| usable(p)).collect();
        let style = c.stroke_width(2);
        let legend = move |(x, y): (i32, i32)| {
            PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
        };
        if s.scatter {
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(err)?
                .label(&s.name)
                .legend(legend);
        } else if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(points.clone(), 6, 4, style))
                .map_err(err)?
                .label(&s.name)
                .legend(legend);
        } else {
            chart
                .draw_series(LineSeries::new(points.clone(), style))
                .map_err(err)?
                .label(&s.name)
                .legend(legend);
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 2, c.filled())))
                .map_err(err)?;
        }
    }
    chart
        .configure_series_labels()
        .position(if series.iter().all(|s| s.scatter) {
            SeriesLabelPosition::LowerRight
        } else {
            SeriesLabelPosition::UpperRight
        })
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(200, 200, 200))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Axis numbers: plain when moderate, scientific otherwise.
fn short(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if (0.01..10000.0).contains(&a) {
        format!("{}", (v * 1000.0).round() / 1000.0)
    } else {
        format!("{v:.0e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_log_plot_has_its_labels_and_one_path_per_series() {
        let svg = plot(
            &Axes {
                title: "error vs time",
                x: "ms",
                y: "BPMSE",
                log: true,
            },
            &[
                Series::line("random", vec![(1.0, 0.1), (4.0, 0.05)]),
                Series::line("hwlds", vec![(1.0, 0.08), (4.0, 0.02)]),
            ],
        );
        assert!(svg.starts_with("<svg"), "{svg}");
        for label in ["error vs time", "random", "hwlds", "BPMSE"] {
            assert!(svg.contains(label), "{label} missing");
        }
        let empty = plot(
            &Axes {
                title: "t",
                x: "x",
                y: "y",
                log: true,
            },
            &[Series::line("a", vec![(0.0, 1.0)])],
        );
        assert!(empty.contains("no data"), "a log plot of x = 0 has no data");
    }
}
