// bin: tile binning like hardware, exact at every size. bin_count counts triangles per tile,
// bin_scan turns counts into list offsets (one workgroup, no inter-workgroup waits), and
// bin_scatter writes triangle ids (local to the batch), each with the tile's pixel rows its
// bounds reach, into the per-tile lists (common.wgsl `entry_id`, `entry_cells`). Reads
// setups; writes tile lists. A triangle covering many tiles is split over workgroup y by
// rows (`work.rows` each), so no invocation loops more than the device allows.
//
// With time cells (frame.time_cells = K > 1) every tile has K lists, one per equal interval
// of the shutter, laid out tile-major: list (tile, cell) holds the triangles whose bounds
// for that interval — its pinhole bounds grown by the circle of confusion — reach the tile.
// raster.wgsl `raster_cells` tests each sample only against its interval's list.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(1) @binding(0) var<uniform> work: Pass;
@group(0) @binding(1) var<storage, read> setups: array<TriSetup>;
// The batch's triangles (common.wgsl `triangle_texel`).
@group(0) @binding(5) var triangle_texels: texture_2d<u32>;
// Counts in bin_count; in bin_scatter the same binding holds each tile's write cursor.
@group(0) @binding(2) var<storage, read_write> tile_counts: array<atomic<u32>>;
// tiles_x · tiles_y · K + 5 words: the offsets, the total, the most entries of one tile's K
// lists, the estimate of entries with estimate_cells, and the pixel rows the raster's
// subgroup culling keeps (two words, low and high; the host reads back these five).
// tile_counts has three words more, for the estimates.
@group(0) @binding(3) var<storage, read_write> tile_offsets: array<u32>;
// The lists' entries (common.wgsl `list_texel`).
@group(0) @binding(4) var list_texels: texture_storage_2d<r32uint, write>;

const SCAN_THREADS: u32 = 256u;
var<workgroup> partial: array<u32, SCAN_THREADS>;
var<workgroup> longest: atomic<u32>;
// Set when a sum leaves u32: the total then reads 0xffffffff and the host refuses the batch.
var<workgroup> overflow: atomic<u32>;

// Raster bounds of a triangle (corners `c`, setup `s`) for the samples of time cell `cell` of
// `cells`: the pinhole bounds of its interval grown by the largest circle of confusion, as
// setup grows the whole shutter's.
fn cell_bounds(c: TriCorners, s: TriSetup, cell: u32, cells: u32) -> vec4<f32> {
    if cells == 1u || (s.flags & FLAG_CROSSES_NEAR) != 0u {
        return s.bounds;
    }
    let t0 = f32(cell) / f32(cells);
    let t1 = f32(cell + 1u) / f32(cells);
    let slab = slab_bounds(c, t0, t1);
    let radius = max(abs(s.coc.x), abs(s.coc.y));
    return vec4<f32>(slab.xy - radius, slab.zw + radius);
}

// The first and last tile (x0, y0, x1, y1) of a triangle in `cell` of `cells`; x0 > x1 when
// none.
fn cell_tiles(c: TriCorners, s: TriSetup, cell: u32, cells: u32) -> vec4<u32> {
    let b = cell_bounds(c, s, cell, cells);
    let w = f32(frame.width);
    let h = f32(frame.height);
    if !(b.x < w && b.y < h && b.z >= 0.0 && b.w >= 0.0) {
        return vec4<u32>(1u, 0u, 0u, 0u);
    }
    let last = vec2<u32>(frame.tiles_x - 1u, frame.tiles_y - 1u);
    let t0 = min(vec2<u32>(max(b.xy, vec2<f32>(0.0))) / TILE_SIZE, last);
    let t1 = min(vec2<u32>(min(b.zw, vec2<f32>(w, h))) / TILE_SIZE, last);
    // Within the whole-shutter tiles, which bound every cell.
    return vec4<u32>(max(t0, s.tiles.xy), min(t1, s.tiles.zw));
}

// The tile rows [begin, end) of tile range `tiles` that row group `group` handles.
fn row_range(tiles: vec4<u32>, group: u32) -> vec2<u32> {
    let first = group * work.rows;
    let begin = max(tiles.y, first);
    let end = min(tiles.w + 1u, first + work.rows);
    return vec2<u32>(begin, max(begin, end));
}

