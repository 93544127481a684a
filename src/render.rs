//! The front door: render a scene with a sampler on a backend, with timings and statistics.

use std::path::PathBuf;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use crate::error::Result;
use crate::gpu::GpuRenderer;
use crate::sampling::{SampleSource, SamplerKind};
use crate::scene::{Effects, FrameGeometry, Scene};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Gpu,
    Cpu,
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
        }
    }
}

/// Wall-clock milliseconds per pipeline stage (names as the shader files).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    pub sample_table_ms: f64,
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
    /// Sample chunks the render was split into (bounded memory at any spp).
    pub chunks: u32,
    /// Triangle batches (each fits one storage binding).
    pub triangle_batches: u32,
    /// Raster dispatches per chunk: list slices of every batch, each bounded in loop length.
    pub raster_dispatches_per_chunk: u32,
    /// Chunks taken from a checkpoint instead of rendered in this run.
    pub resumed_chunks: u32,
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
            chunks: 0,
            triangle_batches: 0,
            raster_dispatches_per_chunk: 0,
            resumed_chunks: 0,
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

/// Progress for long work: an indicatif bar on a terminal; elsewhere (a log, CI, a pipe) a
/// plain line on stderr every [`PLAIN_INTERVAL`] once the work has run that long, so short
/// commands stay quiet and long ones still show they are alive.
pub struct Progress {
    bar: ProgressBar,
    plain: Option<std::sync::Mutex<PlainProgress>>,
}

/// How often plain progress lines are written.
pub const PLAIN_INTERVAL: std::time::Duration = std::time::Duration::from_secs(10);

struct PlainProgress {
    message: &'static str,
    len: u64,
    pos: u64,
    started: Instant,
    last_line: Option<Instant>,
}

impl PlainProgress {
    fn line(&mut self, now: Instant) {
        self.last_line = Some(now);
        eprintln!(
            "strata: {} {}/{} ({:.0} s)",
            self.message,
            self.pos,
            self.len,
            (now - self.started).as_secs_f64()
        );
    }
}

impl Progress {
    pub fn hidden() -> Self {
        Self {
            bar: ProgressBar::hidden(),
            plain: None,
        }
    }

    /// A bar on stderr when it is a terminal, plain lines otherwise.
    pub fn terminal() -> Self {
        use std::io::IsTerminal;
        if !std::io::stderr().is_terminal() {
            return Self {
                bar: ProgressBar::hidden(),
                plain: Some(std::sync::Mutex::new(PlainProgress {
                    message: "",
                    len: 0,
                    pos: 0,
                    started: Instant::now(),
                    last_line: None,
                })),
            };
        }
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{msg:>18} [{bar:40}] {pos}/{len} ({eta})")
                .expect("static template")
                .progress_chars("=> "),
        );
        Self { bar, plain: None }
    }

    fn with_plain(&self, f: impl FnOnce(&mut PlainProgress)) {
        if let Some(plain) = &self.plain {
            f(&mut plain.lock().unwrap_or_else(|e| e.into_inner()));
        }
    }

    pub fn start(&self, len: u64, message: &'static str) {
        self.bar.reset();
        self.bar.set_length(len);
        self.bar.set_position(0);
        self.bar.set_message(message);
        self.with_plain(|p| {
            *p = PlainProgress {
                message,
                len,
                pos: 0,
                started: Instant::now(),
                last_line: None,
            }
        });
    }

    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
        self.with_plain(|p| {
            p.pos += n;
            let now = Instant::now();
            if now - p.last_line.unwrap_or(p.started) >= PLAIN_INTERVAL {
                p.line(now);
            }
        });
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
        // Close a reported run with its final count.
        self.with_plain(|p| {
            if p.last_line.is_some() && p.pos > 0 {
                p.line(Instant::now());
                p.last_line = None;
            }
        });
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

    pub fn render(
        &mut self,
        scene: &Scene,
        settings: &RenderSettings,
        progress: &Progress,
    ) -> Result<RenderImage> {
        let start = Instant::now();
        let frame = scene.geometry(settings.size)?;
        let table_start = Instant::now();
        let source = SampleSource::new(settings.sampler, settings.spp, settings.seed, progress)?;
        let sample_table_ms = table_start.elapsed().as_secs_f64() * 1e3;
        let mut image = match self {
            Renderer::Gpu(gpu) => gpu.render(&frame, &source, settings, progress)?,
            Renderer::Cpu => {
                crate::cpu::render(&frame, &source, settings.spp, settings.record_ids, progress)
            }
        };
        let stats = &mut image.stats;
        stats.scene = scene.name.clone();
        stats.sampler = settings.sampler.name().into();
        stats.spp = settings.spp;
        stats.seed = settings.seed;
        stats.ste = if stats.sample_tests > 0 {
            stats.hits as f64 / stats.sample_tests as f64
        } else {
            0.0
        };
        stats.timings.sample_table_ms = sample_table_ms;
        stats.timings.total_ms = start.elapsed().as_secs_f64() * 1e3;
        stats.samples_per_second = stats.samples as f64 / (stats.timings.total_ms * 1e-3);
        Ok(image)
    }
}
