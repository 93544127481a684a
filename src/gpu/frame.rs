//! One GPU render in progress: everything a frame needs lives on the device, set up and
//! binned once; each `advance` runs more sample chunks (raster slices, shade, resolve into
//! the running totals) without host round trips except the waits that report progress.

use std::collections::VecDeque;
use std::ops::Range;
use std::time::Instant;

use crate::checkpoint::{Checkpoint, Loaded, wide_fingerprint};
use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::render::{RenderImage, RenderSettings, RenderStats};
use crate::sampling::SampleSource;
use crate::scene::FrameGeometry;

use super::binning::{Batch, ListFit, prepare_batch};
use super::device::Device;
use super::layout::{self, FrameUniform};
use super::pipelines::{RasterPipelines, RasterVariant, material_bits, needs_axis_permutation};
use super::plan::{self, FramePlan, SampleCells};
use super::raster::{ChunkWork, SharedBuffers};
use super::resolve::Totals;
use super::{GpuRenderer, Spent, seconds_ms};

/// Raster dispatches submitted together (progress moves between submissions).
const RASTER_SUBMIT: usize = 8;

/// Everything that determines a render's totals (the frame uniform with spp and chunk size,
/// geometry, materials, samples), hashed for its checkpoint.
fn render_key(uniform: &FrameUniform, frame: &FrameGeometry, source: &SampleSource) -> u64 {
    let (kind, table) = (source.shader_kind(), source.table_samples());
    wide_fingerprint([
        bytemuck::bytes_of(uniform),
        bytemuck::cast_slice(&frame.triangles),
        bytemuck::cast_slice(&frame.materials),
        bytemuck::cast_slice(&frame.textures.levels),
        bytemuck::cast_slice(&frame.textures.texels),
        bytemuck::cast_slice(table),
        &kind.to_le_bytes(),
    ])
}

pub struct GpuFrame<'r> {
    gpu: &'r GpuRenderer,
    plan: FramePlan,
    uniform: FrameUniform,
    shared: SharedBuffers,
    /// The triangle batches the chunk work's bind groups read (owned here).
    _batches: Vec<Batch>,
    pipelines: RasterPipelines,
    work: ChunkWork,
    totals: Totals,
    checkpoint: Option<Checkpoint>,
    chunks_done: u32,
    record_ids: bool,
    base_stats: RenderStats,
    spent: Spent,
}

