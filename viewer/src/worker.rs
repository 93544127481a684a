//! The render worker: a thread that owns the renderer, loads or renders the reference, then
//! refines the render chunk by chunk through strata's streaming API, sending a snapshot
//! with its errors after each step. The UI never waits on it: requests go in over one
//! channel, updates come back over another, and a newer request or a cancel ends the
//! current work at the next chunk.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender, TryRecvError};
use std::time::{Duration, Instant};

use strata::image_io::Image;
use strata::metrics::blur::Plane;
use strata::metrics::bpmse::{self, ColourMode};
use strata::metrics::{basic, flip, weights};
use strata::study::reference;
use strata::{Backend, Budget, NoProgress, RenderSettings, Renderer, SamplerKind, Scene};

/// What to render.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    pub scene: PathBuf,
    pub sampler: SamplerKind,
    pub spp: u32,
    pub seed: u32,
    /// Image width (aspect kept); `None`: the scene's own size.
    pub width: Option<u32>,
    pub backend: Backend,
    pub force_effects: bool,
    /// GPU: per-sample bounds forced on or off (`None`: the device's default).
    pub sample_bounds: Option<bool>,
    pub reference_spp: u32,
    /// BPMSE weights: the CSF-derived ones or the study's evolved ones.
    pub evolved_weights: bool,
    pub mono: bool,
}

/// Messages to the worker.
pub enum Command {
    Render(Request),
    /// Stop the current work (the reference or the render) at the next chunk.
    Cancel,
}

/// The errors of a snapshot against the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Errors {
    pub bpmse: f64,
    pub psnr: f64,
    /// Mean FLIP, computed on the final image only (it costs more than a chunk).
    pub flip: Option<f64>,
}

/// Messages from the worker.
pub enum Update {
    /// The reference is being rendered: chunks done of all.
    ReferenceProgress {
        done: u32,
        total: u32,
    },
    Reference {
        image: Image,
        cached: bool,
    },
    /// A snapshot of the render: the image of the samples so far.
    Frame(Box<Frame>),
    /// The request failed (missing scene, no adapter, …); the message says why.
    Failed(String),
    Cancelled,
}

pub struct Frame {
    pub image: Image,
    pub heatmap: Option<Plane>,
    pub flip_map: Option<Vec<f32>>,
    pub errors: Option<Errors>,
    pub spp_done: u32,
    pub spp: u32,
    /// Render time so far (sample table, setup and chunks; metrics excluded).
    pub render_ms: f64,
    pub done: bool,
    pub summary: String,
}

/// How long one refinement step renders before a snapshot goes to the UI.
const STEP: Duration = Duration::from_millis(150);

/// Starts the worker thread; references are cached in `cache` (none: not cached).
pub fn spawn(
    adapter: Option<String>,
    cache: Option<PathBuf>,
) -> (Sender<Command>, Receiver<Update>) {
    let (commands, inbox) = std::sync::mpsc::channel();
    let (outbox, updates) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("strata-render".into())
        .spawn(move || Worker::new(adapter, cache, outbox).serve(inbox))
        .expect("spawn the render thread");
    (commands, updates)
}

struct Worker {
    adapter: Option<String>,
    cache: Option<PathBuf>,
    out: Sender<Update>,
    /// One renderer per backend, made on first use (the GPU's pipelines stay cached).
    gpu: Option<Renderer>,
    cpu: Option<Renderer>,
}

/// Why work stopped early.
enum Stop {
    /// A newer request replaces this one.
    Superseded(Request),
    Cancelled,
    /// The UI is gone.
    Closed,
}

impl Worker {
    fn new(adapter: Option<String>, cache: Option<PathBuf>, out: Sender<Update>) -> Self {
        Self {
            adapter,
            cache,
            out,
            gpu: None,
            cpu: None,
        }
    }

