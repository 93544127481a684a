//! Error heatmaps: a colour-mapped PNG with a labelled colour bar, or the raw values as EXR.
//! The viewer uses the same colour map.

use std::path::Path;

use super::blur::Plane;
use crate::error::Result;
use crate::image_io::{self, Image};

/// Anchors of a perceptually ordered dark-to-bright map (inferno-like), in sRGB.
const ANCHORS: [[f32; 3]; 5] = [
    [0.0, 0.0, 0.016],
    [0.34, 0.06, 0.43],
    [0.73, 0.21, 0.33],
    [0.98, 0.55, 0.04],
    [0.99, 1.0, 0.64],
];

/// sRGB colour of t in [0, 1] (piecewise linear between the anchors).
pub fn colour_map(t: f32) -> [f32; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = t * (ANCHORS.len() - 1) as f32;
    let i = (x.floor() as usize).min(ANCHORS.len() - 2);
    let f = x - i as f32;
    [0, 1, 2].map(|c| ANCHORS[i][c] + f * (ANCHORS[i + 1][c] - ANCHORS[i][c]))
}

/// 3×5 glyphs for the colour bar labels, one row of 3 bits per line.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        'e' => [0, 7, 7, 4, 7],
        _ => [0; 5],
    }
}

const SCALE: usize = 2;
const BAR_WIDTH: usize = 16;
const MARGIN: usize = 6;

fn draw_text(rgb: &mut [[u8; 3]], width: usize, x0: usize, y0: usize, text: &str) {
    for (n, c) in text.chars().enumerate() {
        let g = glyph(c);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits >> (2 - col) & 1 == 1 {
                    for dy in 0..SCALE {
                        for dx in 0..SCALE {
                            let x = x0 + (n * 4 + col) * SCALE + dx;
                            let y = y0 + row * SCALE + dy;
                            if x < width && y * width + x < rgb.len() {
                                rgb[y * width + x] = [255; 3];
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Colour-maps `values` scaled by `max` and appends a colour bar labelled 0 … max.
pub fn heatmap_rgb8(values: &Plane, max: f32) -> (u32, u32, Vec<u8>) {
    let label = format!("{max:.2e}");
    let label_width = label.len() * 4 * SCALE;
    let (w, h) = (values.width, values.height.max(5 * SCALE * 2 + 4));
    let total_w = w + MARGIN + BAR_WIDTH + MARGIN + label_width;
    let mut rgb = vec![[24u8; 3]; total_w * h];
    let to8 = |c: [f32; 3]| c.map(|v| (v * 255.0 + 0.5) as u8);
    for y in 0..values.height {
        for x in 0..w {
            let t = if max > 0.0 {
                values.data[y * w + x] / max
            } else {
                0.0
            };
            rgb[y * total_w + x] = to8(colour_map(t));
        }
    }
    let bar_x = w + MARGIN;
    for y in 0..h {
        let t = 1.0 - y as f32 / (h - 1).max(1) as f32;
        for x in bar_x..bar_x + BAR_WIDTH {
            rgb[y * total_w + x] = to8(colour_map(t));
        }
    }
    let text_x = bar_x + BAR_WIDTH + MARGIN;
    draw_text(&mut rgb, total_w, text_x, 0, &label);
    draw_text(&mut rgb, total_w, text_x, h - 5 * SCALE, "0");
    (total_w as u32, h as u32, rgb.concat())
}

/// Writes a heatmap: `.exr` holds the raw values (grey), anything else a colour-mapped PNG
/// with a colour bar from 0 to the map's maximum.
pub fn write_heatmap(path: &Path, values: &Plane) -> Result<()> {
    let is_exr = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    if is_exr {
        let pixels = values.data.iter().map(|&v| [v; 3]).collect();
        return image_io::write_image(
            path,
            &Image::new(values.width as u32, values.height as u32, pixels),
        );
    }
    let max = values.data.iter().copied().fold(0.0f32, f32::max);
    let (w, h, rgb) = heatmap_rgb8(values, max);
    image_io::write_atomically(path, |tmp| {
        image::save_buffer_with_format(
            tmp,
            &rgb,
            w,
            h,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| crate::Error::bad_input(format!("{}: cannot write PNG: {e}", path.display())))
    })
}
