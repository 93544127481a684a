//! Sample patterns as point sets for analysis and figures: the points of a pixel region,
//! the study's 10 two-dimensional projections (it verified its patterns by inspecting
//! them), and spectrum figures.

use super::plot::colour8;
use super::plot::{BLACK, Canvas, GREY, WHITE};
use super::spectrum::Ring;
use crate::sampling::{Sample, SampleSource};

/// One sample with its pixel.
#[derive(Debug, Clone, Copy)]
pub struct PixelSample {
    pub px: u32,
    pub py: u32,
    pub index: u32,
    pub sample: Sample,
}

/// Every sample of the `width × height` pixels starting at `origin`.
pub fn region_samples(
    source: &SampleSource,
    spp: u32,
    origin: [u32; 2],
    size: [u32; 2],
) -> Vec<PixelSample> {
    let mut out = Vec::with_capacity((size[0] * size[1] * spp) as usize);
    for py in origin[1]..origin[1] + size[1] {
        for px in origin[0]..origin[0] + size[0] {
            for index in 0..spp {
                out.push(PixelSample {
                    px,
                    py,
                    index,
                    sample: source.sample(px, py, index),
                });
            }
        }
    }
    out
}

pub const DIMENSION_NAMES: [&str; 5] = ["x", "y", "t", "u", "v"];

/// The five coordinates in [0, 1): x, y normalised over the region, t, u, v as sampled.
pub fn unit_coordinates(s: &PixelSample, origin: [u32; 2], size: [u32; 2]) -> [f64; 5] {
    let u = s.sample.unit();
    [
        ((s.px - origin[0]) as f64 + u[0]) / size[0] as f64,
        ((s.py - origin[1]) as f64 + u[1]) / size[1] as f64,
        u[2],
        u[3],
        u[4],
    ]
}

/// The samples as CSV: `px,py,i,x,y,t,u,v` with x, y in pixels over the region and (u, v) the
/// lens point on the unit disk, or before the concentric map with `square`.
pub fn samples_csv(samples: &[PixelSample], square: bool) -> String {
    let mut csv = String::from("px,py,i,x,y,t,u,v\n");
    for s in samples {
        let [u, v] = if square {
            s.sample.square
        } else {
            s.sample.lens
        };
        csv += &format!(
            "{},{},{},{},{},{},{},{}\n",
            s.px,
            s.py,
            s.index,
            s.px as f64 + s.sample.x as f64,
            s.py as f64 + s.sample.y as f64,
            s.sample.t,
            u,
            v
        );
    }
    csv
}

/// Parses a dimension name (x, y, t, u, v).
pub fn dimension_index(name: &str) -> Option<usize> {
    DIMENSION_NAMES.iter().position(|&d| d == name)
}

/// The 10 projections onto pairs of dimensions, 5 × 2 panels of `panel` pixels.
pub fn projection_figure(points: &[[f64; 5]], title: &str, panel: usize) -> Canvas {
    let pairs: Vec<(usize, usize)> = (0..5)
        .flat_map(|a| (a + 1..5).map(move |b| (a, b)))
        .collect();
    let (margin, label) = (8usize, 14usize);
    let cols = 5;
    let width = cols * (panel + margin) + margin;
    let height = 2 * (panel + margin + label) + margin + label;
    let mut c = Canvas::new(width, height, WHITE);
    c.text(margin as i64, 4, title, 2, BLACK);
    for (k, &(a, b)) in pairs.iter().enumerate() {
        let x0 = margin + (k % cols) * (panel + margin);
        let y0 = label + margin + (k / cols) * (panel + margin + label) + label;
        c.frame(
            x0 as i64 - 1,
            y0 as i64 - 1,
            panel as i64 + 2,
            panel as i64 + 2,
            GREY,
        );
        let name = format!("{},{}", DIMENSION_NAMES[a], DIMENSION_NAMES[b]);
        c.text(x0 as i64, y0 as i64 - 12, &name, 2, BLACK);
        for p in points {
            let x = x0 as f64 + p[a] * panel as f64;
            let y = y0 as f64 + (1.0 - p[b]) * panel as f64;
            c.fill_rect(x as i64, y as i64, 2, 2, BLACK);
        }
    }
    c
}

/// Periodogram (log scale, colour-mapped), radial mean power and anisotropy side by side.
pub fn spectrum_figure(power: &[f64], max_frequency: i64, rings: &[Ring], title: &str) -> Canvas {
    let side = (2 * max_frequency + 1) as usize;
    let scale = (384 / side).max(1);
    let image = side * scale;
    let plot_w = 320usize;
    let (margin, top) = (12usize, 28usize);
    let width = image + 2 * (plot_w + margin) + 2 * margin;
    let height = image.max(200) + top + margin;
    let mut c = Canvas::new(width, height, WHITE);
    c.text(margin as i64, 6, title, 2, BLACK);
    // Periodogram in dB from −20 to +20 around white noise's 1.
    for (i, &p) in power.iter().enumerate() {
        let db = 10.0 * p.max(1e-12).log10();
        let t = ((db + 20.0) / 40.0) as f32;
        let (x, y) = (i % side, i / side);
        c.fill_rect(
            (margin + x * scale) as i64,
            (top + y * scale) as i64,
            scale as i64,
            scale as i64,
            colour8(t),
        );
    }
    let panel = |c: &mut Canvas, x0: usize, label: &str, values: Vec<f64>, lo: f64, hi: f64| {
        let h = image.max(200);
        c.frame(x0 as i64, top as i64, plot_w as i64, h as i64, GREY);
        c.text(x0 as i64 + 4, top as i64 + 4, label, 2, BLACK);
        c.text(
            x0 as i64 + 4,
            (top + h) as i64 - 14,
            &format!("{lo}"),
            2,
            GREY,
        );
        c.text(x0 as i64 + 4, top as i64 + 18, &format!("{hi}"), 2, GREY);
        let to_y = |v: f64| (top + h) as f64 - ((v - lo) / (hi - lo)).clamp(0.0, 1.0) * h as f64;
        let to_x = |i: usize| x0 as f64 + (i as f64 + 0.5) / values.len() as f64 * plot_w as f64;
        c.line(
            x0 as f64,
            to_y(1.0f64.min(hi)),
            (x0 + plot_w) as f64,
            to_y(1.0f64.min(hi)),
            GREY,
        );
        for i in 1..values.len() {
            c.line(
                to_x(i - 1),
                to_y(values[i - 1]),
                to_x(i),
                to_y(values[i]),
                BLACK,
            );
        }
    };
    let max_power = rings
        .iter()
        .map(|r| r.mean_power)
        .fold(2.0, f64::max)
        .ceil();
    panel(
        &mut c,
        image + 2 * margin,
        "power",
        rings.iter().map(|r| r.mean_power).collect(),
        0.0,
        max_power,
    );
    panel(
        &mut c,
        image + 3 * margin + plot_w,
        "anisotropy db",
        rings.iter().map(|r| r.anisotropy_db).collect(),
        -10.0,
        10.0,
    );
    c
}
