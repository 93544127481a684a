//! The viewer's state and layout: settings on the left, the error plot at the bottom, the
//! render, reference and error map side by side in the middle. Work goes to the render
//! worker; its updates are applied at the start of each frame, so the UI never blocks.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender};

use eframe::egui;
use serde::{Deserialize, Serialize};

use strata::image_io::Image;
use strata::metrics::blur::Plane;
use strata::{Backend, SamplerKind};

use crate::images::{ErrorMap, Views};
use crate::worker::{self, Command, Errors, Request, Update};
use crate::{controls, pattern, plot};

/// What the user chose; kept between runs (eframe storage).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    pub scene: PathBuf,
    pub sampler: String,
    pub spp: u32,
    pub seed: u32,
    pub width: u32,
    pub gpu: bool,
    pub force_effects: bool,
    /// GPU: per-sample bounds forced on or off (`None`: the device's default).
    pub sample_bounds: Option<bool>,
    pub reference_spp: u32,
    pub evolved_weights: bool,
    pub mono: bool,
    pub exposure: f32,
    pub error_map: ErrorMap,
    pub save_folder: PathBuf,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            scene: PathBuf::from("scenes/02-billboard-motion-defocus.toml"),
            sampler: SamplerKind::Stratified.name().into(),
            spp: 16,
            seed: 0,
            width: 512,
            gpu: true,
            force_effects: false,
            sample_bounds: None,
            reference_spp: 1024,
            evolved_weights: false,
            mono: false,
            exposure: 0.0,
            error_map: ErrorMap::Bpmse,
            save_folder: PathBuf::from("."),
        }
    }
}

impl Settings {
    /// The worker's request, or why these settings cannot be rendered.
    pub fn request(&self) -> Result<Request, String> {
        let sampler: SamplerKind = self
            .sampler
            .parse()
            .map_err(|e: strata::Error| e.to_string())?;
        if self.spp == 0 || self.spp >= self.reference_spp {
            return Err(format!(
                "spp {} must be at least 1 and below the reference's {}",
                self.spp, self.reference_spp
            ));
        }
        Ok(Request {
            scene: self.scene.clone(),
            sampler,
            spp: self.spp,
            seed: self.seed,
            width: (self.width > 0).then_some(self.width),
            backend: if self.gpu { Backend::Gpu } else { Backend::Cpu },
            force_effects: self.force_effects,
            sample_bounds: if self.gpu { self.sample_bounds } else { None },
            reference_spp: self.reference_spp,
            evolved_weights: self.evolved_weights,
            mono: self.mono,
        })
    }
}

/// One point of the error-vs-time curve of the current render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    pub ms: f64,
    pub spp: u32,
    pub errors: Errors,
}

/// A finished curve kept on the plot for comparison.
pub struct Pinned {
    pub label: String,
    pub points: Vec<CurvePoint>,
}

/// Where the worker is.
#[derive(Debug, Clone, PartialEq)]
pub enum Activity {
    Idle,
    Reference { done: u32, total: u32 },
    Rendering,
    Done,
    Cancelled,
}

pub struct ViewerApp {
    pub settings: Settings,
    /// The settings of the last request sent, to notice changes.
    requested: Option<Settings>,
    commands: Sender<Command>,
    updates: Receiver<Update>,
    pub activity: Activity,
    pub error: Option<String>,
    pub render: Option<Image>,
    pub reference: Option<Image>,
    pub reference_cached: bool,
    pub heatmap: Option<Plane>,
    pub flip_map: Option<Vec<f32>>,
    pub errors: Option<Errors>,
    pub spp_done: u32,
    pub summary: String,
    pub curve: Vec<CurvePoint>,
    pub pinned: Vec<Pinned>,
    /// The plot's x axis: spp instead of time.
    pub plot_by_spp: bool,
    pub views: Views,
    /// Bundled scenes for the picker.
    pub scenes: Vec<PathBuf>,
    /// A line about the last save.
    pub message: Option<String>,
    pub clock: Clock,
}

/// UI timing for `--bench`: time to the first image, and frames drawn while the worker
/// renders (reference and render), to show the UI stays responsive.
#[derive(Debug, Clone)]
pub struct Clock {
    pub opened: std::time::Instant,
    pub first_image: Option<std::time::Duration>,
    pub busy_frames: u32,
    pub busy_time: std::time::Duration,
    last_frame: Option<std::time::Instant>,
    /// When the first render finished.
    pub finished: Option<std::time::Duration>,
}

impl Clock {
    fn new() -> Self {
        Self {
            opened: std::time::Instant::now(),
            first_image: None,
            busy_frames: 0,
            busy_time: std::time::Duration::ZERO,
            last_frame: None,
            finished: None,
        }
    }

    fn tick(&mut self, busy: bool, has_image: bool, done: bool) {
        let now = std::time::Instant::now();
        if busy && let Some(last) = self.last_frame {
            self.busy_frames += 1;
            self.busy_time += now - last;
        }
        self.last_frame = Some(now);
        if has_image && self.first_image.is_none() {
            self.first_image = Some(self.opened.elapsed());
        }
        if done && self.finished.is_none() {
            self.finished = Some(self.opened.elapsed());
        }
    }

