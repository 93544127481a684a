//! The wgpu pipeline: per triangle batch setup → bin (count, scan, scatter); then per sample
//! chunk, raster slices of every batch into the per-sample hit state, shade, and resolve.
//!
//! Host code owns no math the CPU oracle lacks: it plans (src/gpu/plan.rs), uploads,
//! dispatches, reads back, and adds the per-chunk pixel sums in f64 (the resolve), so
//! 16384-spp references stay exact.

mod context;
pub mod layout;
pub mod plan;
pub mod shaders;

pub use context::{ADAPTER_ENV, GpuContext, adapter_names};

use std::collections::HashMap;
use std::time::Instant;

use wgpu::util::DeviceExt;

use crate::checkpoint::{Accumulation, Checkpoint, fingerprint};
use crate::error::{Error, Result};
use crate::render::{Progress, RenderImage, RenderSettings, RenderStats, Timings};
use crate::sampling::{Sample, SampleSource};
use bytemuck::Zeroable;

use crate::scene::{Effects, FrameGeometry, Triangle};

use layout::{PassParams, TriSetup};
use plan::{DeviceLimits, FramePlan, HIT_STATE_BYTES};

struct Pipelines {
    setup: wgpu::ComputePipeline,
    bin_count: wgpu::ComputePipeline,
    bin_scan: wgpu::ComputePipeline,
    bin_scatter: wgpu::ComputePipeline,
}

/// The raster and shade entry points of one specialisation.
#[derive(Clone)]
struct RasterPipelines {
    raster: wgpu::ComputePipeline,
    shade: wgpu::ComputePipeline,
}

/// One triangle batch on the device, set up and binned once per render.
struct Batch {
    range: std::ops::Range<u32>,
    triangles: wgpu::Buffer,
    setups: wgpu::Buffer,
    tile_offsets: wgpu::Buffer,
    tile_lists: wgpu::Buffer,
    /// Entries in the longest tile list (sets the raster slices).
    longest_list: u32,
    entries: u64,
}

/// The pass parameters naming triangle batch `range`.
fn batch_params(range: &std::ops::Range<u32>) -> PassParams {
    PassParams {
        id_base: range.start,
        id_count: range.end - range.start,
        ..PassParams::default()
    }
}

impl Batch {
    fn params(&self) -> PassParams {
        batch_params(&self.range)
    }
}

/// The buffers every triangle batch and chunk of a render shares.
struct SharedBuffers {
    frame: wgpu::Buffer,
    materials: wgpu::Buffer,
    samples: wgpu::Buffer,
    /// Nearest hit per chunk sample.
    hits: wgpu::Buffer,
    pixel_sums: wgpu::Buffer,
    pixel_counts: wgpu::Buffer,
    sample_ids: wgpu::Buffer,
    /// Words of `sample_ids` in use: W·H·spp when ids are recorded.
    id_words: u64,
}

/// The bind groups of one chunk's dispatches, built once per render: (batch, pass) for each
/// raster slice and shade range, and each batch's resources.
struct ChunkWork {
    raster: Vec<(usize, wgpu::BindGroup)>,
    shade: Vec<(usize, wgpu::BindGroup)>,
    raster_resources: Vec<wgpu::BindGroup>,
    shade_resources: Vec<wgpu::BindGroup>,
}

impl ChunkWork {
    /// The raster and the shade dispatches of a chunk, in order.
    fn dispatches<'a>(
        &'a self,
        pipelines: &'a RasterPipelines,
        plan: &FramePlan,
    ) -> (Vec<Dispatch<'a>>, Vec<Dispatch<'a>>) {
        let (x, y) = (plan.tiles_x, plan.tiles_y);
        let raster = self
            .raster
            .iter()
            .map(|(b, work)| Dispatch {
                pipeline: &pipelines.raster,
                resources: &self.raster_resources[*b],
                work: Some(work),
                workgroups: (x, y, plan.raster_sample_groups()),
            })
            .collect();
        let shade = self
            .shade
            .iter()
            .map(|(b, work)| Dispatch {
                pipeline: &pipelines.shade,
                resources: &self.shade_resources[*b],
                work: Some(work),
                workgroups: (x, y, 1),
            })
            .collect();
        (raster, shade)
    }
}

