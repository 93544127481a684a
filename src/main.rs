//! The `strata` command line: parses arguments and calls the library.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod bench;
mod compare;
mod device_costs;
mod lab;
mod progress_bar;
mod study_cli;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use progress_bar::TerminalProgress;
use strata::{Backend, RenderSettings, Renderer, SamplerKind, Scene, image_io};

#[derive(Parser)]
#[command(
    name = "strata",
    version,
    about = "Stochastic rasterization of motion and defocus blur"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the bundled scenes with their effects and resolution.
    Scenes {
        /// Folder holding the scene files.
        #[arg(long, default_value = "scenes")]
        dir: PathBuf,
    },
    /// List the Vulkan adapters strata can use.
    Adapters,
    /// Render a scene to a 32-bit float linear RGB EXR.
    Render(RenderArgs),
    /// Render a high-quality reference: padded stratified sampling at 16384 spp (study §6.3).
    Reference(ReferenceArgs),
    /// Time the renderer on the bundled scenes and print a table.
    Bench(bench::BenchArgs),
    /// Compare a test image with a reference (EXR or PNG) by image metrics.
    Compare(compare::CompareArgs),
    /// Print BPMSE band weights, or fit them to perceptual scores.
    Weights(compare::WeightsArgs),
    /// Dither an image to N grey levels (a reference for an (N − 1)-spp render).
    Dither(compare::DitherArgs),
    /// Export a sampler's samples as CSV and/or a figure of its 2-D projections.
    Samples(lab::SamplesArgs),
    /// 5-D star discrepancy of a sampler inside K×K pixel tiles.
    Discrepancy(lab::DiscrepancyArgs),
    /// Periodogram, radial power and anisotropy of a 2-D projection.
    Spectrum(lab::SpectrumArgs),
    /// Reference quality (study Table 6.1): each scene's reference with two seeds and the
    /// PSNR between them, next to the study's values. Resumable; references are cached in -o.
    ReferenceQuality(ReferenceQualityArgs),
    /// Run a study: scenes × samplers × spp × seeds, each render compared with its scene's
    /// reference by every metric, timed, with a report (`study merge`, `study report` too).
    Study(study_cli::StudyArgs),
}

/// Where a command renders: `--backend` and `--adapter`, shared by every rendering command.
#[derive(clap::Args)]
pub struct DeviceArgs {
    /// gpu (Vulkan through wgpu) or cpu (the reference rasterizer).
    #[arg(long, default_value = "gpu")]
    backend: String,
    /// Vulkan adapter name (substring); also $STRATA_ADAPTER.
    #[arg(long)]
    adapter: Option<String>,
    /// GPU: reject samples by per-sample bounds (time slab, lens offset) before the exact
    /// test, on or off; default on GPUs, off on CPU Vulkan, which runs rejected tests
    /// masked (also $STRATA_SAMPLE_BOUNDS=1/0). The image is the same; the exact tests
    /// (STE) and the time differ.
    #[arg(long, value_name = "on|off", value_parser = on_off())]
    sample_bounds: Option<bool>,
}

impl DeviceArgs {
    pub fn backend(&self) -> Result<Backend> {
        Ok(self.backend.parse()?)
    }

    /// The renderer on the chosen backend and adapter.
    pub fn renderer(&self) -> Result<Renderer> {
        let backend = self.backend()?;
        if self.sample_bounds.is_some() && backend == Backend::Cpu {
            anyhow::bail!("--sample-bounds: a setting of the GPU raster; the CPU oracle has none");
        }
        let mut renderer = Renderer::new(backend, self.adapter.as_deref())
            .map_err(|e| with_cpu_hint(e, "--backend cpu"))?;
        set_sample_bounds(&mut renderer, self.sample_bounds);
        Ok(renderer)
    }
}

