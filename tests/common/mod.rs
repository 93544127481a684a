//! Shared helpers: one GPU renderer per test binary (lavapipe compiles each pipeline once),
//! scene loading at test sizes, and image comparisons.
#![allow(dead_code)]

use std::sync::{Mutex, OnceLock};

use strata::{Backend, NoProgress, RenderImage, RenderSettings, Renderer, SamplerKind, Scene};

/// The GPU renderer shared by a test binary's tests; prints the adapter once.
pub fn gpu() -> &'static Mutex<Renderer> {
    static GPU: OnceLock<Mutex<Renderer>> = OnceLock::new();
    GPU.get_or_init(|| {
        let renderer = Renderer::new(Backend::Gpu, test_adapter().as_deref()).unwrap_or_else(|e| {
            panic!("GPU tests need a Vulkan adapter (lavapipe: apt-get install mesa-vulkan-drivers): {e}")
        });
        if let Renderer::Gpu(g) = &renderer {
            eprintln!("GPU tests run on: {}", g.adapter_name());
        }
        Mutex::new(renderer)
    })
}

/// The adapter GPU tests ask for: the software one (the one CI has) unless
/// $STRATA_ADAPTER picks another.
fn test_adapter() -> Option<String> {
    let env_set = std::env::var_os(strata::gpu::ADAPTER_ENV).is_some();
    strata::gpu::adapter_names()
        .into_iter()
        .find(|n| n.contains("llvmpipe"))
        .filter(|_| !env_set)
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
    render_gpu_with(scene, settings, bounds, None)
}

/// Renders on the GPU with per-sample bounds on or off and, with `slice_cap`, at most that
/// many triangles per tile and raster dispatch (many slices, the shade pass, no fusion).
pub fn render_gpu_with(
    scene: &Scene,
    settings: &RenderSettings,
    bounds: bool,
    slice_cap: Option<u32>,
) -> RenderImage {
    let knobs = Knobs {
        bounds,
        slice_cap,
        ..Knobs::default()
    };
    render_gpu_knobs(scene, settings, knobs)
}

/// What a test forces on the shared GPU renderer for one render (reset afterwards).
#[derive(Debug, Clone, Copy, Default)]
pub struct Knobs {
    /// Per-sample bounds on or off.
    pub bounds: bool,
    /// At most this many triangles per tile and raster dispatch.
    pub slice_cap: Option<u32>,
    /// At most this many samples per pixel per chunk.
    pub chunk_cap: Option<u32>,
    /// At most this many triangles per triangle batch.
    pub batch_cap: Option<u32>,
    /// At most this many tile-list entries per triangle batch.
    pub list_cap: Option<u64>,
    /// Time cells forced on or off (`None`: the renderer's choice).
    pub cells: Option<bool>,
    /// Culling by 4×2-pixel blocks forced on or off (`None`: the renderer's choice).
    pub blocks: Option<bool>,
}

pub fn render_gpu_knobs(scene: &Scene, settings: &RenderSettings, knobs: Knobs) -> RenderImage {
    try_render_gpu_knobs(scene, settings, knobs)
        .unwrap_or_else(|e| panic!("GPU render of {}: {e}", scene.name))
}

/// `render_gpu_knobs`, giving the render's error back (for tests of refusals).
pub fn try_render_gpu_knobs(
    scene: &Scene,
    settings: &RenderSettings,
    knobs: Knobs,
) -> strata::Result<RenderImage> {
    let mut gpu = gpu().lock().unwrap_or_else(|e| e.into_inner());
    if let Renderer::Gpu(g) = &mut *gpu {
        g.set_sample_bounds(Some(knobs.bounds));
        g.set_raster_slice_cap(knobs.slice_cap);
        g.set_chunk_spp_cap(knobs.chunk_cap);
        g.set_batch_cap(knobs.batch_cap);
        g.set_list_cap(knobs.list_cap);
        g.set_sample_cells(knobs.cells);
        g.set_cull_blocks(knobs.blocks);
    }
    let image = gpu.render(scene, settings, &NoProgress);
    if let Renderer::Gpu(g) = &mut *gpu {
        g.set_raster_slice_cap(None);
        g.set_chunk_spp_cap(None);
        g.set_batch_cap(None);
        g.set_list_cap(None);
        g.set_sample_cells(None);
        g.set_cull_blocks(None);
    }
    image
}