    fn serve(mut self, inbox: Receiver<Command>) {
        let mut next = None;
        loop {
            let request = match next.take() {
                Some(r) => r,
                None => match inbox.recv() {
                    Ok(Command::Render(r)) => r,
                    Ok(Command::Cancel) => continue,
                    Err(_) => return,
                },
            };
            match self.handle(&request, &inbox) {
                Ok(None) => {}
                Ok(Some(Stop::Superseded(r))) => next = Some(r),
                Ok(Some(Stop::Cancelled)) => {
                    let _ = self.out.send(Update::Cancelled);
                }
                Ok(Some(Stop::Closed)) => return,
                Err(e) => {
                    let _ = self.out.send(Update::Failed(format!("{e:#}")));
                }
            }
        }
    }

    fn renderer(&mut self, backend: Backend) -> strata::Result<&mut Renderer> {
        let slot = match backend {
            Backend::Gpu => &mut self.gpu,
            Backend::Cpu => &mut self.cpu,
        };
        if slot.is_none() {
            *slot = Some(Renderer::new(backend, self.adapter.as_deref())?);
        }
        Ok(slot.as_mut().expect("made above"))
    }

    /// Renders `request`: reference first, then the refining render. `Ok(Some(stop))` when
    /// a command interrupted it.
    fn handle(
        &mut self,
        request: &Request,
        inbox: &Receiver<Command>,
    ) -> anyhow::Result<Option<Stop>> {
        let scene = Scene::load(&request.scene)?;
        let size = request.width.map(|w| scene.size_at_width(w));
        let reference = match self.reference(request, &scene, size, inbox)? {
            Ok(image) => image,
            Err(stop) => return Ok(Some(stop)),
        };
        let mut settings = RenderSettings::new(request.sampler, request.spp);
        settings.seed = request.seed;
        settings.size = size;
        settings.force_effects = request.force_effects;
        let weights = if request.evolved_weights {
            weights::EVOLVED
        } else {
            weights::csf_weights(weights::DEFAULT_PPD, weights::DEFAULT_F0)
        };
        let mode = if request.mono {
            ColourMode::Mono
        } else {
            ColourMode::Rgb
        };
        let out = self.out.clone();
        let renderer = self.renderer(request.backend)?;
        if let Renderer::Gpu(gpu) = renderer {
            gpu.set_sample_bounds(request.sample_bounds);
        }
        let mut frame = renderer.begin(&scene, &settings, &NoProgress)?;
        let mut render_ms = 0.0;
        loop {
            let start = Instant::now();
            let more = frame.advance(Budget::Time(STEP), &NoProgress)?;
            render_ms += start.elapsed().as_secs_f64() * 1e3;
            let snapshot = frame.snapshot()?;
            let s = &snapshot.stats;
            let effects = match (s.effects.motion, s.effects.defocus) {
                (true, true) => "motion + defocus",
                (true, false) => "motion",
                (false, true) => "defocus",
                (false, false) => "static, in focus",
            };
            let summary = format!(
                "{} {}×{} ({effects}{}) {} on {} ({}), STE {:.3}{}",
                s.scene,
                s.width,
                s.height,
                if request.force_effects {
                    ", every effect simulated"
                } else {
                    ""
                },
                s.sampler,
                s.backend,
                s.adapter,
                s.ste,
                match s.sample_bounds {
                    Some(true) => " with per-sample bounds",
                    _ => "",
                }
            );
            let image = Image::new(snapshot.width, snapshot.height, snapshot.pixels);
            let status = frame.status();
            let (heatmap, errors, final_flip) = measure(&reference, &image, &weights, mode, !more)?;
            let update = Frame {
                image,
                heatmap: Some(heatmap),
                flip_map: final_flip,
                errors: Some(errors),
                spp_done: status.spp_done,
                spp: status.spp,
                render_ms,
                done: !more,
                summary,
            };
            if out.send(Update::Frame(Box::new(update))).is_err() {
                return Ok(Some(Stop::Closed));
            }
            if !more {
                return Ok(None);
            }
            if let Some(stop) = interruption(inbox) {
                return Ok(Some(stop));
            }
        }
    }

