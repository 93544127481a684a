// resolve: adds one chunk's per-pixel colour sums into the frame's running totals, which
// stay on the device across chunks; the host reads them only for checkpoints, and reads the
// image for snapshots (`finish_image`) and at the end (written by the last chunk's resolve).
// Colours accumulate as compensated f32 pairs (common.wgsl `add_compensated`); exact tests
// and hits accumulate into frame-wide 64-bit counters. A fused raster resolves its chunk
// itself (raster.wgsl `RESOLVE_CHUNK`, the same arithmetic), and only `add_counts` runs here.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(1) @binding(0) var<uniform> work: Pass;
@group(0) @binding(8) var<storage, read> pixel_sums: array<vec4<f32>>;
// Per tile: the chunk's exact tests and hits.
@group(0) @binding(9) var<storage, read> tile_tests: array<u32>;
// Two bindings rather than one array of pairs, so each stays under the binding limit at the
// image sizes the pixel sums allow.
@group(0) @binding(12) var<storage, read_write> total_sums: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read_write> total_compensations: array<vec4<f32>>;
// Tests (low, high), hits (low, high) of the whole frame.
@group(0) @binding(14) var<storage, read_write> frame_counts: array<atomic<u32>, 4>;
// The image: the mean of each pixel's samples so far, RGB.
@group(0) @binding(15) var<storage, read_write> image: array<f32>;

// Adds `x` to the 64-bit counter at words (low, low + 1): a carry out of the low word's
// atomic add shows as a sum below the old value.
fn add_u64(low: u32, x: u32) {
    if x == 0u {
        return;
    }
    let old = atomicAdd(&frame_counts[low], x);
    if old + x < old {
        atomicAdd(&frame_counts[low + 1u], 1u);
    }
}

// Pixels one invocation resolves, down a column: a tile's height, so that the invocation of
// a tile's first column adds the tile's counts to the frame's, with no workgroup barrier
// (which llvmpipe pays for by switching between the workgroup's SIMD rows).
const RESOLVE_ROWS: u32 = TILE_SIZE;

// Adds tile (x / TILE_SIZE, y)'s counts to the frame's from the invocation of its first
// column.
fn add_tile_counts(x: u32, y: u32) {
    if x < frame.width && x % TILE_SIZE == 0u {
        let tile = y * frame.tiles_x + x / TILE_SIZE;
        add_u64(0u, tile_tests[tile * 2u]);
        add_u64(2u, tile_tests[tile * 2u + 1u]);
    }
}

// `work.fresh` = 1: the totals are still zero (the frame's first chunk), so they are written,
// not read. `work.sample_count` > 0: the frame's last chunk, which also writes the image of
// that many samples per pixel (what `finish_image` would), saving a pass over the totals.
// Both: the frame's only chunk, whose image is all the totals would ever give, so they are
// not written (the host binds placeholders: 25 MB at 1024×768 not cleared, paged in and
// written).
@compute @workgroup_size(64)
fn resolve(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x < frame.width {
        let n = f32(max(work.sample_count, 1u));
        let keep_totals = work.fresh == 0u || work.sample_count == 0u;
        for (var row = 0u; row < RESOLVE_ROWS; row++) {
            let y = gid.y * RESOLVE_ROWS + row;
            if y >= frame.height {
                break;
            }
            let pixel = y * frame.width + gid.x;
            var total = Compensated(vec4<f32>(0.0), vec4<f32>(0.0));
            if work.fresh == 0u {
                total = Compensated(total_sums[pixel], total_compensations[pixel]);
            }
            total = add_compensated(total, pixel_sums[pixel]);
            if keep_totals {
                total_compensations[pixel] = total.compensation;
                total_sums[pixel] = total.sum;
            }
            if work.sample_count > 0u {
                write_mean(pixel, (total.sum + total.compensation) / n);
            }
        }
    }
    add_tile_counts(gid.x, gid.y);
}

fn write_mean(pixel: u32, mean: vec4<f32>) {
    image[pixel * 3u] = mean.x;
    image[pixel * 3u + 1u] = mean.y;
    image[pixel * 3u + 2u] = mean.z;
}

// The image after `work.sample_count` samples per pixel: (sum + compensation) / count, in
// f32 (within one unit of roundoff of the exactly rounded mean).
@compute @workgroup_size(8, 8)
fn finish_image(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= frame.width || gid.y >= frame.height {
        return;
    }
    let pixel = gid.y * frame.width + gid.x;
    let n = f32(max(work.sample_count, 1u));
    write_mean(pixel, (total_sums[pixel] + total_compensations[pixel]) / n);
}

// A chunk its raster resolved itself (raster.wgsl `RESOLVE_CHUNK`): only its counts are
// added, a column of tiles per invocation, summed in 64 bits (tiles'
// counts together may pass u32) so that the frame's counters take few atomics.
@compute @workgroup_size(64)
fn add_counts(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= frame.tiles_x {
        return;
    }
    var tests = vec2<u32>(0u);
    var hits = vec2<u32>(0u);
    for (var y = 0u; y < frame.tiles_y; y++) {
        let tile = y * frame.tiles_x + gid.x;
        tests = add_wide(tests, tile_tests[tile * 2u]);
        hits = add_wide(hits, tile_tests[tile * 2u + 1u]);
    }
    add_u64(0u, tests.x);
    add_u64(2u, hits.x);
    if tests.y > 0u {
        atomicAdd(&frame_counts[1], tests.y);
    }
    if hits.y > 0u {
        atomicAdd(&frame_counts[3], hits.y);
    }
}

// (low, high) + x, with the carry.
fn add_wide(sum: vec2<u32>, x: u32) -> vec2<u32> {
    let low = sum.x + x;
    return vec2<u32>(low, sum.y + select(0u, 1u, low < x));
}
