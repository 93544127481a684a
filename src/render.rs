//! The front door: render a scene with a sampler on a backend, with timings and statistics.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::cpu::CpuFrame;
use crate::error::{Error, Result};
use crate::gpu::{GpuFrame, GpuRenderer};
use crate::progress::Progress;
use crate::sampling::{SampleSource, SamplerKind};
use crate::scene::{Effects, FrameGeometry, Scene};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Gpu,
    Cpu,
}

impl Backend {
    /// `gpu` or `cpu`, as on the command line and in the stats.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Gpu => "gpu",
            Backend::Cpu => "cpu",
        }
    }
}

impl std::str::FromStr for Backend {
    type Err = crate::Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "gpu" => Ok(Backend::Gpu),
            "cpu" => Ok(Backend::Cpu),
            _ => Err(crate::Error::bad_input(format!(
                "unknown backend '{s}': choose gpu or cpu"
            ))),
        }
    }
}

/// Parses `WIDTHxHEIGHT` (both ≥ 1) given to the command-line flag `flag`.
pub fn parse_size(flag: &str, text: &str) -> Result<[u32; 2]> {
    let bad = || {
        crate::Error::bad_input(format!(
            "{flag} {text}: expected WIDTHxHEIGHT with both ≥ 1, e.g. 1024x768"
        ))
    };
    let (w, h) = text.split_once('x').ok_or_else(bad)?;
    let size: [u32; 2] = [w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?];
    if size.contains(&0) {
        return Err(bad());
    }
    Ok(size)
}

/// What to render: sampler, samples per pixel, seed, optional image size override.
#[derive(Debug, Clone)]
pub struct RenderSettings {
    pub sampler: SamplerKind,
    pub spp: u32,
    pub seed: u32,
    /// Overrides the scene's resolution (the vertical field of view is kept).
    pub size: Option<[u32; 2]>,
    /// Record the nearest triangle id of every sample (tests; W·H·spp words).
    pub record_ids: bool,
    /// Keep the running sums here while rendering and resume from a matching file (GPU
    /// backend; the CPU oracle renders in one piece).
    pub checkpoint: Option<PathBuf>,
    /// Stop with [`crate::Error::Interrupted`] after this many sample chunks, leaving the
    /// checkpoint (splits a long reference into several runs).
    pub stop_after_chunks: Option<u32>,
    /// Simulate every effect (motion, defocus, transparency, textures, every material kind
    /// and filter, and the general ray test) even where the scene has none: the
    /// unspecialised pipeline, to measure what specialisation saves. GPU only; the image is
    /// the same.
    pub force_effects: bool,
}

impl RenderSettings {
    pub fn new(sampler: SamplerKind, spp: u32) -> Self {
        Self {
            sampler,
            spp,
            seed: 0,
            size: None,
            record_ids: false,
            checkpoint: None,
            stop_after_chunks: None,
            force_effects: false,
        }
    }
}

/// Wall-clock milliseconds per pipeline stage (names as the shader files).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    pub sample_table_ms: f64,
    /// Compiling the frame's specialised raster pipeline (0 when cached in this process).
    pub compile_ms: f64,
    pub upload_ms: f64,
    pub setup_ms: f64,
    pub bin_ms: f64,
    pub raster_ms: f64,
    pub shade_ms: f64,
    pub readback_ms: f64,
    pub resolve_ms: f64,
    pub total_ms: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct RenderStats {
    pub scene: String,
    pub sampler: String,
    pub spp: u32,
    pub seed: u32,
    pub width: u32,
    pub height: u32,
    pub backend: String,
    pub adapter: String,
    pub effects: Effects,
    pub triangles: usize,
    pub samples: u64,
    /// Exact (sample, triangle) visibility tests run after the bounding-box reject.
    pub sample_tests: u64,
    /// Tests that found the sample inside the triangle.
    pub hits: u64,
    /// Sample-test efficiency: hits / sample_tests.
    pub ste: f64,
    /// Triangle references in all tile lists after binning.
    pub tile_list_entries: u64,
    /// Whether the GPU raster rejected samples by per-sample bounds before the exact test
    /// (`None` on the CPU oracle). Only `sample_tests` and the time depend on it (a resumed
    /// render's tests include its checkpoint's, whatever setting those chunks ran with).
    pub sample_bounds: Option<bool>,
    /// Time cells the GPU binned per tile (1: pixel batches over whole-shutter lists; the
    /// CPU oracle has none).
    pub time_cells: u32,
    /// Sample chunks the render was split into (bounded memory at any spp).
    pub chunks: u32,
    /// Triangle batches (each fits one storage binding).
    pub triangle_batches: u32,
    /// Raster dispatches per chunk: list slices of every batch, each bounded in loop length.
    pub raster_dispatches_per_chunk: u32,
    /// Chunks taken from a checkpoint instead of rendered in this run.
    pub resumed_chunks: u32,
    /// Why a checkpoint at the render's path was not resumed (damaged, or from a render of
    /// another chunk count): the render started afresh.
    pub rejected_checkpoint: Option<String>,
    /// Bytes copied from the device to the host (list lengths, totals, recorded ids).
    pub readback_bytes: u64,
    pub samples_per_second: f64,
    pub timings: Timings,
}

