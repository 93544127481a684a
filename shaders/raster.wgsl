// raster: one workgroup per 16×16-pixel tile and one invocation per pixel; for each sample of
// this chunk, test every triangle of the tile's list (box reject, then the exact watertight
// test at the sample's time from its lens point), keep the nearest, shade it, and sum the
// chunk's colours. Reads frame, triangles, setups, tile lists, materials, samples;
// writes pixel_out (and sample_ids when RECORD_IDS).
// Mirrored line by line in src/cpu/raster.rs.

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

// Samples per batch (see the raster loop).
const BATCH: u32 = 8u;

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<storage, read> triangles: array<Triangle>;
@group(0) @binding(2) var<storage, read> setups: array<TriSetup>;
@group(0) @binding(3) var<storage, read> tile_offsets: array<u32>;
@group(0) @binding(4) var<storage, read> tile_lists: array<u32>;
@group(0) @binding(5) var<storage, read> materials: array<Material>;
@group(0) @binding(6) var<storage, read> samples: array<Sample>;
@group(0) @binding(7) var<storage, read_write> pixel_out: array<PixelOut>;
@group(0) @binding(8) var<storage, read_write> sample_ids: array<u32>;

struct SampleRay {
    origin: vec2<f32>,
    shear: vec2<f32>,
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
    ray.shear = vec2<f32>(fx, fy);
    ray.lens = vec2<f32>(0.0);
    if DEFOCUS {
        ray.lens = s.lens;
        ray.origin = vec2<f32>(frame.aperture * s.lens.x, frame.aperture * s.lens.y);
        // The ray meets the focal plane z = zf at (fx, fy) · zf.
        ray.shear = vec2<f32>(fx - ray.origin.x / frame.focal_distance,
                              fy - ray.origin.y / frame.focal_distance);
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
    let lo = slab.xy - max(a, b);
    let hi = slab.zw - min(a, b);
    return any(ray.raster < lo) || any(ray.raster > hi);
}

fn vertex_at(a: vec4<f32>, b: vec4<f32>, t: f32, moving: bool) -> vec3<f32> {
    if !MOTION || !moving {
        return a.xyz;
    }
    return vec3<f32>(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), a.z + t * (b.z - a.z));
}

// Sheared projection (Woop, Benthin & Wald 2013): the ray becomes the origin of a 2-D plane.
fn project(p: vec3<f32>, ray: SampleRay) -> vec3<f32> {
    return vec3<f32>((p.x - ray.origin.x) - ray.shear.x * p.z,
                     (p.y - ray.origin.y) - ray.shear.y * p.z, p.z);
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
    let a = project(vertex_at(v.open0, v.close0, ray.t, moving), ray);
    let b = project(vertex_at(v.open1, v.close1, ray.t, moving), ray);
    let c = project(vertex_at(v.open2, v.close2, ray.t, moving), ray);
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
    let depth = (e0 * a.z + e1 * b.z + e2 * c.z) / det;
    if !(depth > frame.near) {
        return hit;
    }
    hit.valid = true;
    hit.depth = depth;
    hit.bary = vec3<f32>(e0 / det, e1 / det, e2 / det);
    return hit;
}

fn shade(id: u32, bary: vec3<f32>) -> vec3<f32> {
    let tri = triangles[id];
    let m = materials[tri.material];
    let u = bary.x * tri.uv[0].x + bary.y * tri.uv[1].x + bary.z * tri.uv[2].x;
    let v = bary.x * tri.uv[0].y + bary.y * tri.uv[1].y + bary.z * tri.uv[2].y;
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

@compute @workgroup_size(16, 16)
fn raster(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let px = wg.x * TILE_SIZE + lid.x;
    let py = wg.y * TILE_SIZE + lid.y;
    if px >= frame.width || py >= frame.height {
        return;
    }
    let tile = wg.y * frame.tiles_x + wg.x;
    let begin = tile_offsets[tile];
    let end = tile_offsets[tile + 1u];
    let pixel = py * frame.width + px;
    let n = frame.table_tile;
    let table_base = ((py % n) * n + px % n) * frame.spp;
    var sum = vec3<f32>(0.0);
    var tests = 0u;
    var hits = 0u;
    // Samples go in batches so that each triangle's data is loaded once per batch, not once
    // per sample: on a CPU-based Vulkan (lavapipe) those per-lane gathers dominate.
    for (var first = 0u; first < frame.chunk_spp; first += BATCH) {
        let count = min(BATCH, frame.chunk_spp - first);
        var rays: array<SampleRay, BATCH>;
        var best_depth: array<f32, BATCH>;
        var best_id: array<u32, BATCH>;
        var best_bary: array<vec3<f32>, BATCH>;
        for (var k = 0u; k < count; k++) {
            rays[k] = sample_ray(px, py, sample_at(px, py, table_base, frame.sample_offset + first + k));
            best_depth[k] = FAR_DEPTH;
            best_id[k] = NO_HIT;
            best_bary[k] = vec3<f32>(0.0);
        }
        for (var j = begin; j < end; j++) {
            let id = tile_lists[j];
            let slabs = setups[id].slabs;
            let coc = setups[id].coc;
            let moving = (setups[id].flags & FLAG_MOVING) != 0u;
            let corners = load_corners(id);
            for (var k = 0u; k < count; k++) {
                let ray = rays[k];
                if SAMPLE_BOUNDS && outside_bounds(ray, slabs, coc) {
                    continue;
                }
                tests += 1u;
                let hit = intersect(corners, ray, moving);
                if hit.valid {
                    hits += 1u;
                    if hit.depth < best_depth[k] || (hit.depth == best_depth[k] && id < best_id[k]) {
                        best_depth[k] = hit.depth;
                        best_id[k] = id;
                        best_bary[k] = hit.bary;
                    }
                }
            }
        }
        for (var k = 0u; k < count; k++) {
            var rgb = frame.background.xyz;
            if best_id[k] != NO_HIT {
                rgb = shade(best_id[k], best_bary[k]);
            }
            sum += rgb;
            if RECORD_IDS {
                sample_ids[pixel * frame.spp + frame.sample_offset + first + k] = best_id[k];
            }
        }
    }
    var out: PixelOut;
    out.sum = vec4<f32>(sum, 0.0);
    out.tests = tests;
    out.hits = hits;
    pixel_out[pixel] = out;
}
