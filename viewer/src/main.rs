//! strata-viewer: opens the window. `strata-viewer [SCENE.toml] [--sampler S] [--spp N]
//! [--seed K] [--width W] [--backend gpu|cpu] [--adapter NAME]`; settings not given come
//! from the last session.

use clap::Parser;
use eframe::egui;

use strata_viewer::{Settings, ViewerApp, app::SETTINGS_KEY};

#[derive(Parser)]
#[command(
    name = "strata-viewer",
    version,
    about = "Render, reference and BPMSE heatmap side by side, refining live"
)]
struct Args {
    /// Scene file (TOML).
    scene: Option<std::path::PathBuf>,
    #[arg(long)]
    sampler: Option<String>,
    #[arg(long)]
    spp: Option<u32>,
    #[arg(long)]
    seed: Option<u32>,
    /// Render width (aspect kept).
    #[arg(long)]
    width: Option<u32>,
    /// gpu or cpu.
    #[arg(long)]
    backend: Option<String>,
    /// Vulkan adapter name (substring); also $STRATA_ADAPTER.
    #[arg(long)]
    adapter: Option<String>,
    /// Folder of the scene picker's bundled scenes.
    #[arg(long, default_value = "scenes")]
    scenes: std::path::PathBuf,
    /// Print the time to the first image and the frame rate while refining, then close
    /// when the render is done.
    #[arg(long)]
    bench: bool,
}

/// The app, closing itself after one finished render under `--bench`.
struct Bench(ViewerApp);

impl eframe::App for Bench {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        eframe::App::ui(&mut self.0, ui, frame);
        ui.ctx().request_repaint();
        if self.0.clock.finished.is_some() {
            eprintln!("{}: {}", self.0.summary, self.0.clock.report());
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
        if let Some(error) = &self.0.error {
            eprintln!("error: {error}");
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }
}

fn main() -> eframe::Result<()> {
    let args = Args::parse();
    eframe::run_native(
        "strata viewer",
        eframe::NativeOptions {
            viewport: egui::ViewportBuilder::default().with_inner_size([1500.0, 860.0]),
            ..Default::default()
        },
        Box::new(move |cc| {
            let mut settings: Settings = cc
                .storage
                .and_then(|s| s.get_string(SETTINGS_KEY))
                .and_then(|json| serde_json::from_str(&json).ok())
                .unwrap_or_default();
            if let Some(scene) = args.scene {
                settings.scene = scene;
            }
            settings.sampler = args.sampler.unwrap_or(settings.sampler);
            settings.spp = args.spp.unwrap_or(settings.spp);
            settings.seed = args.seed.unwrap_or(settings.seed);
            settings.width = args.width.unwrap_or(settings.width);
            if let Some(backend) = args.backend {
                settings.gpu = match backend.parse::<strata::Backend>()? {
                    strata::Backend::Gpu => true,
                    strata::Backend::Cpu => false,
                };
            }
            let app = ViewerApp::new(
                settings,
                args.adapter,
                &args.scenes,
                strata_viewer::worker::cache_folder(),
            );
            Ok(if args.bench {
                Box::new(Bench(app))
            } else {
                Box::new(app)
            })
        }),
    )
}
