// raster: stochastic visibility in bounded dispatches. One workgroup per 16×16-pixel tile,
// one invocation per pixel and batch of BATCH samples (workgroup z): test the samples against
// one slice of the tile's triangle list (`work.list_begin`, `work.list_count`) and keep the
// nearest hit per sample in the hit state, which persists across slices and triangle batches. Then
// `shade_samples` (or, for a frame one dispatch settles, the raster itself) turns each
// sample's winner into a colour and sums the chunk per pixel.
// The CPU oracle (src/cpu/raster.rs) decides visibility its own way, in f64.
//
// llvmpipe (lavapipe) silently ends every loop of an invocation after 65 535 iterations in
// total, so no loop here depends on the scene: the host sizes list slices and shaded sample
// ranges so that each invocation stays under the device's loop budget (src/gpu/plan.rs).

// Specialisation: a scene without motion or defocus compiles to a plain multisample
// rasterizer (no per-vertex lerp, pinhole rays). Software rasterizers such as lavapipe run
// both sides of a branch under a lane mask, so whatever a frame cannot use is compiled out
// rather than branched around: the other sampler kind, and the per-sample id output.
override MOTION: bool = true;
override DEFOCUS: bool = true;
// 0: samples come from the table; 1: `random`; 2: `sobol-owen` (src/sampling HashedKind).
override HASH_SAMPLER: u32 = 1u;
override RECORD_IDS: bool = false;
// Per-sample reject by time slab and lens offset; off, only the tile binning bounds apply.
override SAMPLE_BOUNDS: bool = true;
// Some ray may be steeper than 45° off the view axis (wide field of view, or a lens offset
// large against the focal distance): the ray test then permutes axes so the dominant one
// becomes z, as Woop, Benthin & Wald publish, keeping |shear| ≤ 1. Compiled out otherwise.
override PERMUTE_AXES: bool = false;
// One batch of triangles, one list slice and one sample batch per pixel: the winners are
// final in the raster itself, which shades them and skips the hit state and the shade pass,
// so a simple frame costs what one multisampling pass costs.
override FUSED_SHADE: bool = false;

// Samples per raster invocation: each triangle's data is loaded once per batch, not once per
// sample (on a CPU-based Vulkan those per-lane gathers dominate). `RASTER_BATCH` in plan.rs.
const BATCH: u32 = 16u;

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<storage, read> triangles: array<Triangle>;
@group(0) @binding(2) var<storage, read> setups: array<TriSetup>;
@group(0) @binding(3) var<storage, read> tile_offsets: array<u32>;
@group(0) @binding(4) var<storage, read> tile_lists: array<u32>;
@group(0) @binding(5) var<storage, read> materials: array<Material>;
@group(0) @binding(6) var<storage, read> samples: array<Sample>;
// Nearest hit per chunk sample, pixel-major, in two buffers so that each binding holds
// twice the samples: (depth bits, global triangle id) and (barycentrics 1 and 2 bits).
@group(0) @binding(7) var<storage, read_write> hit_depth_ids: array<vec2<u32>>;
@group(0) @binding(12) var<storage, read_write> hit_barycentrics: array<vec2<u32>>;
// Per pixel: the chunk's colour sum.
@group(0) @binding(8) var<storage, read_write> pixel_sums: array<vec4<f32>>;
// Per pixel: exact tests and hits of the chunk.
@group(0) @binding(9) var<storage, read_write> pixel_counts: array<atomic<u32>>;
@group(0) @binding(10) var<storage, read_write> sample_ids: array<u32>;
@group(1) @binding(0) var<uniform> work: Pass;

struct SampleRay {
    origin: vec2<f32>,
    // Shear of the projected axes and scale of the dominant one: (Dx/Dz, Dy/Dz, 1/Dz) in
    // the permuted frame; (Dx, Dy, 1) without permutation, as the direction has z = 1.
    shear: vec3<f32>,
    // Camera axes that become the projected x, y and the dominant z.
    axes: vec3<u32>,
    t: f32,
    raster: vec2<f32>,
    // Lens point on the unit disk (zero without defocus), for the per-sample bounds.
    lens: vec2<f32>,
}

