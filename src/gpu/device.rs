//! Device helpers every pass shares: buffers checked against the binding limit, pass tables,
//! bind groups, recording, submission and readback.

use std::sync::Mutex;

use wgpu::util::DeviceExt;

use crate::error::{Error, Result};
use crate::sampling::Sample;
use crate::scene::{Material, TextureLevel, Triangle};

use super::context::GpuContext;
use super::layout::{
    Bindings, IMAGE_TEXTURE_WIDTH, LIST_TEXTURE_WIDTH, PassParams, SAMPLE_TEXTURE_WIDTH,
    TABLE_TEXTURE_WIDTH, TIME_SLABS, TRIANGLE_TEXTURE_WIDTH,
};
use super::plan::DeviceLimits;

/// The opened device and the limits a frame plan is checked against.
pub struct Device {
    pub ctx: GpuContext,
    pub limits: DeviceLimits,
    /// The frame-sized buffers the last frame gave back (`recycle`), for the next frame's
    /// `reused`: a new buffer's memory is paged in and zero-filled on its first use (on
    /// lavapipe ≈ 10 ms for a 1024×768 image), a reused one is neither.
    recycled: Mutex<Vec<wgpu::Buffer>>,
}

/// One dispatch: pipeline, its bind groups (group 1 when it reads a `Pass`), workgroups.
pub struct Dispatch<'a> {
    pub pipeline: &'a wgpu::ComputePipeline,
    pub resources: &'a wgpu::BindGroup,
    pub work: Option<&'a wgpu::BindGroup>,
    pub workgroups: (u32, u32, u32),
    /// Workgroup counts a pass wrote on the device (three u32 at this byte offset), instead
    /// of `workgroups`.
    pub indirect: Option<(&'a wgpu::Buffer, u64)>,
}

impl Device {
    pub fn new(ctx: GpuContext, limits: DeviceLimits) -> Self {
        Self {
            ctx,
            limits,
            recycled: Mutex::new(Vec::new()),
        }
    }

    pub fn wgpu(&self) -> &wgpu::Device {
        &self.ctx.device
    }

    /// Whether the device has subgroup operations (requested wherever the adapter has them).
    pub fn has_subgroups(&self) -> bool {
        self.ctx
            .device
            .features()
            .contains(wgpu::Features::SUBGROUP)
    }

    /// Runs `f` in a validation error scope: a wgpu validation error becomes an `Err`.
    pub fn validated<T>(&self, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let scope = self
            .ctx
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        let result = f();
        match (result, pollster::block_on(scope.pop())) {
            (_, Some(e)) => Err(Error::Device(format!("GPU validation error: {e}"))),
            (result, None) => result,
        }
    }

