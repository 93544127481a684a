//! The three linked image panels — render, reference, error map — with shared pan and zoom
//! (drag to pan, scroll to zoom, double-click to reset), a colour bar for the error map and
//! a pixel inspector for the pixel under the cursor.

use eframe::egui::{
    self, Color32, ColorImage, Rect, Sense, TextureHandle, TextureOptions, Vec2, pos2, vec2,
};
use serde::{Deserialize, Serialize};

use strata::image_io::{Image, linear_to_srgb};
use strata::metrics::heatmap::colour8;

use crate::app::ViewerApp;

/// What the third panel shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ErrorMap {
    /// Σ_k W_k |BP_k(render − reference)| per pixel (`bpmse::heatmap`).
    Bpmse,
    /// Luminance of render − reference, signed: blue below, red above.
    Difference,
    /// FLIP's per-pixel error (on the finished render).
    Flip,
}

impl ErrorMap {
    pub const ALL: [ErrorMap; 3] = [ErrorMap::Bpmse, ErrorMap::Difference, ErrorMap::Flip];

    pub fn label(self) -> &'static str {
        match self {
            ErrorMap::Bpmse => "BPMSE heatmap",
            ErrorMap::Difference => "difference",
            ErrorMap::Flip => "FLIP map",
        }
    }
}

/// Shared view state and the textures of the current images.
pub struct Views {
    /// 1 = the whole image; larger zooms in.
    pub zoom: f32,
    /// Centre of the view in texture coordinates.
    pub centre: Vec2,
    pub hovered: Option<[u32; 2]>,
    /// Where the three panels were drawn last frame (tests hover over them).
    pub panels: Vec<Rect>,
    textures: Option<[Option<TextureHandle>; 3]>,
    /// The exposure and map the textures were made for.
    made_for: (f32, ErrorMap),
    /// The error map's value at full scale (colour bar top) and whether it is signed.
    scale: (f32, bool),
}

impl Default for Views {
    fn default() -> Self {
        Self {
            zoom: 1.0,
            centre: vec2(0.5, 0.5),
            hovered: None,
            panels: Vec::new(),
            textures: None,
            made_for: (0.0, ErrorMap::Bpmse),
            scale: (0.0, false),
        }
    }
}

impl Views {
    /// New images arrived: textures are made again on the next frame.
    pub fn invalidate(&mut self) {
        self.textures = None;
    }

    fn uv(&self) -> Rect {
        let half = 0.5 / self.zoom;
        Rect::from_center_size(self.centre.to_pos2(), vec2(2.0 * half, 2.0 * half))
    }
}

/// sRGB of a linear image at `exposure` stops (display only).
fn colour_image(image: &Image, exposure: f32) -> ColorImage {
    let gain = 2f32.powf(exposure);
    let rgb: Vec<u8> = image
        .pixels
        .iter()
        .flat_map(|p| p.map(|v| (linear_to_srgb(v * gain) * 255.0).round() as u8))
        .collect();
    ColorImage::from_rgb([image.width as usize, image.height as usize], &rgb)
}

/// The current error map's values per pixel, and whether they are signed.
pub fn error_values(app: &ViewerApp) -> Option<(Vec<f32>, bool)> {
    match app.settings.error_map {
        ErrorMap::Bpmse => app.heatmap.as_ref().map(|h| (h.data.clone(), false)),
        ErrorMap::Flip => app.flip_map.clone().map(|m| (m, false)),
        ErrorMap::Difference => {
            let (r, f) = (app.render.as_ref()?, app.reference.as_ref()?);
            (r.pixels.len() == f.pixels.len()).then(|| {
                let values = r
                    .pixels
                    .iter()
                    .zip(&f.pixels)
                    .map(|(a, b)| strata::image_io::luminance(*a) - strata::image_io::luminance(*b))
                    .collect();
                (values, true)
            })
        }
    }
}

fn diverging(t: f32) -> [u8; 3] {
    let t = t.clamp(-1.0, 1.0);
    let fade = |v: f32| (255.0 * (1.0 - v.abs())) as u8;
    if t < 0.0 {
        [fade(t), fade(t), 255]
    } else {
        [255, fade(t), fade(t)]
    }
}

fn error_image(values: &[f32], signed: bool, width: u32, height: u32) -> (ColorImage, f32) {
    let max = values.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let rgb: Vec<u8> = values
        .iter()
        .flat_map(|&v| {
            let t = if max > 0.0 { v / max } else { 0.0 };
            if signed { diverging(t) } else { colour8(t) }
        })
        .collect();
    (
        ColorImage::from_rgb([width as usize, height as usize], &rgb),
        max,
    )
}