    /// The summary `--bench` prints.
    pub fn report(&self) -> String {
        let secs = |d: Option<std::time::Duration>| {
            d.map_or("–".into(), |d| format!("{:.2} s", d.as_secs_f64()))
        };
        format!(
            "first image {} and finished {} after opening; UI {:.1} frames/s while rendering ({} frames in {:.2} s)",
            secs(self.first_image),
            secs(self.finished),
            self.busy_frames as f64 / self.busy_time.as_secs_f64().max(1e-9),
            self.busy_frames,
            self.busy_time.as_secs_f64()
        )
    }
}

impl ViewerApp {
    /// A viewer with its own render worker, listing the scenes of `scene_folder` and caching
    /// references in `cache` (see [`worker::cache_folder`]).
    pub fn new(
        settings: Settings,
        adapter: Option<String>,
        scene_folder: &std::path::Path,
        cache: Option<PathBuf>,
    ) -> Self {
        let (commands, updates) = worker::spawn(adapter, cache);
        let mut scenes: Vec<PathBuf> = std::fs::read_dir(scene_folder)
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| worker::is_scene(p))
                    .collect()
            })
            .unwrap_or_default();
        scenes.sort();
        Self {
            settings,
            requested: None,
            commands,
            updates,
            activity: Activity::Idle,
            error: None,
            render: None,
            reference: None,
            reference_cached: false,
            heatmap: None,
            flip_map: None,
            errors: None,
            spp_done: 0,
            summary: String::new(),
            curve: Vec::new(),
            pinned: Vec::new(),
            plot_by_spp: false,
            views: Views::default(),
            scenes,
            message: None,
            clock: Clock::new(),
        }
    }

    /// Whether the worker still has work (for tests and repaint scheduling).
    pub fn busy(&self) -> bool {
        matches!(
            self.activity,
            Activity::Reference { .. } | Activity::Rendering
        )
    }

    /// Sends a request when the settings changed since the last one.
    fn request_if_changed(&mut self) {
        let display_only = |s: &Settings| Settings {
            exposure: 0.0,
            error_map: ErrorMap::Bpmse,
            save_folder: PathBuf::new(),
            ..s.clone()
        };
        if self.requested.as_ref().map(display_only) == Some(display_only(&self.settings)) {
            return;
        }
        self.requested = Some(self.settings.clone());
        match self.settings.request() {
            Ok(request) => {
                self.error = None;
                self.curve.clear();
                self.errors = None;
                self.activity = Activity::Rendering;
                let _ = self.commands.send(Command::Render(request));
            }
            Err(why) => self.error = Some(why),
        }
    }

    pub fn cancel(&mut self) {
        let _ = self.commands.send(Command::Cancel);
    }

    /// Applies the worker's updates.
    pub fn poll(&mut self) {
        while let Ok(update) = self.updates.try_recv() {
            match update {
                Update::ReferenceProgress { done, total } => {
                    self.activity = Activity::Reference { done, total }
                }
                Update::Reference { image, cached } => {
                    self.reference = Some(image);
                    self.reference_cached = cached;
                    self.activity = Activity::Rendering;
                }
                Update::Frame(frame) => {
                    if let Some(errors) = frame.errors {
                        self.curve.push(CurvePoint {
                            ms: frame.render_ms,
                            spp: frame.spp_done,
                            errors,
                        });
                    }
                    self.render = Some(frame.image);
                    self.heatmap = frame.heatmap;
                    self.flip_map = frame.flip_map;
                    self.errors = frame.errors;
                    self.spp_done = frame.spp_done;
                    self.summary = frame.summary;
                    self.activity = if frame.done {
                        Activity::Done
                    } else {
                        Activity::Rendering
                    };
                }
                Update::Failed(why) => {
                    self.error = Some(why);
                    self.activity = Activity::Idle;
                }
                Update::Cancelled => self.activity = Activity::Cancelled,
            }
            self.views.invalidate();
        }
    }

    /// What tells the current curve from others: the sampling, and what changes its time.
    fn curve_label(&self) -> String {
        let s = &self.settings;
        let mut label = format!("{} {} spp seed {}", s.sampler, s.spp, s.seed);
        if !s.gpu {
            label += ", cpu";
        } else if let Some(on) = s.sample_bounds {
            label += if on { ", bounds on" } else { ", bounds off" };
        }
        if s.force_effects {
            label += ", every effect";
        }
        label
    }

    /// Pins the current curve onto the plot.
    pub fn pin(&mut self) {
        if !self.curve.is_empty() {
            self.pinned.push(Pinned {
                label: self.curve_label(),
                points: self.curve.clone(),
            });
        }
    }

    /// The whole window: also what the headless tests drive.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        self.poll();
        self.clock.tick(
            self.busy(),
            self.render.is_some(),
            self.activity == Activity::Done,
        );
        self.request_if_changed();
        egui::Panel::left("controls")
            .default_size(260.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    controls::show(ui, self);
                    ui.separator();
                    pattern::show(ui, &self.settings);
                });
            });
        egui::Panel::bottom("plot")
            .default_size(220.0)
            .show(ui, |ui| plot::show(ui, self));
        egui::CentralPanel::default_margins().show(ui, |ui| crate::images::show(ui, self));
        if self.busy() {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(50));
        }
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if let Ok(json) = serde_json::to_string(&self.settings) {
            storage.set_string(SETTINGS_KEY, json);
        }
    }
}

pub const SETTINGS_KEY: &str = "strata-viewer-settings";