struct Hit {
    valid: bool,
    depth: f32,
    bary: vec3<f32>,
}

// `table_base` is the first table entry of this pixel's tile position (table samplers).
fn sample_at(px: u32, py: u32, table_base: u32, index: u32) -> Sample {
    if HASH_SAMPLER == 1u {
        return random_sample(px, py, index, frame.seed);
    }
    if HASH_SAMPLER == 2u {
        return sobol_owen_sample(px, py, index, frame.seed);
    }
    return samples[table_base + index];
}

fn sample_ray(px: u32, py: u32, s: Sample) -> SampleRay {
    let rx = f32(px) + s.x;
    let ry = f32(py) + s.y;
    let fx = (rx - frame.half_width) * frame.film_per_pixel;
    let fy = (ry - frame.half_height) * frame.film_per_pixel;
    var ray: SampleRay;
    ray.origin = vec2<f32>(0.0);
    var dir = vec2<f32>(fx, fy);
    ray.lens = vec2<f32>(0.0);
    if DEFOCUS {
        ray.lens = s.lens;
        ray.origin = vec2<f32>(frame.aperture * s.lens.x, frame.aperture * s.lens.y);
        // The ray meets the focal plane z = zf at (fx, fy) · zf.
        dir = vec2<f32>(fx - ray.origin.x / frame.focal_distance,
                        fy - ray.origin.y / frame.focal_distance);
    }
    ray.shear = vec3<f32>(dir, 1.0);
    ray.axes = vec3<u32>(0u, 1u, 2u);
    if PERMUTE_AXES && max(abs(dir.x), abs(dir.y)) > 1.0 {
        let d = vec3<f32>(dir, 1.0);
        var kz = 0u;
        if abs(dir.y) > abs(dir.x) {
            kz = 1u;
        }
        var kx = (kz + 1u) % 3u;
        var ky = (kx + 1u) % 3u;
        // Keep the winding: a negative dominant component mirrors the projected plane.
        if d[kz] < 0.0 {
            let swap = kx;
            kx = ky;
            ky = swap;
        }
        ray.axes = vec3<u32>(kx, ky, kz);
        ray.shear = vec3<f32>(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]);
    }
    ray.t = s.t;
    ray.raster = vec2<f32>(rx, ry);
    return ray;
}

// Cheap reject: the pinhole bounds of the sample's time slab, moved by its lens offset
// (−l·c for c in the triangle's circle-of-confusion range, interval arithmetic).
fn outside_bounds(ray: SampleRay, slabs: array<vec4<f32>, 4>, coc: vec2<f32>) -> bool {
    var slab = slabs[0];
    if MOTION {
        let k = min(u32(ray.t * f32(TIME_SLABS)), TIME_SLABS - 1u);
        slab = select(select(select(slabs[0], slabs[1], k == 1u), slabs[2], k == 2u), slabs[3],
                      k == 3u);
    }
    let a = ray.lens * coc.x;
    let b = ray.lens * coc.y;
    // Lens shifts can be millions of pixels (a huge aperture against a tiny focal distance),
    // where f32 rounding alone passes the half-pixel slack of the slabs: widen relatively.
    let slack = (abs(a) + abs(b)) * 1e-5;
    let lo = slab.xy - max(a, b) - slack;
    let hi = slab.zw - min(a, b) + slack;
    return any(ray.raster < lo) || any(ray.raster > hi);
}

fn vertex_at(a: vec4<f32>, b: vec4<f32>, t: f32, moving: bool) -> vec3<f32> {
    if !MOTION || !moving {
        return a.xyz;
    }
    return vec3<f32>(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), a.z + t * (b.z - a.z));
}

