//! Error against time (or spp) for the current render as it refines, with pinned curves of
//! other settings for comparison. Log–log: the axes show log10 values.

use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints};

use crate::app::{CurvePoint, ViewerApp};

fn points(curve: &[CurvePoint], by_spp: bool) -> PlotPoints<'static> {
    curve
        .iter()
        .filter(|p| p.errors.bpmse > 0.0 && p.ms > 0.0)
        .map(|p| {
            let x = if by_spp { p.spp as f64 } else { p.ms };
            [x.log10(), p.errors.bpmse.log10()]
        })
        .collect()
}

pub fn show(ui: &mut egui::Ui, app: &mut ViewerApp) {
    let mut by_spp = app.plot_by_spp;
    ui.horizontal(|ui| {
        ui.label("BPMSE against");
        ui.radio_value(&mut by_spp, false, "time (ms)");
        ui.radio_value(&mut by_spp, true, "spp");
        if ui.button("pin this curve").clicked() {
            app.pin();
        }
        if ui.button("clear pinned").clicked() {
            app.pinned.clear();
        }
    });
    app.plot_by_spp = by_spp;
    let power = |v: f64| format!("{:.3}", 10f64.powf(v));
    Plot::new("error-plot")
        .legend(Legend::default())
        .x_axis_label(if by_spp { "spp (log)" } else { "time ms (log)" })
        .y_axis_label("BPMSE (log)")
        .x_axis_formatter(move |mark, _| power(mark.value))
        .y_axis_formatter(move |mark, _| format!("{:.1e}", 10f64.powf(mark.value)))
        .show(ui, |plot| {
            for pinned in &app.pinned {
                plot.line(Line::new(
                    pinned.label.clone(),
                    points(&pinned.points, by_spp),
                ));
            }
            plot.line(Line::new("current", points(&app.curve, by_spp)).width(2.5));
        });
}