impl GpuRenderer {
    /// Uploads, sets up and bins `frame` and prepares its chunks (resuming from a matching
    /// checkpoint); `GpuFrame::advance` renders them.
    pub fn begin(
        &mut self,
        frame: &FrameGeometry,
        source: &SampleSource,
        settings: &RenderSettings,
    ) -> Result<GpuFrame<'_>> {
        let variant = self.device.validated(|| {
            let (spp, record_ids) = (settings.spp, settings.record_ids);
            let hash_sampler = source.shader_kind();
            let plan = FramePlan::new(
                [frame.camera.width, frame.camera.height],
                frame.triangles.len() as u64,
                spp,
                frame.effects.motion,
                record_ids,
                &self.device.limits,
            )?;
            Ok((plan, hash_sampler))
        })?;
        let (mut plan, hash_sampler) = variant;
        if let Some(on) = self.cull_blocks {
            plan.force_cull_blocks(on);
        }
        let mut spent = Spent::default();
        let device = &self.device;
        let start = Instant::now();
        let mut uniform = layout::frame_uniform(frame, source, settings.spp, &plan);
        let mut shared = device.validated(|| {
            SharedBuffers::new(device, frame, source, &plan, &uniform, settings.record_ids)
        })?;
        spent.timings.upload_ms = seconds_ms(start);
        let mut batches = self.prepare_batches(frame, &mut plan, &shared.frame, &mut spent)?;
        let cells =
            self.choose_cells(&plan, &mut uniform, &shared.frame, &mut batches, &mut spent)?;
        let entries: u64 = batches.iter().map(|b| b.entries).sum();
        let longest: u64 = batches.iter().map(|b| b.longest_list as u64).sum();
        plan.fit_test_counters(longest)?;
        // The unspecialised variant keeps a shade pass, and chunks the hit state holds.
        let fused_shade = !settings.force_effects && plan.fuse(longest as u32, cells);
        let (material_kinds, texture_filters) = material_bits(&frame.materials);
        let wide = entries <= plan::WIDE_PACKING_ENTRIES * plan.tiles() as u64;
        let packing = plan::packing(plan.chunk_spp, wide);
        let mut variant = RasterVariant {
            effects: frame.effects,
            hash_sampler,
            record_ids: settings.record_ids,
            sample_bounds: self.sample_bounds,
            permute_axes: needs_axis_permutation(&frame.camera, frame.effects.defocus),
            fused_shade,
            defer_barycentrics: plan.batches.len() > 1,
            compact_tiles: plan.compact_tiles(fused_shade, settings.record_ids),
            resolve_chunk: fused_shade,
            one_chunk: fused_shade && plan.chunks == 1,
            cell_lanes: if cells != SampleCells::ONE {
                cells.lanes(plan.chunk_spp)
            } else {
                0
            },
            // Sorted batches mix pixels, so they are whole unless a tile runs out.
            groups: if cells != SampleCells::ONE {
                4
            } else {
                packing.1
            },
            pack: if cells != SampleCells::ONE {
                1
            } else {
                packing.0
            },
            material_kinds,
            texture_filters,
            one_material: frame.materials.len() == 1,
        };
        if settings.force_effects {
            variant = variant.unspecialised();
        }
        if !variant.fused_shade {
            device.validated(|| shared.allocate_hit_state(device, &plan))?;
        }
        if !variant.resolve_chunk {
            device.validated(|| shared.allocate_pixel_sums(device, &plan))?;
        }
        let start = Instant::now();
        let pipelines = self.raster.get(&self.device, variant)?;
        spent.timings.compile_ms = seconds_ms(start);
        let device = &self.device;
        // Recorded ids live only in GPU memory, so such renders cannot resume.
        let mut checkpoint = settings
            .checkpoint
            .as_deref()
            .filter(|_| !settings.record_ids)
            .map(|path| {
                let key = render_key(&uniform, frame, source);
                Checkpoint::new(path, key, plan.chunks)
            });
        let mut base_stats = RenderStats::new(frame);
        let resumed = match checkpoint.as_mut().map(|c| c.load(plan.pixels as usize)) {
            Some(Loaded::Resume(acc)) => Some(acc),
            Some(Loaded::Rejected(why)) => {
                base_stats.rejected_checkpoint = Some(why);
                None
            }
            Some(Loaded::Nothing) | None => None,
        };
        let size = [frame.camera.width, frame.camera.height];
        let totals = device.validated(|| {
            Totals::new(
                device,
                &self.pipelines,
                &shared,
                size,
                plan.chunks,
                resumed.as_ref(),
                variant.resolve_chunk,
            )
        })?;
        let work = device.validated(|| {
            ChunkWork::new(
                device,
                &plan,
                &batches,
                &pipelines,
                &shared,
                totals.raster_buffers(),
                cells,
            )
        })?;
        device.release_recycled();
        let resumed_chunks = resumed.map_or(0, |a| a.chunks_done);
        base_stats.tile_list_entries = entries;
        base_stats.time_cells = cells.time;
        base_stats.sample_bounds = Some(self.sample_bounds);
        base_stats.triangle_batches = batches.len() as u32;
        base_stats.raster_dispatches_per_chunk = work.raster_dispatch_count() as u32;
        base_stats.chunks = plan.chunks;
        base_stats.resumed_chunks = resumed_chunks;
        Ok(GpuFrame {
            gpu: self,
            plan,
            uniform,
            shared,
            _batches: batches,
            pipelines,
            work,
            totals,
            checkpoint,
            chunks_done: resumed_chunks,
            record_ids: settings.record_ids,
            base_stats,
            spent,
        })
    }
}

