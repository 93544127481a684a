//! How a frame is cut into GPU work that every device finishes correctly.
//!
//! Three limits shape the plan, and each is checked here, before any buffer exists, with an
//! error naming the quantity, its value and the limit:
//! - **Storage bindings** (`max_storage_buffer_binding_size`, 128 MiB on lavapipe): triangles
//!   go in batches whose buffers fit; samples go in chunks whose per-sample hit state fits.
//! - **Loop iterations per invocation**: llvmpipe ends every loop of one shader invocation
//!   after 65 535 iterations in total (gallivm `LP_MAX_TGSI_LOOP_ITERATIONS`), silently. Every
//!   loop in the shaders is bounded by counts this plan sets — triangles per raster slice,
//!   samples per shade dispatch, tile rows per binning invocation — so an invocation's
//!   iterations stay under [`loop_budget`] whatever the scene.
//! - **Dispatch size** (`max_compute_workgroups_per_dimension`).
//!
//! What costs time on llvmpipe shapes the plan too: a loop there is a do-while under a lane
//! mask that exits when every lane is done, so a per-lane loop bound that shrinks for some
//! lanes, or a `continue`, saves nothing while one lane of the vector still works (measured:
//! per-sample rejects cut the exact tests 30× and made the frame 1.5× slower), and a loop
//! that tests its condition at the top runs its body once more, masked, after the last lane
//! has left (so the raster's hot loops test at the end of a pass). Only the
//! number of list entries an invocation visits counts, so tiles are small (8×8), each
//! invocation carries a batch of samples ([`RASTER_BATCH`]) through one list slice, and with
//! motion the samples may be sorted by time into [`SampleCells`] with a list each.

use std::ops::Range;

use crate::error::{Error, Result};

use super::layout::{
    TILE_SIZE, TRIANGLE_TEXELS, TRIANGLE_TEXTURE_WIDTH, TRIANGLE_WORKGROUP, TriSetup,
};

/// llvmpipe's limit on the loop iterations of one invocation (all loops together).
pub const LLVMPIPE_LOOP_LIMIT: u64 = 65_535;
/// Samples per raster invocation (`BATCH` in raster.wgsl).
pub const RASTER_BATCH: u32 = 16;
/// Pixel batches of chunks with at most this many samples per pixel pack 4 / spp pixels
/// into a group of four samples (raster.wgsl `PACK`, [`packing`]).
pub const MAX_PACKED_SPP: u32 = 2;
/// Frames whose tile lists are short pack up to this many samples per pixel into a whole
/// batch ([`packing`]).
pub const MAX_WIDE_PACKED_SPP: u32 = 8;
/// Tile lists hold at most this many entries per tile on average in a frame whose raster
/// packs wide: there the work per invocation (the list walk, the entries' loads, the
/// counts) outweighs the tests, and an invocation's batch is shared by up to 8 pixels. With
/// longer lists a subgroup covering more pixels culls less (131 k-triangle grid at 1024×768,
/// 1–8 spp: 18–20 % slower packed wide), so those pack only a group of four.
pub const WIDE_PACKING_ENTRIES: u64 = 4;

/// Pixels per raster invocation (raster.wgsl `PACK`) and groups of four samples per batch
/// (`GROUPS`) for pixel batches of `chunk_spp` samples per pixel. A packed invocation gives
/// each of its pixels the chunk's samples rounded up to a power of two as slots (the
/// shader's `PACKED_STRIDE`, which is 4 · groups / pack), for as many pixels as fill one
/// group of four or, packing `wide` (short tile lists), its whole batch, at most a tile
/// column's 8.
pub fn packing(chunk_spp: u32, wide: bool) -> (u32, u32) {
    let (most, slots) = match wide {
        true => (MAX_WIDE_PACKED_SPP, RASTER_BATCH),
        false => (MAX_PACKED_SPP, 4),
    };
    if chunk_spp > most {
        return (1, chunk_spp.min(RASTER_BATCH).div_ceil(4));
    }
    let stride = chunk_spp.max(1).next_power_of_two();
    let pack = (slots / stride).min(TILE_SIZE);
    (pack, (pack * stride).div_ceil(4))
}

/// Samples per pixel per chunk that a tile's u32 test counters (raster.wgsl `count_tests`)
/// hold when its lists have `longest` entries, each tested by the chunk's samples of the
/// tile's pixels.
fn counted_spp(longest: u64) -> u64 {
    (u32::MAX as u64 - 1) / (longest.max(1) * (TILE_SIZE * TILE_SIZE) as u64)
}

/// Loop iterations of one batch of a fused raster invocation (`FramePlan::fuse`): the
/// batch's own, its walk of a list of `longest_list` entries and the batch loop's trip.
fn fused_batch_iterations(longest_list: u32) -> u64 {
    RASTER_BATCH_ITERATIONS + longest_list as u64 * RASTER_ENTRY_ITERATIONS + 1
}

