//! `strata bench`: renders scenes at several sizes and sample counts on each backend and
//! prints a table with the machine and settings. Speed lives here, never in tests.

use std::path::PathBuf;

use strata::{Backend, NoProgress, RenderSettings, Renderer};
use strata::{Error, Result};

use crate::progress_bar::TerminalProgress;
use strata::sampling::SamplerKind;
use strata::scene::Scene;

/// Samples per second measured on this project's 2-core reference machine for the
/// 1024×768 billboard at 16 spp (motion + defocus; Mitsuba 3 defocus only).
const PBRT_V4_SAMPLES_PER_S: f64 = 2.4e6;
const MITSUBA3_LLVM_SAMPLES_PER_S: f64 = 30e6;

#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Scene files; default: the bundled billboard scenes.
    #[arg(long, num_args = 1..)]
    pub scenes: Vec<PathBuf>,
    /// Image sizes as WxH.
    #[arg(long, num_args = 1.., default_values = ["256x256", "1024x768"])]
    pub sizes: Vec<String>,
    #[arg(long, num_args = 1.., default_values_t = [1, 4, 16, 64])]
    pub spp: Vec<u32>,
    /// Backends to time: gpu, cpu.
    #[arg(long, num_args = 1.., default_values = ["gpu", "cpu"])]
    pub backends: Vec<String>,
    #[arg(long, default_value = "stratified")]
    pub sampler: String,
    /// Rounds: every configuration renders once a round, interleaved with the others so
    /// that a host's slow minutes touch them all alike; each one's fastest is reported (the
    /// first round also creates the pipelines). --metrics and --device-costs: runs each.
    #[arg(long, default_value_t = 2)]
    pub repeat: u32,
    /// Vulkan adapter name (substring); also $STRATA_ADAPTER.
    #[arg(long)]
    pub adapter: Option<String>,
    /// GPU backends: per-sample bounds on or off (default: on GPUs, off on CPU Vulkan; also
    /// $STRATA_SAMPLE_BOUNDS=1/0).
    #[arg(long, value_name = "on|off", value_parser = crate::on_off())]
    pub sample_bounds: Option<bool>,
    /// Time the image metrics on a 1024×768 RGB pair instead of the renderer.
    #[arg(long)]
    pub metrics: bool,
    /// Time sample generation and the discrepancy algorithms instead of the renderer.
    #[arg(long)]
    pub samplers: bool,
    /// Instead of the scenes: a 4×3 grid of about N triangles in motion and out of focus
    /// (the peers' heavy scene) for each N, on every backend, with peak memory.
    #[arg(long, num_args = 1..)]
    pub triangles: Vec<u64>,
    /// Also time each configuration with the unspecialised pipeline (every effect simulated)
    /// and print what specialisation saves.
    #[arg(long)]
    pub force_effects: bool,
    /// Instead of the renderer: what the GPU charges for the ways lanes can share a tile-list
    /// entry's words (shuffles, per-lane loads, workgroup memory, texel fetches) and whether a
    /// branch no lane takes still costs — the numbers the raster's design rests on.
    #[arg(long)]
    pub device_costs: bool,
    /// Entries each invocation folds in --device-costs (1 … 2048; default 1024).
    #[arg(long)]
    pub cost_entries: Option<u32>,
}

