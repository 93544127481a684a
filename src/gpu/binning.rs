//! Setup and binning of one triangle batch (setup.wgsl, bin.wgsl): conservative bounds per
//! triangle, then exact per-tile triangle lists (one per tile and sample cell). Setup, count
//! and scan are queued before one wait; the host reads back only five words (the total
//! list length, to size the lists, the most entries of one tile, which sets the raster
//! slices, the entries time cells would give and, in two words, the pixel rows the pixel
//! raster's culling would test), then the scatter fills the lists. A frame may bin again
//! with time cells. A batch whose lists would hold more entries than one list texture is
//! reported as such before its scatter, for the frame to split it.

use std::ops::Range;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::scene::Triangle;

use super::device::{Device, Dispatch};
use super::layout::{self, PassParams, TriSetup, bindings};
use super::pipelines::Pipelines;
use super::plan::{FramePlan, SampleCells};
use super::{Spent, seconds_ms};

/// One triangle batch on the device, set up and binned once per render.
pub struct Batch {
    pub range: Range<u32>,
    pub setups: wgpu::Buffer,
    /// Per-sample time-slab bounds (common.wgsl `slab_texel`): one placeholder texel unless
    /// the frame's raster reads them.
    pub sample_slabs: wgpu::TextureView,
    /// The batch's triangles, which every pass fetches from (common.wgsl `triangle_texel`:
    /// llvmpipe's texel fetches cost about a twelfth of its storage loads).
    pub triangle_texels: wgpu::TextureView,
    pub tile_offsets: wgpu::Buffer,
    /// The lists' entries (common.wgsl `list_texel`).
    pub list_texels: wgpu::TextureView,
    /// Most entries of one tile, all its cells' lists together (sets the raster slices).
    pub longest_list: u32,
    pub entries: u64,
    /// Entries the lists would have with the frame's `estimate_cells` time cells.
    pub cell_estimate: u64,
    /// Pixel rows of the entries that the pixel raster's culling keeps (bin.wgsl
    /// `count_kept_rows`): with pixel batches each is tested by a row's samples.
    pub kept_rows: u64,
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

/// What setting up and binning a batch, or binning it again, gave: the batch or its lists,
/// or the entries they would need beyond one list texture.
pub enum ListFit<T> {
    Ready(T),
    /// `entries` (at least; `u32::MAX` when the count wrapped) against the `capacity` of
    /// one list texture.
    Overfull {
        entries: u64,
        capacity: u64,
    },
}

/// Uploads triangle batch `range` of the frame's `triangles`, sets it up and bins it into
/// exact whole-shutter tile lists (the estimate of time-cell entries counted on the way);
/// with `sample_bounds` setup also writes the per-sample time-slab bounds.
pub fn prepare_batch(
    device: &Device,
    pipelines: &Pipelines,
    frame_buffer: &wgpu::Buffer,
    plan: &FramePlan,
    (triangles, range): (&[Triangle], Range<u32>),
    sample_bounds: bool,
    spent: &mut Spent,
) -> Result<ListFit<Box<Batch>>> {
    let start = Instant::now();
    let count = (range.end - range.start) as u64;
    let triangle_texels =
        device.triangle_texture(&triangles[range.start as usize..range.end as usize])?;
    let setups = device.zeroed(
        "triangle setups",
        count.max(1),
        "triangles",
        size_of::<TriSetup>() as u64,
        wgpu::BufferUsages::empty(),
    )?;
    let sample_slabs = device.slab_texture(if sample_bounds { count } else { 0 })?;
    let p = pipelines;
    let setup = if sample_bounds {
        &p.setup_slabs
    } else {
        &p.setup
    };
    let table = device.pass_table(&[batch_params(&range)]);
    let work = device.pass_group(setup, &table, 0);
    let mut encoder = device.encoder("strata.setup");
    let setup_bg = device.bind_resources(
        &bindings::SETUP,
        setup,
        vec![
            frame_buffer.as_entire_binding(),
            wgpu::BindingResource::TextureView(&triangle_texels),
            setups.as_entire_binding(),
            wgpu::BindingResource::TextureView(&sample_slabs),
        ],
    );
    spent.timings.upload_ms += seconds_ms(start);

    let start = Instant::now();
    Device::record(
        &mut encoder,
        "strata.setup",
        &[Dispatch {
            pipeline: setup,
            resources: &setup_bg,
            work: Some(&work),
            workgroups: (triangle_groups(count), 1, 1),
            indirect: None,
        }],
    );
    // Not waited for: the binning's readback waits for both.
    device.submit(encoder);
    spent.timings.setup_ms += seconds_ms(start);
    let lists = match bin(
        device,
        pipelines,
        frame_buffer,
        plan,
        (&range, &triangle_texels, &setups),
        SampleCells::ONE,
        spent,
    )? {
        ListFit::Ready(lists) => lists,
        ListFit::Overfull { entries, capacity } => {
            return Ok(ListFit::Overfull { entries, capacity });
        }
    };
    Ok(ListFit::Ready(Box::new(Batch {
        range,
        setups,
        sample_slabs,
        triangle_texels,
        tile_offsets: lists.offsets,
        list_texels: lists.entries,
        longest_list: lists.longest,
        entries: lists.total,
        cell_estimate: lists.estimate,
        kept_rows: lists.kept_rows,
    })))
}

impl Batch {
    /// The batch's lists binned for `cells` (the frame uniform must name them); lists that
    /// would not fit one list texture are refused (the frame then keeps pixel batches).
    pub fn bin(
        &self,
        device: &Device,
        pipelines: &Pipelines,
        frame_buffer: &wgpu::Buffer,
        plan: &FramePlan,
        cells: SampleCells,
        spent: &mut Spent,
    ) -> Result<TileLists> {
        let batch = (&self.range, &self.triangle_texels, &self.setups);
        match bin(device, pipelines, frame_buffer, plan, batch, cells, spent)? {
            ListFit::Ready(lists) => Ok(lists),
            ListFit::Overfull { entries, capacity } => Err(Error::Limits(format!(
                "tile lists: {} triangles give {entries} entries with {} time cells, more than \
                 one list texture holds ({capacity})",
                self.range.len(),
                cells.count()
            ))),
        }
    }