/// Samples one chunk may hold (pixels × chunk spp): bounds a chunk's time and the progress
/// granularity; the per-sample state may lower it further.
pub const SAMPLES_PER_CHUNK: u64 = 1 << 24;
/// At most this many samples in a chunk whose raster loops over its sample batches itself
/// ([`FramePlan::fuse`]): ≈ 1 s on lavapipe, so that progress, checkpoints and a streaming
/// caller's budget still come in steps of that size.
pub const FUSED_SAMPLES_PER_CHUNK: u64 = 1 << 26;
/// At most this many samples per pixel per chunk, so each f32 chunk sum stays exact to
/// ~1e-5 before the resolve adds it to the compensated totals.
pub const MAX_CHUNK_SPP: u32 = 256;
/// Bytes a pixel of the largest per-pixel buffers (a chunk's colour sums, the running totals'
/// sums and compensations: four f32 each).
const PIXEL_BYTES: u64 = 16;
/// Bytes of hit state per chunk sample in each of its two buffers: (depth, triangle id) and
/// two barycentrics.
pub const HIT_STATE_BYTES: u64 = 8;
/// Largest triangle count a frame may have (32-bit ids with NO_HIT reserved; host memory).
pub const MAX_TRIANGLES: u64 = crate::scene::MAX_SCENE_TRIANGLES;
/// Threads of the one-workgroup tile scans (`SCAN_THREADS` in bin.wgsl, `ORDER_THREADS` in
/// raster.wgsl).
const SCAN_THREADS: u64 = 256;
/// Most sample cells per tile (`MAX_CELLS` in raster.wgsl: workgroup memory of the sort).
pub const MAX_CELLS: u32 = 32;
/// Time cells are used when the exact tests they leave, weighted by this, plus
/// [`CELLS_OVERHEAD_TESTS`], are fewer than the tests of whole-shutter lists that the pixel
/// raster's culling keeps (per sample, estimated by the binning): a test in a cell
/// workgroup costs about 1.7 of one in a culled pixel batch (131 k triangles in motion,
/// sort and shading included: 2.6 ns a test in cells with stratified samples, 3.7 with
/// random ones, whose cells overflow a workgroup's 128 samples into a second, part-empty
/// one; 1.5 in pixel batches) …
pub const CELLS_TEST_COST: f64 = 1.7;
/// … and the sort, the separate shade pass and the second binning cost about as many tests
/// per sample (≈ 15–20 ns a sample on lavapipe). Measured at 1024×768, 16 spp: 131 k
/// triangles in motion go from 196 to 67 tests per sample and render 1.9× faster; the
/// 2 k-triangle car in motion would go from 13 to 5.7 and rendered 20 % slower, so it keeps
/// pixel batches, as do the billboards (their lists hold one or two triangles).
pub const CELLS_OVERHEAD_TESTS: f64 = 8.0;

// A tile-list entry holds a triangle's id within its batch in 24 bits (common.wgsl
// `entry_id`): every id of a frame fits.
const _: () = assert!(MAX_TRIANGLES <= 1 << 24);

/// Loop iterations one tile-list entry costs the raster at most (see `FramePlan::new`).
const RASTER_ENTRY_ITERATIONS: u64 = 3;

/// Loop iterations a raster invocation spends outside its list walk, for its batch of
/// samples (see `FramePlan::new`).
const RASTER_BATCH_ITERATIONS: u64 = RASTER_BATCH as u64 * 2 + 16;

/// How the shutter is cut into equal time intervals ("cells") for binning (bin.wgsl): a
/// tile has one list per cell, and the raster tests each sample against its cell's list
/// only (raster.wgsl `raster_cells`). One cell: pixel batches over whole-shutter lists.
///
/// Only time is cut. Lens squares (the lens domain cut likewise, Laine et al.'s dual-space
/// bounds) were built and measured: slower wherever tried on lavapipe — 131 k triangles in
/// defocus 1017 → 1188 ms, the 64-cell checker in defocus 290 → 692 ms, a circle of
/// confusion larger than the screen 346 → 626 ms, the car in defocus 501 → 774 ms, and with
/// motion slower than time cells alone — because a lens offset moves a triangle's image by
/// less than a tile in most scenes, and where it moves it more (huge blur) the triangles
/// are large and every cell's list holds them anyway.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SampleCells {
    pub time: u32,
}

impl SampleCells {
    pub const ONE: Self = Self { time: 1 };

    /// The cells for a frame at `chunk_spp`: without motion one; with motion as many as
    /// keep a full SIMD row of raster batches (8 × 16 samples) per cell of a full tile on
    /// average, a power of two, at most [`MAX_CELLS`].
    pub fn for_frame(motion: bool, chunk_spp: u32) -> Self {
        let tile = (TILE_SIZE * TILE_SIZE) as u64;
        let row = 8 * RASTER_BATCH as u64;
        let most = (tile * chunk_spp as u64 / row).clamp(1, MAX_CELLS as u64) as u32;
        let time = if motion { 1 << most.ilog2() } else { 1 };
        Self { time }
    }

    pub fn count(&self) -> u32 {
        self.time
    }

    /// Invocations of a `raster_cells` workgroup at `chunk_spp`: the raster batches one
    /// cell of a full tile holds on average, a power of two in 8 (llvmpipe's SIMD width
    /// on 256-bit vectors) … 64.
    pub fn lanes(&self, chunk_spp: u32) -> u32 {
        let per_cell = (TILE_SIZE * TILE_SIZE * chunk_spp / self.count() / RASTER_BATCH).max(1);
        (1 << per_cell.ilog2()).clamp(8, 64)
    }
}