impl GpuRenderer {
    /// Sets up and bins the plan's triangle batches in order. A batch whose lists would hold
    /// more entries than one list texture (a dense mesh under long motion or a wide blur) is
    /// cut into as many equal parts as its entries need, each prepared in turn (and cut
    /// again if it still does not fit); the plan then names the batches as prepared. Only a
    /// single triangle whose lists do not fit is refused.
    fn prepare_batches(
        &self,
        frame: &FrameGeometry,
        plan: &mut FramePlan,
        frame_buffer: &wgpu::Buffer,
        spent: &mut Spent,
    ) -> Result<Vec<Batch>> {
        let device = &self.device;
        let mut pending: VecDeque<Range<u32>> = plan.batches.iter().cloned().collect();
        let mut batches: Vec<Batch> = Vec::with_capacity(pending.len());
        while let Some(range) = pending.pop_front() {
            let prepared = device.validated(|| {
                prepare_batch(
                    device,
                    &self.pipelines,
                    frame_buffer,
                    plan,
                    (&frame.triangles, range.clone()),
                    self.sample_bounds,
                    spent,
                )
            })?;
            match prepared {
                ListFit::Ready(batch) => batches.push(*batch),
                ListFit::Overfull { entries, capacity } if range.len() > 1 => {
                    let parts = entries.div_ceil(capacity).clamp(2, range.len() as u64);
                    for part in split_range(&range, parts as u32).into_iter().rev() {
                        pending.push_front(part);
                    }
                }
                ListFit::Overfull { entries, capacity } => {
                    return Err(Error::Limits(format!(
                        "tile lists: triangle {} alone gives {entries} entries, more than one \
                         list texture holds ({capacity})",
                        range.start
                    )));
                }
            }
        }
        plan.batches = batches.iter().map(|b| b.range.clone()).collect();
        Ok(batches)
    }

    /// Bins the batches again with the plan's time cells where they pay, or where forced
    /// (`sample_cells`). Exact tests are estimated by the first binning — the pixel rows of
    /// whole-shutter entries that the pixel raster's culling keeps, times their samples,
    /// and with cells a tile's entries over the cell count, counted without writing those
    /// lists — and cells pay when their tests, at
    /// [`plan::CELLS_TEST_COST`] each plus [`plan::CELLS_OVERHEAD_TESTS`], are fewer.
    /// Otherwise, or when their lists would not fit the device, the frame keeps pixel
    /// batches and the uniform as it was.
    fn choose_cells(
        &self,
        plan: &FramePlan,
        uniform: &mut FrameUniform,
        frame_buffer: &wgpu::Buffer,
        batches: &mut [Batch],
        spent: &mut Spent,
    ) -> Result<SampleCells> {
        let cells = plan.cells;
        let forced = self.sample_cells;
        if cells == SampleCells::ONE || forced == Some(false) {
            return Ok(SampleCells::ONE);
        }
        let device = &self.device;
        let write = |uniform: &FrameUniform| {
            let bytes = bytemuck::bytes_of(uniform);
            device.ctx.queue.write_buffer(frame_buffer, 0, bytes);
        };
        // Exact tests per sample: with pixel batches an entry is tested by the samples of the
        // pixel rows that the raster's culling keeps, with cells by all of its tile's
        // samples in its interval.
        let per_sample = (layout::TILE_SIZE * layout::TILE_SIZE) as f64 / plan.pixels as f64;
        let kept_rows = batches.iter().map(|b| b.kept_rows).sum::<u64>() as f64;
        let whole = kept_rows * layout::TILE_SIZE as f64 / plan.pixels as f64;
        let estimate = batches.iter().map(|b| b.cell_estimate).sum::<u64>() as f64;
        let with_cells = estimate / cells.count() as f64 * per_sample;
        let pays = with_cells * plan::CELLS_TEST_COST + plan::CELLS_OVERHEAD_TESTS < whole;
        if forced != Some(true) && !pays {
            return Ok(SampleCells::ONE);
        }
        let before = *uniform;
        uniform.time_cells = cells.time;
        uniform.estimate_cells = 0;
        write(uniform);
        let binned: Result<Vec<_>> = batches
            .iter()
            .map(|batch| {
                device.validated(|| {
                    batch.bin(device, &self.pipelines, frame_buffer, plan, cells, spent)
                })
            })
            .collect();
        match binned {
            Ok(lists) => {
                for (batch, lists) in batches.iter_mut().zip(lists) {
                    batch.set_lists(lists);
                }
                return Ok(cells);
            }
            // Lists too long for the device (the estimate wrapped, or the lists fit no
            // binding) leave the frame on pixel batches unless cells are forced.
            Err(Error::Limits(_)) if forced != Some(true) => {}
            Err(e) => return Err(e),
        }
        *uniform = before;
        write(uniform);
        Ok(SampleCells::ONE)
    }
}

