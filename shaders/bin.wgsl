// bin: tile binning like hardware, exact at every size. bin_count counts triangles per tile,
// bin_scan turns counts into list offsets (one workgroup, no inter-workgroup waits), and
// bin_scatter writes triangle ids (local to the batch) into the per-tile lists. Reads
// setups; writes tile lists. A triangle covering many tiles is split over workgroup y by
// rows (`work.rows` each), so no invocation loops more than the device allows.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(1) @binding(0) var<uniform> work: Pass;
@group(0) @binding(1) var<storage, read> setups: array<TriSetup>;
// Counts in bin_count; in bin_scatter the same binding holds each tile's write cursor.
@group(0) @binding(2) var<storage, read_write> tile_counts: array<atomic<u32>>;
// tiles_x · tiles_y + 2 words: the offsets, the total, then the longest list (the host
// reads back only these last two).
@group(0) @binding(3) var<storage, read_write> tile_offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> tile_lists: array<u32>;

const SCAN_THREADS: u32 = 256u;
var<workgroup> partial: array<u32, SCAN_THREADS>;
var<workgroup> longest: atomic<u32>;
// Set when a sum leaves u32: the total then reads 0xffffffff and the host refuses the batch.
var<workgroup> overflow: atomic<u32>;

// The tile rows [begin, end) of this triangle that row group `group` handles.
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
    let rows = row_range(s.tiles, gid.y);
    for (var ty = rows.x; ty < rows.y; ty++) {
        for (var tx = s.tiles.x; tx <= s.tiles.z; tx++) {
            atomicAdd(&tile_counts[ty * frame.tiles_x + tx], 1u);
        }
    }
}

@compute @workgroup_size(256)
fn bin_scan(@builtin(local_invocation_index) lid: u32) {
    let n = frame.tiles_x * frame.tiles_y;
    let per = (n + SCAN_THREADS - 1u) / SCAN_THREADS;
    let begin = min(lid * per, n);
    let end = min(begin + per, n);
    var sum = 0u;
    var most = 0u;
    for (var k = begin; k < end; k++) {
        let count = atomicLoad(&tile_counts[k]);
        if sum + count < sum {
            atomicOr(&overflow, 1u);
        }
        sum += count;
        most = max(most, count);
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
    }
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
    let rows = row_range(s.tiles, gid.y);
    for (var ty = rows.x; ty < rows.y; ty++) {
        for (var tx = s.tiles.x; tx <= s.tiles.z; tx++) {
            let slot = atomicAdd(&tile_counts[ty * frame.tiles_x + tx], 1u);
            tile_lists[slot] = i;
        }
    }
}