fn make_textures(ui: &egui::Ui, app: &mut ViewerApp) {
    let wanted = (app.settings.exposure, app.settings.error_map);
    if app.views.textures.is_some() && app.views.made_for == wanted {
        return;
    }
    app.views.made_for = wanted;
    let ctx = ui.ctx();
    let exposure = app.settings.exposure;
    let load =
        |name: &str, image: ColorImage| ctx.load_texture(name, image, TextureOptions::NEAREST);
    let render = app
        .render
        .as_ref()
        .map(|i| load("render", colour_image(i, exposure)));
    let reference = app
        .reference
        .as_ref()
        .map(|i| load("reference", colour_image(i, exposure)));
    let size = app.render.as_ref().map(|i| (i.width, i.height));
    let error = match (error_values(app), size) {
        (Some((values, signed)), Some((w, h))) if values.len() == (w * h) as usize => {
            let (image, max) = error_image(&values, signed, w, h);
            app.views.scale = (max, signed);
            Some(load("error", image))
        }
        _ => None,
    };
    app.views.textures = Some([render, reference, error]);
}

/// The central panel.
pub fn show(ui: &mut egui::Ui, app: &mut ViewerApp) {
    make_textures(ui, app);
    let Some(image) = app.render.as_ref().or(app.reference.as_ref()) else {
        ui.centered_and_justified(|ui| {
            ui.label(if app.error.is_some() {
                "nothing to show: see the error on the left"
            } else {
                "rendering…"
            })
        });
        return;
    };
    let (w, h) = (image.width as f32, image.height as f32);
    let titles = ["render", "reference", app.settings.error_map.label()];
    let bar = 64.0;
    let panel_width = ((ui.available_width() - bar - 16.0) / 3.0).max(32.0);
    let size = vec2(panel_width, panel_width * h / w);
    let uv = app.views.uv();
    let textures = app.views.textures.clone().unwrap_or_default();
    let mut hovered = None;
    app.views.panels.clear();
    ui.horizontal(|ui| {
        for (title, texture) in titles.iter().zip(&textures) {
            ui.vertical(|ui| {
                ui.label(*title);
                let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
                app.views.panels.push(rect);
                match texture {
                    Some(t) => {
                        ui.painter().image(t.id(), rect, uv, Color32::WHITE);
                    }
                    None => {
                        ui.painter().rect_filled(rect, 0.0, Color32::from_gray(30));
                    }
                }
                if response.dragged() {
                    app.views.centre -= response.drag_delta() / rect.size() * uv.size();
                }
                if response.double_clicked() {
                    app.views.zoom = 1.0;
                    app.views.centre = vec2(0.5, 0.5);
                }
                if let Some(pos) = response.hover_pos() {
                    let scroll = ui.input(|i| i.smooth_scroll_delta.y);
                    if scroll != 0.0 {
                        app.views.zoom = (app.views.zoom * (scroll * 0.003).exp()).clamp(1.0, 64.0);
                    }
                    let t = (pos - rect.min) / rect.size();
                    let p = uv.min + t * uv.size();
                    if (0.0..1.0).contains(&p.x) && (0.0..1.0).contains(&p.y) {
                        hovered = Some([(p.x * w) as u32, (p.y * h) as u32]);
                    }
                }
            });
        }
        colour_bar(ui, app.views.scale, size.y);
    });
    if hovered.is_some() {
        app.views.hovered = hovered;
    }
    ui.label(inspector(app));
}

fn colour_bar(ui: &mut egui::Ui, (max, signed): (f32, bool), height: f32) {
    ui.vertical(|ui| {
        let label = |ui: &mut egui::Ui, text: String| {
            ui.add(
                egui::Label::new(egui::RichText::new(text).small())
                    .wrap_mode(egui::TextWrapMode::Extend),
            );
        };
        label(ui, format!("{max:.2e}"));
        let (rect, _) = ui.allocate_exact_size(vec2(16.0, height - 40.0), Sense::hover());
        let steps = 64;
        for i in 0..steps {
            let t = 1.0 - i as f32 / (steps - 1) as f32;
            let c = if signed {
                diverging(2.0 * t - 1.0)
            } else {
                colour8(t)
            };
            let y0 = rect.min.y + rect.height() * i as f32 / steps as f32;
            let band = Rect::from_min_max(
                pos2(rect.min.x, y0),
                pos2(rect.max.x, y0 + rect.height() / steps as f32 + 1.0),
            );
            ui.painter()
                .rect_filled(band, 0.0, Color32::from_rgb(c[0], c[1], c[2]));
        }
        label(
            ui,
            if signed {
                format!("{:.2e}", -max)
            } else {
                "0".into()
            },
        );
    });
}

/// The inspector line: the pixel under the cursor in all three panels.
pub fn inspector(app: &ViewerApp) -> String {
    let Some([x, y]) = app.views.hovered else {
        return "pixel inspector: hover over an image".into();
    };
    let rgb = |image: Option<&Image>| {
        image
            .filter(|i| x < i.width && y < i.height)
            .map(|i| {
                let p = i.pixels[(y * i.width + x) as usize];
                format!("({:.4}, {:.4}, {:.4})", p[0], p[1], p[2])
            })
            .unwrap_or_else(|| "–".into())
    };
    let error = error_values(app)
        .zip(app.render.as_ref())
        .and_then(|((v, _), r)| v.get((y * r.width + x) as usize).copied())
        .map_or("–".into(), |v| format!("{v:.4e}"));
    format!(
        "pixel ({x}, {y}): render {}  reference {}  {} {error}",
        rgb(app.render.as_ref()),
        rgb(app.reference.as_ref()),
        app.settings.error_map.label()
    )
}