/// One dispatch: pipeline, its bind groups (group 1 when it reads a `Pass`), workgroups.
struct Dispatch<'a> {
    pipeline: &'a wgpu::ComputePipeline,
    resources: &'a wgpu::BindGroup,
    work: Option<&'a wgpu::BindGroup>,
    workgroups: (u32, u32, u32),
}

/// A GPU renderer: the device plus pipelines, compiled once and reused across frames.
pub struct GpuRenderer {
    ctx: GpuContext,
    pipelines: Pipelines,
    raster_module: wgpu::ShaderModule,
    /// Raster variants specialised per frame, compiled on first use.
    raster: HashMap<RasterVariant, RasterPipelines>,
    device_limits: DeviceLimits,
    /// Per-sample time-slab and lens bounds (see raster.wgsl `SAMPLE_BOUNDS`).
    sample_bounds: bool,
}

/// Raster dispatches submitted together (progress moves between submissions).
const RASTER_SUBMIT: usize = 8;

/// Environment variable forcing the per-sample bounds on (1) or off (0).
pub const SAMPLE_BOUNDS_ENV: &str = "STRATA_SAMPLE_BOUNDS";

/// What a raster pipeline is specialised on (WGSL `override` constants in raster.wgsl).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct RasterVariant {
    effects: Effects,
    /// 0 for table samplers, else the `HashedKind` discriminant.
    hash_sampler: u32,
    record_ids: bool,
    sample_bounds: bool,
    permute_axes: bool,
    fused_shade: bool,
}