/// Loop iterations the shaders may run per invocation on a device: half of llvmpipe's limit
/// on CPU implementations of Vulkan (room for loops a compiler adds), and a bound on a single
/// dispatch's length elsewhere (GPUs have no such limit, but drivers time out long dispatches).
pub fn loop_budget(device_type: wgpu::DeviceType) -> u64 {
    match device_type {
        wgpu::DeviceType::Cpu => LLVMPIPE_LOOP_LIMIT / 2,
        _ => 1 << 18,
    }
}

/// The device numbers a plan depends on.
#[derive(Debug, Clone, Copy)]
pub struct DeviceLimits {
    pub max_binding: u64,
    pub max_workgroups: u32,
    pub loop_budget: u64,
    /// Caps the tile-list entries per raster slice below what the budget allows (tests use
    /// it to exercise many slices on small scenes); `u32::MAX` normally.
    pub slice_cap: u32,
    /// Caps the triangles per batch below what the device holds (tests: several batches on
    /// small scenes); `u32::MAX` normally.
    pub batch_cap: u32,
    /// Caps the samples per pixel of a chunk (tests: many chunks on small images).
    pub chunk_spp_cap: u32,
    /// Caps the entries of one batch's tile lists below what a list texture holds (tests:
    /// batches split by their lists on small scenes); `u64::MAX` normally.
    pub list_cap: u64,
    /// Texels along each side of a 2-D texture (a batch's corner texture).
    pub max_texture_side: u32,
}

impl DeviceLimits {
    pub fn of(limits: &wgpu::Limits, device_type: wgpu::DeviceType) -> Self {
        Self {
            max_binding: limits
                .max_storage_buffer_binding_size
                .min(limits.max_buffer_size),
            max_workgroups: limits.max_compute_workgroups_per_dimension,
            loop_budget: loop_budget(device_type),
            slice_cap: u32::MAX,
            batch_cap: u32::MAX,
            chunk_spp_cap: u32::MAX,
            list_cap: u64::MAX,
            max_texture_side: limits.max_texture_dimension_2d,
        }
    }

    /// Fails unless a buffer of `bytes` for `what` fits one storage binding.
    pub fn check_binding(&self, what: &str, count: u64, unit: &str, bytes: u64) -> Result<()> {
        if bytes > self.max_binding {
            return Err(Error::Limits(format!(
                "{what}: {count} {unit} need {} MiB, more than this device's storage binding \
                 limit of {} MiB",
                bytes.div_ceil(1 << 20),
                self.max_binding >> 20
            )));
        }
        Ok(())
    }
}

/// Words of the sorted sample order with `cells` (raster.wgsl `tile_order_base`): per tile
/// its cell offsets and its samples.
fn order_words(tiles: u64, chunk_spp: u32, cells: SampleCells) -> u64 {
    if cells == SampleCells::ONE {
        return 1;
    }
    let tile = (TILE_SIZE * TILE_SIZE) as u64 * chunk_spp as u64;
    tiles * (cells.count() as u64 + 1 + tile)
}

/// The frame's division into triangle batches, sample chunks and bounded dispatches.
#[derive(Debug, Clone)]
pub struct FramePlan {
    pub tiles_x: u32,
    pub tiles_y: u32,
    pub pixels: u64,
    pub spp: u32,
    pub chunk_spp: u32,
    pub chunks: u32,
    /// The raster shades its samples itself and loops over a chunk's sample batches
    /// (`fuse`); otherwise each batch is a workgroup of its own (dispatch z).
    pub fused: bool,
    /// Global triangle id ranges, each small enough for one storage binding.
    pub batches: Vec<Range<u32>>,
    /// The time cells binning would use (`SampleCells::ONE` without motion); whether it
    /// does is decided after binning without them.
    pub cells: SampleCells,
    /// Whether binning marks each entry with the 4×2-pixel blocks of its tile that its
    /// bounds reach, and the pixel raster's subgroups cover those blocks (raster.wgsl
    /// `cell_pixel`), rather than pixel rows: without motion, where bounds are about as
    /// tall as wide, blocks cull more (rows suit bounds that motion stretches), and only
    /// for chunks of more than [`MAX_PACKED_SPP`] samples, whose raster packs no pixels.
    pub cull_blocks: bool,
    /// Tile-list entries one raster invocation tests.
    pub raster_slice: u32,
    /// Samples per pixel one shade dispatch handles.
    pub shade_samples: u32,
    pub loop_budget: u64,
    /// Workgroups one dispatch dimension may have.
    pub max_workgroups: u32,
    /// `DeviceLimits::chunk_spp_cap`.
    chunk_spp_cap: u32,
}

/// Most tiles `order_tiles` (raster.wgsl) orders: `SCAN_THREADS` invocations of at most 256
/// tiles each.
const MAX_ORDERED_TILES: u64 = SCAN_THREADS * 256;

