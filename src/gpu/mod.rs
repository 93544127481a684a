//! The wgpu pipeline: setup → bin (count, scan, scatter) → raster per sample chunk → resolve.
//!
//! Host code owns no math the CPU oracle lacks: it uploads, dispatches, reads back, and adds
//! the per-chunk pixel sums in f64 (the resolve), so 16384-spp references stay exact.

mod context;
pub mod layout;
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

use layout::{PixelOut, RenderConfig, TriSetup};

struct Pipelines {
    setup: wgpu::ComputePipeline,
    bin_count: wgpu::ComputePipeline,
    bin_scan: wgpu::ComputePipeline,
    bin_scatter: wgpu::ComputePipeline,
}

/// A GPU renderer: the device plus pipelines, compiled once and reused across frames.
pub struct GpuRenderer {
    ctx: GpuContext,
    pipelines: Pipelines,
    raster_module: wgpu::ShaderModule,
    /// Raster variants specialised per frame, compiled on first use.
    raster: HashMap<RasterVariant, wgpu::ComputePipeline>,
    /// Per-sample time-slab and lens bounds (see raster.wgsl `SAMPLE_BOUNDS`).
    sample_bounds: bool,
}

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
}

impl RasterVariant {
    fn constants(&self) -> [(&'static str, f64); 5] {
        let flag = |b: bool| b as u32 as f64;
        [
            ("MOTION", flag(self.effects.motion)),
            ("DEFOCUS", flag(self.effects.defocus)),
            ("HASH_SAMPLER", self.hash_sampler as f64),
            ("RECORD_IDS", flag(self.record_ids)),
            ("SAMPLE_BOUNDS", flag(self.sample_bounds)),
        ]
    }
}

/// Everything that determines a render's chunk sums, hashed for its checkpoint.
fn render_key(
    frame: &FrameGeometry,
    source: &SampleSource,
    spp: u32,
    config: &RenderConfig,
) -> u64 {
    let uniform = config.frame_uniform(frame, source, spp);
    let (kind, table): (u32, &[crate::sampling::Sample]) = match source {
        SampleSource::Hashed { kind, .. } => (*kind as u32, &[]),
        SampleSource::Table(t) => (0, &t.samples),
    };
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
        Ok(Self {
            ctx,
            pipelines,
            raster_module,
            raster: HashMap::new(),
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

    pub fn adapter_name(&self) -> &str {
        &self.ctx.info.name
    }

    fn raster_pipeline(&mut self, variant: RasterVariant) -> &wgpu::ComputePipeline {
        let device = &self.ctx.device;
        let module = &self.raster_module;
        self.raster.entry(variant).or_insert_with(|| {
            let constants = variant.constants();
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("strata.raster"),
                layout: None,
                module,
                entry_point: Some("raster"),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    ..Default::default()
                },
                cache: None,
            })
        })
    }