impl RasterVariant {
    fn constants(&self) -> [(&'static str, f64); 7] {
        let flag = |b: bool| b as u32 as f64;
        [
            ("MOTION", flag(self.effects.motion)),
            ("DEFOCUS", flag(self.effects.defocus)),
            ("HASH_SAMPLER", self.hash_sampler as f64),
            ("RECORD_IDS", flag(self.record_ids)),
            ("SAMPLE_BOUNDS", flag(self.sample_bounds)),
            ("PERMUTE_AXES", flag(self.permute_axes)),
            ("FUSED_SHADE", flag(self.fused_shade)),
        ]
    }
}

/// Whether some ray of the frame may leave the view axis by more than 45° (a film corner
/// beyond unit slope, or a lens offset large against the focal distance), so the ray test
/// needs its axis permutation (raster.wgsl `PERMUTE_AXES`). Slightly conservative.
fn needs_axis_permutation(cam: &crate::scene::CameraParams, defocus: bool) -> bool {
    let film = cam.half_width.max(cam.half_height) as f64 * cam.film_per_pixel as f64;
    let lens = if defocus {
        cam.aperture as f64 / cam.focal_distance as f64
    } else {
        0.0
    };
    film + lens >= 0.999
}

/// Everything that determines a render's chunk sums, hashed for its checkpoint.
fn render_key(frame: &FrameGeometry, source: &SampleSource, spp: u32, plan: &FramePlan) -> u64 {
    let uniform = layout::frame_uniform(frame, source, spp, plan);
    let (kind, table) = (source.shader_kind(), source.table_samples());
    fingerprint([
        bytemuck::bytes_of(&uniform),
        bytemuck::cast_slice(&frame.triangles),
        bytemuck::cast_slice(&frame.materials),
        bytemuck::cast_slice(table),
        &kind.to_le_bytes(),
    ])
}

fn seconds_ms(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

impl GpuRenderer {
    pub fn new(adapter: Option<&str>) -> Result<Self> {
        let ctx = GpuContext::new(adapter)?;
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = |name: &str, stage: &str| {
            ctx.device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(&format!("strata.{name}")),
                    source: wgpu::ShaderSource::Wgsl(shaders::stage_source(stage).into()),
                })
        };
        let setup_module = module("setup", shaders::SETUP);
        let bin_module = module("bin", shaders::BIN);
        let raster_module = module("raster", shaders::RASTER);
        let pipeline = |module: &wgpu::ShaderModule, entry: &str| {
            ctx.device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(&format!("strata.{entry}")),
                    layout: None,
                    module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                })
        };
        let pipelines = Pipelines {
            setup: pipeline(&setup_module, "setup"),
            bin_count: pipeline(&bin_module, "bin_count"),
            bin_scan: pipeline(&bin_module, "bin_scan"),
            bin_scatter: pipeline(&bin_module, "bin_scatter"),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Device(format!("GPU pipeline creation failed: {e}")));
        }
        // A CPU implementation of Vulkan runs both sides of every branch under a lane mask,
        // so rejecting a sample saves nothing there and the bounds only cost (≈ 10 % on
        // lavapipe); on GPUs whole warps skip the exact test.
        let sample_bounds = match std::env::var(SAMPLE_BOUNDS_ENV).as_deref() {
            Ok("1") => true,
            Ok("0") => false,
            _ => ctx.info.device_type != wgpu::DeviceType::Cpu,
        };
        let device_limits = DeviceLimits::of(&ctx.limits, ctx.info.device_type);
        Ok(Self {
            ctx,
            pipelines,
            raster_module,
            raster: HashMap::new(),
            device_limits,
            sample_bounds,
        })
    }

    /// Whether the raster rejects samples by per-sample (time-slab, lens) bounds.
    pub fn sample_bounds(&self) -> bool {
        self.sample_bounds
    }

    pub fn set_sample_bounds(&mut self, on: bool) {
        self.sample_bounds = on;
    }

    /// Caps the triangles one raster dispatch tests per tile (`None`: as the device's loop
    /// budget allows). For tests: many list slices on small scenes.
    pub fn set_raster_slice_cap(&mut self, cap: Option<u32>) {
        self.device_limits.slice_cap = cap.unwrap_or(u32::MAX);
    }

    /// The largest storage binding this device allows, in bytes.
    pub fn max_binding_size(&self) -> u64 {
        self.device_limits.max_binding
    }

    pub fn adapter_name(&self) -> &str {
        &self.ctx.info.name
    }

    fn raster_pipelines(&mut self, variant: RasterVariant) -> &RasterPipelines {
        let device = &self.ctx.device;
        let module = &self.raster_module;
        self.raster.entry(variant).or_insert_with(|| {
            let constants = variant.constants();
            let pipeline = |entry: &str| {
                device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(&format!("strata.{entry}")),
                    layout: None,
                    module,
                    entry_point: Some(entry),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &constants,
                        ..Default::default()
                    },
                    cache: None,
                })
            };
            RasterPipelines {
                raster: pipeline("raster"),
                shade: pipeline("shade_samples"),
            }
        })
    }

    /// A storage buffer holding `items`, checked against the binding limit.
    fn storage<T: bytemuck::Pod>(
        &self,
        label: &str,
        unit: &str,
        items: &[T],
        placeholder: T,
    ) -> Result<wgpu::Buffer> {
        let bytes = size_of_val(items) as u64;
        self.device_limits
            .check_binding(label, items.len() as u64, unit, bytes)?;
        // Bindings must not be empty: an empty list gets one placeholder element.
        let one = [placeholder];
        let data: &[T] = if items.is_empty() { &one } else { items };
        Ok(self
            .ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(data),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            }))
    }

    /// A zeroed storage buffer of `count` items of `item_bytes`, checked against the limit.
    fn zeroed(
        &self,
        label: &str,
        count: u64,
        unit: &str,
        item_bytes: u64,
        extra: wgpu::BufferUsages,
    ) -> Result<wgpu::Buffer> {
        let size = count
            .checked_mul(item_bytes)
            .ok_or_else(|| Error::Limits(format!("{label}: {count} {unit} overflow a size")))?;
        self.device_limits.check_binding(label, count, unit, size)?;
        Ok(self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(16),
            usage: wgpu::BufferUsages::STORAGE | extra,
            mapped_at_creation: false,
        }))
    }

    /// A uniform buffer with one `PassParams` slot per dispatch, at the device's alignment.
    fn pass_table(&self, params: &[PassParams]) -> (wgpu::Buffer, u64) {
        let align = self.ctx.limits.min_uniform_buffer_offset_alignment.max(16) as u64;
        let stride = (size_of::<PassParams>() as u64).next_multiple_of(align);
        let mut bytes = vec![0u8; (stride * params.len().max(1) as u64) as usize];
        for (i, p) in params.iter().enumerate() {
            let at = i * stride as usize;
            bytes[at..at + size_of::<PassParams>()].copy_from_slice(bytemuck::bytes_of(p));
        }
        let buffer = self
            .ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("strata.passes"),
                contents: &bytes,
                usage: wgpu::BufferUsages::UNIFORM,
            });
        (buffer, stride)
    }

    /// The group-1 bind group of `pipeline` reading slot `slot` of a pass table.
    fn pass_group(
        &self,
        pipeline: &wgpu::ComputePipeline,
        table: &(wgpu::Buffer, u64),
        slot: usize,
    ) -> wgpu::BindGroup {
        let (buffer, stride) = table;
        self.ctx
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("strata.pass"),
                layout: &pipeline.get_bind_group_layout(1),
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer,
                        offset: slot as u64 * stride,
                        size: wgpu::BufferSize::new(size_of::<PassParams>() as u64),
                    }),
                }],
            })
    }

    fn bind_group(
        &self,
        label: &str,
        pipeline: &wgpu::ComputePipeline,
        buffers: &[(u32, &wgpu::Buffer)],
    ) -> wgpu::BindGroup {
        let entries: Vec<_> = buffers
            .iter()
            .map(|&(binding, b)| wgpu::BindGroupEntry {
                binding,
                resource: b.as_entire_binding(),
            })
            .collect();
        self.ctx
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &entries,
            })
    }

    /// Records `dispatches` in order in one compute pass: each dispatch sees the writes of
    /// the ones before it.
    fn record(encoder: &mut wgpu::CommandEncoder, label: &str, dispatches: &[Dispatch]) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(label),
            timestamp_writes: None,
        });
        for d in dispatches {
            pass.set_pipeline(d.pipeline);
            pass.set_bind_group(0, d.resources, &[]);
            if let Some(work) = d.work {
                pass.set_bind_group(1, work, &[]);
            }
            let (x, y, z) = d.workgroups;
            pass.dispatch_workgroups(x, y, z);
        }
    }

    fn encoder(&self, label: &str) -> wgpu::CommandEncoder {
        self.ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
    }

    /// Runs `dispatches` in order and waits for them.
    fn run(&self, label: &str, dispatches: &[Dispatch]) -> Result<()> {
        let mut encoder = self.encoder(label);
        Self::record(&mut encoder, label, dispatches);
        self.submit_and_wait([encoder.finish()])
    }

    fn submit_and_wait(
        &self,
        commands: impl IntoIterator<Item = wgpu::CommandBuffer>,
    ) -> Result<()> {
        self.ctx.queue.submit(commands);
        self.ctx
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Device(format!("GPU wait failed: {e}")))?;
        Ok(())
    }

    /// Copies `size` bytes of `buffer` into host memory (a separate MAP_READ buffer, since
    /// storage buffers cannot be mapped).
    fn read_back(&self, buffer: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
        let staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("strata.readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("strata.readback"),
            });
        encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, size);
        self.submit_and_wait([encoder.finish()])?;
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ctx
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Device(format!("GPU wait failed: {e}")))?;
        rx.recv()
            .map_err(|e| Error::Device(format!("readback lost: {e}")))?
            .map_err(|e| Error::Device(format!("readback failed: {e}")))?;
        let bytes = slice
            .get_mapped_range()
            .map_err(|e| Error::Device(format!("readback mapping failed: {e}")))?
            .to_vec();
        staging.unmap();
        Ok(bytes)
    }

    pub fn render(
        &mut self,
        frame: &FrameGeometry,
        source: &SampleSource,
        settings: &RenderSettings,
        progress: &Progress,
    ) -> Result<RenderImage> {
        let scope = self
            .ctx
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        let result = self.render_inner(frame, source, settings, progress);
        let error = pollster::block_on(scope.pop());
        match (result, error) {
            (_, Some(e)) => Err(Error::Device(format!("GPU validation error: {e}"))),
            (result, None) => result,
        }
    }

    /// Samples `first .. first + count` of every pixel of a `width` × `height` image, as the
    /// raster generates them on this device (pixel-major): to check that every backend sees
    /// the CPU's samples bit for bit.
    pub fn device_samples(
        &mut self,
        source: &SampleSource,
        size: [u32; 2],
        first: u32,
        count: u32,
    ) -> Result<Vec<Sample>> {
        let [width, height] = size;
        let pixels = width as u64 * height as u64;
        if count > self.device_limits.max_workgroups {
            return Err(Error::Limits(format!(
                "{count} samples per pixel: one dispatch reads back at most {}",
                self.device_limits.max_workgroups
            )));
        }
        let (seed, table_tile, spp) = match source {
            SampleSource::Hashed { seed, .. } => (*seed, 1, first + count),
            SampleSource::Table(t) => (0, t.tile, t.spp),
        };
        let uniform = layout::FrameUniform {
            width,
            height,
            tiles_x: width.div_ceil(layout::TILE_SIZE),
            tiles_y: height.div_ceil(layout::TILE_SIZE),
            spp,
            sample_offset: first,
            chunk_spp: count,
            seed,
            table_tile,
            ..Zeroable::zeroed()
        };
        let device = &self.ctx.device;
        let frame_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("strata.frame"),
            contents: bytemuck::bytes_of(&uniform),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let samples = self.storage(
            "sample table",
            "samples",
            source.table_samples(),
            Zeroable::zeroed(),
        )?;
        let out_count = pixels * count as u64;
        let out = self.zeroed(
            "dumped samples",
            out_count,
            "samples",
            size_of::<Sample>() as u64,
            wgpu::BufferUsages::COPY_SRC,
        )?;
        let constants = [("HASH_SAMPLER", source.shader_kind() as f64)];
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("strata.dump_samples"),
            layout: None,
            module: &self.raster_module,
            entry_point: Some("dump_samples"),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: &constants,
                ..Default::default()
            },
            cache: None,
        });
        let bg = self.bind_group(
            "strata.dump_samples",
            &pipeline,
            &[(0, &frame_buffer), (6, &samples), (11, &out)],
        );
        self.run(
            "strata.dump_samples",
            &[Dispatch {
                pipeline: &pipeline,
                resources: &bg,
                work: None,
                workgroups: (uniform.tiles_x, uniform.tiles_y, count),
            }],
        )?;
        let bytes = self.read_back(&out, out_count * size_of::<Sample>() as u64)?;
        Ok(bytemuck::cast_slice(&bytes).to_vec())
    }

    /// The buffers every triangle batch and chunk shares.
    fn shared_buffers(
        &self,
        frame: &FrameGeometry,
        source: &SampleSource,
        plan: &FramePlan,
        uniform: &layout::FrameUniform,
        record_ids: bool,
    ) -> Result<SharedBuffers> {
        let device = &self.ctx.device;
        let pixels = plan.pixels;
        let read = wgpu::BufferUsages::COPY_SRC;
        let id_words = if record_ids {
            pixels * uniform.spp as u64
        } else {
            1
        };
        Ok(SharedBuffers {
            frame: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("strata.frame"),
                contents: bytemuck::bytes_of(uniform),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            }),
            materials: self.storage(
                "materials",
                "materials",
                &frame.materials,
                Zeroable::zeroed(),
            )?,
            samples: self.storage(
                "sample table",
                "samples",
                source.table_samples(),
                Zeroable::zeroed(),
            )?,
            hits: self.zeroed(
                "per-sample hit state",
                pixels * plan.chunk_spp as u64,
                "samples",
                HIT_STATE_BYTES,
                wgpu::BufferUsages::empty(),
            )?,
            pixel_sums: self.zeroed("pixel sums", pixels, "pixels", 16, read)?,
            pixel_counts: self.zeroed(
                "pixel counts",
                pixels * 2,
                "counters",
                4,
                read | wgpu::BufferUsages::COPY_DST,
            )?,
            sample_ids: self.zeroed("recorded sample ids", id_words, "samples", 4, read)?,
            id_words,
        })
    }

    /// The bind groups of one chunk's dispatches: raster slices of every batch, then shading
    /// per batch and sample range (none when the raster shades itself). The first of each
    /// kind starts the chunk's state afresh.
    fn chunk_work(
        &self,
        plan: &FramePlan,
        batches: &[Batch],
        pipelines: &RasterPipelines,
        shared: &SharedBuffers,
        fused_shade: bool,
    ) -> ChunkWork {
        let mut raster = Vec::new();
        let mut shade = Vec::new();
        for (b, batch) in batches.iter().enumerate() {
            for slice in 0..plan.raster_slices(batch.longest_list) {
                let fresh = raster.is_empty() as u32;
                raster.push((
                    b,
                    PassParams {
                        list_begin: slice * plan.raster_slice,
                        list_count: plan.raster_slice,
                        fresh,
                        ..batch.params()
                    },
                ));
            }
            let dispatches = if fused_shade {
                0
            } else {
                plan.shade_dispatches()
            };
            for d in 0..dispatches {
                let fresh = shade.is_empty() as u32;
                shade.push((
                    b,
                    PassParams {
                        sample_begin: d * plan.shade_samples,
                        sample_count: plan.shade_samples,
                        fresh,
                        ..batch.params()
                    },
                ));
            }
        }
        if raster.is_empty() {
            // No triangle lands on screen: one empty slice still writes the background state.
            let fresh = PassParams {
                fresh: 1,
                ..batches[0].params()
            };
            raster.push((0, fresh));
        }
        let groups = |pipeline: &wgpu::ComputePipeline, params: &[(usize, PassParams)]| {
            let table = self.pass_table(&params.iter().map(|p| p.1).collect::<Vec<_>>());
            (0..params.len())
                .map(|i| (params[i].0, self.pass_group(pipeline, &table, i)))
                .collect()
        };
        let s = shared;
        ChunkWork {
            raster: groups(&pipelines.raster, &raster),
            shade: groups(&pipelines.shade, &shade),
            raster_resources: batches
                .iter()
                .map(|batch| {
                    self.bind_group(
                        "strata.raster",
                        &pipelines.raster,
                        &[
                            (0, &s.frame),
                            (1, &batch.triangles),
                            (2, &batch.setups),
                            (3, &batch.tile_offsets),
                            (4, &batch.tile_lists),
                            (5, &s.materials),
                            (6, &s.samples),
                            (7, &s.hits),
                            (8, &s.pixel_sums),
                            (9, &s.pixel_counts),
                            (10, &s.sample_ids),
                        ],
                    )
                })
                .collect(),
            shade_resources: batches
                .iter()
                .map(|batch| {
                    self.bind_group(
                        "strata.shade",
                        &pipelines.shade,
                        &[
                            (0, &s.frame),
                            (1, &batch.triangles),
                            (5, &s.materials),
                            (7, &s.hits),
                            (8, &s.pixel_sums),
                            (10, &s.sample_ids),
                        ],
                    )
                })
                .collect(),
        }
    }

    /// Uploads one triangle batch, sets it up and bins it into exact per-tile lists.
    fn prepare_batch(
        &self,
        frame_buffer: &wgpu::Buffer,
        plan: &FramePlan,
        triangles: &[Triangle],
        range: std::ops::Range<u32>,
        timings: &mut Timings,
    ) -> Result<Batch> {
        let start = Instant::now();
        let count = (range.end - range.start) as u64;
        let batch_triangles = &triangles[range.start as usize..range.end as usize];
        let triangles = self.storage(
            "triangle batch",
            "triangles",
            batch_triangles,
            Triangle::zeroed(),
        )?;
        let usage = wgpu::BufferUsages::empty();
        let setups = self.zeroed(
            "triangle setups",
            count.max(1),
            "triangles",
            size_of::<TriSetup>() as u64,
            usage,
        )?;
        let tiles = plan.tiles() as u64;
        let copy = wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let tile_counts = self.zeroed("tile counts", tiles, "tiles", 4, copy)?;
        let tile_offsets = self.zeroed("tile offsets", tiles + 1, "tiles", 4, copy)?;
        let params = PassParams {
            rows: plan.bin_rows,
            ..batch_params(&range)
        };
        let table = self.pass_table(&[params]);
        let p = &self.pipelines;
        let work =
            [&p.setup, &p.bin_count, &p.bin_scatter].map(|pl| self.pass_group(pl, &table, 0));
        let triangle_groups = (count as u32).div_ceil(layout::TRIANGLE_WORKGROUP).max(1);
        let row_groups = plan.bin_row_groups();
        timings.upload_ms += seconds_ms(start);

        let start = Instant::now();
        let setup_bg = self.bind_group(
            "strata.setup",
            &p.setup,
            &[(0, frame_buffer), (1, &triangles), (2, &setups)],
        );
        self.run(
            "strata.setup",
            &[Dispatch {
                pipeline: &p.setup,
                resources: &setup_bg,
                work: Some(&work[0]),
                workgroups: (triangle_groups, 1, 1),
            }],
        )?;
        timings.setup_ms += seconds_ms(start);

        // bin: count, then read the counts back so the lists get their exact size.
        let start = Instant::now();
        let count_bg = self.bind_group(
            "strata.bin_count",
            &p.bin_count,
            &[(0, frame_buffer), (1, &setups), (2, &tile_counts)],
        );
        self.run(
            "strata.bin_count",
            &[Dispatch {
                pipeline: &p.bin_count,
                resources: &count_bg,
                work: Some(&work[1]),
                workgroups: (triangle_groups, row_groups, 1),
            }],
        )?;
        let counts: Vec<u32> =
            bytemuck::cast_slice(&self.read_back(&tile_counts, tiles * 4)?).to_vec();
        let entries: u64 = counts.iter().map(|&c| c as u64).sum();
        let longest_list = counts.iter().copied().max().unwrap_or(0);
        if entries >= u32::MAX as u64 {
            return Err(Error::Limits(format!(
                "tile lists: {entries} entries, more than 32-bit offsets address"
            )));
        }
        let tile_lists = self.zeroed("tile lists", entries.max(1), "entries", 4, usage)?;
        let scan_bg = self.bind_group(
            "strata.bin_scan",
            &p.bin_scan,
            &[(0, frame_buffer), (2, &tile_counts), (3, &tile_offsets)],
        );
        let scatter_bg = self.bind_group(
            "strata.bin_scatter",
            &p.bin_scatter,
            &[
                (0, frame_buffer),
                (1, &setups),
                (2, &tile_counts),
                (4, &tile_lists),
            ],
        );
        let mut encoder = self.encoder("strata.bin");
        Self::record(
            &mut encoder,
            "strata.bin_scan",
            &[Dispatch {
                pipeline: &p.bin_scan,
                resources: &scan_bg,
                work: None,
                workgroups: (1, 1, 1),
            }],
        );
        // The scatter pass uses the counts buffer as per-tile write cursors, starting at each
        // tile's offset.
        encoder.copy_buffer_to_buffer(&tile_offsets, 0, &tile_counts, 0, tiles * 4);
        Self::record(
            &mut encoder,
            "strata.bin_scatter",
            &[Dispatch {
                pipeline: &p.bin_scatter,
                resources: &scatter_bg,
                work: Some(&work[2]),
                workgroups: (triangle_groups, row_groups, 1),
            }],
        );
        self.submit_and_wait([encoder.finish()])?;
        timings.bin_ms += seconds_ms(start);
        Ok(Batch {
            range,
            triangles,
            setups,
            tile_offsets,
            tile_lists,
            longest_list,
            entries,
        })
    }

    fn render_inner(
        &mut self,
        frame: &FrameGeometry,
        source: &SampleSource,
        settings: &RenderSettings,
        progress: &Progress,
    ) -> Result<RenderImage> {
        let (spp, record_ids) = (settings.spp, settings.record_ids);
        let hash_sampler = source.shader_kind();
        let plan = FramePlan::new(
            frame.camera.width,
            frame.camera.height,
            frame.triangles.len() as u64,
            spp,
            record_ids,
            hash_sampler,
            &self.device_limits,
        )?;
        let mut timings = Timings::default();

        let start = Instant::now();
        let mut uniform = layout::frame_uniform(frame, source, spp, &plan);
        let shared = self.shared_buffers(frame, source, &plan, &uniform, record_ids)?;
        timings.upload_ms = seconds_ms(start);

        let mut batches = Vec::with_capacity(plan.batches.len());
        for range in &plan.batches {
            batches.push(self.prepare_batch(
                &shared.frame,
                &plan,
                &frame.triangles,
                range.clone(),
                &mut timings,
            )?);
        }
        let entries: u64 = batches.iter().map(|b| b.entries).sum();
        let longest: u64 = batches.iter().map(|b| b.longest_list as u64).sum();
        // Per-pixel test counters are u32 per chunk.
        if longest * plan.chunk_spp as u64 >= u32::MAX as u64 {
            return Err(Error::Limits(format!(
                "a tile holds {longest} triangles: {} samples per pixel per chunk would \
                 overflow the per-pixel test counters",
                plan.chunk_spp
            )));
        }

        let fused_shade = plan.fused_shade(longest as u32);
        let pipelines = self
            .raster_pipelines(RasterVariant {
                effects: frame.effects,
                hash_sampler,
                record_ids,
                sample_bounds: self.sample_bounds,
                permute_axes: needs_axis_permutation(&frame.camera, frame.effects.defocus),
                fused_shade,
            })
            .clone();
        let work = self.chunk_work(&plan, &batches, &pipelines, &shared, fused_shade);
        let (raster_dispatches, shade_dispatches) = work.dispatches(&pipelines, &plan);
        let SharedBuffers {
            frame: frame_buffer,
            pixel_sums,
            pixel_counts,
            sample_ids,
            id_words,
            ..
        } = &shared;
        let pixels = plan.pixels;

        // Recorded ids live only in GPU memory, so such renders cannot resume.
        let mut checkpoint = settings
            .checkpoint
            .as_deref()
            .filter(|_| !record_ids)
            .map(|path| Checkpoint::new(path, render_key(frame, source, spp, &plan)));
        let mut acc = checkpoint
            .as_mut()
            .and_then(|c| c.load(pixels as usize))
            .unwrap_or_else(|| Accumulation::new(pixels as usize));
        let resumed_chunks = acc.chunks_done;
        let per_chunk = raster_dispatches.len() as u64;
        progress.start(plan.chunks as u64 * per_chunk, "gpu raster dispatches");
        progress.inc(resumed_chunks as u64 * per_chunk);
        for chunk in resumed_chunks..plan.chunks {
            if let Some(limit) = settings.stop_after_chunks
                && chunk - resumed_chunks >= limit
            {
                progress.finish();
                let cp = checkpoint.as_mut().ok_or_else(|| {
                    Error::bad_input("stopping early needs a checkpoint file to resume from")
                })?;
                cp.save(&acc)?;
                return Err(Error::Interrupted {
                    done: chunk,
                    total: plan.chunks,
                    checkpoint: settings.checkpoint.clone().expect("checkpoint path"),
                });
            }
            let start = Instant::now();
            uniform.sample_offset = chunk * plan.chunk_spp;
            uniform.chunk_spp = plan.chunk_spp.min(spp - uniform.sample_offset);
            self.ctx
                .queue
                .write_buffer(frame_buffer, 0, bytemuck::bytes_of(&uniform));
            // Large meshes take many dispatches a chunk: submit them in groups so progress
            // moves during a chunk, not only between chunks.
            for (i, group) in raster_dispatches.chunks(RASTER_SUBMIT).enumerate() {
                let mut encoder = self.encoder("strata.raster");
                if i == 0 {
                    encoder.clear_buffer(pixel_counts, 0, None);
                }
                Self::record(&mut encoder, "strata.raster", group);
                self.submit_and_wait([encoder.finish()])?;
                progress.inc(group.len() as u64);
            }
            timings.raster_ms += seconds_ms(start);

            if !shade_dispatches.is_empty() {
                let start = Instant::now();
                self.run("strata.shade", &shade_dispatches)?;
                timings.shade_ms += seconds_ms(start);
            }

            let start = Instant::now();
            let sums = self.read_back(pixel_sums, pixels * 16)?;
            let counts = self.read_back(pixel_counts, pixels * 8)?;
            timings.readback_ms += seconds_ms(start);
            let start = Instant::now();
            let sums: &[[f32; 4]] = bytemuck::cast_slice(&sums);
            for (acc_sum, sum) in acc.sums.iter_mut().zip(sums) {
                for (a, s) in acc_sum.iter_mut().zip(sum) {
                    *a += *s as f64;
                }
            }
            let counts: &[[u32; 2]] = bytemuck::cast_slice(&counts);
            for c in counts {
                acc.tests += c[0] as u64;
                acc.hits += c[1] as u64;
            }
            acc.chunks_done = chunk + 1;
            timings.resolve_ms += seconds_ms(start);
            if let Some(cp) = &mut checkpoint
                && acc.chunks_done < plan.chunks
            {
                cp.save_if_due(&acc)?;
            }
        }
        progress.finish();
        if let Some(cp) = &checkpoint {
            cp.remove();
        }

        let sample_ids = if record_ids {
            let start = Instant::now();
            let bytes = self.read_back(sample_ids, id_words * 4)?;
            timings.readback_ms += seconds_ms(start);
            Some(bytemuck::cast_slice(&bytes).to_vec())
        } else {
            None
        };
        let start = Instant::now();
        let pixels = acc
            .sums
            .iter()
            .map(|s| s.map(|v| (v / spp as f64) as f32))
            .collect();
        timings.resolve_ms += seconds_ms(start);

        let stats = RenderStats {
            backend: "gpu".into(),
            adapter: self.ctx.info.name.clone(),
            samples: plan.pixels * spp as u64,
            sample_tests: acc.tests,
            hits: acc.hits,
            resumed_chunks,
            tile_list_entries: entries,
            chunks: plan.chunks,
            triangle_batches: batches.len() as u32,
            raster_dispatches_per_chunk: raster_dispatches.len() as u32,
            timings,
            ..RenderStats::new(frame)
        };
        Ok(RenderImage {
            width: frame.camera.width,
            height: frame.camera.height,
            pixels,
            sample_ids,
            sample_flags: None,
            stats,
        })
    }
}