// Sheared projection (Woop, Benthin & Wald 2013): the ray becomes the origin of a 2-D plane,
// and z the ray parameter's share of the vertex.
fn project(p: vec3<f32>, ray: SampleRay) -> vec3<f32> {
    if !PERMUTE_AXES {
        return vec3<f32>((p.x - ray.origin.x) - ray.shear.x * p.z,
                         (p.y - ray.origin.y) - ray.shear.y * p.z, p.z);
    }
    let d = vec3<f32>(p.x - ray.origin.x, p.y - ray.origin.y, p.z);
    let z = d[ray.axes.z];
    return vec3<f32>(d[ray.axes.x] - ray.shear.x * z, d[ray.axes.y] - ray.shear.y * z,
                     ray.shear.z * z);
}

// Top-left fill rule: of two triangles sharing an edge exactly one owns it.
fn owns_edge(dx: f32, dy: f32) -> bool {
    return dy > 0.0 || (dy == 0.0 && dx < 0.0);
}

fn edge_inside(e: f32, dx: f32, dy: f32, positive: bool) -> bool {
    if positive {
        return e > 0.0 || (e == 0.0 && owns_edge(dx, dy));
    }
    return e < 0.0 || (e == 0.0 && owns_edge(-dx, -dy));
}

// A triangle's vertices at shutter open and close, loaded once per batch of samples.
struct Corners {
    open0: vec4<f32>,
    open1: vec4<f32>,
    open2: vec4<f32>,
    close0: vec4<f32>,
    close1: vec4<f32>,
    close2: vec4<f32>,
}

fn load_corners(id: u32) -> Corners {
    var v: Corners;
    v.open0 = triangles[id].open[0];
    v.open1 = triangles[id].open[1];
    v.open2 = triangles[id].open[2];
    if MOTION {
        v.close0 = triangles[id].close[0];
        v.close1 = triangles[id].close[1];
        v.close2 = triangles[id].close[2];
    }
    return v;
}

fn intersect(v: Corners, ray: SampleRay, moving: bool) -> Hit {
    var hit: Hit;
    hit.valid = false;
    let pa = vertex_at(v.open0, v.close0, ray.t, moving);
    let pb = vertex_at(v.open1, v.close1, ray.t, moving);
    let pc = vertex_at(v.open2, v.close2, ray.t, moving);
    let a = project(pa, ray);
    let b = project(pb, ray);
    let c = project(pc, ray);
    // Edge functions: e0 for edge b→c (weight of a), e1 for c→a, e2 for a→b.
    let e0 = b.x * c.y - b.y * c.x;
    let e1 = c.x * a.y - c.y * a.x;
    let e2 = a.x * b.y - a.y * b.x;
    let det = e0 + e1 + e2;
    if det == 0.0 {
        return hit;
    }
    let positive = det > 0.0;
    if !(edge_inside(e0, c.x - b.x, c.y - b.y, positive)
        && edge_inside(e1, a.x - c.x, a.y - c.y, positive)
        && edge_inside(e2, b.x - a.x, b.y - a.y, positive)) {
        return hit;
    }
    // The ray parameter is the hit's depth (origin z = 0, direction z = 1). The near-plane
    // rule, shared with setup and the oracle: a hit counts when its depth, clamped to the
    // vertices' depth range it lies in, exceeds near; so a triangle whose vertices are all
    // at or behind near (which setup drops) is never hit, whatever the rounding.
    let z_lo = min(pa.z, min(pb.z, pc.z));
    let z_hi = max(pa.z, max(pb.z, pc.z));
    let depth = clamp((e0 * a.z + e1 * b.z + e2 * c.z) / det, z_lo, z_hi);
    if !(depth > frame.near) {
        return hit;
    }
    hit.valid = true;
    hit.depth = depth;
    hit.bary = vec3<f32>(e0 / det, e1 / det, e2 / det);
    return hit;
}