    fn storage<T: bytemuck::Pod>(&self, label: &str, items: &[T], placeholder: T) -> wgpu::Buffer {
        // Bindings must not be empty: an empty list gets one placeholder element.
        let one = [placeholder];
        let data: &[T] = if items.is_empty() { &one } else { items };
        self.ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(data),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            })
    }

    fn zeroed(&self, label: &str, size: u64, extra: wgpu::BufferUsages) -> Result<wgpu::Buffer> {
        let limit = self.ctx.limits.max_storage_buffer_binding_size;
        if size > limit {
            return Err(Error::Limits(format!(
                "{label} needs {} MiB, more than this device's {} MiB storage binding limit: \
                 lower the resolution, the spp of recorded ids, or the blur",
                size >> 20,
                limit >> 20
            )));
        }
        Ok(self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(16),
            usage: wgpu::BufferUsages::STORAGE | extra,
            mapped_at_creation: false,
        }))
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

    fn dispatch(
        &self,
        label: &str,
        pipeline: &wgpu::ComputePipeline,
        bind_group: &wgpu::BindGroup,
        workgroups: (u32, u32),
    ) -> wgpu::CommandBuffer {
        let mut encoder = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(label),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, bind_group, &[]);
            pass.dispatch_workgroups(workgroups.0, workgroups.1, 1);
        }
        encoder.finish()
    }

    /// Binds `buffers`, dispatches `workgroups` of `pipeline` and waits for it.
    fn run_pass(
        &self,
        label: &str,
        pipeline: &wgpu::ComputePipeline,
        buffers: &[(u32, &wgpu::Buffer)],
        workgroups: (u32, u32),
    ) -> Result<()> {
        let bind_group = self.bind_group(label, pipeline, buffers);
        self.submit_and_wait([self.dispatch(label, pipeline, &bind_group, workgroups)])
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

    fn render_inner(
        &mut self,
        frame: &FrameGeometry,
        source: &SampleSource,
        settings: &RenderSettings,
        progress: &Progress,
    ) -> Result<RenderImage> {
        let (spp, record_ids) = (settings.spp, settings.record_ids);
        let config = RenderConfig::new(frame, spp);
        let mut timings = Timings::default();
        let max_triangles = self.ctx.limits.max_compute_workgroups_per_dimension as u64
            * layout::TRIANGLE_WORKGROUP as u64;
        if frame.triangles.len() as u64 > max_triangles {
            return Err(Error::Limits(format!(
                "{} triangles: this device dispatches at most {max_triangles} per pass",
                frame.triangles.len()
            )));
        }

        // Upload.
        let start = Instant::now();
        let mut uniform = config.frame_uniform(frame, source, spp);
        let device = &self.ctx.device;
        let frame_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("strata.frame"),
            contents: bytemuck::bytes_of(&uniform),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let triangles = self.storage("strata.triangles", &frame.triangles, Triangle::zeroed());
        let materials = self.storage("strata.materials", &frame.materials, Zeroable::zeroed());
        let table: &[Sample] = match source {
            SampleSource::Table(t) => &t.samples,
            SampleSource::Hashed { .. } => &[],
        };
        let samples = self.storage("strata.samples", table, Zeroable::zeroed());
        let tri_count = frame.triangles.len().max(1) as u64;
        let setups = self.zeroed(
            "strata.setup.triangles",
            tri_count * size_of::<TriSetup>() as u64,
            wgpu::BufferUsages::empty(),
        )?;
        let tiles = config.tiles() as u64;
        let tile_counts = self.zeroed(
            "strata.bin.counts",
            tiles * 4,
            wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        )?;
        let tile_offsets = self.zeroed(
            "strata.bin.offsets",
            (tiles + 1) * 4,
            wgpu::BufferUsages::COPY_SRC,
        )?;
        timings.upload_ms = seconds_ms(start);

        // setup
        let start = Instant::now();
        let per_triangle = (config.triangle_workgroups.max(1), 1);
        self.run_pass(
            "strata.setup",
            &self.pipelines.setup,
            &[(0, &frame_buffer), (1, &triangles), (2, &setups)],
            per_triangle,
        )?;
        timings.setup_ms = seconds_ms(start);

        // bin: count, then read the counts back so the lists get their exact size.
        let start = Instant::now();
        self.run_pass(
            "strata.bin_count",
            &self.pipelines.bin_count,
            &[(0, &frame_buffer), (1, &setups), (2, &tile_counts)],
            per_triangle,
        )?;
        let counts: Vec<u32> =
            bytemuck::cast_slice(&self.read_back(&tile_counts, tiles * 4)?).to_vec();
        let entries: u64 = counts.iter().map(|&c| c as u64).sum();
        if entries >= u32::MAX as u64 {
            return Err(Error::Limits(format!(
                "tile lists need {entries} entries, more than 32-bit offsets can address: \
                 lower the resolution or the blur"
            )));
        }
        let tile_lists = self.zeroed(
            "strata.bin.lists",
            entries.max(1) * 4,
            wgpu::BufferUsages::empty(),
        )?;
        let scan_bg = self.bind_group(
            "strata.bin_scan",
            &self.pipelines.bin_scan,
            &[(0, &frame_buffer), (2, &tile_counts), (3, &tile_offsets)],
        );
        let scan_cmd = self.dispatch(
            "strata.bin_scan",
            &self.pipelines.bin_scan,
            &scan_bg,
            (1, 1),
        );
        // The scatter pass uses the counts buffer as per-tile write cursors, starting at each
        // tile's offset.
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("strata.bin.cursors"),
        });
        encoder.copy_buffer_to_buffer(&tile_offsets, 0, &tile_counts, 0, tiles * 4);
        let scatter_bg = self.bind_group(
            "strata.bin_scatter",
            &self.pipelines.bin_scatter,
            &[
                (0, &frame_buffer),
                (1, &setups),
                (2, &tile_counts),
                (4, &tile_lists),
            ],
        );
        let scatter_cmd = self.dispatch(
            "strata.bin_scatter",
            &self.pipelines.bin_scatter,
            &scatter_bg,
            per_triangle,
        );
        self.submit_and_wait([scan_cmd, encoder.finish(), scatter_cmd])?;
        timings.bin_ms = seconds_ms(start);

        // raster, one dispatch per sample chunk; resolve adds the chunk sums in f64.
        let pixel_out = self.zeroed(
            "strata.raster.pixels",
            config.pixels * size_of::<PixelOut>() as u64,
            wgpu::BufferUsages::COPY_SRC,
        )?;
        let id_words = if record_ids {
            config.pixels * spp as u64
        } else {
            1
        };
        let sample_ids = self.zeroed(
            "strata.raster.sample_ids",
            id_words * 4,
            wgpu::BufferUsages::COPY_SRC,
        )?;
        let pipeline = self
            .raster_pipeline(RasterVariant {
                effects: frame.effects,
                hash_sampler: match source {
                    SampleSource::Hashed { kind, .. } => *kind as u32,
                    SampleSource::Table(_) => 0,
                },
                record_ids,
                sample_bounds: self.sample_bounds,
            })
            .clone();
        let raster_bg = self.bind_group(
            "strata.raster",
            &pipeline,
            &[
                (0, &frame_buffer),
                (1, &triangles),
                (2, &setups),
                (3, &tile_offsets),
                (4, &tile_lists),
                (5, &materials),
                (6, &samples),
                (7, &pixel_out),
                (8, &sample_ids),
            ],
        );
        // Recorded ids live only in GPU memory, so such renders cannot resume.
        let mut checkpoint = settings
            .checkpoint
            .as_deref()
            .filter(|_| !record_ids)
            .map(|path| Checkpoint::new(path, render_key(frame, source, spp, &config)));
        let mut acc = checkpoint
            .as_mut()
            .and_then(|c| c.load(config.pixels as usize))
            .unwrap_or_else(|| Accumulation::new(config.pixels as usize));
        let resumed_chunks = acc.chunks_done;
        progress.start(config.chunks as u64, "gpu raster chunks");
        progress.inc(resumed_chunks as u64);
        for chunk in resumed_chunks..config.chunks {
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
                    total: config.chunks,
                    checkpoint: settings.checkpoint.clone().expect("checkpoint path"),
                });
            }
            let start = Instant::now();
            uniform.sample_offset = chunk * config.chunk_spp;
            uniform.chunk_spp = config.chunk_spp.min(spp - uniform.sample_offset);
            self.ctx
                .queue
                .write_buffer(&frame_buffer, 0, bytemuck::bytes_of(&uniform));
            let cmd = self.dispatch(
                "strata.raster",
                &pipeline,
                &raster_bg,
                (config.tiles_x, config.tiles_y),
            );
            self.submit_and_wait([cmd])?;
            timings.raster_ms += seconds_ms(start);

            let start = Instant::now();
            let bytes = self.read_back(&pixel_out, config.pixels * size_of::<PixelOut>() as u64)?;
            timings.readback_ms += seconds_ms(start);
            let start = Instant::now();
            let out: &[PixelOut] = bytemuck::cast_slice(&bytes);
            for (sum, p) in acc.sums.iter_mut().zip(out) {
                for (a, s) in sum.iter_mut().zip(p.sum) {
                    *a += s as f64;
                }
                acc.tests += p.tests as u64;
                acc.hits += p.hits as u64;
            }
            acc.chunks_done = chunk + 1;
            timings.resolve_ms += seconds_ms(start);
            if let Some(cp) = &mut checkpoint
                && acc.chunks_done < config.chunks
            {
                cp.save_if_due(&acc)?;
            }
            progress.inc(1);
        }
        progress.finish();
        if let Some(cp) = &checkpoint {
            cp.remove();
        }

        let sample_ids = if record_ids {
            let start = Instant::now();
            let bytes = self.read_back(&sample_ids, id_words * 4)?;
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
            samples: config.pixels * spp as u64,
            sample_tests: acc.tests,
            hits: acc.hits,
            resumed_chunks,
            tile_list_entries: entries,
            chunks: config.chunks,
            timings,
            ..RenderStats::new(frame)
        };
        Ok(RenderImage {
            width: frame.camera.width,
            height: frame.camera.height,
            pixels,
            sample_ids,
            stats,
        })
    }
}