    pub fn set_lists(&mut self, lists: TileLists) {
        self.tile_offsets = lists.offsets;
        self.list_texels = lists.entries;
        self.longest_list = lists.longest;
        self.entries = lists.total;
        self.cell_estimate = lists.estimate;
        self.kept_rows = lists.kept_rows;
    }
}

/// A batch's tile lists: offsets (then the total, the longest tile and the estimate), entries.
pub struct TileLists {
    offsets: wgpu::Buffer,
    entries: wgpu::TextureView,
    longest: u32,
    total: u64,
    /// Entries the frame's `estimate_cells` time cells would give (0 when not asked).
    estimate: u64,
    /// Pixel rows of whole-shutter entries the pixel raster's culling keeps (0 with cells).
    kept_rows: u64,
}

fn triangle_groups(count: u64) -> u32 {
    (count as u32).div_ceil(layout::TRIANGLE_WORKGROUP).max(1)
}

/// Bins a set-up batch (range, triangle texture, setups) into exact lists, one per tile and
/// cell (the frame uniform must name `cells`), unless they would not fit one list texture.
fn bin(
    device: &Device,
    pipelines: &Pipelines,
    frame_buffer: &wgpu::Buffer,
    plan: &FramePlan,
    (range, triangles, setups): (&Range<u32>, &wgpu::TextureView, &wgpu::Buffer),
    cells: SampleCells,
    spent: &mut Spent,
) -> Result<ListFit<TileLists>> {
    let timings = &mut spent.timings;
    let start = Instant::now();
    let count = (range.end - range.start) as u64;
    let lists = plan.tiles() as u64 * cells.count() as u64;
    let copy = wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    // The counts, then the estimates (bin.wgsl).
    let tile_counts = device.zeroed("tile counts", lists + 3, "tile lists", 4, copy)?;
    // Offsets, then the total, the most entries of one tile and the estimates.
    let tile_offsets = device.zeroed("tile offsets", lists + 5, "tile lists", 4, copy)?;
    let params = PassParams {
        rows: plan.bin_rows(cells),
        ..batch_params(range)
    };
    let table = device.pass_table(&[params]);
    let p = pipelines;
    let work = [&p.bin_count, &p.bin_scatter].map(|pl| device.pass_group(pl, &table, 0));
    let triangle_groups = triangle_groups(count);
    let row_groups = plan.bin_row_groups(cells);
    let count_bg = device.bind_resources(
        &bindings::BIN_COUNT,
        &p.bin_count,
        vec![
            frame_buffer.as_entire_binding(),
            setups.as_entire_binding(),
            tile_counts.as_entire_binding(),
            wgpu::BindingResource::TextureView(triangles),
        ],
    );
    let scan_bg = device.bind_group(
        &bindings::BIN_SCAN,
        &p.bin_scan,
        &[frame_buffer, &tile_counts, &tile_offsets],
    );
    timings.upload_ms += seconds_ms(start);

    let start = Instant::now();
    let mut encoder = device.encoder("strata.bin_count");
    Device::record(
        &mut encoder,
        "strata.bin_count",
        &[
            Dispatch {
                pipeline: &p.bin_count,
                resources: &count_bg,
                work: Some(&work[0]),
                workgroups: (triangle_groups, row_groups, 1),
                indirect: None,
            },
            Dispatch {
                pipeline: &p.bin_scan,
                resources: &scan_bg,
                work: None,
                workgroups: (1, 1, 1),
                indirect: None,
            },
        ],
    );
    device.submit(encoder);
    // Only the total, the longest tile and the estimates come back.
    let lengths: Vec<u32> = device.read_back_range(&tile_offsets, lists * 4, 20)?;
    spent.readback_bytes += 20;
    let [entries, longest_list, estimate, rows_low, rows_high] = lengths[..] else {
        unreachable!("20 bytes are five words")
    };
    let entries = entries as u64;
    timings.setup_ms += seconds_ms(start);

    let start = Instant::now();
    // The scan marks a total beyond u32 as u32::MAX, more than a list texture holds: such a
    // batch is split, not wrapped.
    let capacity = device.list_capacity();
    if entries > capacity || entries == u32::MAX as u64 {
        timings.bin_ms += seconds_ms(start);
        return Ok(ListFit::Overfull { entries, capacity });
    }
    let list_texels = device.list_texture(entries)?;
    let scatter_bg = device.bind_resources(
        &bindings::BIN_SCATTER,
        &p.bin_scatter,
        vec![
            frame_buffer.as_entire_binding(),
            setups.as_entire_binding(),
            tile_counts.as_entire_binding(),
            wgpu::BindingResource::TextureView(&list_texels),
            wgpu::BindingResource::TextureView(triangles),
        ],
    );
    let mut encoder = device.encoder("strata.bin_scatter");
    // The scatter pass uses the counts buffer as per-list write cursors, starting at each
    // list's offset.
    encoder.copy_buffer_to_buffer(&tile_offsets, 0, &tile_counts, 0, lists * 4);
    Device::record(
        &mut encoder,
        "strata.bin_scatter",
        &[Dispatch {
            pipeline: &p.bin_scatter,
            resources: &scatter_bg,
            work: Some(&work[1]),
            workgroups: (triangle_groups, row_groups, 1),
            indirect: None,
        }],
    );
    device.submit(encoder);
    timings.bin_ms += seconds_ms(start);
    Ok(ListFit::Ready(TileLists {
        offsets: tile_offsets,
        entries: list_texels,
        longest: longest_list,
        total: entries,
        estimate: estimate as u64,
        kept_rows: (rows_high as u64) << 32 | rows_low as u64,
    }))
}