/// Sample-table generation per sampler at 1, 16, 256 spp, hashed-sample evaluation, and
/// exact discrepancy time against point count.
fn bench_samplers() -> Result<()> {
    use strata::analysis::discrepancy::{star_discrepancy_bounds, star_discrepancy_exact};
    use strata::sampling::SampleSource;
    println!("machine: {}", machine_description());
    println!(
        "sample generation (tables uncached; hashed samplers: 64x64 pixels evaluated on the CPU)"
    );
    println!(
        "{:<22} {:>5} {:>6} {:>10} {:>12} {:>14}",
        "sampler", "spp", "tile", "samples", "time ms", "ns/sample"
    );
    for kind in SamplerKind::ALL {
        for spp in [1u32, 16, 256] {
            let start = std::time::Instant::now();
            let source = SampleSource::uncached(kind, spp, 1, &NoProgress)?;
            let (count, tile) = match &source {
                strata::sampling::SampleSource::Table(t) => (t.samples.len() as u64, t.tile),
                strata::sampling::SampleSource::Hashed { .. } => {
                    let mut acc = 0.0f32;
                    for py in 0..64 {
                        for px in 0..64 {
                            for i in 0..spp {
                                acc += source.sample(px, py, i).x;
                            }
                        }
                    }
                    std::hint::black_box(acc);
                    (64 * 64 * spp as u64, 0)
                }
            };
            let ms = start.elapsed().as_secs_f64() * 1e3;
            let tile = if tile == 0 {
                "-".to_string()
            } else {
                format!("{tile}x{tile}")
            };
            println!(
                "{:<22} {spp:>5} {tile:>6} {count:>10} {ms:>12.2} {:>14.1}",
                kind.name(),
                ms * 1e6 / count as f64
            );
        }
    }
    println!(
        "\n5-D star discrepancy of random points (exact: O(n^5 log n) enumeration with pruning)"
    );
    println!(
        "{:>6} {:>12} {:>12} {:>12} {:>12}",
        "points", "exact ms", "D*", "bounds ms", "lower..upper"
    );
    let mut rng = strata::sampling::Pcg32::new(7, 7);
    for n in [8usize, 16, 32, 48, 64, 96] {
        let points: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..5).map(|_| rng.next_f64()).collect())
            .collect();
        let start = std::time::Instant::now();
        let exact = if n <= 64 {
            Some(star_discrepancy_exact(&points))
        } else {
            None
        };
        let exact_ms = start.elapsed().as_secs_f64() * 1e3;
        let start = std::time::Instant::now();
        let (lo, hi) = star_discrepancy_bounds(&points, 1);
        let bounds_ms = start.elapsed().as_secs_f64() * 1e3;
        match exact {
            Some(d) => {
                println!("{n:>6} {exact_ms:>12.1} {d:>12.5} {bounds_ms:>12.1} {lo:>6.4}..{hi:.4}")
            }
            None => println!(
                "{n:>6} {:>12} {:>12} {bounds_ms:>12.1} {lo:>6.4}..{hi:.4}",
                "(skipped)", "-"
            ),
        }
    }
    Ok(())
}

/// Times every metric on a 1024×768 RGB pair: a rendered billboard against a noisy copy.
fn bench_metrics(repeat: u32) -> Result<()> {
    use strata::image_io::Image;
    use strata::metrics::{Metric, weights};
    let (w, h) = (1024u32, 768u32);
    let mut rng = strata::sampling::Pcg32::new(1, 1);
    let reference: Vec<[f32; 3]> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            [
                x as f32 / w as f32,
                y as f32 / h as f32,
                ((x / 32 + y / 32) % 2) as f32,
            ]
        })
        .collect();
    let test: Vec<[f32; 3]> = reference
        .iter()
        .map(|p| p.map(|v| (v + 0.1 * (rng.next_f64() as f32 - 0.5)).clamp(0.0, 1.0)))
        .collect();
    let (a, b) = (Image::new(w, h, reference), Image::new(w, h, test));
    let csf = weights::csf_weights(weights::DEFAULT_PPD, weights::DEFAULT_F0);
    println!("machine: {}", machine_description());
    println!(
        "metrics on a {w}x{h} RGB pair, best of {} runs, rayon {} threads",
        repeat.max(1),
        rayon::current_num_threads()
    );
    println!("{:<12} {:>10} {:>14}", "metric", "time ms", "value");
    for metric in Metric::ALL {
        let mut best = f64::INFINITY;
        let mut value = 0.0;
        for _ in 0..repeat.max(1) {
            let start = std::time::Instant::now();
            value = metric.evaluate(&a, &b, &csf)?;
            best = best.min(start.elapsed().as_secs_f64() * 1e3);
        }
        println!("{:<12} {best:>10.1} {value:>14.6}", metric.name());
    }
    // What a study or `compare --metric all` pays: every metric of the pair, shared work
    // (band errors, MSE, 8-bit codes, luminance, full-size SSIM terms) done once.
    let mut best = f64::INFINITY;
    for _ in 0..repeat.max(1) {
        let start = std::time::Instant::now();
        let pair = strata::metrics::PairMetrics::new(&a, &b)?;
        for metric in Metric::ALL {
            pair.value(metric, &csf)?;
        }
        best = best.min(start.elapsed().as_secs_f64() * 1e3);
    }
    println!("{:<12} {best:>10.1}", "all, shared");
    Ok(())
}