@compute @workgroup_size(64)
fn bin_count(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= work.id_count {
        return;
    }
    let s = setups[i];
    if (s.flags & FLAG_VISIBLE) == 0u {
        return;
    }
    let cells = frame.time_cells;
    // Corners, loaded once, only where time cells or their estimate need them (llvmpipe's
    // loads skip the lanes a branch leaves out).
    var c: TriCorners;
    if cells > 1u || frame.estimate_cells > 0u {
        c = tri_corners(i);
    }
    for (var cell = 0u; cell < cells; cell++) {
        let tiles = cell_tiles(c, s, cell, cells);
        let rows = row_range(tiles, gid.y);
        for (var ty = rows.x; ty < rows.y; ty++) {
            for (var tx = tiles.x; tx <= tiles.z; tx++) {
                atomicAdd(&tile_counts[(ty * frame.tiles_x + tx) * cells + cell], 1u);
            }
        }
    }
    // The entries this triangle's rows would have with estimate_cells time cells (counted
    // after the lists; wraps past u32, which the host's second binning then refuses).
    var estimate = 0u;
    for (var cell = 0u; cell < frame.estimate_cells; cell++) {
        let tiles = cell_tiles(c, s, cell, frame.estimate_cells);
        let rows = row_range(tiles, gid.y);
        if tiles.x <= tiles.z {
            estimate += (rows.y - rows.x) * (tiles.z - tiles.x + 1u);
        }
    }
    if estimate > 0u {
        atomicAdd(&tile_counts[frame.tiles_x * frame.tiles_y * cells], estimate);
    }
    if cells == 1u {
        count_kept_rows(s, cell_tiles(c, s, 0u, 1u), gid.y);
    }
}

// Adds to the estimate the pixel rows of this triangle's entries in row group `group` that
// the pixel raster's culling keeps (raster.wgsl `test_list`: the bounds reach row p when
// b.y ≤ p + 1 and b.w ≥ p), as a 64-bit count in two words.
fn count_kept_rows(s: TriSetup, tiles: vec4<u32>, group: u32) {
    let rows = row_range(tiles, group);
    if rows.x >= rows.y {
        return;
    }
    let h = f32(frame.height);
    let lo = u32(clamp(ceil(s.bounds.y - 1.0), 0.0, h));
    let hi = u32(clamp(floor(s.bounds.w) + 1.0, 0.0, h));
    let first = max(lo, rows.x * TILE_SIZE);
    let end = min(hi, rows.y * TILE_SIZE);
    if first >= end {
        return;
    }
    let kept = (end - first) * (tiles.z - tiles.x + 1u);
    let at = frame.tiles_x * frame.tiles_y + 1u;
    let before = atomicAdd(&tile_counts[at], kept);
    if before + kept < before {
        atomicAdd(&tile_counts[at + 1u], 1u);
    }
}

@compute @workgroup_size(256)
fn bin_scan(@builtin(local_invocation_index) lid: u32) {
    let cells = frame.time_cells;
    let tiles = frame.tiles_x * frame.tiles_y;
    let n = tiles * cells;
    // Each thread scans whole tiles (all K lists of each), so it sees every tile's total.
    let per = (tiles + SCAN_THREADS - 1u) / SCAN_THREADS * cells;
    let begin = min(lid * per, n);
    let end = min(begin + per, n);
    var sum = 0u;
    var most = 0u;
    var tile_sum = 0u;
    for (var k = begin; k < end; k++) {
        let count = atomicLoad(&tile_counts[k]);
        if sum + count < sum {
            atomicOr(&overflow, 1u);
        }
        sum += count;
        tile_sum += count;
        if (k + 1u) % cells == 0u {
            most = max(most, tile_sum);
            tile_sum = 0u;
        }
    }
    partial[lid] = sum;
    atomicMax(&longest, most);
    workgroupBarrier();
    // Hillis–Steele inclusive scan over the per-thread sums.
    for (var offset = 1u; offset < SCAN_THREADS; offset <<= 1u) {
        var add = 0u;
        if lid >= offset {
            add = partial[lid - offset];
        }
        workgroupBarrier();
        if partial[lid] + add < add {
            atomicOr(&overflow, 1u);
        }
        partial[lid] += add;
        workgroupBarrier();
    }
    var running = partial[lid] - sum;
    for (var k = begin; k < end; k++) {
        tile_offsets[k] = running;
        running += atomicLoad(&tile_counts[k]);
    }
    if lid == SCAN_THREADS - 1u {
        tile_offsets[n] = select(partial[lid], 0xffffffffu, atomicLoad(&overflow) != 0u);
        tile_offsets[n + 1u] = atomicLoad(&longest);
        tile_offsets[n + 2u] = atomicLoad(&tile_counts[n]);
        tile_offsets[n + 3u] = atomicLoad(&tile_counts[n + 1u]);
        tile_offsets[n + 4u] = atomicLoad(&tile_counts[n + 2u]);
    }
}