    pub fn shader_module(&self, name: &str, stage: &str) -> wgpu::ShaderModule {
        self.ctx
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(&format!("strata.{name}")),
                source: wgpu::ShaderSource::Wgsl(super::shaders::stage_source(stage).into()),
            })
    }

    /// The compute pipeline of `entry` with override `constants`: with `layout`, or with the
    /// one wgpu derives from what the entry point uses.
    pub fn pipeline(
        &self,
        module: &wgpu::ShaderModule,
        entry: &str,
        layout: Option<&wgpu::PipelineLayout>,
        constants: &[(&str, f64)],
    ) -> wgpu::ComputePipeline {
        self.ctx
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&format!("strata.{entry}")),
                layout,
                module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants,
                    ..Default::default()
                },
                cache: None,
            })
    }

    /// A storage buffer holding `items`, checked against the binding limit.
    pub fn storage<T: bytemuck::Pod>(
        &self,
        label: &str,
        unit: &str,
        items: &[T],
        placeholder: T,
    ) -> Result<wgpu::Buffer> {
        let bytes = size_of_val(items) as u64;
        self.limits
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

    /// The triangle texture of a batch (common.wgsl `triangle_texel`), written from the
    /// host, for setup, binning and the raster to fetch; checked against the device's texture
    /// size. Written directly rather than copied in from a storage buffer: one buffer of the
    /// batch's size and one copy of it fewer (first-touched pages and copies are much of what
    /// a large batch costs before its raster on lavapipe).
    pub fn triangle_texture(&self, triangles: &[Triangle]) -> Result<wgpu::TextureView> {
        let what = format!(
            "a triangle texture for a batch of {} triangles",
            triangles.len()
        );
        self.table_texture(&what, triangles, TRIANGLE_TEXTURE_WIDTH)
    }

    /// The frame's material texels (common.wgsl `image_texel`) in a texture, checked against
    /// the device's texture size; one placeholder texel when the frame has none.
    pub fn image_texture(&self, texels: &[[f32; 4]]) -> Result<wgpu::TextureView> {
        let what = format!("the texture of {} material texels", texels.len());
        self.texel_texture(
            &what,
            bytemuck::cast_slice(texels),
            IMAGE_TEXTURE_WIDTH as u64,
            wgpu::TextureFormat::Rgba32Float,
        )
    }

    /// A table sampler's samples (common.wgsl `sample_texel`) in a texture, two texels a
    /// sample, checked against the device's texture size; one placeholder texel for a hashed
    /// sampler, which has no table.
    pub fn sample_texture(&self, samples: &[Sample]) -> Result<wgpu::TextureView> {
        let what = format!("the texture of a table of {} samples", samples.len());
        self.table_texture(&what, samples, SAMPLE_TEXTURE_WIDTH)
    }

    /// The frame's materials (common.wgsl `table_texel`, material.wgsl `material_load`) in a
    /// texture, [`MATERIAL_TEXELS`](super::layout::MATERIAL_TEXELS) texels each, checked likewise.
    pub fn material_texture(&self, materials: &[Material]) -> Result<wgpu::TextureView> {
        let what = format!("the texture of {} materials", materials.len());
        self.table_texture(&what, materials, TABLE_TEXTURE_WIDTH)
    }

    /// The frame's texture mip levels (material.wgsl `texture_level`) in a texture, one texel
    /// each, checked likewise; one placeholder texel when the frame has none.
    pub fn level_texture(&self, levels: &[TextureLevel]) -> Result<wgpu::TextureView> {
        let what = format!("the texture of {} texture levels", levels.len());
        self.table_texture(&what, levels, TABLE_TEXTURE_WIDTH)
    }

    /// A texture of `items`, whole texels each, `width` texels a row, fetched as rgba32uint.
    fn table_texture<T: bytemuck::Pod>(
        &self,
        what: &str,
        items: &[T],
        width: u32,
    ) -> Result<wgpu::TextureView> {
        assert_eq!(size_of::<T>() % 16, 0, "{what}: whole texels");
        let texels = bytemuck::cast_slice(items);
        self.texel_texture(what, texels, width as u64, wgpu::TextureFormat::Rgba32Uint)
    }

    /// A texture holding `texels` (their 16 bytes each, as the texture's format reads them),
    /// `width` a row, written from the host.
    fn texel_texture(
        &self,
        what: &str,
        texels: &[[u32; 4]],
        width: u64,
        format: wgpu::TextureFormat,
    ) -> Result<wgpu::TextureView> {
        let count = texels.len() as u64;
        let usage = wgpu::TextureUsages::COPY_DST;
        let (texture, view) = self.pass_texture(what, count, width, format, usage)?;
        for (first_row, rows, row_texels) in texel_rows(count, width) {
            let first = (first_row * width) as usize;
            let data = &texels[first..first + (rows * row_texels) as usize];
            self.ctx.queue.write_texture(
                texture_rows(&texture, first_row),
                bytemuck::cast_slice(data),
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row_texels as u32 * 16),
                    rows_per_image: None,
                },
                texel_extent(rows, row_texels),
            );
        }
        Ok(view)
    }

    /// Most tile-list entries one list texture holds: `LIST_TEXTURE_WIDTH` a row, as many
    /// rows as a texture side (a batch whose lists hold more is split, frame.rs
    /// `prepare_batches`).
    pub fn list_capacity(&self) -> u64 {
        (LIST_TEXTURE_WIDTH as u64 * self.limits.max_texture_side as u64).min(self.limits.list_cap)
    }

    /// The list texture of a batch's `entries` tile-list entries (common.wgsl
    /// `list_texel`), which binning writes and the raster fetches; checked likewise.
    pub fn list_texture(&self, entries: u64) -> Result<wgpu::TextureView> {
        let width = LIST_TEXTURE_WIDTH as u64;
        let what = format!("a list texture for {entries} tile-list entries");
        let format = wgpu::TextureFormat::R32Uint;
        let usage = wgpu::TextureUsages::STORAGE_BINDING;
        Ok(self.pass_texture(&what, entries, width, format, usage)?.1)
    }

    /// A batch's per-sample time-slab bounds for `triangles` triangles (setup.wgsl writes
    /// them; one placeholder texel for none), `TIME_SLABS` rgba32float texels each; checked
    /// likewise.
    pub fn slab_texture(&self, triangles: u64) -> Result<wgpu::TextureView> {
        let what = format!("a slab texture for {triangles} triangles");
        let texels = triangles * TIME_SLABS as u64;
        let format = wgpu::TextureFormat::Rgba32Float;
        let usage = wgpu::TextureUsages::STORAGE_BINDING;
        Ok(self
            .pass_texture(&what, texels, TABLE_TEXTURE_WIDTH as u64, format, usage)?
            .1)
    }

    /// A texture that passes fetch from, holding `texels` texels `row` a row (at least one),
    /// written by a copy or a pass (`usage`).
    fn pass_texture(
        &self,
        what: &str,
        texels: u64,
        row: u64,
        format: wgpu::TextureFormat,
        usage: wgpu::TextureUsages,
    ) -> Result<(wgpu::Texture, wgpu::TextureView)> {
        let (width, height) = (texels.clamp(1, row), texels.div_ceil(row).max(1));
        let side = self.limits.max_texture_side as u64;
        if width.max(height) > side {
            return Err(Error::Limits(format!(
                "{what} would be {width}×{height} texels; this device allows {side} a side"
            )));
        }
        let texture = self.ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("strata.pass_texture"),
            size: wgpu::Extent3d {
                width: width as u32,
                height: height as u32,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: usage | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        Ok((texture, view))
    }

    /// A zeroed storage buffer of `count` items of `item_bytes`, checked against the limit.
    pub fn zeroed(
        &self,
        label: &str,
        count: u64,
        unit: &str,
        item_bytes: u64,
        extra: wgpu::BufferUsages,
    ) -> Result<wgpu::Buffer> {
        let descriptor = self.descriptor(label, count, unit, item_bytes, extra)?;
        Ok(self.ctx.device.create_buffer(&descriptor))
    }

    /// A storage buffer like `zeroed`'s, but one the last frame gave back where it has the
    /// same size and usage, holding what that frame left: only for buffers a frame writes
    /// before it reads them.
    pub fn reused(
        &self,
        label: &str,
        count: u64,
        unit: &str,
        item_bytes: u64,
        extra: wgpu::BufferUsages,
    ) -> Result<wgpu::Buffer> {
        let descriptor = self.descriptor(label, count, unit, item_bytes, extra)?;
        let mut recycled = self.recycled.lock().unwrap_or_else(|e| e.into_inner());
        let same = |b: &wgpu::Buffer| b.size() == descriptor.size && b.usage() == descriptor.usage;
        Ok(match recycled.iter().position(same) {
            Some(at) => recycled.swap_remove(at),
            None => self.ctx.device.create_buffer(&descriptor),
        })
    }

    /// Keeps a finished frame's `buffers` for the next frame's `reused`, and drops those of
    /// the frame before, so that at most one frame's buffers wait.
    pub fn recycle(&self, buffers: Vec<wgpu::Buffer>) {
        *self.recycled.lock().unwrap_or_else(|e| e.into_inner()) = buffers;
    }

    /// Drops the recycled buffers a new frame did not take (another size), before its first
    /// submission touches its own: the two frames' memory is never resident together.
    pub fn release_recycled(&self) {
        self.recycled
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clear();
    }

    fn descriptor<'a>(
        &self,
        label: &'a str,
        count: u64,
        unit: &str,
        item_bytes: u64,
        extra: wgpu::BufferUsages,
    ) -> Result<wgpu::BufferDescriptor<'a>> {
        let size = count
            .checked_mul(item_bytes)
            .ok_or_else(|| Error::Limits(format!("{label}: {count} {unit} overflow a size")))?;
        self.limits.check_binding(label, count, unit, size)?;
        Ok(wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(16),
            usage: wgpu::BufferUsages::STORAGE | extra,
            mapped_at_creation: false,
        })
    }

    /// A uniform buffer with one `PassParams` slot per dispatch, at the device's alignment.
    pub fn pass_table(&self, params: &[PassParams]) -> (wgpu::Buffer, u64) {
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
    pub fn pass_group(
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

    /// The group-0 bind group of `pipeline` for the entry point `table` describes: one whole
    /// buffer per slot, in the table's order.
    pub fn bind_group(
        &self,
        table: &Bindings,
        pipeline: &wgpu::ComputePipeline,
        buffers: &[&wgpu::Buffer],
    ) -> wgpu::BindGroup {
        let resources = buffers.iter().map(|b| b.as_entire_binding()).collect();
        self.bind_resources(table, pipeline, resources)
    }

    /// As `bind_group`, for tables that also bind textures.
    pub fn bind_resources(
        &self,
        table: &Bindings,
        pipeline: &wgpu::ComputePipeline,
        resources: Vec<wgpu::BindingResource<'_>>,
    ) -> wgpu::BindGroup {
        assert_eq!(
            table.slots.len(),
            resources.len(),
            "resources for {}",
            table.entry
        );
        let entries: Vec<_> = table
            .slots
            .iter()
            .zip(resources)
            .map(|(&(binding, _), resource)| wgpu::BindGroupEntry { binding, resource })
            .collect();
        self.ctx
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&format!("strata.{}", table.entry)),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &entries,
            })
    }

    /// Records `dispatches` in order in one compute pass: each dispatch sees the writes of
    /// the ones before it.
    pub fn record(encoder: &mut wgpu::CommandEncoder, label: &str, dispatches: &[Dispatch]) {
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
            match d.indirect {
                Some((counts, offset)) => pass.dispatch_workgroups_indirect(counts, offset),
                None => {
                    let (x, y, z) = d.workgroups;
                    pass.dispatch_workgroups(x, y, z);
                }
            }
        }
    }

    pub fn encoder(&self, label: &str) -> wgpu::CommandEncoder {
        self.ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
    }

    /// Queues `commands` without waiting for them.
    pub fn submit(&self, commands: wgpu::CommandEncoder) -> wgpu::SubmissionIndex {
        self.ctx.queue.submit([commands.finish()])
    }

    /// Waits until `submission` (every queued submission when `None`) has finished.
    pub fn wait(&self, submission: Option<wgpu::SubmissionIndex>) -> Result<()> {
        let poll = match submission {
            Some(index) => wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: None,
            },
            None => wgpu::PollType::wait_indefinitely(),
        };
        self.ctx
            .device
            .poll(poll)
            .map_err(|e| Error::Device(format!("GPU wait failed: {e}")))?;
        Ok(())
    }

    /// Runs `dispatches` in order and waits for them.
    pub fn run(&self, label: &str, dispatches: &[Dispatch]) -> Result<()> {
        let mut encoder = self.encoder(label);
        Self::record(&mut encoder, label, dispatches);
        let index = self.submit(encoder);
        self.wait(Some(index))
    }

    /// The first `size` bytes of `buffer` as values of `T`, after all queued work.
    pub fn read_back<T: bytemuck::Pod + Send + Sync>(
        &self,
        buffer: &wgpu::Buffer,
        size: u64,
    ) -> Result<Vec<T>> {
        self.read_back_range(buffer, 0, size)
    }

    /// Whether storage buffers can be mapped (`readable`): on CPU devices.
    pub fn maps_storage(&self) -> bool {
        self.ctx
            .device
            .features()
            .contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS)
    }

    /// MAP_READ where storage buffers can be mapped, so that `read_back` maps such a buffer
    /// itself; nothing otherwise.
    pub fn readable(&self) -> wgpu::BufferUsages {
        match self.maps_storage() {
            true => wgpu::BufferUsages::MAP_READ,
            false => wgpu::BufferUsages::empty(),
        }
    }

    /// `size` bytes of `buffer` from `offset` as values of `T`, after all queued work: mapped
    /// in place when the buffer is MAP_READ (`readable`), else copied through a separate
    /// MAP_READ buffer first. The values are collected straight from the mapping: one copy
    /// of what can be megabytes.
    pub fn read_back_range<T: bytemuck::Pod + Send + Sync>(
        &self,
        buffer: &wgpu::Buffer,
        offset: u64,
        size: u64,
    ) -> Result<Vec<T>> {
        // Submitted even when empty (a buffer mapped in place), for the wait below.
        let mut encoder = self.encoder("strata.readback");
        let staging;
        let (mapped, slice) = if buffer.usage().contains(wgpu::BufferUsages::MAP_READ) {
            (buffer, buffer.slice(offset..offset + size))
        } else {
            staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("strata.readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            encoder.copy_buffer_to_buffer(buffer, offset, &staging, 0, size);
            (&staging, staging.slice(..))
        };
        let index = self.submit(encoder);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait(Some(index))?;
        rx.recv()
            .map_err(|e| Error::Device(format!("readback lost: {e}")))?
            .map_err(|e| Error::Device(format!("readback failed: {e}")))?;
        let view = slice
            .get_mapped_range()
            .map_err(|e| Error::Device(format!("readback mapping failed: {e}")))?;
        let values = copy_mapped::<T>(&view[..]);
        drop(view);
        mapped.unmap();
        Ok(values)
    }
}

