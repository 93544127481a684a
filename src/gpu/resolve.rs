//! The frame's running totals on the device (resolve.wgsl): each chunk's pixel sums and
//! counts are added there, so the host reads them only at checkpoints, previews and the end.

use crate::error::Result;

use super::device::{Device, Dispatch};
use super::layout::PixelTotal;
use super::pipelines::Pipelines;
use super::raster::SharedBuffers;

/// Colour sums, their compensations, and (tests, hits) as 64-bit pairs: 16 bytes per pixel
/// each, in three buffers.
pub struct Totals {
    sums: wgpu::Buffer,
    compensations: wgpu::Buffer,
    counts: wgpu::Buffer,
    resources: wgpu::BindGroup,
    pixels: u64,
    workgroups: (u32, u32),
}

impl Totals {
    /// Totals for `size` pixels, starting from `resumed` (a checkpoint) or zero.
    pub fn new(
        device: &Device,
        pipelines: &Pipelines,
        shared: &SharedBuffers,
        size: [u32; 2],
        resumed: Option<&[PixelTotal]>,
    ) -> Result<Self> {
        let pixels = size[0] as u64 * size[1] as u64;
        let zero = PixelTotal {
            sum: [0.0; 4],
            compensation: [0.0; 4],
            tests: [0; 2],
            hits: [0; 2],
        };
        let buffer = |label: &str, part: fn(&PixelTotal) -> [u32; 4]| match resumed {
            Some(totals) => {
                let words: Vec<[u32; 4]> = totals.iter().map(part).collect();
                device.storage(label, "pixels", &words, part(&zero))
            }
            None => device.zeroed(label, pixels, "pixels", 16, wgpu::BufferUsages::COPY_SRC),
        };
        let sums = buffer("pixel totals", |t| bytemuck::cast(t.sum))?;
        let compensations = buffer("pixel total compensations", |t| {
            bytemuck::cast(t.compensation)
        })?;
        let counts = buffer("pixel total counts", |t| {
            [t.tests[0], t.tests[1], t.hits[0], t.hits[1]]
        })?;
        let resources = device.bind_group(
            "strata.resolve",
            &pipelines.resolve,
            &[
                (0, &shared.frame),
                (8, &shared.pixel_sums),
                (9, &shared.pixel_counts),
                (12, &sums),
                (13, &compensations),
                (14, &counts),
            ],
        );
        let tile = super::layout::TILE_SIZE;
        Ok(Self {
            sums,
            compensations,
            counts,
            resources,
            pixels,
            workgroups: (size[0].div_ceil(tile), size[1].div_ceil(tile)),
        })
    }

    /// The dispatch adding the chunk in `pixel_sums` and `pixel_counts` to the totals.
    pub fn add_chunk<'a>(&'a self, pipelines: &'a Pipelines) -> Dispatch<'a> {
        Dispatch {
            pipeline: &pipelines.resolve,
            resources: &self.resources,
            work: None,
            workgroups: (self.workgroups.0, self.workgroups.1, 1),
        }
    }

    /// The totals after all queued work, and the bytes read back.
    pub fn download(&self, device: &Device) -> Result<(Vec<PixelTotal>, u64)> {
        let size = self.pixels * 16;
        let read = |b: &wgpu::Buffer| -> Result<Vec<[u32; 4]>> {
            Ok(bytemuck::pod_collect_to_vec(&device.read_back(b, size)?))
        };
        let (sums, compensations, counts) = (
            read(&self.sums)?,
            read(&self.compensations)?,
            read(&self.counts)?,
        );
        let totals = sums
            .iter()
            .zip(&compensations)
            .zip(&counts)
            .map(|((s, c), n)| PixelTotal {
                sum: bytemuck::cast(*s),
                compensation: bytemuck::cast(*c),
                tests: [n[0], n[1]],
                hits: [n[2], n[3]],
            })
            .collect();
        Ok((totals, 3 * size))
    }
}