impl RenderStats {
    pub fn new(frame: &FrameGeometry) -> Self {
        Self {
            scene: String::new(),
            sampler: String::new(),
            spp: 0,
            seed: 0,
            width: frame.camera.width,
            height: frame.camera.height,
            backend: String::new(),
            adapter: String::new(),
            effects: frame.effects,
            triangles: frame.triangles.len(),
            samples: 0,
            sample_tests: 0,
            hits: 0,
            ste: 0.0,
            tile_list_entries: 0,
            sample_bounds: None,
            time_cells: 1,
            chunks: 0,
            triangle_batches: 0,
            raster_dispatches_per_chunk: 0,
            resumed_chunks: 0,
            rejected_checkpoint: None,
            readback_bytes: 0,
            samples_per_second: 0.0,
            timings: Timings::default(),
        }
    }
}

/// A rendered image: linear RGB, row-major, plus statistics.
#[derive(Debug, Clone)]
pub struct RenderImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
    /// Nearest triangle id per sample, pixel-major, when requested.
    pub sample_ids: Option<Vec<u32>>,
    /// The oracle's per-sample `AMBIGUOUS_*` flags (`crate::cpu`), with the ids: where the
    /// f32 GPU may legitimately differ.
    pub sample_flags: Option<Vec<u8>>,
    pub stats: RenderStats,
}

/// How much more of a frame one [`RenderFrame::advance`] call renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Budget {
    /// At most this many sample chunks.
    Chunks(u32),
    /// Chunks until this much time has passed (at least one chunk).
    Time(Duration),
    /// Every chunk left.
    Rest,
}

/// Where a frame stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameStatus {
    pub chunks_done: u32,
    pub chunks: u32,
    /// Samples per pixel in the chunks done, and of the whole render.
    pub spp_done: u32,
    pub spp: u32,
    /// Wall time since `begin`, set-up included.
    pub elapsed: Duration,
}

enum FrameBackend<'r> {
    Gpu(Box<GpuFrame<'r>>),
    Cpu(Box<CpuFrame>),
}

/// One render in progress on either backend, refined chunk by chunk of samples: the one
/// API that `render`, `reference`, `bench`, the viewer and the study use.
///
/// ```no_run
/// use std::time::Duration;
/// use strata::{Backend, Budget, NoProgress, RenderSettings, Renderer, SamplerKind, Scene};
///
/// let scene = Scene::load("scenes/02-billboard-motion-defocus.toml")?;
/// let mut renderer = Renderer::new(Backend::Gpu, None)?;
/// let settings = RenderSettings::new(SamplerKind::SobolOwen, 1024);
/// let mut frame = renderer.begin(&scene, &settings, &NoProgress)?;
/// while frame.advance(Budget::Time(Duration::from_millis(100)), &NoProgress)? {
///     let preview = frame.snapshot()?; // the mean of the samples so far
///     println!("{} spp so far", frame.status().spp_done);
/// #   let _ = preview;
/// }
/// let image = frame.finish(&NoProgress)?;
/// # Ok::<(), strata::Error>(())
/// ```
pub struct RenderFrame<'r> {
    backend: FrameBackend<'r>,
    scene: String,
    settings: RenderSettings,
    started: Instant,
    sample_table_ms: f64,
    progress_started: bool,
}