/// CPU model and core count, for the table header.
pub fn machine_description() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{model}, {cores} cores")
}

/// The heavy benchmark scene: a 4×3 grid of `divisions`² cells at z = 0 seen from z = 5,
/// moving 0.25 to the right over the shutter, lens radius 0.05 focused at 4.
fn grid_scene(divisions: u32) -> Result<Scene> {
    let text = format!(
        r#"
description = "bench: {divisions}x{divisions} grid, motion + defocus"
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [1024, 768]
focal_distance = 4.0
aperture = 0.05

[[object]]
shape = {{ type = "grid", size = [4.0, 3.0], divisions = [{divisions}, {divisions}] }}
material = {{ type = "solid", color = [1.0, 1.0, 1.0] }}
close = {{ translate = [0.25, 0.0, 0.0] }}
"#
    );
    Scene::from_toml(
        &format!("grid-{}", 2 * divisions as u64 * divisions as u64),
        &text,
    )
}

/// Resets the process's peak resident set (Linux `clear_refs`); false where unsupported.
fn reset_peak_memory() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Peak resident set in MiB since the last reset (lavapipe's buffers are host memory).
fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// The backend a table was measured on: adapter, per-sample bounds and lanes, or the oracle.
fn device_description(renderer: &Renderer) -> String {
    let on_off = |on: bool| if on { "on" } else { "off" };
    match renderer {
        Renderer::Gpu(gpu) => format!(
            "gpu: {}, per-sample bounds {} (--sample-bounds, ${}=0/1), shared entries (subgroups) {} (${}=0); \
             cells: time cells per tile (${}=0/1 forces); culling by 4×2-pixel blocks without \
             motion, by pixel rows with it (${}=0/1 forces)",
            gpu.adapter_name(),
            on_off(gpu.sample_bounds()),
            strata::gpu::SAMPLE_BOUNDS_ENV,
            on_off(gpu.subgroups()),
            strata::gpu::SUBGROUPS_ENV,
            strata::gpu::SAMPLE_CELLS_ENV,
            strata::gpu::CULL_BLOCKS_ENV
        ),
        Renderer::Cpu => format!(
            "cpu oracle (f64, brute force): rayon, {} threads",
            rayon::current_num_threads()
        ),
    }
}

/// One row of the scene benchmark: indices into its renderers and scenes, and the settings.
#[derive(Clone, Copy)]
struct SceneConfig {
    backend: usize,
    scene: usize,
    size: [u32; 2],
    spp: u32,
    /// The unspecialised pipeline (`--force-effects`), timed beside its specialised twin.
    forced: bool,
}

/// What one configuration's rounds kept: its fastest run's stats and the largest peak
/// memory seen, where the system reports it.
struct Fastest {
    stats: strata::RenderStats,
    peak_mib: Option<f64>,
}

/// Renders every configuration once a round for `repeat` rounds (at least one), the
/// configurations interleaved so that a host's slow minutes touch them all alike rather than
/// one configuration's runs, and keeps each one's fastest run. The first round also creates
/// the pipelines each configuration needs.
fn fastest_of_rounds<C>(
    configs: &[C],
    repeat: u32,
    mut render: impl FnMut(&C) -> Result<strata::RenderStats>,
) -> Result<Vec<Fastest>> {
    let mut kept: Vec<Option<Fastest>> = configs.iter().map(|_| None).collect();
    let rounds = repeat.max(1);
    for round in 1..=rounds {
        if rounds > 1 {
            eprintln!(
                "bench: round {round} of {rounds}, {} renders",
                configs.len()
            );
        }
        for (config, kept) in configs.iter().zip(&mut kept) {
            let tracked = reset_peak_memory();
            let stats = render(config)?;
            let peak = peak_memory_mib().filter(|_| tracked);
            match kept {
                Some(k) => {
                    k.peak_mib = match (k.peak_mib, peak) {
                        (Some(a), Some(b)) => Some(a.max(b)),
                        (a, b) => a.or(b),
                    };
                    if stats.timings.total_ms < k.stats.timings.total_ms {
                        k.stats = stats;
                    }
                }
                None => {
                    *kept = Some(Fastest {
                        stats,
                        peak_mib: peak,
                    })
                }
            }
        }
    }
    Ok(kept
        .into_iter()
        .map(|k| k.expect("one round at least"))
        .collect())
}

/// Prints the cost line fitted to one scene and size's times against spp (three sample
/// counts or more): what linear growth and the fixed part of a frame look like here.
fn print_cost_line(points: &[(f64, f64)]) {
    let distinct = {
        let mut spp: Vec<u64> = points.iter().map(|p| p.0 as u64).collect();
        spp.sort_unstable();
        spp.dedup();
        spp.len()
    };
    if distinct < 3 {
        return;
    }
    if let Some(line) = strata::analysis::cost_line::fit_cost_line(points) {
        println!(
            "{:<28} time ≈ {:.1} ms + {:.2} ms per spp, every point within {:.1} %; fixed part {:.1} % of a 16-spp frame",
            "",
            line.fixed_ms,
            line.per_spp_ms,
            100.0 * line.max_relative_error,
            100.0 * line.fixed_fraction(16.0)
        );
    }
}

/// Time, tests/s, STE and peak memory against triangle count.
fn bench_triangles(args: &BenchArgs, sampler: SamplerKind, sizes: &[[u32; 2]]) -> Result<()> {
    println!("machine: {}", machine_description());
    println!(
        "scene: 4x3 grid of N triangles at depth 5, motion 0.25, lens r 0.05 focus 4; sampler \
         {sampler}, {}",
        rounds_description(args.repeat)
    );
    let mut renderers = renderers(args)?;
    let mut configs = Vec::new();
    for backend in 0..renderers.len() {
        for &n in &args.triangles {
            for &size in sizes {
                for &spp in &args.spp {
                    configs.push((backend, n, size, spp));
                }
            }
        }
    }
    // Scenes are built for each render (outside its timing): a few 2 M-triangle grids held
    // at once would take gigabytes.
    let fastest = fastest_of_rounds(&configs, args.repeat, |&(backend, n, size, spp)| {
        let divisions = ((n as f64 / 2.0).sqrt().round() as u32).max(1);
        let scene = grid_scene(divisions)?;
        let mut settings = RenderSettings::new(sampler, spp);
        settings.size = Some(size);
        let image = renderers[backend].render(&scene, &settings, &TerminalProgress::new())?;
        Ok(image.stats)
    })?;
    for (backend, renderer) in renderers.iter().enumerate() {
        println!("\n{}", device_description(renderer));
        println!(
            "{:>10} {:>10} {:>5} {:>10} {:>10} {:>9} {:>7} {:>8} {:>11} {:>9}",
            "triangles",
            "size",
            "spp",
            "time ms",
            "Mtests/s",
            "tests/spl",
            "STE",
            "batches",
            "dispatches",
            "peak MiB"
        );
        for (&(_, _, size, spp), f) in configs.iter().zip(&fastest).filter(|(c, _)| c.0 == backend)
        {
            let s = &f.stats;
            let secs = s.timings.total_ms * 1e-3;
            println!(
                "{:>10} {:>10} {:>5} {:>10.1} {:>10.1} {:>9.1} {:>7.3} {:>8} {:>11} {:>9}",
                s.triangles,
                format!("{}x{}", size[0], size[1]),
                spp,
                s.timings.total_ms,
                s.sample_tests as f64 / secs * 1e-6,
                s.sample_tests as f64 / s.samples as f64,
                s.ste,
                s.triangle_batches,
                s.raster_dispatches_per_chunk as u64 * s.chunks as u64,
                f.peak_mib.map_or("-".to_string(), |m| format!("{m:.0}"))
            );
        }
    }
    Ok(())
}

/// A renderer per `--backends` entry, with `--sample-bounds` applied.
fn renderers(args: &BenchArgs) -> Result<Vec<Renderer>> {
    args.backends
        .iter()
        .map(|backend| {
            let backend: Backend = backend.parse()?;
            let mut renderer = Renderer::new(backend, args.adapter.as_deref())
                .map_err(|e| crate::with_cpu_hint(e, "--backends cpu"))?;
            crate::set_sample_bounds(&mut renderer, args.sample_bounds);
            Ok(renderer)
        })
        .collect()
}

/// How a table's times were taken, for its header.
fn rounds_description(repeat: u32) -> String {
    match repeat.max(1) {
        1 => "one run per configuration".to_string(),
        n => format!("fastest of {n} rounds (every configuration once a round, interleaved)"),
    }
}

pub fn run(args: &BenchArgs) -> Result<()> {
    // Options that would be silently ignored are refused.
    if args.repeat == 0 {
        return Err(Error::bad_input(
            "--repeat 0: at least one run per configuration",
        ));
    }
    for &spp in &args.spp {
        crate::check_spp_flag(spp)?;
    }
    if [
        args.metrics,
        args.samplers,
        !args.triangles.is_empty(),
        args.device_costs,
    ]
    .iter()
    .filter(|&&m| m)
    .count()
        > 1
    {
        return Err(Error::bad_input(
            "--metrics, --samplers, --triangles and --device-costs are separate benchmarks: \
             choose one",
        ));
    }
    if args.cost_entries.is_some() && !args.device_costs {
        return Err(Error::bad_input(
            "--cost-entries applies to --device-costs only",
        ));
    }
    if args.device_costs {
        return crate::device_costs::run(
            args.adapter.as_deref(),
            args.cost_entries.unwrap_or(1024),
            args.repeat,
        );
    }
    if args.metrics {
        return bench_metrics(args.repeat.max(7));
    }
    if args.samplers {
        return bench_samplers();
    }
    let sampler: SamplerKind = args.sampler.parse()?;
    let sizes: Vec<[u32; 2]> = args
        .sizes
        .iter()
        .map(|s| strata::parse_size("--sizes", s))
        .collect::<Result<_>>()?;
    if !args.triangles.is_empty() {
        return bench_triangles(args, sampler, &sizes);
    }
    let scene_paths = if args.scenes.is_empty() {
        [
            "01-billboard-motion",
            "02-billboard-motion-defocus",
            "03-billboard-defocus",
            "static-checker",
        ]
        .map(|n| PathBuf::from(format!("scenes/{n}.toml")))
        .to_vec()
    } else {
        args.scenes.clone()
    };
    let scenes: Vec<Scene> = scene_paths.iter().map(Scene::load).collect::<Result<_>>()?;
    let mut renderers = renderers(args)?;

    println!("machine: {}", machine_description());
    println!(
        "sampler: {sampler}, {}, times are wall clock per frame (setup+bin+raster+readback+resolve)",
        rounds_description(args.repeat)
    );
    // Every configuration, and with --force-effects its unspecialised twin right after it.
    let mut configs = Vec::new();
    for (backend, renderer) in renderers.iter().enumerate() {
        let twins = args.force_effects && matches!(renderer, Renderer::Gpu(_));
        for scene in 0..scenes.len() {
            for &size in &sizes {
                for &spp in &args.spp {
                    let config = SceneConfig {
                        backend,
                        scene,
                        size,
                        spp,
                        forced: false,
                    };
                    configs.push(config);
                    if twins {
                        configs.push(SceneConfig {
                            forced: true,
                            ..config
                        });
                    }
                }
            }
        }
    }
    let fastest = fastest_of_rounds(&configs, args.repeat, |c| {
        let mut settings = RenderSettings::new(sampler, c.spp);
        settings.size = Some(c.size);
        settings.force_effects = c.forced;
        let image =
            renderers[c.backend].render(&scenes[c.scene], &settings, &TerminalProgress::new())?;
        Ok(image.stats)
    })?;
    let forced_ms = |at: usize| {
        configs
            .get(at + 1)
            .filter(|c| c.forced)
            .map(|_| fastest[at + 1].stats.timings.total_ms)
    };

    // The reference case per backend: 1024×768, motion + defocus, 16 spp.
    let mut reference_rates: Vec<(String, f64)> = Vec::new();
    for (backend, renderer) in renderers.iter().enumerate() {
        let device = device_description(renderer);
        println!("\n{device}");
        print!(
            "{:<28} {:>10} {:>5} {:>10} {:>12} {:>12} {:>7} {:>8} {:>9} {:>6}",
            "scene",
            "size",
            "spp",
            "time ms",
            "Msamples/s",
            "Mtests/s",
            "STE",
            "raster%",
            "chunks",
            "cells"
        );
        if configs.iter().any(|c| c.backend == backend && c.forced) {
            print!(" {:>10} {:>8}", "forced ms", "saving");
        }
        println!();
        for scene in 0..scenes.len() {
            for &size in &sizes {
                let mut points = Vec::new();
                let rows = configs.iter().enumerate().filter(|(_, c)| {
                    c.backend == backend && c.scene == scene && c.size == size && !c.forced
                });
                for (at, config) in rows {
                    let s = &fastest[at].stats;
                    let secs = s.timings.total_ms * 1e-3;
                    let spp = config.spp;
                    print!(
                        "{:<28} {:>10} {:>5} {:>10.1} {:>12.2} {:>12.2} {:>7.3} {:>7.0}% {:>9} {:>6}",
                        s.scene,
                        format!("{}x{}", size[0], size[1]),
                        spp,
                        s.timings.total_ms,
                        s.samples as f64 / secs * 1e-6,
                        s.sample_tests as f64 / secs * 1e-6,
                        s.ste,
                        100.0 * s.timings.raster_ms / s.timings.total_ms,
                        s.chunks,
                        s.time_cells
                    );
                    if let Some(forced) = forced_ms(at) {
                        print!(" {forced:>10.1} {:>7.2}×", forced / s.timings.total_ms);
                    }
                    println!();
                    points.push((spp as f64, s.timings.total_ms));
                    let is_reference_case =
                        s.effects.motion && s.effects.defocus && size == [1024, 768] && spp == 16;
                    if is_reference_case {
                        reference_rates.push((device.clone(), s.samples as f64 / secs));
                    }
                }
                print_cost_line(&points);
            }
        }
    }
    if !reference_rates.is_empty() {
        println!(
            "\n1024x768 billboard, motion + defocus, 16 spp, against pbrt-v4 ({:.1} M samples/s) and Mitsuba 3 LLVM ({:.0} M samples/s, defocus only) on the reference 2-core machine:",
            PBRT_V4_SAMPLES_PER_S * 1e-6,
            MITSUBA3_LLVM_SAMPLES_PER_S * 1e-6
        );
    }
    for (device, rate) in reference_rates {
        println!(
            "  {device}: {:.1} M samples/s = {:.1}× pbrt-v4, {:.2}× Mitsuba 3",
            rate * 1e-6,
            rate / PBRT_V4_SAMPLES_PER_S,
            rate / MITSUBA3_LLVM_SAMPLES_PER_S
        );
    }
    Ok(())
}
