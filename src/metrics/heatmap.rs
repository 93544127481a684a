//! Error heatmaps: a colour-mapped PNG with a labelled colour bar, or the raw values as EXR.
//! The viewer uses the same colour map.

use std::path::Path;

use super::blur::Plane;
use crate::analysis::plot::{Canvas, WHITE};
pub use crate::analysis::plot::{colour_map, colour8};
use crate::error::Result;
use crate::image_io::{self, Image};

const SCALE: i64 = 2;
const BAR_WIDTH: usize = 16;
const MARGIN: usize = 6;

/// Colour-maps `values` scaled by `max` and appends a colour bar labelled 0 … max.
pub fn heatmap_canvas(values: &Plane, max: f32) -> Canvas {
    let label = format!("{max:.2e}");
    let label_width = Canvas::text_width(&label, SCALE) as usize;
    let (w, h) = (values.width, values.height.max(5 * SCALE as usize * 2 + 4));
    let total_w = w + MARGIN + BAR_WIDTH + MARGIN + label_width + MARGIN;
    let mut canvas = Canvas::new(total_w, h, [24; 3]);
    for y in 0..values.height {
        for x in 0..w {
            let t = if max > 0.0 {
                values.data[y * w + x] / max
            } else {
                0.0
            };
            canvas.set(x as i64, y as i64, colour8(t));
        }
    }
    let bar_x = w + MARGIN;
    for y in 0..h {
        let t = 1.0 - y as f32 / (h - 1).max(1) as f32;
        canvas.fill_rect(bar_x as i64, y as i64, BAR_WIDTH as i64, 1, colour8(t));
    }
    let text_x = (bar_x + BAR_WIDTH + MARGIN) as i64;
    // Inset from the top and right edges so the label is never cut.
    canvas.text(text_x, 2, &label, SCALE, WHITE);
    canvas.text(text_x, h as i64 - 5 * SCALE, "0", SCALE, WHITE);
    canvas
}

/// Writes a heatmap: `.exr` holds the raw values (grey), anything else a colour-mapped PNG
/// with a colour bar from 0 to the map's maximum.
pub fn write_heatmap(path: &Path, values: &Plane) -> Result<()> {
    if image_io::is_exr(path) {
        let pixels = values.data.iter().map(|&v| [v; 3]).collect();
        return image_io::write_image(
            path,
            &Image::new(values.width as u32, values.height as u32, pixels),
        );
    }
    let max = values.data.iter().copied().fold(0.0f32, f32::max);
    heatmap_canvas(values, max).write_png(path)
}