impl RenderFrame<'_> {
    pub fn status(&self) -> FrameStatus {
        let (chunks_done, chunks, spp_done) = match &self.backend {
            FrameBackend::Gpu(f) => (f.chunks_done(), f.chunks(), f.spp_done()),
            FrameBackend::Cpu(f) => (f.chunks_done(), f.chunks(), f.spp_done()),
        };
        FrameStatus {
            chunks_done,
            chunks,
            spp_done,
            spp: self.settings.spp,
            elapsed: self.started.elapsed(),
        }
    }

    /// Whether every chunk is done.
    pub fn is_complete(&self) -> bool {
        let s = self.status();
        s.chunks_done == s.chunks
    }

    /// Renders more chunks within `budget`; `Ok(true)` while chunks remain. `progress`
    /// counts raster dispatches (GPU) or image rows (CPU) over the whole render.
    pub fn advance(&mut self, budget: Budget, progress: &dyn Progress) -> Result<bool> {
        if !self.progress_started {
            self.progress_started = true;
            match &self.backend {
                FrameBackend::Gpu(f) => {
                    progress.start(f.dispatches_left(), "gpu raster dispatches")
                }
                FrameBackend::Cpu(f) => progress.start(f.rows_left(), "cpu raster rows"),
            }
        }
        let start = Instant::now();
        let mut done = 0;
        while !self.is_complete() {
            let enough = match budget {
                Budget::Chunks(n) => done >= n,
                Budget::Time(limit) => done > 0 && start.elapsed() >= limit,
                Budget::Rest => false,
            };
            if enough {
                break;
            }
            match &mut self.backend {
                FrameBackend::Gpu(f) => f.render_chunk(progress)?,
                FrameBackend::Cpu(f) => f.render_chunk(progress),
            }
            done += 1;
        }
        if self.is_complete() {
            progress.finish();
        }
        Ok(!self.is_complete())
    }

    /// The image of the samples done so far, with statistics; after the last chunk, the
    /// render's result (its checkpoint is then removed).
    pub fn snapshot(&mut self) -> Result<RenderImage> {
        let mut image = match &mut self.backend {
            FrameBackend::Gpu(f) => f.snapshot()?,
            FrameBackend::Cpu(f) => f.snapshot(),
        };
        let stats = &mut image.stats;
        stats.scene = self.scene.clone();
        stats.sampler = self.settings.sampler.name().into();
        stats.spp = self.status().spp_done;
        stats.seed = self.settings.seed;
        stats.ste = if stats.sample_tests > 0 {
            stats.hits as f64 / stats.sample_tests as f64
        } else {
            0.0
        };
        stats.timings.sample_table_ms = self.sample_table_ms;
        stats.timings.total_ms = self.started.elapsed().as_secs_f64() * 1e3;
        stats.samples_per_second = stats.samples as f64 / (stats.timings.total_ms * 1e-3);
        Ok(image)
    }

    /// Writes the checkpoint now, if the render keeps one and has a chunk done (GPU);
    /// whether it wrote.
    pub fn save_checkpoint(&mut self) -> Result<bool> {
        match &mut self.backend {
            FrameBackend::Gpu(f) => f.save_checkpoint(),
            FrameBackend::Cpu(_) => Ok(false),
        }
    }

    /// Renders the chunks left and returns the image.
    pub fn finish(mut self, progress: &dyn Progress) -> Result<RenderImage> {
        self.advance(Budget::Rest, progress)?;
        self.snapshot()
    }
}

/// A renderer on one backend, holding the GPU device and its cached pipelines.
pub enum Renderer {
    Gpu(Box<GpuRenderer>),
    Cpu,
}

impl Renderer {
    pub fn new(backend: Backend, adapter: Option<&str>) -> Result<Self> {
        Ok(match backend {
            Backend::Gpu => Renderer::Gpu(Box::new(GpuRenderer::new(adapter)?)),
            Backend::Cpu => Renderer::Cpu,
        })
    }

    /// `gpu` or `cpu`, as in the stats.
    pub fn backend_name(&self) -> &'static str {
        match self {
            Renderer::Gpu(_) => Backend::Gpu.name(),
            Renderer::Cpu => Backend::Cpu.name(),
        }
    }

    /// Starts rendering `scene`: builds its geometry and samples, uploads, sets up and bins
    /// (GPU), and resumes from `settings.checkpoint` when it holds this render's state.
    /// `progress` reports the sample table's generation where that is long (best candidate).
    pub fn begin(
        &mut self,
        scene: &Scene,
        settings: &RenderSettings,
        progress: &dyn Progress,
    ) -> Result<RenderFrame<'_>> {
        let started = Instant::now();
        let frame = scene.geometry(settings.size)?;
        let table_start = Instant::now();
        let source = SampleSource::new(settings.sampler, settings.spp, settings.seed, progress)?;
        let sample_table_ms = table_start.elapsed().as_secs_f64() * 1e3;
        let backend = match self {
            Renderer::Gpu(gpu) => {
                FrameBackend::Gpu(Box::new(gpu.begin(&frame, &source, settings)?))
            }
            Renderer::Cpu => FrameBackend::Cpu(Box::new(CpuFrame::new(
                frame,
                source,
                settings.spp,
                settings.record_ids,
            )?)),
        };
        Ok(RenderFrame {
            backend,
            scene: scene.name.clone(),
            settings: settings.clone(),
            started,
            sample_table_ms,
            progress_started: false,
        })
    }

    /// Renders `scene` whole: `begin`, then every chunk. With `settings.stop_after_chunks`,
    /// stops after that many chunks with [`Error::Interrupted`], leaving the checkpoint.
    pub fn render(
        &mut self,
        scene: &Scene,
        settings: &RenderSettings,
        progress: &dyn Progress,
    ) -> Result<RenderImage> {
        let mut frame = self.begin(scene, settings, progress)?;
        if let Some(limit) = settings.stop_after_chunks {
            let more = frame.advance(Budget::Chunks(limit), progress)?;
            if more {
                progress.finish();
                let checkpoint = settings.checkpoint.clone().ok_or_else(|| {
                    Error::bad_input("stopping early needs a checkpoint file to resume from")
                })?;
                frame.save_checkpoint()?;
                let s = frame.status();
                return Err(Error::Interrupted {
                    done: s.chunks_done,
                    total: s.chunks,
                    checkpoint,
                });
            }
        }
        frame.finish(progress)
    }
}
