//! The settings panel: scene, sampler, spp, seed, size, backend, effects, metric options,
//! display exposure, the error map, and saving.

use std::path::Path;

use eframe::egui;

use strata::SamplerKind;

use crate::app::{Activity, ViewerApp};
use crate::images::ErrorMap;

pub fn show(ui: &mut egui::Ui, app: &mut ViewerApp) {
    ui.heading("strata viewer");
    let s = &mut app.settings;
    let label = ui.label("scene");
    egui::ComboBox::from_id_salt("scene")
        .selected_text(file_name(&s.scene))
        .width(220.0)
        .show_ui(ui, |ui| {
            for path in &app.scenes {
                ui.selectable_value(&mut s.scene, path.clone(), file_name(path));
            }
        })
        .response
        .labelled_by(label.id);
    let mut path = s.scene.display().to_string();
    let edit = ui.add(egui::TextEdit::singleline(&mut path).hint_text("scene file"));
    if edit.labelled_by(label.id).lost_focus() {
        s.scene = path.into();
    }
    egui::Grid::new("settings").num_columns(2).show(ui, |ui| {
        let label = ui.label("sampler");
        egui::ComboBox::from_id_salt("sampler")
            .selected_text(s.sampler.as_str())
            .show_ui(ui, |ui| {
                for kind in SamplerKind::ALL {
                    ui.selectable_value(&mut s.sampler, kind.name().to_string(), kind.name());
                }
            })
            .response
            .labelled_by(label.id);
        ui.end_row();
        let label = ui.label("spp");
        egui::ComboBox::from_id_salt("spp")
            .selected_text(s.spp.to_string())
            .show_ui(ui, |ui| {
                for spp in [1, 2, 4, 8, 16, 32, 64, 128, 256] {
                    ui.selectable_value(&mut s.spp, spp, spp.to_string());
                }
            })
            .response
            .labelled_by(label.id);
        ui.end_row();
        let label = ui.label("seed");
        ui.add(egui::DragValue::new(&mut s.seed))
            .labelled_by(label.id);
        ui.end_row();
        let label = ui.label("width");
        ui.add(egui::DragValue::new(&mut s.width).range(16..=4096))
            .labelled_by(label.id);
        ui.end_row();
        let label = ui.label("reference spp");
        ui.add(egui::DragValue::new(&mut s.reference_spp).range(2..=16384))
            .labelled_by(label.id);
        ui.end_row();
        ui.label("backend");
        ui.horizontal(|ui| {
            ui.radio_value(&mut s.gpu, true, "gpu");
            ui.radio_value(&mut s.gpu, false, "cpu");
        });
        ui.end_row();
        // Only the GPU raster has them (the CPU oracle tests every sample).
        if s.gpu {
            ui.label("per-sample bounds")
                .on_hover_text("the same image; fewer exact tests (STE), and the time they cost");
            ui.horizontal(|ui| {
                ui.radio_value(&mut s.sample_bounds, None, "default");
                ui.radio_value(&mut s.sample_bounds, Some(true), "on");
                ui.radio_value(&mut s.sample_bounds, Some(false), "off");
            });
            ui.end_row();
        }
    });
    ui.checkbox(
        &mut s.force_effects,
        "simulate every effect (unspecialised pipeline)",
    );
    ui.horizontal(|ui| {
        ui.label("BPMSE weights");
        ui.radio_value(&mut s.evolved_weights, false, "csf");
        ui.radio_value(&mut s.evolved_weights, true, "evolved");
    });
    ui.checkbox(&mut s.mono, "luminance only (mono BPMSE)");
    ui.add(egui::Slider::new(&mut s.exposure, -4.0..=4.0).text("exposure (display)"));
    ui.horizontal(|ui| {
        for map in ErrorMap::ALL {
            ui.radio_value(&mut s.error_map, map, map.label());
        }
    });
    ui.separator();
    status(ui, app);
    ui.separator();
    save(ui, app);
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

fn status(ui: &mut egui::Ui, app: &mut ViewerApp) {
    match &app.activity {
        Activity::Reference { done, total } => {
            ui.label("rendering the reference…");
            ui.add(egui::ProgressBar::new(*done as f32 / (*total).max(1) as f32).show_percentage());
        }
        Activity::Rendering => {
            ui.label(format!(
                "refining: {} of {} spp",
                app.spp_done, app.settings.spp
            ));
        }
        Activity::Done => {
            ui.label(format!("done: {} spp", app.spp_done));
        }
        Activity::Cancelled => {
            ui.label("cancelled");
        }
        Activity::Idle => {}
    }
    if app.busy() && ui.button("cancel").clicked() {
        app.cancel();
    }
    if let Some(last) = app.curve.last() {
        let e = last.errors;
        ui.label(format!(
            "time {:.0} ms  ·  BPMSE {:.3e}  ·  PSNR {:.2} dB",
            last.ms, e.bpmse, e.psnr
        ));
        if let Some(flip) = e.flip {
            ui.label(format!("FLIP {flip:.4}"));
        }
    }
    if app.reference.is_some() {
        ui.label(if app.reference_cached {
            "reference: from the cache"
        } else {
            "reference: rendered"
        });
    }
    if !app.summary.is_empty() {
        ui.small(app.summary.clone());
    }
    if let Some(error) = &app.error {
        ui.colored_label(
            egui::Color32::from_rgb(230, 80, 80),
            format!("error: {error}"),
        );
    }
}

fn save(ui: &mut egui::Ui, app: &mut ViewerApp) {
    let label = ui.label("save to folder");
    let mut folder = app.settings.save_folder.display().to_string();
    if ui
        .text_edit_singleline(&mut folder)
        .labelled_by(label.id)
        .changed()
    {
        app.settings.save_folder = folder.into();
    }
    ui.horizontal_wrapped(|ui| {
        let targets: [(&str, crate::save::Writer); 4] = [
            ("render.exr", crate::save::render_exr),
            ("render.png", crate::save::render_png),
            ("heatmap.png", crate::save::heatmap_png),
            ("curve.csv", crate::save::curve_csv),
        ];
        for (name, write) in targets {
            if ui.button(name).clicked() {
                let path = app
                    .settings
                    .save_folder
                    .join(format!("strata-viewer-{name}"));
                app.message = Some(match write(app, &path) {
                    Ok(()) => format!("saved {}", path.display()),
                    Err(e) => format!("not saved: {e}"),
                });
            }
        }
    });
    if let Some(message) = &app.message {
        ui.small(message.clone());
    }
}
