//! The current sampler's samples in a 2×2-pixel tile, in three 2-D projections (x–y, t–u,
//! u–v): the sampling lab's figure, live.

use eframe::egui::{self, Color32, Sense, Stroke, pos2, vec2};

use strata::NoProgress;
use strata::sampling::{SampleSource, SamplerKind};

use crate::app::Settings;

/// Samples shown at most (a 2×2 tile at high spp would be a grey square).
const MAX_POINTS: u32 = 1024;

pub fn show(ui: &mut egui::Ui, settings: &Settings) {
    egui::CollapsingHeader::new("sample pattern (2×2 pixels)").show(ui, |ui| {
        let Ok(kind) = settings.sampler.parse::<SamplerKind>() else {
            return;
        };
        let spp = settings.spp.min(MAX_POINTS / 4);
        let Ok(source) = SampleSource::new(kind, spp, settings.seed, &NoProgress) else {
            ui.label("cannot generate these samples");
            return;
        };
        let samples: Vec<[f32; 5]> = (0..4u32)
            .flat_map(|p| (0..spp).map(move |i| (p, i)))
            .map(|(p, i)| {
                let (px, py) = (p % 2, p / 2);
                let s = source.sample(px, py, i);
                [
                    (px as f32 + s.x) / 2.0,
                    (py as f32 + s.y) / 2.0,
                    s.t,
                    s.square[0],
                    s.square[1],
                ]
            })
            .collect();
        ui.horizontal(|ui| {
            for (name, a, b) in [("x–y", 0, 1), ("t–u", 2, 3), ("u–v", 3, 4)] {
                ui.vertical(|ui| {
                    ui.small(name);
                    let (rect, _) = ui.allocate_exact_size(vec2(72.0, 72.0), Sense::hover());
                    let painter = ui.painter();
                    painter.rect_stroke(
                        rect,
                        0.0,
                        Stroke::new(1.0, Color32::GRAY),
                        egui::StrokeKind::Inside,
                    );
                    let at = |s: &[f32; 5]| {
                        pos2(
                            rect.min.x + s[a] * rect.width(),
                            rect.min.y + s[b] * rect.height(),
                        )
                    };
                    for s in &samples {
                        painter.circle_filled(at(s), 1.2, Color32::LIGHT_BLUE);
                    }
                });
            }
        });
        if spp < settings.spp {
            ui.small(format!("first {spp} of {} samples per pixel", settings.spp));
        }
    });
}
