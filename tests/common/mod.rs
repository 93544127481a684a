//! Shared helpers: one GPU renderer per test binary (lavapipe compiles each pipeline once),
//! scene loading at test sizes, and image comparisons.
#![allow(dead_code)]

use std::sync::{Mutex, OnceLock};

use strata::{Backend, Progress, RenderImage, RenderSettings, Renderer, SamplerKind, Scene};

/// The GPU renderer shared by a test binary's tests; prints the adapter once.
pub fn gpu() -> &'static Mutex<Renderer> {
    static GPU: OnceLock<Mutex<Renderer>> = OnceLock::new();
    GPU.get_or_init(|| {
        // Prefer the software adapter (the one CI has) unless $STRATA_ADAPTER picks another.
        let env_set = std::env::var_os(strata::gpu::ADAPTER_ENV).is_some();
        let software = strata::gpu::adapter_names()
            .into_iter()
            .find(|n| n.contains("llvmpipe"))
            .filter(|_| !env_set);
        let renderer = Renderer::new(Backend::Gpu, software.as_deref()).unwrap_or_else(|e| {
            panic!("GPU tests need a Vulkan adapter (lavapipe: apt-get install mesa-vulkan-drivers): {e}")
        });
        if let Renderer::Gpu(g) = &renderer {
            eprintln!("GPU tests run on: {}", g.adapter_name());
        }
        Mutex::new(renderer)
    })
}

pub fn scene(name: &str) -> Scene {
    let path = format!("{}/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scene::load(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

pub fn settings(sampler: SamplerKind, spp: u32, size: [u32; 2]) -> RenderSettings {
    let mut s = RenderSettings::new(sampler, spp);
    s.size = Some(size);
    s
}

/// Renders on the GPU with the per-sample bounds on: the riskier path for correctness,
/// which lavapipe would otherwise leave out (see `GpuRenderer::sample_bounds`).
pub fn render_gpu(scene: &Scene, settings: &RenderSettings) -> RenderImage {
    render_gpu_with_bounds(scene, settings, true)
}

pub fn render_gpu_with_bounds(
    scene: &Scene,
    settings: &RenderSettings,
    bounds: bool,
) -> RenderImage {
    let mut gpu = gpu().lock().unwrap_or_else(|e| e.into_inner());
    if let Renderer::Gpu(g) = &mut *gpu {
        g.set_sample_bounds(bounds);
    }
    gpu.render(scene, settings, &Progress::hidden())
        .unwrap_or_else(|e| panic!("GPU render of {}: {e}", scene.name))
}

pub fn render_cpu(scene: &Scene, settings: &RenderSettings) -> RenderImage {
    Renderer::Cpu
        .render(scene, settings, &Progress::hidden())
        .unwrap_or_else(|e| panic!("CPU render of {}: {e}", scene.name))
}

/// Root-mean-square difference over all channels.
pub fn rmse(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    assert_eq!(a.len(), b.len());
    let sum: f64 = a
        .iter()
        .zip(b)
        .flat_map(|(p, q)| (0..3).map(move |c| (p[c] as f64 - q[c] as f64).powi(2)))
        .sum();
    (sum / (a.len() * 3) as f64).sqrt()
}

pub fn max_abs_diff(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| (0..3).map(move |c| (p[c] as f64 - q[c] as f64).abs()))
        .fold(0.0, f64::max)
}
