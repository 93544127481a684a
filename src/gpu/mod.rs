//! The wgpu pipeline: per triangle batch setup → bin (count, scan, scatter); then per sample
//! chunk, raster slices of every batch into the per-sample hit state, shade, and resolve into
//! running totals that stay on the device.
//!
//! Host code owns no math the CPU oracle lacks: it plans (`plan.rs`), uploads, dispatches and
//! reads back; the resolve's compensated sums (`resolve.rs`) keep 16384-spp references exact.
//! One module per role: `device` (buffers, submission, readback), `pipelines` (the variant
//! cache), `binning` (setup and bin), `raster`, `resolve`, and `frame` (a render in
//! progress, driven chunk by chunk).

mod binning;
mod context;
mod device;
mod frame;
pub mod layout;
mod pipelines;
pub mod plan;
mod raster;
mod resolve;
pub mod shaders;
mod specialise;

pub use context::{ADAPTER_ENV, GpuContext, adapter_names};
pub use frame::GpuFrame;

use std::time::Instant;

use bytemuck::Zeroable;
use wgpu::util::DeviceExt;

use crate::error::{Error, Result};
use crate::sampling::{Sample, SampleSource};

use device::{Device, Dispatch};
use pipelines::{Pipelines, RasterCache};
use plan::DeviceLimits;

/// A GPU renderer: the device plus pipelines, compiled once and reused across frames.
pub struct GpuRenderer {
    device: Device,
    pipelines: Pipelines,
    /// Raster variants specialised per frame, compiled on first use.
    raster: RasterCache,
    /// Per-sample time-slab and lens bounds (see raster.wgsl `SAMPLE_BOUNDS`), and the
    /// device's default for them.
    sample_bounds: bool,
    default_sample_bounds: bool,
    /// Sample cells forced on or off (`None`: chosen per frame, plan.rs).
    sample_cells: Option<bool>,
    /// Culling by 4×2-pixel blocks forced on or off (`None`: chosen per frame,
    /// `FramePlan::cull_blocks`).
    cull_blocks: Option<bool>,
}

/// Environment variable forcing the per-sample bounds on (1) or off (0).
pub const SAMPLE_BOUNDS_ENV: &str = "STRATA_SAMPLE_BOUNDS";

/// Environment variable turning the raster's subgroup operations off (0) on a device that has
/// them: for measurements and tests (images are the same).
pub const SUBGROUPS_ENV: &str = "STRATA_SUBGROUPS";

/// Environment variable forcing sample-cell binning on (1) or off (0).
pub const SAMPLE_CELLS_ENV: &str = "STRATA_SAMPLE_CELLS";

/// Environment variable forcing the raster's culling by 4×2-pixel blocks on (1) or by pixel
/// rows (0); for measurements (images are the same).
pub const CULL_BLOCKS_ENV: &str = "STRATA_CULL_BLOCKS";

/// A switch forced on (`1`) or off (`0`) by environment variable `name`; `None` otherwise.
fn env_switch(name: &str) -> Option<bool> {
    match std::env::var(name).as_deref() {
        Ok("1") => Some(true),
        Ok("0") => Some(false),
        _ => None,
    }
}

/// What a frame has spent so far: wall time per stage and bytes read back to the host.
#[derive(Debug, Clone, Default)]
struct Spent {
    timings: crate::render::Timings,
    readback_bytes: u64,
}