// Colour of triangle `id` at barycentrics (1 − b.x − b.y, b.x, b.y), as the hit state keeps
// them.
fn shade(id: u32, b: vec2<f32>) -> vec3<f32> {
    let bary = vec3<f32>(1.0 - b.x - b.y, b.x, b.y);
    // Field by field: on a CPU Vulkan every load is a per-lane gather.
    let uv0 = triangles[id].uv[0];
    let uv1 = triangles[id].uv[1];
    let uv2 = triangles[id].uv[2];
    let m = materials[triangles[id].material];
    let u = bary.x * uv0.x + bary.y * uv1.x + bary.z * uv2.x;
    let v = bary.x * uv0.y + bary.y * uv1.y + bary.z * uv2.y;
    if m.kind == MATERIAL_GRADIENT {
        var w = v;
        if m.axis == 0u {
            w = u;
        }
        w = clamp(w, 0.0, 1.0);
        return vec3<f32>(m.a.x + (m.b.x - m.a.x) * w, m.a.y + (m.b.y - m.a.y) * w,
                         m.a.z + (m.b.z - m.a.z) * w);
    }
    if m.kind == MATERIAL_CHECKER {
        let cells = f32(m.cells);
        let parity = (i32(floor(u * cells)) + i32(floor(v * cells))) & 1;
        if parity == 0 {
            return m.a.xyz;
        }
        return m.b.xyz;
    }
    return m.a.xyz;
}

struct PixelSlot {
    valid: bool,
    px: u32,
    py: u32,
    pixel: u32,
    tile: u32,
    table_base: u32,
}

fn pixel_slot(wg: vec3<u32>, lid: vec3<u32>) -> PixelSlot {
    var slot: PixelSlot;
    slot.px = wg.x * TILE_SIZE + lid.x;
    slot.py = wg.y * TILE_SIZE + lid.y;
    slot.valid = slot.px < frame.width && slot.py < frame.height;
    slot.pixel = slot.py * frame.width + slot.px;
    slot.tile = wg.y * frame.tiles_x + wg.x;
    let n = frame.table_tile;
    slot.table_base = ((slot.py % n) * n + slot.px % n) * frame.spp;
    return slot;
}