impl FramePlan {
    pub fn new(
        [width, height]: [u32; 2],
        triangles: u64,
        spp: u32,
        motion: bool,
        record_ids: bool,
        device: &DeviceLimits,
    ) -> Result<Self> {
        if triangles > MAX_TRIANGLES {
            return Err(Error::Limits(format!(
                "{triangles} triangles: strata renders at most {MAX_TRIANGLES} per frame"
            )));
        }
        let pixels = width as u64 * height as u64;
        let tiles_x = width.div_ceil(TILE_SIZE);
        let tiles_y = height.div_ceil(TILE_SIZE);
        let tiles = tiles_x as u64 * tiles_y as u64;
        let budget = device.loop_budget;

        // Per-pixel buffers (the largest hold 16 bytes a pixel: chunk sums, running totals)
        // and recorded ids.
        let most_pixels = device.max_binding / PIXEL_BYTES;
        if pixels > most_pixels {
            return Err(Error::Limits(format!(
                "image of {width}×{height} ({pixels} pixels): this device renders at most \
                 {most_pixels} pixels a frame ({PIXEL_BYTES} bytes a pixel of running sums in \
                 one storage binding of {} MiB)",
                device.max_binding >> 20
            )));
        }
        device.check_binding(
            "per-sample hit state",
            pixels,
            "pixels at 1 sample each",
            pixels * HIT_STATE_BYTES,
        )?;
        if record_ids {
            let ids = pixels * spp as u64;
            device.check_binding("recorded sample ids", ids, "samples", ids * 4)?;
        }
        let state_spp = device.max_binding / (pixels * HIT_STATE_BYTES);
        let mut chunk_spp = (SAMPLES_PER_CHUNK / pixels)
            .min(state_spp)
            .clamp(1, MAX_CHUNK_SPP as u64)
            .min(spp as u64)
            .min(device.chunk_spp_cap.max(1) as u64) as u32;
        // Whole raster batches, so no invocation runs a partial one it could have filled.
        if chunk_spp > RASTER_BATCH && chunk_spp < spp {
            chunk_spp -= chunk_spp % RASTER_BATCH;
        }

        // Dispatch sizes.
        let most_groups = device.max_workgroups as u64;
        if tiles_x as u64 > most_groups || tiles_y as u64 > most_groups {
            return Err(Error::Limits(format!(
                "image of {width}×{height} needs {tiles_x}×{tiles_y} tiles, more than this \
                 device's {most_groups} workgroups per dispatch dimension"
            )));
        }
        // The scan loops twice over its share of the tiles' lists.
        let scan_iterations =
            |c: SampleCells| tiles.div_ceil(SCAN_THREADS) * c.count() as u64 * 2 + 64;
        if scan_iterations(SampleCells::ONE) > budget {
            return Err(Error::Limits(format!(
                "image of {width}×{height} has {tiles} tiles, more than the tile scan handles \
                 within this device's loop budget of {budget} iterations"
            )));
        }
        // Sample cells where the sort's order fits a binding and its scan the loop budget
        // (otherwise pixel batches, which work at any size).
        let mut cells = SampleCells::for_frame(motion, chunk_spp);
        let order_bytes = order_words(tiles, chunk_spp, cells) * 4;
        if order_bytes > device.max_binding || scan_iterations(cells) > budget {
            cells = SampleCells::ONE;
        }

        // Triangle batches: the setups of a batch fit one binding, its triangle texture the
        // device's texture size (and so its slab texture, of fewer texels a triangle), and a
        // batch fits one dispatch.
        let per_triangle = size_of::<TriSetup>() as u64;
        let texture_texels = device.max_texture_side as u64 * TRIANGLE_TEXTURE_WIDTH as u64;
        let batch = (device.max_binding / per_triangle)
            .min(texture_texels / TRIANGLE_TEXELS as u64)
            .min(most_groups * TRIANGLE_WORKGROUP as u64)
            .min(device.batch_cap as u64)
            .max(1);
        // An empty scene still has one (empty) batch, which draws the background.
        let batches = (0..triangles.div_ceil(batch).max(1))
            .map(|b| (b * batch) as u32..((b + 1) * batch).min(triangles) as u32)
            .collect();

        // Raster: per batch of samples the fused shading's loop (raster.wgsl `shade_best`,
        // one pass a sample) with headroom (RASTER_BATCH_ITERATIONS), then per list entry one
        // iteration of the entry loop and, per block of entries its lanes load together
        // (raster.wgsl `test_list`), one of the block loop (both loops test at the end of a
        // pass, and an entry loop with nothing to test still runs once): at most two per
        // entry where a lane is its own block (the batch's four groups of four are written
        // out, not looped), budgeted as three.
        let raster_slice = budget.saturating_sub(RASTER_BATCH_ITERATIONS) / RASTER_ENTRY_ITERATIONS;
        // Shade: a state read and a material per sample.
        let shade_samples = budget.saturating_sub(16) / 2;
        if raster_slice == 0 || shade_samples == 0 {
            return Err(Error::Limits(format!(
                "this device's loop budget of {budget} iterations cannot hold one batch of \
                 {RASTER_BATCH} samples"
            )));
        }
        Ok(Self {
            tiles_x,
            tiles_y,
            pixels,
            spp,
            chunk_spp,
            chunks: spp.div_ceil(chunk_spp),
            fused: false,
            batches,
            cells,
            cull_blocks: !motion && chunk_spp > MAX_PACKED_SPP,
            raster_slice: raster_slice.min(device.slice_cap.max(1) as u64) as u32,
            shade_samples: shade_samples.min(MAX_CHUNK_SPP as u64) as u32,
            loop_budget: budget,
            max_workgroups: device.max_workgroups,
            chunk_spp_cap: device.chunk_spp_cap.max(1),
        })
    }

    pub fn tiles(&self) -> u32 {
        self.tiles_x * self.tiles_y
    }

