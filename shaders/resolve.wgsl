// resolve: adds one chunk's per-pixel colour sums and test counts into the frame's running
// totals, which stay on the device across chunks; the host reads them back only at
// checkpoints, for previews and at the end. Colours accumulate as compensated f32 pairs
// (Neumaier's variant of Kahan summation: sum + compensation carries about twice f32's
// precision, so 16384 spp in many chunks keep ~1e-7 relative accuracy); counts as 64-bit
// (low, high) pairs. The host divides (sum + compensation) by the samples done, in f64.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(8) var<storage, read> pixel_sums: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read> pixel_counts: array<u32>;
// Three bindings rather than one array of structs, so each stays under the binding limit
// at the image sizes the pixel sums allow.
@group(0) @binding(12) var<storage, read_write> total_sums: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read_write> total_compensations: array<vec4<f32>>;
// Exact tests, then hits, each as (low, high) words.
@group(0) @binding(14) var<storage, read_write> total_counts: array<vec4<u32>>;

fn add_u64(a: vec2<u32>, b: u32) -> vec2<u32> {
    let low = a.x + b;
    return vec2<u32>(low, a.y + select(0u, 1u, low < b));
}

@compute @workgroup_size(8, 8)
fn resolve(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= frame.width || gid.y >= frame.height {
        return;
    }
    let pixel = gid.y * frame.width + gid.x;
    let old = total_sums[pixel];
    let x = pixel_sums[pixel];
    let sum = old + x;
    // Whichever addend is larger lost no bits; the rounding error of the other is exact.
    let big = abs(old) >= abs(x);
    total_compensations[pixel] += select((x - sum) + old, (old - sum) + x, big);
    total_sums[pixel] = sum;
    let counts = total_counts[pixel];
    total_counts[pixel] = vec4<u32>(add_u64(counts.xy, pixel_counts[pixel * 2u]),
                                    add_u64(counts.zw, pixel_counts[pixel * 2u + 1u]));
}