/// What `render` and `reference` share: the scene, the frame and the outputs.
#[derive(clap::Args)]
struct FrameArgs {
    /// Scene file (TOML).
    scene: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// Image width (overrides the scene; the vertical field of view is kept).
    #[arg(long, requires = "height")]
    width: Option<u32>,
    #[arg(long, requires = "width")]
    height: Option<u32>,
    #[command(flatten)]
    device: DeviceArgs,
    /// Output EXR (linear RGB, f32).
    #[arg(short, long)]
    output: PathBuf,
    /// Also write an sRGB PNG preview.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Write render statistics (timings per pass, samples, tests, STE) as JSON.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Stop after N sample chunks, keeping OUTPUT.partial to resume from (GPU backend).
    /// Every GPU render keeps that checkpoint while it runs and resumes from a matching one.
    #[arg(long)]
    stop_after_chunks: Option<u32>,
    /// Simulate every effect whatever the scene uses (motion, defocus, transparency,
    /// textures, every material kind and filter): the unspecialised GPU pipeline, to measure
    /// what specialisation saves (same image).
    #[arg(long)]
    force_effects: bool,
}

#[derive(clap::Args)]
struct RenderArgs {
    #[command(flatten)]
    frame: FrameArgs,
    /// Sampling pattern (see README): random, stratified, latin, best-candidate, …
    #[arg(long, default_value = "stratified")]
    sampler: String,
    /// Samples per pixel.
    #[arg(long, default_value_t = 16)]
    spp: u32,
}

#[derive(clap::Args)]
struct ReferenceArgs {
    #[command(flatten)]
    frame: FrameArgs,
    /// Samples per pixel (padded stratified, like the study's references).
    #[arg(long, default_value_t = 16384)]
    spp: u32,
}

#[derive(clap::Args)]
struct ReferenceQualityArgs {
    /// Scene files; default: the study's scenes in scenes/ (files named NN-…).
    scenes: Vec<PathBuf>,
    #[arg(long, default_value_t = 16384)]
    spp: u32,
    /// Render every scene this wide (aspect kept); default: the scene's own size.
    #[arg(long)]
    width: Option<u32>,
    #[arg(long, num_args = 2, default_values_t = [0, 1])]
    seeds: Vec<u32>,
    #[command(flatten)]
    device: DeviceArgs,
    /// Folder for the references and reference-quality.csv / .md.
    #[arg(short, long)]
    output: PathBuf,
}

fn reference_quality(args: ReferenceQualityArgs) -> Result<()> {
    use strata::study::quality;
    check_spp_flag(args.spp)?;
    let mut paths = args.scenes.clone();
    if paths.is_empty() {
        paths = std::fs::read_dir("scenes")
            .context("cannot read the scene folder scenes/; name the scene files")?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().is_some_and(|e| e == "toml")
                    && p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                        n.split('-')
                            .next()
                            .is_some_and(|k| k.parse::<u32>().is_ok())
                    })
            })
            .collect();
        paths.sort();
    }
    let scenes = paths
        .iter()
        .map(|p| Scene::load(p).map_err(Into::into))
        .collect::<Result<Vec<Scene>>>()?;
    if args.output.exists() && !args.output.is_dir() {
        anyhow::bail!("-o {}: exists and is not a folder", args.output.display());
    }
    let mut renderer = args.device.renderer()?;
    let progress = TerminalProgress::new();
    let mut rows = Vec::new();
    for scene in &scenes {
        let size = args.width.map(|w| scene.size_at_width(w));
        let batch = quality::Batch {
            size,
            spp: args.spp,
            seeds: [args.seeds[0], args.seeds[1]],
        };
        let q = quality::measure(&mut renderer, scene, batch, &args.output, &progress)?;
        eprintln!(
            "{}: PSNR {:.2} dB between seeds {} and {}{}",
            q.scene,
            q.psnr,
            args.seeds[0],
            args.seeds[1],
            q.study_psnr
                .map_or(String::new(), |v| format!(" (study: {v:.2} dB)"))
        );
        rows.push(q);
        // The table grows scene by scene, so a stopped batch still has what it measured.
        quality::write_table(&args.output, &rows)?;
    }
    eprintln!(
        "table: {}",
        args.output.join("reference-quality.md").display()
    );
    Ok(())
}

/// Exit status of a render stopped by `--stop-after-chunks` or a study by
/// `--stop-after-runs` (resumable, not a failure).
const EXIT_INTERRUPTED: u8 = 3;

/// A study stopped on request; its message is already printed.
#[derive(Debug, thiserror::Error)]
#[error("study stopped")]
struct StudyStopped;