// The culling cells of tile (tx, ty) that raster bounds `b` reach (common.wgsl
// `entry_cells`), for the raster's subgroup culling (raster.wgsl `test_list`). A sample of
// pixel p has its raster position in [p, p + 1), so bounds can only reach a cell whose
// pixels span [x, x + w) × [y, y + h) when b.x ≤ x + w, b.z ≥ x, b.y ≤ y + h and b.w ≥ y; in
// f32, exact for pixels below 2^24.
fn reached_cells(b: vec4<f32>, tx: u32, ty: u32) -> u32 {
    let none = vec4<u32>(0u);
    let y = f32(ty * TILE_SIZE);
    if frame.cull_blocks == 0u {
        // Row r: pixels [8·ty + r, + 1) over the tile's width.
        let p = y + vec4<f32>(0.0, 1.0, 2.0, 3.0);
        let q = p + 4.0;
        let low = (vec4<f32>(b.y) <= p + 1.0) & (vec4<f32>(b.w) >= p);
        let high = (vec4<f32>(b.y) <= q + 1.0) & (vec4<f32>(b.w) >= q);
        return dot(select(none, vec4<u32>(1u, 2u, 4u, 8u), low), vec4<u32>(1u))
            | dot(select(none, vec4<u32>(16u, 32u, 64u, 128u), high), vec4<u32>(1u));
    }
    // Block 2·j + i: pixels x0 + 4i + [0, 4), y0 + 2j + [0, 2).
    let x = f32(tx * TILE_SIZE);
    let pairs = y + vec4<f32>(0.0, 2.0, 4.0, 6.0);
    let rows = (vec4<f32>(b.y) <= pairs + 2.0) & (vec4<f32>(b.w) >= pairs);
    let left = rows & vec4<bool>(b.x <= x + 4.0 && b.z >= x);
    let right = rows & vec4<bool>(b.x <= x + 8.0 && b.z >= x + 4.0);
    return dot(select(none, vec4<u32>(1u, 4u, 16u, 64u), left), vec4<u32>(1u))
        | dot(select(none, vec4<u32>(2u, 8u, 32u, 128u), right), vec4<u32>(1u));
}

@compute @workgroup_size(64)
fn bin_scatter(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= work.id_count {
        return;
    }
    let s = setups[i];
    if (s.flags & FLAG_VISIBLE) == 0u {
        return;
    }
    let cells = frame.time_cells;
    var c: TriCorners;
    if cells > 1u {
        c = tri_corners(i);
    }
    for (var cell = 0u; cell < cells; cell++) {
        let tiles = cell_tiles(c, s, cell, cells);
        let rows = row_range(tiles, gid.y);
        for (var ty = rows.x; ty < rows.y; ty++) {
            for (var tx = tiles.x; tx <= tiles.z; tx++) {
                let at = (ty * frame.tiles_x + tx) * cells + cell;
                let slot = atomicAdd(&tile_counts[at], 1u);
                let entry = i | (reached_cells(s.bounds, tx, ty) << 24u);
                textureStore(list_texels, list_texel(slot), vec4<u32>(entry, 0u, 0u, 0u));
            }
        }
    }
}
