// resolve: adds one chunk's per-pixel colour sums into the frame's running totals, which
// stay on the device across chunks; the host reads them only for checkpoints, and reads the
// finished image (`finish_image`) for snapshots and at the end. Colours accumulate as
// compensated f32 pairs (Neumaier's variant of Kahan summation: sum + compensation carries
// about twice f32's precision, so 16384 spp in many chunks keep ~1e-7 relative accuracy);
// exact tests and hits accumulate into frame-wide 64-bit counters.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(1) @binding(0) var<uniform> work: Pass;
@group(0) @binding(8) var<storage, read> pixel_sums: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read> pixel_counts: array<u32>;
// Two bindings rather than one array of pairs, so each stays under the binding limit at the
// image sizes the pixel sums allow.
@group(0) @binding(12) var<storage, read_write> total_sums: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read_write> total_compensations: array<vec4<f32>>;
// Tests (low, high), hits (low, high) of the whole frame.
@group(0) @binding(14) var<storage, read_write> frame_counts: array<atomic<u32>, 4>;
// The image: the mean of each pixel's samples so far, RGB.
@group(0) @binding(15) var<storage, read_write> image: array<f32>;

var<workgroup> group_tests: atomic<u32>;
var<workgroup> group_hits: atomic<u32>;

// Adds `x` to the 64-bit counter at words (low, low + 1): a carry out of the low word's
// atomic add shows as a sum below the old value.
fn add_u64(low: u32, x: u32) {
    let old = atomicAdd(&frame_counts[low], x);
    if old + x < old {
        atomicAdd(&frame_counts[low + 1u], 1u);
    }
}

@compute @workgroup_size(8, 8)
fn resolve(@builtin(global_invocation_id) gid: vec3<u32>,
           @builtin(local_invocation_index) lid: u32) {
    let inside = gid.x < frame.width && gid.y < frame.height;
    let pixel = gid.y * frame.width + gid.x;
    if inside {
        let old = total_sums[pixel];
        let x = pixel_sums[pixel];
        let sum = old + x;
        // Whichever addend is larger lost no bits; the rounding error of the other is exact.
        let big = abs(old) >= abs(x);
        total_compensations[pixel] += select((x - sum) + old, (old - sum) + x, big);
        total_sums[pixel] = sum;
        // A tile's counts fit u32 (the host checks a chunk's tests per pixel).
        atomicAdd(&group_tests, pixel_counts[pixel * 2u]);
        atomicAdd(&group_hits, pixel_counts[pixel * 2u + 1u]);
    }
    workgroupBarrier();
    if lid == 0u {
        add_u64(0u, atomicLoad(&group_tests));
        add_u64(2u, atomicLoad(&group_hits));
    }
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
    let mean = (total_sums[pixel] + total_compensations[pixel]) / n;
    image[pixel * 3u] = mean.x;
    image[pixel * 3u + 1u] = mean.y;
    image[pixel * 3u + 2u] = mean.z;
}
