//! Setup and binning of one triangle batch (setup.wgsl, bin.wgsl): conservative bounds per
//! triangle, then exact per-tile triangle lists. Setup, count and scan go in one submission;
//! the host reads back only two words (the total list length, to size the lists, and the
//! longest list, which sets the raster slices), then the scatter fills the lists.

use std::ops::Range;
use std::time::Instant;

use bytemuck::Zeroable;

use crate::error::{Error, Result};
use crate::scene::Triangle;

use super::device::{Device, Dispatch};
use super::layout::{self, PassParams, TriSetup, bindings};
use super::pipelines::Pipelines;
use super::plan::FramePlan;
use super::{Spent, seconds_ms};

/// One triangle batch on the device, set up and binned once per render.
pub struct Batch {
    pub range: Range<u32>,
    pub triangles: wgpu::Buffer,
    pub setups: wgpu::Buffer,
    pub tile_offsets: wgpu::Buffer,
    pub tile_lists: wgpu::Buffer,
    /// Entries in the longest tile list (sets the raster slices).
    pub longest_list: u32,
    pub entries: u64,
}

/// The pass parameters naming triangle batch `range`.
pub fn batch_params(range: &Range<u32>) -> PassParams {
    PassParams {
        id_base: range.start,
        id_count: range.end - range.start,
        ..PassParams::default()
    }
}

impl Batch {
    pub fn params(&self) -> PassParams {
        batch_params(&self.range)
    }
}

/// Uploads one triangle batch, sets it up and bins it into exact per-tile lists.
pub fn prepare_batch(
    device: &Device,
    pipelines: &Pipelines,
    frame_buffer: &wgpu::Buffer,
    plan: &FramePlan,
    triangles: &[Triangle],
    range: Range<u32>,
    spent: &mut Spent,
) -> Result<Batch> {
    let timings = &mut spent.timings;
    let start = Instant::now();
    let count = (range.end - range.start) as u64;
    let batch_triangles = &triangles[range.start as usize..range.end as usize];
    let triangles = device.storage(
        "triangle batch",
        "triangles",
        batch_triangles,
        Triangle::zeroed(),
    )?;
    let none = wgpu::BufferUsages::empty();
    let setups = device.zeroed(
        "triangle setups",
        count.max(1),
        "triangles",
        size_of::<TriSetup>() as u64,
        none,
    )?;
    let tiles = plan.tiles() as u64;
    let copy = wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    let tile_counts = device.zeroed("tile counts", tiles, "tiles", 4, copy)?;
    // Offsets, then the total and the longest list.
    let tile_offsets = device.zeroed("tile offsets", tiles + 2, "tiles", 4, copy)?;
    let params = PassParams {
        rows: plan.bin_rows,
        ..batch_params(&range)
    };
    let table = device.pass_table(&[params]);
    let p = pipelines;
    let work = [&p.setup, &p.bin_count, &p.bin_scatter].map(|pl| device.pass_group(pl, &table, 0));
    let triangle_groups = (count as u32).div_ceil(layout::TRIANGLE_WORKGROUP).max(1);
    let row_groups = plan.bin_row_groups();
    let setup_bg = device.bind_group(
        &bindings::SETUP,
        &p.setup,
        &[frame_buffer, &triangles, &setups],
    );
    let count_bg = device.bind_group(
        &bindings::BIN_COUNT,
        &p.bin_count,
        &[frame_buffer, &setups, &tile_counts],
    );
    let scan_bg = device.bind_group(
        &bindings::BIN_SCAN,
        &p.bin_scan,
        &[frame_buffer, &tile_counts, &tile_offsets],
    );
    timings.upload_ms += seconds_ms(start);

    let start = Instant::now();
    let mut encoder = device.encoder("strata.setup_bin");
    Device::record(
        &mut encoder,
        "strata.setup_bin",
        &[
            Dispatch {
                pipeline: &p.setup,
                resources: &setup_bg,
                work: Some(&work[0]),
                workgroups: (triangle_groups, 1, 1),
            },
            Dispatch {
                pipeline: &p.bin_count,
                resources: &count_bg,
                work: Some(&work[1]),
                workgroups: (triangle_groups, row_groups, 1),
            },
            Dispatch {
                pipeline: &p.bin_scan,
                resources: &scan_bg,
                work: None,
                workgroups: (1, 1, 1),
            },
        ],
    );
    device.submit(encoder);
    // Only the total and the longest list come back.
    let lengths = device.read_back_range(&tile_offsets, tiles * 4, 8)?;
    spent.readback_bytes += lengths.len() as u64;
    let [entries, longest_list]: [u32; 2] = bytemuck::pod_read_unaligned(&lengths);
    let entries = entries as u64;
    timings.setup_ms += seconds_ms(start);

    let start = Instant::now();
    // The scan marks a total beyond u32 as u32::MAX: such a batch is refused, not wrapped.
    if entries == u32::MAX as u64 {
        return Err(Error::Limits(format!(
            "tile lists: {} triangles give {} entries or more, more than 32-bit offsets \
             address",
            count,
            u32::MAX
        )));
    }
    let tile_lists = device.zeroed("tile lists", entries.max(1), "entries", 4, none)?;
    let scatter_bg = device.bind_group(
        &bindings::BIN_SCATTER,
        &p.bin_scatter,
        &[frame_buffer, &setups, &tile_counts, &tile_lists],
    );
    let mut encoder = device.encoder("strata.bin_scatter");
    // The scatter pass uses the counts buffer as per-tile write cursors, starting at each
    // tile's offset.
    encoder.copy_buffer_to_buffer(&tile_offsets, 0, &tile_counts, 0, tiles * 4);
    Device::record(
        &mut encoder,
        "strata.bin_scatter",
        &[Dispatch {
            pipeline: &p.bin_scatter,
            resources: &scatter_bg,
            work: Some(&work[2]),
            workgroups: (triangle_groups, row_groups, 1),
        }],
    );
    device.submit(encoder);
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