    /// Culls by 4×2-pixel blocks (`on`) or pixel rows whatever the frame's motion; blocks
    /// still only where the raster packs no pixels (see `cull_blocks`).
    pub fn force_cull_blocks(&mut self, on: bool) {
        self.cull_blocks = on && self.chunk_spp > MAX_PACKED_SPP;
    }

    /// Workgroup row y of a dispatch over the tiles works on tile row y · stride mod tiles_y
    /// (raster.wgsl `tile_row`: llvmpipe gives each thread one contiguous run of a
    /// dispatch's workgroups, so consecutive rows should spread over the image): the stride
    /// nearest 0.618 of the rows that is coprime with them, so the rows are a permutation.
    pub fn row_stride(&self) -> u32 {
        row_stride(self.tiles_y)
    }

    /// Tile rows one binning invocation handles for each of `cells` (it loops over the
    /// cells, then over rows and tiles, and once more over up to [`MAX_CELLS`] cells to
    /// estimate their entries).
    pub fn bin_rows(&self, cells: SampleCells) -> u32 {
        let per_row = self.tiles_x as u64 + 1;
        let budget = self.loop_budget.saturating_sub(MAX_CELLS as u64);
        let rows = (budget / cells.count() as u64).saturating_sub(1) / per_row;
        rows.clamp(1, self.tiles_y as u64) as u32
    }

    /// Workgroups along y of a binning dispatch (row groups).
    pub fn bin_row_groups(&self, cells: SampleCells) -> u32 {
        self.tiles_y.div_ceil(self.bin_rows(cells))
    }

    /// Words of the per-tile sorted sample order (and its scratch) with `cells`.
    pub fn order_words(&self, cells: SampleCells) -> u64 {
        order_words(self.tiles() as u64, self.chunk_spp, cells)
    }

    /// Loop iterations of the busiest sort invocation (raster.wgsl `order_samples`).
    pub fn order_iterations(&self) -> u64 {
        let spp = self.chunk_spp as u64;
        let tile = (TILE_SIZE * TILE_SIZE) as u64;
        2 * MAX_CELLS as u64 + tile + spp * 2
    }

    /// Workgroups along z of a pixel-batch raster dispatch (sample batches of a chunk);
    /// with sample cells the sort sets them (an indirect dispatch).
    pub fn raster_sample_groups(&self) -> u32 {
        match self.fused {
            true => 1,
            false => self.chunk_spp.div_ceil(RASTER_BATCH),
        }
    }

    /// Raster slices a batch needs so that its longest tile list is covered.
    pub fn raster_slices(&self, longest_list: u32) -> u32 {
        longest_list.div_ceil(self.raster_slice)
    }

    /// Makes the raster shade its samples itself (raster.wgsl `FUSED_SHADE`) where it can:
    /// pixel batches and one triangle batch whose longest list fits one slice. Such a
    /// raster loops over its chunk's sample batches, so the chunk grows to as many batches
    /// as one invocation's loop budget, the per-tile test counters, [`MAX_CHUNK_SPP`] and
    /// [`FUSED_SAMPLES_PER_CHUNK`] allow: each chunk costs every pixel a round trip of its
    /// totals (16 words at per-lane addresses on llvmpipe, an eighth of a 16-spp chunk at
    /// 1024×768), which then comes once per up to 80 samples rather than per 16. Whether
    /// it did.
    pub fn fuse(&mut self, longest_list: u32, cells: SampleCells) -> bool {
        if cells != SampleCells::ONE
            || self.batches.len() > 1
            || self.raster_slices(longest_list) > 1
        {
            return false;
        }
        let by_budget = self.loop_budget / fused_batch_iterations(longest_list);
        if by_budget == 0 {
            return false;
        }
        let by_counters = counted_spp(longest_list as u64);
        let most = (by_budget * RASTER_BATCH as u64)
            .min(by_counters)
            .min(FUSED_SAMPLES_PER_CHUNK / self.pixels)
            .min(MAX_CHUNK_SPP as u64)
            .min(self.chunk_spp_cap as u64) as u32;
        // Whole batches unless the chunk is the whole frame or one batch at most; a chunk of
        // one batch (or less) always fuses, as it needs no batch loop.
        let whole = match most >= RASTER_BATCH {
            true => most - most % RASTER_BATCH,
            false => most,
        };
        let chunk_spp = whole.max(self.chunk_spp.min(RASTER_BATCH)).min(self.spp);
        // Larger chunks than one invocation can loop over keep a workgroup per batch.
        if chunk_spp < self.chunk_spp {
            return false;
        }
        self.chunk_spp = chunk_spp;
        self.chunks = self.spp.div_ceil(chunk_spp);
        self.fused = true;
        true
    }