fn seconds_ms(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

impl GpuRenderer {
    pub fn new(adapter: Option<&str>) -> Result<Self> {
        let ctx = GpuContext::new(adapter)?;
        let limits = DeviceLimits::of(&ctx.limits, ctx.info.device_type);
        // A CPU implementation of Vulkan runs both sides of every branch under a lane mask,
        // so rejecting a sample saves nothing there and the bounds only cost (≈ 10 % on
        // lavapipe); on GPUs whole warps skip the exact test.
        let sample_bounds =
            env_switch(SAMPLE_BOUNDS_ENV).unwrap_or(ctx.info.device_type != wgpu::DeviceType::Cpu);
        let device = Device::new(ctx, limits);
        let subgroups = device.has_subgroups() && env_switch(SUBGROUPS_ENV) != Some(false);
        let (pipelines, raster) =
            device.validated(|| Ok((Pipelines::new(&device), RasterCache::new(subgroups)?)))?;
        Ok(Self {
            device,
            pipelines,
            raster,
            sample_bounds,
            default_sample_bounds: sample_bounds,
            sample_cells: env_switch(SAMPLE_CELLS_ENV),
            cull_blocks: env_switch(CULL_BLOCKS_ENV),
        })
    }

    /// Forces the pixel raster's subgroup culling by 4×2-pixel blocks on or off (pixel rows;
    /// `None`: blocks where the frame has no motion). Images are the same either way; for
    /// tests and measurements.
    pub fn set_cull_blocks(&mut self, on: Option<bool>) {
        self.cull_blocks = on;
    }

    /// Forces time-cell binning on or off (`None`: where the binning's estimate says it
    /// pays). Images are the same either way; for tests and measurements.
    pub fn set_sample_cells(&mut self, on: Option<bool>) {
        self.sample_cells = on;
    }

    /// Whether the raster's lanes share the tile-list entries they load (subgroup
    /// operations; raster.wgsl `test_list`).
    pub fn subgroups(&self) -> bool {
        self.raster.subgroups()
    }

    /// Turns the raster's subgroup operations on (where the device has them) or off; the
    /// raster variants compile again. Images are the same either way.
    pub fn set_subgroups(&mut self, on: bool) -> Result<()> {
        let on = on && self.device.has_subgroups();
        if on != self.raster.subgroups() {
            self.raster = self.device.validated(|| RasterCache::new(on))?;
        }
        Ok(())
    }

    /// Whether the raster rejects samples by per-sample (time-slab, lens) bounds.
    pub fn sample_bounds(&self) -> bool {
        self.sample_bounds
    }

    /// Forces the per-sample bounds on or off (`None`: the device's default — on GPUs, off on
    /// CPU Vulkan, which runs rejected tests masked — or `$STRATA_SAMPLE_BOUNDS`). Images
    /// are the same either way; the exact tests and the time differ.
    pub fn set_sample_bounds(&mut self, on: Option<bool>) {
        self.sample_bounds = on.unwrap_or(self.default_sample_bounds);
    }

    /// Caps the triangles one raster dispatch tests per tile (`None`: as the device's loop
    /// budget allows). For tests: many list slices on small scenes.
    pub fn set_raster_slice_cap(&mut self, cap: Option<u32>) {
        self.device.limits.slice_cap = cap.unwrap_or(u32::MAX);
    }

    /// Caps the triangles of one batch (`None`: as the device's bindings allow). For tests:
    /// several batches on small scenes.
    pub fn set_batch_cap(&mut self, cap: Option<u32>) {
        self.device.limits.batch_cap = cap.unwrap_or(u32::MAX);
    }

    /// Caps the tile-list entries of one triangle batch (`None`: as a list texture holds). For
    /// tests: batches split by their lists on small scenes.
    pub fn set_list_cap(&mut self, cap: Option<u64>) {
        self.device.limits.list_cap = cap.unwrap_or(u64::MAX);
    }

    /// Caps the samples per pixel of one chunk (`None`: as memory allows). For tests: many
    /// chunks on small images.
    pub fn set_chunk_spp_cap(&mut self, cap: Option<u32>) {
        self.device.limits.chunk_spp_cap = cap.unwrap_or(u32::MAX);
    }

    /// The largest storage binding this device allows, in bytes.
    pub fn max_binding_size(&self) -> u64 {
        self.device.limits.max_binding
    }

    pub fn adapter_name(&self) -> &str {
        &self.device.ctx.info.name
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
        if count > self.device.limits.max_workgroups {
            return Err(Error::Limits(format!(
                "{count} samples per pixel: one dispatch reads back at most {}",
                self.device.limits.max_workgroups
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
        let device = self.device.wgpu();
        let frame_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("strata.frame"),
            contents: bytemuck::bytes_of(&uniform),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let samples = self.device.sample_texture(source.table_samples())?;
        let out_count = pixels * count as u64;
        let out = self.device.zeroed(
            "dumped samples",
            out_count,
            "samples",
            size_of::<Sample>() as u64,
            wgpu::BufferUsages::COPY_SRC,
        )?;
        let kind = source.shader_kind();
        let pipeline = self
            .device
            .validated(|| self.raster.dump(&self.device, kind))?;
        let bg = self.device.bind_resources(
            &layout::bindings::DUMP_SAMPLES,
            &pipeline,
            vec![
                frame_buffer.as_entire_binding(),
                wgpu::BindingResource::TextureView(&samples),
                out.as_entire_binding(),
            ],
        );
        self.device.run(
            "strata.dump_samples",
            &[Dispatch {
                pipeline: &pipeline,
                resources: &bg,
                work: None,
                workgroups: (uniform.tiles_x, uniform.tiles_y, count),
                indirect: None,
            }],
        )?;
        self.device
            .read_back(&out, out_count * size_of::<Sample>() as u64)
    }
}