/// `range` cut into `parts` consecutive ranges whose lengths differ by at most one.
fn split_range(range: &Range<u32>, parts: u32) -> Vec<Range<u32>> {
    let (start, len) = (range.start as u64, range.len() as u64);
    let bound = |i: u64| (start + len * i / parts as u64) as u32;
    (0..parts as u64).map(|i| bound(i)..bound(i + 1)).collect()
}

impl Drop for GpuFrame<'_> {
    /// Gives the frame-sized buffers back for the renderer's next frame.
    fn drop(&mut self) {
        let mut buffers = self.totals.frame_buffers().to_vec();
        buffers.extend(self.shared.frame_buffers());
        self.gpu.device.recycle(buffers);
    }
}

impl GpuFrame<'_> {
    fn device(&self) -> &Device {
        &self.gpu.device
    }

    pub fn chunks(&self) -> u32 {
        self.plan.chunks
    }

    pub fn chunks_done(&self) -> u32 {
        self.chunks_done
    }

    /// Samples per pixel in the chunks done.
    pub fn spp_done(&self) -> u32 {
        (self.chunks_done * self.plan.chunk_spp).min(self.uniform.spp)
    }

    /// Raster dispatches of the chunks left (the progress length).
    pub fn dispatches_left(&self) -> u64 {
        (self.plan.chunks - self.chunks_done) as u64 * self.work.raster_dispatch_count() as u64
    }

    /// Renders the next chunk: raster slices in groups (each group's completion moves
    /// `progress`), then shade and resolve, all queued before the first wait.
    pub fn render_chunk(&mut self, progress: &dyn Progress) -> Result<()> {
        let gpu = self.gpu;
        let device = &gpu.device;
        let chunk = self.chunks_done;
        assert!(chunk < self.plan.chunks, "no chunk left");
        self.uniform.sample_offset = chunk * self.plan.chunk_spp;
        self.uniform.chunk_spp = self
            .plan
            .chunk_spp
            .min(self.uniform.spp - self.uniform.sample_offset);
        device.validated(|| {
            let start = Instant::now();
            device
                .ctx
                .queue
                .write_buffer(&self.shared.frame, 0, bytemuck::bytes_of(&self.uniform));
            let (order, raster, shade) = self.work.dispatches(&self.pipelines, &self.plan);
            let mut pending = Vec::new();
            for (i, group) in raster.chunks(RASTER_SUBMIT).enumerate() {
                let mut encoder = device.encoder("strata.raster");
                if i == 0 {
                    encoder.clear_buffer(&self.shared.tile_tests, 0, None);
                    if let (Some(order), Some(groups)) = (&order, self.work.raster_groups()) {
                        encoder.clear_buffer(groups, 8, Some(4));
                        Device::record(&mut encoder, "strata.order", std::slice::from_ref(order));
                    }
                }
                Device::record(&mut encoder, "strata.raster", group);
                pending.push((device.submit(encoder), group.len() as u64));
            }
            let mut encoder = device.encoder("strata.shade");
            Device::record(&mut encoder, "strata.shade", &shade);
            let shaded = device.submit(encoder);
            let mut encoder = device.encoder("strata.resolve");
            let last = chunk + 1 == self.plan.chunks;
            let finish_spp = last.then_some(self.uniform.spp);
            let resolve_work = self
                .totals
                .next_chunk(device, &gpu.pipelines, chunk, finish_spp);
            let resolve = [self.totals.add_chunk(&gpu.pipelines, resolve_work.as_ref())];
            Device::record(&mut encoder, "strata.resolve", &resolve);
            let resolved = device.submit(encoder);
            for (index, steps) in pending {
                device.wait(Some(index))?;
                progress.inc(steps);
            }
            self.spent.timings.raster_ms += seconds_ms(start);
            let start = Instant::now();
            device.wait(Some(shaded))?;
            self.spent.timings.shade_ms += seconds_ms(start);
            let start = Instant::now();
            device.wait(Some(resolved))?;
            self.spent.timings.resolve_ms += seconds_ms(start);
            Ok(())
        })?;
        self.chunks_done += 1;
        if self.chunks_done < self.plan.chunks
            && self.checkpoint.as_ref().is_some_and(Checkpoint::due)
        {
            self.save_checkpoint()?;
        }
        Ok(())
    }

    /// Writes the checkpoint now (no-op without one, before the first chunk, or when every
    /// chunk is done: nothing is left to resume).
    pub fn save_checkpoint(&mut self) -> Result<bool> {
        if self.checkpoint.is_none()
            || self.chunks_done == 0
            || self.chunks_done == self.plan.chunks
        {
            return Ok(false);
        }
        let start = Instant::now();
        let (acc, bytes) = self.totals.download(self.device(), self.chunks_done)?;
        self.spent.readback_bytes += bytes;
        self.spent.timings.readback_ms += seconds_ms(start);
        self.checkpoint.as_mut().expect("checked").save(&acc)?;
        Ok(true)
    }

    /// The image of the chunks done so far (each pixel the mean of its samples so far); when
    /// every chunk is done, the render's result, and its checkpoint is removed.
    pub fn snapshot(&mut self) -> Result<RenderImage> {
        let spp_done = self.spp_done();
        let start = Instant::now();
        let gpu = self.gpu;
        let finished = gpu
            .device
            .validated(|| self.totals.image(&gpu.device, &gpu.pipelines, spp_done))?;
        self.spent.readback_bytes += finished.bytes;
        self.spent.timings.resolve_ms += seconds_ms(start);
        let complete = self.chunks_done == self.plan.chunks;
        let sample_ids = if self.record_ids {
            let start = Instant::now();
            let words = self.shared.id_words;
            let ids: Vec<u32> = self
                .device()
                .read_back(&self.shared.sample_ids, words * 4)?;
            self.spent.readback_bytes += words * 4;
            self.spent.timings.readback_ms += seconds_ms(start);
            Some(ids)
        } else {
            None
        };
        if complete && let Some(cp) = &self.checkpoint {
            cp.remove();
        }
        let stats = RenderStats {
            backend: crate::Backend::Gpu.name().into(),
            adapter: self.gpu.adapter_name().into(),
            samples: self.plan.pixels * spp_done as u64,
            sample_tests: finished.tests,
            hits: finished.hits,
            readback_bytes: self.spent.readback_bytes,
            timings: self.spent.timings.clone(),
            ..self.base_stats.clone()
        };
        Ok(RenderImage {
            width: self.uniform.width,
            height: self.uniform.height,
            pixels: finished.image,
            sample_ids,
            sample_flags: None,
            stats,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::split_range;

    #[test]
    fn a_split_range_covers_its_triangles_once_in_order_in_near_equal_parts() {
        for (range, parts) in [(0..10, 3), (5..6, 1), (7..107, 2), (3..1003, 7), (0..4, 4)] {
            let split = split_range(&range, parts);
            assert_eq!(split.len(), parts as usize);
            assert_eq!(split.first().map(|r| r.start), Some(range.start));
            assert_eq!(split.last().map(|r| r.end), Some(range.end));
            for pair in split.windows(2) {
                assert_eq!(pair[0].end, pair[1].start);
            }
            let lengths: Vec<usize> = split.iter().map(|r| r.len()).collect();
            let (short, long) = (lengths.iter().min(), lengths.iter().max());
            assert!(
                long.zip(short).is_some_and(|(l, s)| l - s <= 1 && *s > 0),
                "{lengths:?}"
            );
        }
    }
}