    /// Shrinks the chunk, where needed, so that a tile's exact tests in one chunk — its
    /// `longest` entries over all batches, each tested by the chunk's samples of its pixels —
    /// fit the per-tile u32 counters (raster.wgsl `count_tests`): a dense mesh seen small at
    /// high spp (2 M triangles, 861 k in one tile of a 16×12 frame, at 256 spp) renders in
    /// more chunks. The chunk stays above the packed sizes, which the plan's pixel layout was
    /// not chosen for; only a tile too full even for that is refused.
    pub fn fit_test_counters(&mut self, longest: u64) -> Result<()> {
        let fits = counted_spp(longest);
        if fits >= self.chunk_spp as u64 {
            return Ok(());
        }
        if fits <= MAX_PACKED_SPP as u64 {
            return Err(Error::Limits(format!(
                "a tile holds {longest} triangles: even {} samples per pixel per chunk would \
                 overflow the per-tile test counters",
                MAX_PACKED_SPP + 1
            )));
        }
        let mut chunk_spp = fits as u32;
        if chunk_spp > RASTER_BATCH {
            chunk_spp -= chunk_spp % RASTER_BATCH;
        }
        self.chunk_spp = chunk_spp;
        self.chunks = self.spp.div_ceil(chunk_spp);
        Ok(())
    }

    /// Loop iterations of a fused raster invocation (`fuse`) with `longest_list` entries.
    pub fn fused_iterations(&self, longest_list: u32) -> u64 {
        self.chunk_spp.div_ceil(RASTER_BATCH) as u64 * fused_batch_iterations(longest_list)
    }

    /// Whether the raster runs only on the tiles some triangle reaches (raster.wgsl
    /// `COMPACT_TILES`): a raster that shades itself and records no ids, with every tile in
    /// one dispatch dimension and within what `order_tiles` orders.
    pub fn compact_tiles(&self, fused_shade: bool, record_ids: bool) -> bool {
        let tiles = self.tiles() as u64;
        fused_shade && !record_ids && tiles <= MAX_ORDERED_TILES.min(self.max_workgroups as u64)
    }

    /// Shade dispatches per batch and chunk.
    pub fn shade_dispatches(&self) -> u32 {
        self.chunk_spp.div_ceil(self.shade_samples)
    }

    /// Loop iterations of the busiest raster invocation (for tests and documentation).
    pub fn raster_iterations(&self) -> u64 {
        RASTER_BATCH_ITERATIONS + self.raster_slice as u64 * RASTER_ENTRY_ITERATIONS
    }

    /// Loop iterations of the busiest shade invocation.
    pub fn shade_iterations(&self) -> u64 {
        self.shade_samples as u64 * 2
    }
}

