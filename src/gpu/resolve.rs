//! The frame's running totals on the device (resolve.wgsl): each chunk's pixel sums are added
//! there and its test counts into frame-wide counters, so the host reads the totals only for
//! checkpoints and, for snapshots and at the end, just the finished image (12 bytes a pixel).

use wgpu::util::DeviceExt;

use crate::checkpoint::Accumulation;
use crate::error::Result;

use super::device::{Device, Dispatch};
use super::layout::{PassParams, PixelTotal, bindings};
use super::pipelines::Pipelines;
use super::raster::SharedBuffers;

/// What a snapshot reads back: the mean image, the frame's tests and hits, and the bytes.
pub struct Finished {
    pub image: Vec<[f32; 3]>,
    pub tests: u64,
    pub hits: u64,
    pub bytes: u64,
}

/// Colour sums and their compensations (16 bytes a pixel each), the frame's (tests, hits)
/// as 64-bit pairs, and the image buffer `finish_image` writes.
pub struct Totals {
    sums: wgpu::Buffer,
    compensations: wgpu::Buffer,
    counts: wgpu::Buffer,
    image: wgpu::Buffer,
    resources: wgpu::BindGroup,
    count_resources: wgpu::BindGroup,
    finish_resources: wgpu::BindGroup,
    /// The raster resolves its chunk (a fused raster): the resolve adds only the counts.
    raster_resolves: bool,
    pixels: u64,
    /// Whether the totals are still zero (no chunk added, nothing resumed).
    zero: bool,
    /// The samples per pixel of the image in `image`, when the last resolve wrote it.
    image_spp: Option<u32>,
    /// Workgroups of `finish_image` (8 × 8 pixels) and of `resolve` (`RESOLVE_COLUMNS`
    /// columns of `RESOLVE_ROWS` pixels).
    workgroups: (u32, u32),
    resolve_workgroups: (u32, u32),
}

/// Pixels one `resolve` invocation adds, down a column (a tile's height, resolve.wgsl
/// `RESOLVE_ROWS`), and invocations (columns) per workgroup (its `@workgroup_size`).
pub(super) const RESOLVE_ROWS: u32 = super::layout::TILE_SIZE;
pub(super) const RESOLVE_COLUMNS: u32 = 64;
/// Tile columns per workgroup of `add_counts` (resolve.wgsl).
pub(super) const COUNT_COLUMNS: u32 = 64;

fn count_words(tests: u64, hits: u64) -> [u32; 4] {
    [
        tests as u32,
        (tests >> 32) as u32,
        hits as u32,
        (hits >> 32) as u32,
    ]
}

