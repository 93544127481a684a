//! Saving what the viewer shows: the render as EXR or PNG, the error map as a PNG with its
//! colour bar, the error curve as CSV. Writes go through strata's atomic, checked writers.

use std::path::Path;

use strata::image_io;
use strata::metrics::blur::Plane;
use strata::metrics::heatmap;
use strata::{Error, Result};

use crate::app::ViewerApp;
use crate::images::error_values;

/// Writes one thing the viewer shows to a path.
pub type Writer = fn(&ViewerApp, &Path) -> Result<()>;

fn render(app: &ViewerApp) -> Result<&image_io::Image> {
    app.render
        .as_ref()
        .ok_or_else(|| Error::bad_input("no render yet"))
}

pub fn render_exr(app: &ViewerApp, path: &Path) -> Result<()> {
    let r = render(app)?;
    image_io::check_outputs(&[], &[path])?;
    image_io::write_exr(path, r.width, r.height, &r.pixels)
}

pub fn render_png(app: &ViewerApp, path: &Path) -> Result<()> {
    let r = render(app)?;
    image_io::check_outputs(&[], &[path])?;
    image_io::write_png(path, r.width, r.height, &r.pixels)
}

/// The error map as shown (absolute values for the signed difference).
pub fn heatmap_png(app: &ViewerApp, path: &Path) -> Result<()> {
    let r = render(app)?;
    let (values, _) = error_values(app).ok_or_else(|| Error::bad_input("no error map yet"))?;
    image_io::check_outputs(&[], &[path])?;
    let plane = Plane::new(
        r.width as usize,
        r.height as usize,
        values.iter().map(|v| v.abs()).collect(),
    );
    heatmap::write_heatmap(path, &plane)
}

/// The current curve and the pinned ones: label, ms, spp, BPMSE, PSNR, FLIP.
pub fn curve_csv(app: &ViewerApp, path: &Path) -> Result<()> {
    image_io::check_outputs(&[], &[path])?;
    let mut text = String::from("curve,ms,spp,bpmse,psnr,flip\n");
    let current = ("current".to_string(), &app.curve);
    for (label, points) in
        std::iter::once(current).chain(app.pinned.iter().map(|p| (p.label.clone(), &p.points)))
    {
        for p in points {
            let flip = p.errors.flip.map_or(String::new(), |f| f.to_string());
            text += &format!(
                "\"{label}\",{},{},{},{},{flip}\n",
                p.ms, p.spp, p.errors.bpmse, p.errors.psnr
            );
        }
    }
    image_io::write_atomically(path, |tmp| {
        std::fs::write(tmp, &text).map_err(|e| Error::io(tmp, e))
    })
}