@compute @workgroup_size(8, 8)
fn raster(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let slot = pixel_slot(wg, lid);
    let first = wg.z * BATCH;
    if !slot.valid || first >= frame.chunk_spp {
        return;
    }
    let count = min(BATCH, frame.chunk_spp - first);
    // This dispatch's slice of the tile's list.
    let list_begin = tile_offsets[slot.tile];
    let list_len = tile_offsets[slot.tile + 1u] - list_begin;
    let begin = list_begin + min(work.list_begin, list_len);
    let end = list_begin + min(work.list_begin + work.list_count, list_len);
    let state = slot.pixel * frame.chunk_spp + first;
    var rays: array<SampleRay, BATCH>;
    var best_depth: array<f32, BATCH>;
    var best_id: array<u32, BATCH>;
    var best_bary: array<vec2<f32>, BATCH>;
    for (var k = 0u; k < count; k++) {
        let s = sample_at(slot.px, slot.py, slot.table_base, frame.sample_offset + first + k);
        rays[k] = sample_ray(slot.px, slot.py, s);
        best_depth[k] = FAR_DEPTH;
        best_id[k] = NO_HIT;
        best_bary[k] = vec2<f32>(0.0);
        if work.fresh == 0u {
            let h = hit_depth_ids[state + k];
            best_depth[k] = bitcast<f32>(h.x);
            best_id[k] = h.y;
            best_bary[k] = bitcast<vec2<f32>>(hit_barycentrics[state + k]);
        }
    }
    var tests = 0u;
    var found = 0u;
    for (var j = begin; j < end; j++) {
        let local = tile_lists[j];
        let id = work.id_base + local;
        let slabs = setups[local].slabs;
        let coc = setups[local].coc;
        let moving = (setups[local].flags & FLAG_MOVING) != 0u;
        let corners = load_corners(local);
        for (var k = 0u; k < count; k++) {
            let ray = rays[k];
            if SAMPLE_BOUNDS && outside_bounds(ray, slabs, coc) {
                continue;
            }
            tests += 1u;
            let hit = intersect(corners, ray, moving);
            if hit.valid {
                found += 1u;
                if hit.depth < best_depth[k] || (hit.depth == best_depth[k] && id < best_id[k]) {
                    best_depth[k] = hit.depth;
                    best_id[k] = id;
                    best_bary[k] = hit.bary.yz;
                }
            }
        }
    }
    if FUSED_SHADE {
        var sum = vec3<f32>(0.0);
        for (var k = 0u; k < count; k++) {
            var rgb = frame.background.xyz;
            if best_id[k] != NO_HIT {
                rgb = shade(best_id[k], best_bary[k]);
            }
            sum += rgb;
            if RECORD_IDS {
                sample_ids[slot.pixel * frame.spp + frame.sample_offset + k] = best_id[k];
            }
        }
        pixel_sums[slot.pixel] = vec4<f32>(sum, 0.0);
    } else {
        for (var k = 0u; k < count; k++) {
            hit_depth_ids[state + k] = vec2<u32>(bitcast<u32>(best_depth[k]), best_id[k]);
            hit_barycentrics[state + k] = bitcast<vec2<u32>>(best_bary[k]);
        }
    }
    if tests > 0u {
        atomicAdd(&pixel_counts[slot.pixel * 2u], tests);
        atomicAdd(&pixel_counts[slot.pixel * 2u + 1u], found);
    }
}

// Shades the samples [work.sample_begin, + work.sample_count) of each pixel whose winner lies
// in this dispatch's triangle batch (the background with the first batch) from the hit state,
// and adds them to the pixel's chunk sum.
@compute @workgroup_size(8, 8)
fn shade_samples(@builtin(workgroup_id) wg: vec3<u32>,
                 @builtin(local_invocation_id) lid: vec3<u32>) {
    let slot = pixel_slot(wg, lid);
    if !slot.valid {
        return;
    }
    let begin = min(work.sample_begin, frame.chunk_spp);
    let end = min(work.sample_begin + work.sample_count, frame.chunk_spp);
    var sum = vec3<f32>(0.0);
    for (var k = begin; k < end; k++) {
        let at = slot.pixel * frame.chunk_spp + k;
        let id = hit_depth_ids[at].y;
        if id == NO_HIT {
            if work.id_base == 0u {
                sum += frame.background.xyz;
            }
        } else if id >= work.id_base && id - work.id_base < work.id_count {
            sum += shade(id - work.id_base, bitcast<vec2<f32>>(hit_barycentrics[at]));
        }
        if RECORD_IDS && work.id_base == 0u {
            sample_ids[slot.pixel * frame.spp + frame.sample_offset + k] = id;
        }
    }
    if work.fresh == 0u {
        sum += pixel_sums[slot.pixel].xyz;
    }
    pixel_sums[slot.pixel] = vec4<f32>(sum, 0.0);
}

// Samples `frame.sample_offset + z` of every pixel as the raster sees them, for the test that
// every backend generates identical samples.
@group(0) @binding(11) var<storage, read_write> dumped: array<Sample>;

@compute @workgroup_size(8, 8)
fn dump_samples(@builtin(workgroup_id) wg: vec3<u32>,
                @builtin(local_invocation_id) lid: vec3<u32>) {
    let slot = pixel_slot(wg, lid);
    if !slot.valid {
        return;
    }
    let index = frame.sample_offset + wg.z;
    dumped[slot.pixel * frame.chunk_spp + wg.z] = sample_at(slot.px, slot.py, slot.table_base,
                                                            index);
}
