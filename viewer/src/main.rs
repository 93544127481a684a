//! strata-viewer: opens a window and shows one render of a scene.
//!
//! Usage: `strata-viewer [SCENE.toml] [--spp N] [--backend gpu|cpu]`.

use anyhow::{Context, Result};
use eframe::egui;

use strata::{Backend, RenderImage, RenderSettings, Renderer, SamplerKind, Scene};

struct ViewerApp {
    image: RenderImage,
    texture: Option<egui::TextureHandle>,
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let image = &self.image;
        let texture = self.texture.get_or_insert_with(|| {
            let rgb = strata::image_io::to_srgb8(&image.pixels);
            let colour =
                egui::ColorImage::from_rgb([image.width as usize, image.height as usize], &rgb);
            ui.ctx()
                .load_texture("render", colour, egui::TextureOptions::NEAREST)
        });
        let s = &image.stats;
        ui.label(format!(
            "{} — {} {} spp on {} ({}): {:.1} ms, STE {:.3}",
            s.scene, s.sampler, s.spp, s.backend, s.adapter, s.timings.total_ms, s.ste
        ));
        ui.add(egui::Image::new(&*texture).shrink_to_fit());
    }
}

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let mut scene_path = "scenes/01-billboard-motion.toml".to_string();
    let mut spp = 16;
    let mut backend = Backend::Gpu;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--spp" => spp = args.next().context("--spp needs a number")?.parse()?,
            "--backend" => backend = args.next().context("--backend needs gpu or cpu")?.parse()?,
            _ => scene_path = arg,
        }
    }
    let scene = Scene::load(&scene_path)?;
    let mut renderer = Renderer::new(backend, None)?;
    let image = renderer.render(
        &scene,
        &RenderSettings::new(SamplerKind::Stratified, spp),
        &strata::NoProgress,
    )?;
    let app = ViewerApp {
        image,
        texture: None,
    };
    eframe::run_native(
        "strata viewer",
        eframe::NativeOptions::default(),
        Box::new(|_cc| Ok(Box::new(app))),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the viewer window: {e}"))
}