impl Totals {
    /// Totals for `size` pixels over `chunks` chunks, starting from `resumed` (a checkpoint)
    /// or zero. A fresh frame of one chunk keeps no totals: its resolve writes the image
    /// straight from the chunk's sums (resolve.wgsl), or with `raster_resolves` its raster
    /// does (raster.wgsl `RESOLVE_CHUNK`), and placeholders stand in for them.
    pub fn new(
        device: &Device,
        pipelines: &Pipelines,
        shared: &SharedBuffers,
        size: [u32; 2],
        chunks: u32,
        resumed: Option<&Accumulation>,
        raster_resolves: bool,
    ) -> Result<Self> {
        let pixels = size[0] as u64 * size[1] as u64;
        let kept = if chunks > 1 { pixels } else { 1 };
        let read = wgpu::BufferUsages::COPY_SRC | device.readable();
        let buffer = |label: &str, part: fn(&PixelTotal) -> [f32; 4]| match resumed {
            Some(state) => {
                let words: Vec<[f32; 4]> = state.totals.iter().map(part).collect();
                device.storage(label, "pixels", &words, [0.0; 4])
            }
            None => device.reused(label, kept, "pixels", 16, read),
        };
        let sums = buffer("pixel totals", |t| t.sum)?;
        let compensations = buffer("pixel total compensations", |t| t.compensation)?;
        let words = resumed.map_or([0; 4], |s| count_words(s.tests, s.hits));
        let counts = device
            .wgpu()
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("frame counts"),
                contents: bytemuck::cast_slice(&words),
                usage: wgpu::BufferUsages::STORAGE | read,
            });
        let image = device.reused("image", pixels * 3, "channels", 4, read)?;
        let resources = device.bind_group(
            &bindings::RESOLVE,
            &pipelines.resolve,
            &[
                &shared.frame,
                &shared.pixel_sums,
                &shared.tile_tests,
                &sums,
                &compensations,
                &counts,
                &image,
            ],
        );
        let count_resources = device.bind_group(
            &bindings::ADD_COUNTS,
            &pipelines.add_counts,
            &[&shared.frame, &shared.tile_tests, &counts],
        );
        let finish_resources = device.bind_group(
            &bindings::FINISH_IMAGE,
            &pipelines.finish_image,
            &[&shared.frame, &sums, &compensations, &image],
        );
        let tile = super::layout::TILE_SIZE;
        Ok(Self {
            sums,
            compensations,
            counts,
            image,
            resources,
            count_resources,
            finish_resources,
            raster_resolves,
            pixels,
            zero: resumed.is_none(),
            image_spp: None,
            workgroups: (size[0].div_ceil(tile), size[1].div_ceil(tile)),
            resolve_workgroups: (
                size[0].div_ceil(RESOLVE_COLUMNS),
                size[1].div_ceil(RESOLVE_ROWS),
            ),
        })
    }

    /// The buffers the next frame may reuse (`Device::reused`): every frame writes them
    /// before it reads them.
    pub fn frame_buffers(&self) -> [wgpu::Buffer; 3] {
        [&self.sums, &self.compensations, &self.image].map(Clone::clone)
    }

    /// The colour sums, compensations and image, which a raster that resolves its chunk
    /// binds (raster.wgsl `total_sums`, `total_compensations`, `image`).
    pub fn raster_buffers(&self) -> [&wgpu::Buffer; 3] {
        [&self.sums, &self.compensations, &self.image]
    }

    /// The pass parameters of chunk `chunk`'s resolve: whether the totals are still zero,
    /// and on the last chunk (`finish_spp`, the frame's samples per pixel) that it also
    /// writes the image; none when the raster resolves its chunk. Call once per chunk, then
    /// record `add_chunk` with its group. A raster that resolves its chunk takes the totals
    /// as zero on the frame's first chunk (sample offset 0), which is when they are here.
    pub fn next_chunk(
        &mut self,
        device: &Device,
        pipelines: &Pipelines,
        chunk: u32,
        finish_spp: Option<u32>,
    ) -> Option<wgpu::BindGroup> {
        let fresh = std::mem::replace(&mut self.zero, false);
        assert_eq!(
            fresh,
            chunk == 0,
            "totals are zero just before the first chunk"
        );
        self.image_spp = finish_spp;
        if self.raster_resolves {
            return None;
        }
        let table = device.pass_table(&[PassParams {
            sample_count: finish_spp.unwrap_or(0),
            fresh: fresh as u32,
            ..PassParams::default()
        }]);
        Some(device.pass_group(&pipelines.resolve, &table, 0))
    }

    /// The dispatch adding the chunk in `pixel_sums` and `tile_tests` to the totals (or,
    /// when the raster resolved it, just the counts), with the parameters `next_chunk`
    /// made.
    pub fn add_chunk<'a>(
        &'a self,
        pipelines: &'a Pipelines,
        work: Option<&'a wgpu::BindGroup>,
    ) -> Dispatch<'a> {
        let workgroups = (self.resolve_workgroups.0, self.resolve_workgroups.1, 1);
        match work {
            Some(work) => Dispatch {
                pipeline: &pipelines.resolve,
                resources: &self.resources,
                work: Some(work),
                workgroups,
                indirect: None,
            },
            None => Dispatch {
                pipeline: &pipelines.add_counts,
                resources: &self.count_resources,
                work: None,
                workgroups: (self.workgroups.0.div_ceil(COUNT_COLUMNS), 1, 1),
                indirect: None,
            },
        }
    }

    fn counts(&self, device: &Device) -> Result<(u64, u64)> {
        let words: Vec<u32> = device.read_back(&self.counts, 16)?;
        let u64_of = |lo: u32, hi: u32| lo as u64 | (hi as u64) << 32;
        Ok((u64_of(words[0], words[1]), u64_of(words[2], words[3])))
    }

    /// The totals after all queued work, for a checkpoint after `chunks_done` chunks, and
    /// the bytes read back.
    pub fn download(&self, device: &Device, chunks_done: u32) -> Result<(Accumulation, u64)> {
        let size = self.pixels * 16;
        let read = |b: &wgpu::Buffer| -> Result<Vec<[f32; 4]>> { device.read_back(b, size) };
        let (sums, compensations) = (read(&self.sums)?, read(&self.compensations)?);
        let (tests, hits) = self.counts(device)?;
        let totals = sums
            .iter()
            .zip(&compensations)
            .map(|(&sum, &compensation)| PixelTotal { sum, compensation })
            .collect();
        let state = Accumulation {
            chunks_done,
            totals,
            tests,
            hits,
        };
        Ok((state, 2 * size + 16))
    }

    /// The mean of each pixel's `spp_done` samples and the frame's counts (the last chunk's
    /// resolve wrote that image already; otherwise `finish_image` writes it).
    pub fn image(&self, device: &Device, pipelines: &Pipelines, spp_done: u32) -> Result<Finished> {
        if spp_done == 0 {
            // Nothing rendered (and a one-chunk frame has no totals to finish).
            return Ok(Finished {
                image: vec![[0.0; 3]; self.pixels as usize],
                tests: 0,
                hits: 0,
                bytes: 0,
            });
        }
        if self.image_spp != Some(spp_done) {
            let table = device.pass_table(&[PassParams {
                sample_count: spp_done,
                ..PassParams::default()
            }]);
            let work = device.pass_group(&pipelines.finish_image, &table, 0);
            device.run(
                "strata.finish_image",
                &[Dispatch {
                    pipeline: &pipelines.finish_image,
                    resources: &self.finish_resources,
                    work: Some(&work),
                    workgroups: (self.workgroups.0, self.workgroups.1, 1),
                    indirect: None,
                }],
            )?;
        }
        let image = device.read_back(&self.image, self.pixels * 12)?;
        let (tests, hits) = self.counts(device)?;
        Ok(Finished {
            image,
            tests,
            hits,
            bytes: self.pixels * 12 + 16,
        })
    }
}