/// The values in `bytes` (a mapping), copied once into a new vector: not zero-filled first
/// (`pod_collect_to_vec` fills before it copies), and a frame's megabytes on every core,
/// as the device waits for the copy.
fn copy_mapped<T: bytemuck::Pod + Send + Sync>(bytes: &[u8]) -> Vec<T> {
    use rayon::prelude::*;
    const PARALLEL_BYTES: usize = 1 << 20;
    match bytemuck::try_cast_slice::<u8, T>(bytes) {
        Ok(values) if bytes.len() >= PARALLEL_BYTES => values.par_iter().copied().collect(),
        Ok(values) => values.to_vec(),
        // A mapping is aligned far beyond any T; this is for a length that is not a whole
        // number of values.
        Err(_) => bytemuck::pod_collect_to_vec(bytes),
    }
}

/// The parts of `texels` texels laid out `width` a row that one copy each can write, as
/// (first row, rows, texels a row): the whole rows, then the last row's texels (a copy's
/// extent is a rectangle); empty parts left out.
fn texel_rows(texels: u64, width: u64) -> impl Iterator<Item = (u64, u64, u64)> {
    let (rows, rest) = (texels / width, texels % width);
    [(0, rows, width), (rows, 1, rest)]
        .into_iter()
        .filter(|&(_, rows, row_texels)| rows > 0 && row_texels > 0)
}