/// Mesa's Vulkan device-select layer probes Wayland and X11 for the display's GPU, which a
/// headless tool has no use for (without a session it prints "XDG_RUNTIME_DIR is invalid"
/// twice); strata picks its adapter itself. Turned off unless the user set it.
#[allow(unsafe_code)] // The one exception to the crate's no-unsafe rule, see below.
fn headless_vulkan() {
    if std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: called first thing in `main`, before any other thread exists, so nothing
        // reads the environment concurrently.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

fn main() -> ExitCode {
    headless_vulkan();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if let Some(interrupted @ strata::Error::Interrupted { .. }) = e.downcast_ref() {
                eprintln!("{interrupted}");
                return ExitCode::from(EXIT_INTERRUPTED);
            }
            if e.downcast_ref::<StudyStopped>().is_some() {
                return ExitCode::from(EXIT_INTERRUPTED);
            }
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::ReferenceQuality(args) => reference_quality(args),
        Command::Study(args) => match study_cli::run(args)? {
            study_cli::Finished::Complete => Ok(()),
            study_cli::Finished::Stopped => Err(StudyStopped.into()),
        },
        Command::Scenes { dir } => list_scenes(&dir),
        Command::Adapters => {
            let names = strata::gpu::adapter_names();
            if names.is_empty() {
                println!("no Vulkan adapter (install mesa-vulkan-drivers for lavapipe)");
            }
            for name in names {
                println!("{name}");
            }
            Ok(())
        }
        Command::Render(args) => render(args),
        Command::Reference(args) => render(RenderArgs {
            frame: args.frame,
            sampler: SamplerKind::Stratified.name().into(),
            spp: args.spp,
        }),
        Command::Bench(args) => bench::run(&args).map_err(Into::into),
        Command::Compare(args) => compare::compare(&args),
        Command::Weights(args) => compare::weights(&args),
        Command::Dither(args) => compare::dither(&args),
        Command::Samples(args) => lab::samples(&args),
        Command::Discrepancy(args) => lab::discrepancy(&args),
        Command::Spectrum(args) => lab::spectrum(&args),
    }
}

/// `--spp` checked as the library checks it, before any work, so that its error names the
/// flag (and keeps the library's kind: `bench` returns it as it is).
pub fn check_spp_flag(spp: u32) -> strata::Result<()> {
    strata::sampling::check_spp(spp).map_err(|e| e.prefixed("--spp"))
}

/// A switch spelled `on` or `off`, so that `--help` lists exactly those.
pub fn on_off() -> impl clap::builder::TypedValueParser<Value = bool> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(["on", "off"]).map(|value| value == "on")
}

/// Forces a GPU renderer's per-sample bounds on or off (`None`: the device's default).
pub fn set_sample_bounds(renderer: &mut Renderer, on: Option<bool>) {
    if let Renderer::Gpu(gpu) = renderer {
        gpu.set_sample_bounds(on);
    }
}

/// A GPU that cannot be opened: the library's error, and the flag that renders without one.
pub fn with_cpu_hint(e: strata::Error, flag: &str) -> strata::Error {
    match e {
        strata::Error::Device(msg) => {
            strata::Error::Device(format!("{msg}; {flag} renders without a GPU"))
        }
        e => e,
    }
}

/// Refuses an output path whose extension does not name the format written to it.
fn require_extension(path: &Path, flag: &str, extension: &str) -> Result<()> {
    let matches = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case(extension));
    if !matches {
        anyhow::bail!(
            "{flag} {}: writes {} data, so the name must end in .{extension}",
            path.display(),
            extension.to_uppercase()
        );
    }
    Ok(())
}