    /// The reference from the cache (checked against its sidecar) or rendered chunk by
    /// chunk with progress, and cached.
    fn reference(
        &mut self,
        request: &Request,
        scene: &Scene,
        size: Option<[u32; 2]>,
        inbox: &Receiver<Command>,
    ) -> anyhow::Result<Result<Image, Stop>> {
        let bytes = std::fs::read(&request.scene)?;
        let [w, h] = size.unwrap_or(scene.resolution());
        let key = format!(
            "{:016x}",
            strata::checkpoint::fingerprint([
                bytes.as_slice(),
                env!("CARGO_PKG_VERSION").as_bytes(),
                &w.to_le_bytes(),
                &h.to_le_bytes(),
                &request.reference_spp.to_le_bytes(),
                request.backend.name().as_bytes(),
            ])
        );
        let path = self
            .cache
            .as_ref()
            .map(|d| d.join(format!("{}-{key}.exr", scene.name)));
        if let Some(path) = &path
            && let Ok(Some(cached)) = reference::load(path, &key)
        {
            let _ = self.out.send(Update::Reference {
                image: cached.image.clone(),
                cached: true,
            });
            return Ok(Ok(cached.image));
        }
        let mut settings = RenderSettings::new(SamplerKind::Stratified, request.reference_spp);
        settings.size = size;
        settings.seed = 0x5eed_0000;
        let out = self.out.clone();
        let renderer = self.renderer(request.backend)?;
        let started = Instant::now();
        let mut frame = renderer.begin(scene, &settings, &NoProgress)?;
        while frame.advance(Budget::Chunks(1), &NoProgress)? {
            let s = frame.status();
            let _ = out.send(Update::ReferenceProgress {
                done: s.chunks_done,
                total: s.chunks,
            });
            if let Some(stop) = interruption(inbox) {
                return Ok(Err(stop));
            }
        }
        let done = frame.snapshot()?;
        let image = Image::new(done.width, done.height, done.pixels);
        if let Some(path) = &path
            && let Some(dir) = path.parent()
            && std::fs::create_dir_all(dir).is_ok()
        {
            // A cache that cannot be written is skipped, not an error.
            let _ = reference::store(
                path,
                &key,
                image.clone(),
                started.elapsed().as_secs_f64() * 1e3,
            );
        }
        let _ = out.send(Update::Reference {
            image: image.clone(),
            cached: false,
        });
        Ok(Ok(image))
    }
}

/// The error map and errors of `image` against `reference`; with `last`, FLIP too (its
/// map and mean), which costs more than a refinement step.
pub fn measure(
    reference: &Image,
    image: &Image,
    weights: &[f64; bpmse::BANDS],
    mode: ColourMode,
    last: bool,
) -> strata::Result<(Plane, Errors, Option<Vec<f32>>)> {
    let (heatmap, bands) = bpmse::heatmap_and_band_errors(reference, image, weights, mode)?;
    let flip_map = last.then(|| flip::flip_map(reference, image)).transpose()?;
    let errors = Errors {
        bpmse: bands.weighted(weights),
        psnr: basic::psnr(reference, image)?,
        flip: flip_map.as_deref().map(flip::mean),
    };
    Ok((heatmap, errors, flip_map))
}

/// Where the viewer caches references: `references/` in strata's cache folder.
pub fn cache_folder() -> Option<PathBuf> {
    strata::sampling::cache_dir().map(|d| d.join("references"))
}

/// A command waiting in `inbox` that stops the current work.
fn interruption(inbox: &Receiver<Command>) -> Option<Stop> {
    let mut stop = None;
    loop {
        match inbox.try_recv() {
            Ok(Command::Render(r)) => stop = Some(Stop::Superseded(r)),
            Ok(Command::Cancel) => stop = Some(Stop::Cancelled),
            Err(TryRecvError::Empty) => return stop,
            Err(TryRecvError::Disconnected) => return Some(Stop::Closed),
        }
    }
}

/// Whether `path` names a scene file the picker should list.
pub fn is_scene(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "toml")
}