fn row_stride(rows: u32) -> u32 {
    let gcd = |mut a: u32, mut b: u32| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    let target = (rows as f64 * 0.618_033_988_75).round() as u32;
    (0..=target)
        .flat_map(|d| [target - d, target + d])
        .find(|&s| s >= 1 && gcd(s, rows) == 1)
        .unwrap_or(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_rows_are_a_permutation_that_spreads_each_thread_run() {
        for rows in (1..=300).chain([767, 1024, 2048, 65_535]) {
            let stride = row_stride(rows);
            let order: Vec<u32> = (0..rows)
                .map(|y| ((y as u64 * stride as u64) % rows as u64) as u32)
                .collect();
            let mut seen = vec![false; rows as usize];
            for &r in &order {
                assert!(
                    !seen[r as usize],
                    "{rows} rows, stride {stride}: row {r} twice"
                );
                seen[r as usize] = true;
            }
            assert!(
                (stride as u64) * (rows as u64) < 1 << 32,
                "y · stride stays in u32"
            );
            // A thread's run of half the workgroup rows reaches both halves of the image
            // almost equally (lavapipe on two cores).
            if rows >= 16 {
                let top = order[..rows as usize / 2]
                    .iter()
                    .filter(|&&r| r < rows / 2)
                    .count();
                let share = top as f64 / (rows / 2) as f64;
                assert!(
                    (0.3..=0.7).contains(&share),
                    "{rows} rows: {share} in the top half"
                );
            }
        }
    }

    fn lavapipe() -> DeviceLimits {
        DeviceLimits {
            max_binding: 128 << 20,
            max_workgroups: 65_535,
            loop_budget: LLVMPIPE_LOOP_LIMIT / 2,
            slice_cap: u32::MAX,
            batch_cap: u32::MAX,
            chunk_spp_cap: u32::MAX,
            list_cap: u64::MAX,
            max_texture_side: 16384,
        }
    }

    #[test]
    fn every_invocation_stays_under_the_loop_budget() {
        let device = lavapipe();
        for (w, h, spp) in [(1, 1, 1), (16, 12, 256), (1024, 768, 16), (2048, 2048, 1)] {
            let plan = FramePlan::new([w, h], 1000, spp, true, false, &device).expect("plan");
            assert!(plan.raster_iterations() <= device.loop_budget);
            assert!(plan.shade_iterations() + 16 <= device.loop_budget);
            assert!(plan.order_iterations() <= device.loop_budget);
            for cells in [SampleCells::ONE, plan.cells] {
                let rows = plan.bin_rows(cells) as u64 * (plan.tiles_x as u64 + 1) + 1;
                let estimate = MAX_CELLS as u64;
                assert!(rows * cells.count() as u64 + estimate <= device.loop_budget);
            }
            assert!(
                plan.raster_slice >= 1000,
                "slices stay useful: {}",
                plan.raster_slice
            );
        }
    }

    #[test]
    fn fused_chunks_grow_within_the_loop_budget_the_counters_and_their_size() {
        let device = lavapipe();
        for ([w, h], spp, longest) in [
            ([1024, 768], 256, 2),
            ([1024, 768], 16, 2),
            ([1024, 768], 40, 2),
            ([1024, 768], 256, 2000),
            ([1024, 768], 256, 10_000),
            ([128, 96], 16384, 2),
            ([64, 48], 16384, 10_000),
            ([2048, 2048], 64, 2),
        ] {
            let mut plan =
                FramePlan::new([w, h], 100_000, spp, false, false, &device).expect("plan");
            let before = plan.chunk_spp;
            let at = format!("{w}×{h}, {spp} spp, {longest} entries");
            let fused = plan.fuse(longest, SampleCells::ONE);
            assert_eq!(fused, plan.fused, "{at}");
            if !fused {
                // Only chunks of several batches that one invocation cannot loop over.
                assert!(before > RASTER_BATCH, "{at}");
                assert_eq!(
                    (plan.chunk_spp, plan.raster_sample_groups()),
                    (before, before / 16)
                );
                continue;
            }
            assert!(
                plan.chunk_spp >= before,
                "{at}: {} < {before}",
                plan.chunk_spp
            );
            assert!(
                plan.chunk_spp == spp || plan.chunk_spp.is_multiple_of(RASTER_BATCH),
                "{at}"
            );
            assert_eq!(plan.chunks, spp.div_ceil(plan.chunk_spp), "{at}");
            assert_eq!(plan.raster_sample_groups(), 1, "{at}");
            assert!(plan.fused_iterations(longest) <= device.loop_budget, "{at}");
            let tile_pixels = (TILE_SIZE * TILE_SIZE) as u64;
            assert!(longest as u64 * plan.chunk_spp as u64 * tile_pixels < u32::MAX as u64);
            assert!(plan.chunk_spp <= MAX_CHUNK_SPP, "{at}");
            if plan.chunk_spp > before {
                assert!(
                    plan.pixels * plan.chunk_spp as u64 <= FUSED_SAMPLES_PER_CHUNK,
                    "{at}"
                );
            }
        }
        // A billboard frame at 1024×768: chunks of 80 samples per pixel instead of 16.
        let mut plan = FramePlan::new([1024, 768], 2, 256, true, false, &device).expect("plan");
        assert_eq!(plan.chunk_spp, 16);
        assert!(plan.fuse(2, SampleCells::ONE));
        assert_eq!((plan.chunk_spp, plan.chunks), (80, 4));
        // Sample cells, several slices or several triangle batches keep their chunks.
        for (triangles, longest, cells) in [
            (2, 2, SampleCells::for_frame(true, 16)),
            (2, plan.raster_slice + 1, SampleCells::ONE),
            (9 << 20, 2, SampleCells::ONE),
        ] {
            let mut plan =
                FramePlan::new([1024, 768], triangles, 256, true, false, &device).expect("plan");
            assert!(
                !plan.fuse(longest, cells),
                "{triangles} triangles, {longest} entries"
            );
            assert_eq!((plan.chunk_spp, plan.fused), (16, false));
        }
    }

    #[test]
    fn blocks_cull_frames_without_motion_whose_raster_packs_no_pixels() {
        let device = lavapipe();
        let plan = |spp, motion| FramePlan::new([64, 48], 10, spp, motion, false, &device);
        for (spp, motion, blocks) in [
            (16, false, true),
            (3, false, true),
            (16, true, false),
            (2, false, false),
            (1, false, false),
        ] {
            let mut plan = plan(spp, motion).expect("plan");
            assert_eq!(plan.cull_blocks, blocks, "{spp} spp, motion {motion}");
            plan.force_cull_blocks(true);
            assert_eq!(plan.cull_blocks, spp >= 3, "forced, {spp} spp");
            plan.force_cull_blocks(false);
            assert!(!plan.cull_blocks);
        }
    }

    #[test]
    fn images_past_the_per_pixel_buffers_are_refused_with_the_largest_size() {
        let device = lavapipe();
        let plan = |w, h| FramePlan::new([w, h], 2, 16, false, false, &device);
        plan(3840, 2160).expect("4K UHD fits 128 MiB of 16-byte pixels");
        plan(4096, 2048).expect("exactly 8 388 608 pixels fit");
        let text = plan(4096, 2304).expect_err("9 437 184 pixels").to_string();
        assert!(
            text.contains("4096×2304") && text.contains("at most 8388608 pixels"),
            "{text}"
        );
    }

    #[test]
    fn chunks_shrink_until_a_full_tile_counts_its_tests_in_32_bits() {
        let device = lavapipe();
        let mut plan = FramePlan::new([16, 12], 2 << 20, 256, false, false, &device).expect("plan");
        assert_eq!((plan.chunk_spp, plan.chunks), (256, 1));
        // The peers' 2 M grid at 16×12: 861 360 entries in its fullest tile.
        plan.fit_test_counters(861_360)
            .expect("fits in smaller chunks");
        assert_eq!((plan.chunk_spp, plan.chunks), (64, 4));
        assert!(861_360 * 64 * plan.chunk_spp as u64 <= u32::MAX as u64);
        // A tile that fits keeps its chunk; one too full for 3 spp a chunk is refused.
        plan.fit_test_counters(1000).expect("fits");
        assert_eq!(plan.chunk_spp, 64);
        let text = plan
            .fit_test_counters(30 << 20)
            .expect_err("too full")
            .to_string();
        assert!(text.contains("per-tile test counters"), "{text}");
        let mut small = FramePlan::new([16, 12], 2 << 20, 40, false, false, &device).expect("plan");
        small.fit_test_counters(2_000_000).expect("fits");
        assert_eq!((small.chunk_spp, small.chunks), (32, 2));
    }

    #[test]
    fn packed_invocations_fill_a_group_or_their_batch_from_a_tile_column() {
        for (wide, most, slots) in [(false, MAX_PACKED_SPP, 4), (true, MAX_WIDE_PACKED_SPP, 16)] {
            for spp in 1..=2 * RASTER_BATCH {
                let (pack, groups) = packing(spp, wide);
                let at = format!("{spp} spp, wide {wide}");
                assert!((1..=4).contains(&groups), "{at}: {groups} groups");
                assert!(
                    pack.is_power_of_two() && TILE_SIZE.is_multiple_of(pack),
                    "{at}"
                );
                if spp > most {
                    assert_eq!(pack, 1, "{at}");
                    let unpacked = spp.min(RASTER_BATCH).next_multiple_of(4);
                    assert_eq!(groups * 4, unpacked, "{at}");
                    continue;
                }
                // raster.wgsl `PACKED_STRIDE`: each pixel's slots hold all its samples, with
                // fewer than half of them idle, and the pixels fill the group or the batch (a
                // tile column's eight at 1 spp).
                let stride = groups * 4 / pack;
                assert_eq!(stride * pack, groups * 4, "{at}");
                assert!(spp <= stride && stride < 2 * spp, "{at}: stride {stride}");
                assert!(
                    groups * 4 == slots || pack == TILE_SIZE,
                    "{at}: {groups} groups"
                );
            }
        }
    }

    #[test]
    fn large_meshes_split_into_batches_that_fit_a_binding() {
        let device = lavapipe();
        let plan = FramePlan::new([64, 48], 9 << 20, 4, false, false, &device).expect("plan");
        assert!(plan.batches.len() >= 4);
        assert_eq!(plan.batches.first().map(|b| b.start), Some(0));
        assert_eq!(plan.batches.last().map(|b| b.end), Some(9 << 20));
        for pair in plan.batches.windows(2) {
            assert_eq!(pair[0].end, pair[1].start);
        }
        let texture_texels = device.max_texture_side as u64 * TRIANGLE_TEXTURE_WIDTH as u64;
        for b in &plan.batches {
            let n = (b.end - b.start) as u64;
            assert!(n * size_of::<TriSetup>() as u64 <= device.max_binding);
            assert!(n * TRIANGLE_TEXELS as u64 <= texture_texels);
        }
        // A device with small textures gets batches whose triangle textures fit them.
        let small = DeviceLimits {
            max_texture_side: 60,
            ..device
        };
        let plan = FramePlan::new([64, 48], 1 << 20, 4, true, false, &small).expect("plan");
        for b in &plan.batches {
            let texels = (b.end - b.start) * TRIANGLE_TEXELS;
            assert!(
                texels.div_ceil(TRIANGLE_TEXTURE_WIDTH) <= small.max_texture_side,
                "{b:?}"
            );
        }
        assert!(plan.batches.len() >= 30);
    }

    #[test]
    fn chunks_fit_the_hit_state_binding() {
        let device = lavapipe();
        let plan = FramePlan::new([1024, 768], 2, 16384, true, false, &device).expect("plan");
        assert!(plan.pixels * plan.chunk_spp as u64 * HIT_STATE_BYTES <= device.max_binding);
        assert_eq!(plan.chunks, 16384u32.div_ceil(plan.chunk_spp));
        let order = plan.order_words(plan.cells) * 4;
        assert!(plan.cells.count() > 1 && order <= device.max_binding);
    }

    #[test]
    fn time_cells_keep_a_simd_row_per_cell_and_fit_the_sort() {
        for spp in [1, 2, 4, 16, 256] {
            let cells = SampleCells::for_frame(true, spp);
            let per_cell = TILE_SIZE * TILE_SIZE * spp / cells.count();
            assert!(cells.count() <= MAX_CELLS && cells.time.is_power_of_two());
            let lanes = cells.lanes(spp);
            assert!((8..=64).contains(&lanes) && lanes.is_power_of_two());
            if spp >= 4 {
                assert!(cells.count() > 1, "{spp} spp");
                assert!(per_cell >= 8 * RASTER_BATCH, "{cells:?} at {spp} spp");
                assert!(
                    lanes * RASTER_BATCH <= per_cell,
                    "{lanes} lanes at {spp} spp"
                );
            }
        }
        assert_eq!(SampleCells::for_frame(false, 16), SampleCells::ONE);
    }

    #[test]
    fn limits_are_named_in_errors() {
        let device = lavapipe();
        let too_many = FramePlan::new([16, 16], MAX_TRIANGLES + 1, 1, false, false, &device);
        assert!(format!("{}", too_many.expect_err("cap")).contains("triangles"));
        let ids = FramePlan::new([1024, 1024], 2, 64, false, true, &device);
        let text = format!("{}", ids.expect_err("ids too big"));
        assert!(
            text.contains("recorded sample ids") && text.contains("128 MiB"),
            "{text}"
        );
        let huge = FramePlan::new([16384, 16384], 2, 1, false, false, &device);
        let text = format!("{}", huge.expect_err("image too big"));
        assert!(text.contains("268435456 pixels"), "{text}");
    }
}