pub fn render_cpu(scene: &Scene, settings: &RenderSettings) -> RenderImage {
    Renderer::Cpu
        .render(scene, settings, &NoProgress)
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

/// How a GPU render compares with the oracle's, sample by sample.
#[derive(Debug, Clone, Copy)]
pub struct Agreement {
    pub samples: usize,
    /// Samples whose nearest triangle differs.
    pub mismatched: usize,
    /// Samples the oracle marks as beyond f32's reach (`AMBIGUOUS_VISIBILITY`).
    pub ambiguous: usize,
}

/// The GPU's per-sample ids equal the oracle's except where the oracle marks the sample
/// ambiguous for f32 (within the error bound of an edge, a depth tie or the near plane); at
/// most `max_ambiguous` of all samples may be so marked, so the tolerance cannot swallow a
/// real error. Pixel colours agree to 1e-5 plus, per pixel, the share of its samples marked
/// (for visibility or for checker shading) times the colour range 1.
pub fn assert_agrees_with_oracle(
    what: &str,
    gpu: &RenderImage,
    cpu: &RenderImage,
    max_ambiguous: f64,
) -> Agreement {
    let g = gpu.sample_ids.as_ref().expect("GPU ids recorded");
    let c = cpu.sample_ids.as_ref().expect("oracle ids recorded");
    let flags = cpu.sample_flags.as_ref().expect("oracle flags recorded");
    assert_eq!(g.len(), c.len(), "{what}: sample counts");
    let mut agreement = Agreement {
        samples: g.len(),
        mismatched: 0,
        ambiguous: 0,
    };
    let mut unexplained = Vec::new();
    for i in 0..g.len() {
        let ambiguous = flags[i] & strata::cpu::AMBIGUOUS_VISIBILITY != 0;
        agreement.ambiguous += ambiguous as usize;
        if g[i] != c[i] {
            agreement.mismatched += 1;
            if !ambiguous {
                unexplained.push(i);
            }
        }
    }
    assert!(
        unexplained.is_empty(),
        "{what}: {} of {} samples hit different triangles where f32 is not in doubt; first \
         at sample {} (pixel {}): gpu {} oracle {}",
        unexplained.len(),
        g.len(),
        unexplained[0],
        unexplained[0] / (g.len() / gpu.pixels.len()),
        g[unexplained[0]],
        c[unexplained[0]],
    );
    let share = agreement.ambiguous as f64 / g.len() as f64;
    assert!(
        share <= max_ambiguous,
        "{what}: {} of {} samples ambiguous for f32 ({share:.2e} > {max_ambiguous:.0e})",
        agreement.ambiguous,
        g.len()
    );
    let spp = g.len() / gpu.pixels.len();
    for (p, (a, b)) in gpu.pixels.iter().zip(&cpu.pixels).enumerate() {
        let flagged = flags[p * spp..(p + 1) * spp]
            .iter()
            .filter(|&&f| f != 0)
            .count();
        let tolerance = 1e-5 + flagged as f64 / spp as f64;
        for ch in 0..3 {
            let diff = (a[ch] as f64 - b[ch] as f64).abs();
            assert!(
                diff <= tolerance,
                "{what}: pixel {p} channel {ch} differs by {diff} > {tolerance}"
            );
        }
    }
    eprintln!(
        "{what}: {} mismatched, {} ambiguous of {} samples",
        agreement.mismatched, agreement.ambiguous, agreement.samples
    );
    agreement
}

/// Evaluates the WGSL expression `expression` of `input` (WGSL type `input_type`, one per
/// element of `inputs`) as an `output_type` after common.wgsl, on the adapter the GPU tests
/// use, and returns the outputs: for checking a shader function against its CPU counterpart.
pub fn run_common_kernel<I: bytemuck::Pod, O: bytemuck::Pod>(
    input_type: &str,
    output_type: &str,
    expression: &str,
    inputs: &[I],
) -> Vec<O> {
    use wgpu::util::DeviceExt;
    let kernel = format!(
        "@group(0) @binding(0) var<storage, read> inputs: array<{input_type}>;
         @group(0) @binding(1) var<storage, read_write> outputs: array<{output_type}>;
         @compute @workgroup_size(64)
         fn main(@builtin(global_invocation_id) g: vec3<u32>) {{
             if g.x < arrayLength(&inputs) {{
                 let input = inputs[g.x];
                 outputs[g.x] = {expression};
             }}
         }}"
    );
    let ctx = strata::gpu::GpuContext::new(test_adapter().as_deref()).expect("a Vulkan adapter");
    let device = &ctx.device;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("common.wgsl test kernel"),
        source: wgpu::ShaderSource::Wgsl(
            format!("{}\n{kernel}", strata::gpu::shaders::COMMON).into(),
        ),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: None,
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let input = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(inputs),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let size = (inputs.len() * size_of::<O>()) as u64;
    let output = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: input.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: output.as_entire_binding(),
            },
        ],
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups((inputs.len() as u32).div_ceil(64), 1, 1);
    }
    encoder.copy_buffer_to_buffer(&output, 0, &staging, 0, size);
    ctx.queue.submit([encoder.finish()]);
    staging
        .slice(..)
        .map_async(wgpu::MapMode::Read, |r| r.expect("map"));
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("GPU wait");
    let view = staging.slice(..).get_mapped_range().expect("mapped");
    bytemuck::pod_collect_to_vec(&view)
}