/// `texture` from row `first_row` on, as a copy's destination.
fn texture_rows(texture: &wgpu::Texture, first_row: u64) -> wgpu::TexelCopyTextureInfo<'_> {
    wgpu::TexelCopyTextureInfo {
        texture,
        mip_level: 0,
        origin: wgpu::Origin3d {
            x: 0,
            y: first_row as u32,
            z: 0,
        },
        aspect: wgpu::TextureAspect::All,
    }
}

fn texel_extent(rows: u64, row_texels: u64) -> wgpu::Extent3d {
    wgpu::Extent3d {
        width: row_texels as u32,
        height: rows as u32,
        depth_or_array_layers: 1,
    }
}

#[cfg(test)]
mod tests {
    use super::{copy_mapped, texel_rows};

    #[test]
    fn mapped_bytes_are_copied_whole_and_in_order() {
        // Word-aligned bytes, as a mapping's are, on both sides of the parallel threshold.
        for words in [0usize, 3, 1 << 18, (1 << 18) + 3, 3 << 18] {
            let source: Vec<u32> = (0..words as u32)
                .map(|i| i.wrapping_mul(2_654_435_761))
                .collect();
            let bytes: &[u8] = bytemuck::cast_slice(&source);
            let values: Vec<[f32; 3]> = copy_mapped(&bytes[..bytes.len() / 12 * 12]);
            assert_eq!(values.len(), words / 3);
            assert_eq!(
                bytemuck::cast_slice::<_, u8>(&values),
                &bytes[..values.len() * 12]
            );
        }
        // A length that is no whole number of values ends in a zero-padded one.
        let values: Vec<u32> = copy_mapped(&[1, 0, 0, 0, 2, 0]);
        assert_eq!(values, [1, 2]);
    }

    #[test]
    fn texel_rows_cover_every_texel_once_in_rectangles() {
        let rows = |texels, width| texel_rows(texels, width).collect::<Vec<_>>();
        assert_eq!(rows(10, 4), [(0, 2, 4), (2, 1, 2)]);
        assert_eq!(rows(8, 4), [(0, 2, 4)]);
        assert_eq!(rows(3, 4), [(0, 1, 3)]);
        assert!(rows(0, 4).is_empty());
        for texels in 0..40 {
            let covered: u64 = rows(texels, 7).iter().map(|&(_, r, w)| r * w).sum();
            assert_eq!(covered, texels);
        }
    }
}