fn list_scenes(dir: &Path) -> Result<()> {
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read scene folder {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    println!(
        "{:<32} {:>11} {:>9} {:>7} {:>8} {:>6} {:>8}  description",
        "scene", "resolution", "triangles", "motion", "defocus", "alpha", "textures"
    );
    let mut invalid = 0;
    for path in &paths {
        let loaded = Scene::load(path).and_then(|scene| Ok((scene.geometry(None)?, scene)));
        let (frame, scene) = match loaded {
            Ok(loaded) => loaded,
            Err(e) => {
                // A bad file is marked and the listing goes on.
                invalid += 1;
                let name = path
                    .file_stem()
                    .map(|s| s.to_string_lossy())
                    .unwrap_or_default();
                println!("{name:<32} INVALID: {e}");
                continue;
            }
        };
        let [w, h] = scene.resolution();
        let yes = |b: bool| if b { "yes" } else { "no" };
        let effects = frame.effects;
        println!(
            "{:<32} {:>11} {:>9} {:>7} {:>8} {:>6} {:>8}  {}",
            scene.name,
            format!("{w}×{h}"),
            frame.triangles.len(),
            yes(effects.motion),
            yes(effects.defocus),
            yes(effects.transparency),
            yes(effects.textures),
            scene.file.description
        );
    }
    if invalid > 0 {
        anyhow::bail!(
            "{invalid} of {} scene files in {} are invalid",
            paths.len(),
            dir.display()
        );
    }
    Ok(())
}

fn render(
    RenderArgs {
        frame: args,
        sampler,
        spp,
    }: RenderArgs,
) -> Result<()> {
    let sampler: SamplerKind = sampler.parse()?;
    check_spp_flag(spp)?;
    // Parsed first, so a bad --backend is named before anything else is checked.
    let backend = args.device.backend()?;
    if args.stop_after_chunks.is_some() && backend == Backend::Cpu {
        anyhow::bail!(
            "--stop-after-chunks: only GPU renders keep a checkpoint to resume from; the CPU oracle renders in one go"
        );
    }
    let mut partial = args.output.clone().into_os_string();
    partial.push(".partial");
    // Every output is checked before any work, so a bad one leaves nothing written.
    require_extension(&args.output, "-o", "exr")?;
    if let Some(png) = &args.png {
        require_extension(png, "--png", "png")?;
    }
    let partial_path = PathBuf::from(&partial);
    let outputs: Vec<&Path> = [Some(args.output.as_path()), Some(partial_path.as_path())]
        .into_iter()
        .chain([args.png.as_deref(), args.stats.as_deref()])
        .flatten()
        .collect();
    image_io::check_outputs(&[args.scene.as_path()], &outputs)?;
    let scene = Scene::load(&args.scene)?;
    let mut settings = RenderSettings::new(sampler, spp);
    settings.seed = args.seed;
    settings.checkpoint = Some(partial.into());
    settings.stop_after_chunks = args.stop_after_chunks;
    settings.force_effects = args.force_effects;
    settings.size = args.width.zip(args.height).map(|(w, h)| [w, h]);
    let mut renderer = args.device.renderer()?;
    let image = renderer.render(&scene, &settings, &TerminalProgress::new())?;
    image_io::write_exr(&args.output, image.width, image.height, &image.pixels)?;
    if let Some(png) = &args.png {
        image_io::write_png(png, image.width, image.height, &image.pixels)?;
    }
    let s = &image.stats;
    if let Some(why) = &s.rejected_checkpoint {
        eprintln!("warning: checkpoint not resumed, rendered afresh: {why}");
    }
    if s.resumed_chunks > 0 {
        eprintln!(
            "resumed from a checkpoint: {} of {} sample chunks were already done",
            s.resumed_chunks, s.chunks
        );
    }
    if let Some(path) = &args.stats {
        let json = serde_json::to_string_pretty(s)?;
        image_io::write_atomically(path, |tmp| {
            std::fs::write(tmp, json).map_err(|e| strata::Error::io(tmp, e))
        })?;
    }
    eprintln!(
        "{}: {}×{} {} {} spp on {} ({}) in {:.1} ms — {:.2} M samples/s, {:.2} M tests/s, STE {:.3}{}",
        s.scene,
        s.width,
        s.height,
        s.sampler,
        s.spp,
        s.backend,
        s.adapter,
        s.timings.total_ms,
        s.samples_per_second * 1e-6,
        s.sample_tests as f64 / (s.timings.total_ms * 1e-3) * 1e-6,
        s.ste,
        match s.sample_bounds {
            Some(true) => " (per-sample bounds on)",
            Some(false) => " (per-sample bounds off)",
            None => "",
        }
    );
    Ok(())
}
