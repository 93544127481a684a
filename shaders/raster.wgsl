// raster: stochastic visibility in bounded dispatches. One workgroup per 8×8-pixel tile, one
// invocation per pixel and batch of BATCH samples (workgroup z; at 1–8 spp per chunk, per
// PACK pixels): test the samples against one slice of the tile's triangle list
// (`work.list_begin`, `work.list_count`) and keep the nearest hit per sample in the hit
// state, which persists across slices and batches. Then `shade_samples` (or, for a frame one
// dispatch settles, the raster itself, on busy tiles only, taking its chunk's batches in
// turn) turns each sample's winner into a colour and sums the chunk per pixel.
// The CPU oracle (src/cpu/raster.rs) decides visibility its own way, in f64.
//
// llvmpipe (lavapipe) silently ends every loop of an invocation after 65 535 iterations in
// total, so no loop here depends on the scene: the host sizes list slices and shaded sample
// ranges so that each invocation stays under the device's loop budget (src/gpu/plan.rs).
// The raster loops once per list entry and once per block of entries its lanes load
// together, and nowhere else; the time-cell sort (`order_samples`) loops over a pixel's
// chunk samples and the cells.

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
// A fused raster whose materials read texture coordinates computes them at each hit it
// keeps, from the vertex coordinates its lanes share with the entry: looked up by the
// winner's id at shading time, they were per-lane gathers, about half of a textured
// billboard's raster on llvmpipe.
override CARRY_UV: bool = FUSED_SHADE && (HAS_GRADIENT || HAS_CHECKER || HAS_TEXTURE);
// The list walk carries only each sample's nearest depth and id, and the winners'
// barycentrics are found after it (`finish_best`): on llvmpipe every value the walk's loop
// carries costs a masked blend and a trip to the stack per entry (2 M-triangle grids: 11–18 %
// of the raster), but finding them again costs a test per sample (billboards: 30–60 %;
// 131 k-triangle grids: even). The host sets it for frames of several triangle batches,
// whose lists are long, and for no other: the winners are the same either way, but the
// barycentrics the walk and `finish_best` compute may differ in their last bit, and every
// way of rendering one frame (time cells or pixel batches, slices, chunks) gives the same.
override DEFER_BARYCENTRICS: bool = false;
// Some triangle's coverage decides its visibility (alpha mask, stochastic transparency),
// and some material reads a texture (material.wgsl).
override TRANSPARENCY: bool = true;
override TEXTURES: bool = true;
// The raster runs only on tiles some triangle reaches, listed by `order_tiles`, and
// `fill_empty_tiles` writes the background sums of the others: on a billboard most tiles are
// empty, and software Vulkan pays for every invocation, whatever it does. For fused rasters
// (the one list slice and sample batch of every pixel make the sums final) without recorded
// ids.
override COMPACT_TILES: bool = false;
// A fused raster resolves its chunk itself (`store_pixel`): adds each pixel's sum into the
// frame's compensated totals and, on the frame's last chunk, writes the mean image; the
// resolve pass then only adds the counts. Writing pixel sums for the resolve to read back
// cost a 16-spp chunk at 1024×768 a quarter of its raster time on llvmpipe, whose loads and
// stores at per-lane addresses are scalar loops (and a frame's only chunk keeps no totals:
// it writes just the image, `ONE_CHUNK`: compiled apart, as the totals' loads and stores would
// cost llvmpipe their per-lane loops, masked or not, in every packed pass that writes a
// pixel).
override RESOLVE_CHUNK: bool = false;
override ONE_CHUNK: bool = false;
// Groups of four samples a batch holds, 1 … 4 (from the chunk's samples per pixel): the
// groups a chunk cannot fill are compiled out.
override GROUPS: u32 = 4u;
// Pixels per invocation, 1, 2, 4 or 8: chunks of 1–2 samples per pixel fill a group of four
// from PACK pixel rows of the invocation's column (`packed_rays4`), and in frames of short
// tile lists chunks of up to 8 fill the whole batch (8 samples at 1 spp, where a tile's 8
// invocations are one SIMD row), so that the per-invocation work — the list walk, the
// entries' loads, the counts — is shared by as many samples at low spp as at 16. Unpacked,
// that work made a 1-spp billboard frame cost a quarter of a 16-spp one on llvmpipe. The
// raster's workgroup covers its tile with 64 / PACK invocations (plan.rs `packing`).
override PACK: u32 = 1u;
// Invocations of a `raster_cells` workgroup: one tile's cell holds about this many batches
// (plan.rs), so few lanes idle.
override CELL_LANES: u32 = 64u;

// Samples per raster invocation, as four groups of four (`Rays4`): each triangle's data is
// loaded once per batch, not once per sample (on a CPU-based Vulkan those per-lane gathers
// dominate). `RASTER_BATCH` in plan.rs.
const BATCH: u32 = 16u;

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(2) var<storage, read> setups: array<TriSetup>;
// Per-sample time-slab bounds (read only with SAMPLE_BOUNDS; a placeholder otherwise).
@group(0) @binding(22) var sample_slabs: texture_2d<f32>;
@group(0) @binding(3) var<storage, read> tile_offsets: array<u32>;
// The batch's tile lists as binning wrote them (common.wgsl `list_texel`).
@group(0) @binding(4) var list_texels: texture_2d<u32>;
// The batch's triangles (common.wgsl `triangle_texel`).
@group(0) @binding(21) var triangle_texels: texture_2d<u32>;
// The frame's materials (common.wgsl `table_texel`, material.wgsl `material_load`).
@group(0) @binding(5) var material_texels: texture_2d<u32>;
// A table sampler's samples (common.wgsl `sample_texel`; one placeholder texel otherwise).
@group(0) @binding(6) var sample_texels: texture_2d<u32>;
// Nearest hit per chunk sample, pixel-major, in two buffers so that each binding holds
// twice the samples: (depth bits, global triangle id) and (barycentrics 1 and 2 bits).
@group(0) @binding(7) var<storage, read_write> hit_depth_ids: array<vec2<u32>>;
@group(0) @binding(12) var<storage, read_write> hit_barycentrics: array<vec2<u32>>;
// Per pixel: the chunk's colour sum.
@group(0) @binding(8) var<storage, read_write> pixel_sums: array<vec4<f32>>;
// `RESOLVE_CHUNK`: the frame's totals (resolve.wgsl `total_sums`, `total_compensations`).
@group(0) @binding(23) var<storage, read_write> total_sums: array<vec4<f32>>;
@group(0) @binding(24) var<storage, read_write> total_compensations: array<vec4<f32>>;
// Per tile: exact tests and hits of the chunk (only frame totals are reported).
@group(0) @binding(9) var<storage, read_write> tile_tests: array<atomic<u32>>;
@group(0) @binding(10) var<storage, read_write> sample_ids: array<u32>;
// `RESOLVE_CHUNK`: the frame's mean image, RGB (resolve.wgsl `image`).
@group(0) @binding(20) var<storage, read_write> image: array<f32>;
// Compact rasters: the busy tile count, then the busy tiles and the empty ones, each in tile
// order (`order_tiles`), and the indirect workgroup counts of the raster and of
// `fill_empty_tiles`.
@group(0) @binding(18) var<storage, read_write> tile_order: array<u32>;
@group(0) @binding(19) var<storage, read_write> tile_groups: array<u32, 6>;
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
    // Direction (x, y; z = 1) before any axis permutation, for a texture's level of detail.
    dir: vec2<f32>,
    // Lens point on the unit disk (zero without defocus), for the per-sample bounds.
    lens: vec2<f32>,
    // Transparency dimension.
    alpha: f32,
}

// `table_base` is the first table entry of this pixel's tile position (table samplers).
fn sample_at(px: u32, py: u32, table_base: u32, index: u32) -> Sample {
    if HASH_SAMPLER == 1u {
        return random_sample(px, py, index, frame.seed);
    }
    if HASH_SAMPLER == 2u {
        return sobol_owen_sample(px, py, index, frame.seed);
    }
    let i = table_base + index;
    let head = bitcast<vec4<f32>>(textureLoad(sample_texels, sample_texel(i, 0u), 0));
    let tail = bitcast<vec4<f32>>(textureLoad(sample_texels, sample_texel(i, 1u), 0));
    return Sample(head.x, head.y, head.z, head.w, tail.xy, tail.zw);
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
    ray.dir = dir;
    ray.alpha = s.alpha;
    return ray;
}

// A triangle's vertices at shutter open and close, loaded once per batch of samples, and
// (with CARRY_UV) their texture coordinates.
struct Corners {
    open0: vec4<f32>,
    open1: vec4<f32>,
    open2: vec4<f32>,
    close0: vec4<f32>,
    close1: vec4<f32>,
    close2: vec4<f32>,
    uv0: vec2<f32>,
    uv1: vec2<f32>,
    uv2: vec2<f32>,
}

// Texel k of batch triangle `id` (common.wgsl `triangle_texel`).
fn triangle_load(id: u32, k: u32) -> vec4<u32> {
    return textureLoad(triangle_texels, triangle_texel(id, k), 0);
}

fn corner(texel: vec4<u32>) -> vec4<f32> {
    return bitcast<vec4<f32>>(texel);
}

// The corners (and with CARRY_UV the texture coordinates) of batch triangle `id`.
fn load_corners(id: u32) -> Corners {
    var v: Corners;
    v.open0 = corner(triangle_load(id, 0u));
    v.open1 = corner(triangle_load(id, 1u));
    v.open2 = corner(triangle_load(id, 2u));
    if MOTION {
        v.close0 = corner(triangle_load(id, 3u));
        v.close1 = corner(triangle_load(id, 4u));
        v.close2 = corner(triangle_load(id, 5u));
    }
    if CARRY_UV {
        let uvs = triangle_uvs(id);
        v.uv0 = uvs.uv0;
        v.uv1 = uvs.uv1;
        v.uv2 = uvs.uv2;
    }
    return v;
}

struct PixelSlot {
    valid: bool,
    px: u32,
    py: u32,
    pixel: u32,
    tile: u32,
    table_base: u32,
}

// The pixel of invocation `lid` in tile (x, y) = `tile`.
fn pixel_slot(tile: vec2<u32>, lid: vec3<u32>) -> PixelSlot {
    var slot: PixelSlot;
    slot.px = tile.x * TILE_SIZE + lid.x;
    slot.py = tile.y * TILE_SIZE + lid.y;
    slot.valid = slot.px < frame.width && slot.py < frame.height;
    slot.pixel = slot.py * frame.width + slot.px;
    slot.tile = tile.y * frame.tiles_x + tile.x;
    // Table tiles are powers of two (src/sampling `SampleSource::build` asserts it): a mask,
    // as llvmpipe divides lane by lane.
    let n = frame.table_tile;
    slot.table_base = (((slot.py & (n - 1u)) * n) + (slot.px & (n - 1u))) * frame.spp;
    return slot;
}

// Four samples of one pixel side by side in vec4 components. llvmpipe keeps a dynamically
// indexed private array in memory with a gather per access, so the batch is four Rays4 in
// named variables and every per-sample operation is a vec4 operation.
struct Rays4 {
    ox: vec4<f32>,
    oy: vec4<f32>,
    sx: vec4<f32>,
    sy: vec4<f32>,
    sz: vec4<f32>,
    kx: vec4<u32>,
    ky: vec4<u32>,
    kz: vec4<u32>,
    t: vec4<f32>,
    rx: vec4<f32>,
    ry: vec4<f32>,
    // Directions before any axis permutation (SampleRay.dir).
    dx: vec4<f32>,
    dy: vec4<f32>,
    lx: vec4<f32>,
    ly: vec4<f32>,
    alpha: vec4<f32>,
    // Global sample indices.
    index: vec4<u32>,
    // Hit-state slots (pixel · chunk_spp + chunk sample).
    at: vec4<u32>,
    // Transparency seeds of the samples' pixels.
    seed: vec4<u32>,
    // Components that hold one of the chunk's samples (the last group may be partial).
    live: vec4<bool>,
}

// The nearest hit so far of four samples (u, v: its texture coordinates, with CARRY_UV).
struct Best4 {
    depth: vec4<f32>,
    id: vec4<u32>,
    b1: vec4<f32>,
    b2: vec4<f32>,
    u: vec4<f32>,
    v: vec4<f32>,
}

struct P4 {
    x: vec4<f32>,
    y: vec4<f32>,
    z: vec4<f32>,
}

// Four sample rays side by side (index, at, seed and live are the caller's).
fn pack4(a: SampleRay, b: SampleRay, c: SampleRay, d: SampleRay) -> Rays4 {
    var r: Rays4;
    r.ox = vec4<f32>(a.origin.x, b.origin.x, c.origin.x, d.origin.x);
    r.oy = vec4<f32>(a.origin.y, b.origin.y, c.origin.y, d.origin.y);
    r.sx = vec4<f32>(a.shear.x, b.shear.x, c.shear.x, d.shear.x);
    r.sy = vec4<f32>(a.shear.y, b.shear.y, c.shear.y, d.shear.y);
    r.sz = vec4<f32>(a.shear.z, b.shear.z, c.shear.z, d.shear.z);
    r.kx = vec4<u32>(a.axes.x, b.axes.x, c.axes.x, d.axes.x);
    r.ky = vec4<u32>(a.axes.y, b.axes.y, c.axes.y, d.axes.y);
    r.kz = vec4<u32>(a.axes.z, b.axes.z, c.axes.z, d.axes.z);
    r.t = vec4<f32>(a.t, b.t, c.t, d.t);
    r.rx = vec4<f32>(a.raster.x, b.raster.x, c.raster.x, d.raster.x);
    r.ry = vec4<f32>(a.raster.y, b.raster.y, c.raster.y, d.raster.y);
    r.dx = vec4<f32>(a.dir.x, b.dir.x, c.dir.x, d.dir.x);
    r.dy = vec4<f32>(a.dir.y, b.dir.y, c.dir.y, d.dir.y);
    r.lx = vec4<f32>(a.lens.x, b.lens.x, c.lens.x, d.lens.x);
    r.ly = vec4<f32>(a.lens.y, b.lens.y, c.lens.y, d.lens.y);
    r.alpha = vec4<f32>(a.alpha, b.alpha, c.alpha, d.alpha);
    return r;
}

// Chunk samples [first, first + 4) of the pixel (components from `count` on are not live).
fn rays4(slot: PixelSlot, first: u32, count: u32) -> Rays4 {
    let base = frame.sample_offset + first;
    let last = frame.sample_offset + max(count, 1u) - 1u;
    let a = sample_ray(slot.px, slot.py, sample_at(slot.px, slot.py, slot.table_base,
                                                   min(base, last)));
    let b = sample_ray(slot.px, slot.py, sample_at(slot.px, slot.py, slot.table_base,
                                                   min(base + 1u, last)));
    let c = sample_ray(slot.px, slot.py, sample_at(slot.px, slot.py, slot.table_base,
                                                   min(base + 2u, last)));
    let d = sample_ray(slot.px, slot.py, sample_at(slot.px, slot.py, slot.table_base,
                                                   min(base + 3u, last)));
    var r = pack4(a, b, c, d);
    let lanes = vec4<u32>(0u, 1u, 2u, 3u);
    r.index = base + lanes;
    r.at = slot.pixel * frame.chunk_spp + first + lanes;
    r.seed = vec4<u32>(pixel_seed);
    r.live = first + lanes < vec4<u32>(count);
    return r;
}

// Cheap reject for four samples: the pinhole bounds of each sample's time slab, moved by its
// lens offset (−l·c for c in the triangle's circle-of-confusion range, interval
// arithmetic). Lens shifts can be millions of pixels (a huge aperture against a tiny focal
// distance), where f32 rounding alone passes the half-pixel slack of the slabs: widen
// relatively.
fn outside4(r: Rays4, slabs: array<vec4<f32>, 4>, coc: vec2<f32>) -> vec4<bool> {
    var x0 = vec4<f32>(slabs[0].x);
    var y0 = vec4<f32>(slabs[0].y);
    var x1 = vec4<f32>(slabs[0].z);
    var y1 = vec4<f32>(slabs[0].w);
    if MOTION {
        // Written out rather than looped: no loop iterations per list entry.
        let k = min(vec4<u32>(r.t * f32(TIME_SLABS)), vec4<u32>(TIME_SLABS - 1u));
        let in1 = k == vec4<u32>(1u);
        let in2 = k == vec4<u32>(2u);
        let in3 = k == vec4<u32>(3u);
        x0 = select(select(select(x0, vec4<f32>(slabs[1].x), in1), vec4<f32>(slabs[2].x), in2),
                    vec4<f32>(slabs[3].x), in3);
        y0 = select(select(select(y0, vec4<f32>(slabs[1].y), in1), vec4<f32>(slabs[2].y), in2),
                    vec4<f32>(slabs[3].y), in3);
        x1 = select(select(select(x1, vec4<f32>(slabs[1].z), in1), vec4<f32>(slabs[2].z), in2),
                    vec4<f32>(slabs[3].z), in3);
        y1 = select(select(select(y1, vec4<f32>(slabs[1].w), in1), vec4<f32>(slabs[2].w), in2),
                    vec4<f32>(slabs[3].w), in3);
    }
    let ax = r.lx * coc.x;
    let bx = r.lx * coc.y;
    let ay = r.ly * coc.x;
    let by = r.ly * coc.y;
    let sx = (abs(ax) + abs(bx)) * 1e-5;
    let sy = (abs(ay) + abs(by)) * 1e-5;
    return (r.rx < x0 - max(ax, bx) - sx) | (r.rx > x1 - min(ax, bx) + sx)
        | (r.ry < y0 - max(ay, by) - sy) | (r.ry > y1 - min(ay, by) + sy);
}

// One sample's ray, as the test reads it: the components k of a group's rays. The test runs
// sample by sample rather than on a group's vec4s, which llvmpipe computes side by side: its
// code keeps one sample's values live instead of four, so far fewer of them spill to the
// stack (which was about a third of the raster's instructions).
struct Ray1 {
    ox: f32,
    oy: f32,
    sx: f32,
    sy: f32,
    sz: f32,
    kx: u32,
    ky: u32,
    kz: u32,
    t: f32,
}

fn ray1(r: Rays4, k: u32) -> Ray1 {
    return Ray1(r.ox[k], r.oy[k], r.sx[k], r.sy[k], r.sz[k], r.kx[k], r.ky[k], r.kz[k], r.t[k]);
}

// A corner at the sample's time. A triangle that does not move (b = a) takes the same lerp,
// which gives a exactly: a branch on whether the entry moves cost llvmpipe, which runs both
// sides under a lane mask, more than the lerp it skipped (131 k triangles in motion and
// defocus: 27 % of the raster).
fn vertex1(a: vec4<f32>, b: vec4<f32>, t: f32) -> vec3<f32> {
    if MOTION {
        return a.xyz + t * (b.xyz - a.xyz);
    }
    return a.xyz;
}

// The same corners for four samples (coverage lookups).
fn vertex4(a: vec4<f32>, b: vec4<f32>, t: vec4<f32>) -> P4 {
    if MOTION {
        return P4(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), a.z + t * (b.z - a.z));
    }
    return P4(vec4<f32>(a.x), vec4<f32>(a.y), vec4<f32>(a.z));
}

fn pick(p: vec3<f32>, k: u32) -> f32 {
    return select(select(p.z, p.y, k == 1u), p.x, k == 0u);
}

// Sheared projection (Woop, Benthin & Wald 2013): the ray becomes the origin of a 2-D plane,
// and z the ray parameter's share of the vertex; with `PERMUTE_AXES` the sample's dominant
// axis becomes z.
fn project1(p: vec3<f32>, r: Ray1) -> vec3<f32> {
    if !PERMUTE_AXES {
        return vec3<f32>((p.x - r.ox) - r.sx * p.z, (p.y - r.oy) - r.sy * p.z, p.z);
    }
    let d = vec3<f32>(p.x - r.ox, p.y - r.oy, p.z);
    let z = pick(d, r.kz);
    return vec3<f32>(pick(d, r.kx) - r.sx * z, pick(d, r.ky) - r.sy * z, r.sz * z);
}

// Whether a ray is inside one edge, top-left fill rule included: of two triangles sharing
// an edge exactly one owns it. The edge function e and the edge's direction (dx, dy) arrive
// with the determinant's sign folded in (`flip1`, and `neg_dx` = −dx), so one test serves
// both windings: inside when e > 0, or e = 0 on an owned edge — dy > 0, or dy = 0 and
// dx < 0. Written as the sign of one value chosen by selects (a zero or NaN goes to the
// next tie-breaker, a NaN compares false), which is cheaper than the and-or of compares.
fn inside1(e: f32, neg_dx: f32, dy: f32) -> bool {
    let owner = select(neg_dx, dy, dy != 0.0);
    return select(owner, e, e != 0.0) > 0.0;
}

// x with the sign bit of `sign` toggled: exact negation where it is set.
fn flip1(x: f32, sign: u32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) ^ sign);
}

// What one sample's ray makes of one triangle: whether it hits (its depth past near) and
// where (depth, barycentrics of corners 1 and 2).
struct Hit1 {
    depth: f32,
    b1: f32,
    b2: f32,
    valid: bool,
}

// The watertight ray–triangle test of one sample against corners `v`. The CPU oracle decides
// the same question its own way, in f64.
fn hit1(v: Corners, r: Ray1) -> Hit1 {
    let pa = vertex1(v.open0, v.close0, r.t);
    let pb = vertex1(v.open1, v.close1, r.t);
    let pc = vertex1(v.open2, v.close2, r.t);
    let a = project1(pa, r);
    let b = project1(pb, r);
    let c = project1(pc, r);
    // Edge functions: e0 for edge b→c (weight of a), e1 for c→a, e2 for a→b.
    let e0 = b.x * c.y - b.y * c.x;
    let e1 = c.x * a.y - c.y * a.x;
    let e2 = a.x * b.y - a.y * b.x;
    let det = e0 + e1 + e2;
    // A negative determinant (clockwise) negates every edge function and direction; the
    // sign of zero or NaN does not matter, as det = 0 is refused and a NaN from inf − inf
    // leaves edges of both signs, which no winding passes.
    let sign = bitcast<u32>(det) & 0x80000000u;
    let neg = sign ^ 0x80000000u;
    // `&`, not `&&`: no branch (llvmpipe would run both sides of one).
    let inside = (det != 0.0)
        & inside1(flip1(e0, sign), flip1(c.x - b.x, neg), flip1(c.y - b.y, sign))
        & inside1(flip1(e1, sign), flip1(a.x - c.x, neg), flip1(a.y - c.y, sign))
        & inside1(flip1(e2, sign), flip1(b.x - a.x, neg), flip1(b.y - a.y, sign));
    // The ray parameter is the hit's depth (origin z = 0, direction z = 1). The near-plane
    // rule, shared with setup and the oracle: a hit counts when its depth, clamped to the
    // vertices' depth range it lies in, exceeds near; so a triangle whose vertices are all
    // at or behind near (which setup drops) is never hit, whatever the rounding.
    let z_lo = min(pa.z, min(pb.z, pc.z));
    let z_hi = max(pa.z, max(pb.z, pc.z));
    let depth = clamp((e0 * a.z + e1 * b.z + e2 * c.z) / det, z_lo, z_hi);
    return Hit1(depth, e1 / det, e2 / det, inside & (depth > frame.near));
}

// This invocation's pixel's transparency seed (set once by `raster`).
var<private> pixel_seed: u32;

// The ray of component k of four samples, for a texture's level of detail.
fn lens_ray4(r: Rays4, k: u32) -> LensRay {
    return LensRay(vec3<f32>(r.ox[k], r.oy[k], 0.0), vec3<f32>(r.dx[k], r.dy[k], 1.0), r.t[k]);
}

// Which of four samples that hit a triangle (global `id`, coverage `cov`) at barycentrics
// (b1, b2) its coverage keeps: the material constant, or its texture's alpha at each hit
// (vertices pa, pb, pc at each sample's time).
fn covers4(cov: Cover, id: u32, flags: u32, r: Rays4, b1: vec4<f32>, b2: vec4<f32>,
           pa: P4, pb: P4, pc: P4) -> vec4<bool> {
    var c = vec4<f32>(cov.opacity);
    if TEXTURES && (flags & TRIANGLE_TEXTURE_COVERAGE) != 0u {
        c = texture_coverage4(cov, b1, b2, pa.x, pa.y, pa.z, pb.x, pb.y, pb.z,
                              pc.x, pc.y, pc.z, r.ox, r.oy, r.dx, r.dy);
    }
    return keeps4(cov.mode, cov.cutoff, c, thresholds4(r.alpha, r.index, id, r.seed));
}

// Tests four samples against one triangle (global `id`, `flags` its Triangle.flags) and keeps
// the nearer hits in `best` (equal depth goes to the lower id; with DEFER_BARYCENTRICS their
// depth and id only), counting only hits its coverage keeps; returns how many of the live
// samples hit it geometrically.
fn test4(v: Corners, r: Rays4, cov: Cover, id: u32, flags: u32,
         best: ptr<function, Best4>) -> u32 {
    let h0 = hit1(v, ray1(r, 0u));
    let h1 = hit1(v, ray1(r, 1u));
    let h2 = hit1(v, ray1(r, 2u));
    let h3 = hit1(v, ray1(r, 3u));
    let depth = vec4<f32>(h0.depth, h1.depth, h2.depth, h3.depth);
    let valid = r.live & vec4<bool>(h0.valid, h1.valid, h2.valid, h3.valid);
    let ids = vec4<u32>(id);
    var closer = valid & ((depth < (*best).depth) | ((depth == (*best).depth) & (ids < (*best).id)));
    let b1 = vec4<f32>(h0.b1, h1.b1, h2.b1, h3.b1);
    let b2 = vec4<f32>(h0.b2, h1.b2, h2.b2, h3.b2);
    // Coverage matters only for hits that would win, and is looked up only when one of the
    // four would (a GPU skips the branch then; llvmpipe runs it masked, but its loads skip
    // the lanes the mask leaves out).
    if TRANSPARENCY && (flags & TRIANGLE_COVERAGE) != 0u && any(closer) {
        let pa = vertex4(v.open0, v.close0, r.t);
        let pb = vertex4(v.open1, v.close1, r.t);
        let pc = vertex4(v.open2, v.close2, r.t);
        closer &= covers4(cov, id, flags, r, b1, b2, pa, pb, pc);
    }
    (*best).depth = select((*best).depth, depth, closer);
    (*best).id = select((*best).id, ids, closer);
    if !DEFER_BARYCENTRICS {
        (*best).b1 = select((*best).b1, b1, closer);
        (*best).b2 = select((*best).b2, b2, closer);
    }
    if CARRY_UV {
        // As material.wgsl `surface_uv` computes them, so fusing changes no bit.
        let b0 = 1.0 - b1 - b2;
        let tex_u = b0 * v.uv0.x + b1 * v.uv1.x + b2 * v.uv2.x;
        let tex_v = b0 * v.uv0.y + b1 * v.uv1.y + b2 * v.uv2.y;
        (*best).u = select((*best).u, tex_u, closer);
        (*best).v = select((*best).v, tex_v, closer);
    }
    return dot(select(vec4<u32>(0u), vec4<u32>(1u), valid), vec4<u32>(1u));
}

// The barycentrics of component k's winner, when this dispatch's batch holds it: the same
// test of the same ray against the same corners (up to the compiler's fusing of multiplies
// and adds, which may round the last bit differently). Hits from other batches keep what
// the hit state held.
fn finish_one(r: Rays4, best: ptr<function, Best4>, k: u32) {
    let local = (*best).id[k] - work.id_base;
    let mine = local < work.id_count;
    let h = hit1(load_corners(select(0u, local, mine)), ray1(r, k));
    (*best).b1[k] = select((*best).b1[k], h.b1, mine);
    (*best).b2[k] = select((*best).b2[k], h.b2, mine);
}

// With DEFER_BARYCENTRICS, the barycentrics of the winners the list walk kept.
fn finish_best(r: Rays4, best: ptr<function, Best4>) {
    finish_one(r, best, 0u);
    finish_one(r, best, 1u);
    finish_one(r, best, 2u);
    finish_one(r, best, 3u);
}

// The stored hit of one chunk sample: (depth bits, id, barycentric bits).
fn hit_at(at: u32) -> vec4<u32> {
    return vec4<u32>(hit_depth_ids[at], hit_barycentrics[at]);
}

// The hit state of four samples (fresh or not live: no hit).
fn load_best(r: Rays4) -> Best4 {
    let none = vec4<u32>(bitcast<u32>(FAR_DEPTH), NO_HIT, 0u, 0u);
    var h0 = none;
    var h1 = none;
    var h2 = none;
    var h3 = none;
    if work.fresh == 0u {
        if r.live.x {
            h0 = hit_at(r.at.x);
        }
        if r.live.y {
            h1 = hit_at(r.at.y);
        }
        if r.live.z {
            h2 = hit_at(r.at.z);
        }
        if r.live.w {
            h3 = hit_at(r.at.w);
        }
    }
    return Best4(bitcast<vec4<f32>>(vec4<u32>(h0.x, h1.x, h2.x, h3.x)),
                 vec4<u32>(h0.y, h1.y, h2.y, h3.y),
                 bitcast<vec4<f32>>(vec4<u32>(h0.z, h1.z, h2.z, h3.z)),
                 bitcast<vec4<f32>>(vec4<u32>(h0.w, h1.w, h2.w, h3.w)),
                 vec4<f32>(0.0), vec4<f32>(0.0));
}

fn store_one(at: u32, depth: f32, id: u32, b1: f32, b2: f32) {
    hit_depth_ids[at] = vec2<u32>(bitcast<u32>(depth), id);
    hit_barycentrics[at] = bitcast<vec2<u32>>(vec2<f32>(b1, b2));
}

fn store_best(r: Rays4, best: Best4) {
    if r.live.x {
        store_one(r.at.x, best.depth.x, best.id.x, best.b1.x, best.b2.x);
    }
    if r.live.y {
        store_one(r.at.y, best.depth.y, best.id.y, best.b1.y, best.b2.y);
    }
    if r.live.z {
        store_one(r.at.z, best.depth.z, best.id.z, best.b1.z, best.b2.z);
    }
    if r.live.w {
        store_one(r.at.w, best.depth.w, best.id.w, best.b1.w, best.b2.w);
    }
}

// The colour of the winner of component k of four samples (the background without one),
// for fused rasters; records its id.
fn shade_one(slot: PixelSlot, index: u32, best: Best4, k: u32, ray: LensRay) -> vec3<f32> {
    let id = best.id[k];
    if RECORD_IDS {
        sample_ids[slot.pixel * frame.spp + frame.sample_offset + index] = id;
    }
    if id == NO_HIT {
        return frame.background.xyz;
    }
    let b = vec2<f32>(best.b1[k], best.b2[k]);
    if CARRY_UV {
        return surface_at(id, b, vec2<f32>(best.u[k], best.v[k]), ray).xyz;
    }
    return surface(id, b, ray).xyz;
}

// Adds the colours of four samples' winners to `sum`, one by one in sample order (the order
// `shade_samples` adds them in, so fusing changes no bit). A loop rather than four copies:
// a frame's materials are most of the raster's code, and llvmpipe's LLVM compile of a
// textured, transparent frame took ≈ 30 s with sixteen copies. (Tested at the end of a
// pass: see `test_list`.)
fn shade_best(sum: vec3<f32>, slot: PixelSlot, first: u32, r: Rays4, best: Best4) -> vec3<f32> {
    var total = sum;
    var k = 0u;
    loop {
        if r.live[k] {
            total += shade_one(slot, first + k, best, k, lens_ray4(r, k));
        }
        k += 1u;
        if k == 4u {
            break;
        }
    }
    return total;
}

// Tests the samples `passing` of group `r` against one triangle: (exact tests, geometric
// hits).
fn test_group(v: Corners, r: Rays4, passing: vec4<bool>, cov: Cover, id: u32,
              flags: u32, best: ptr<function, Best4>) -> vec2<u32> {
    let tests = dot(select(vec4<u32>(0u), vec4<u32>(1u), passing), vec4<u32>(1u));
    var tested = r;
    tested.live = passing;
    return vec2<u32>(tests, test4(v, tested, cov, id, flags, best));
}

// What every sample test of one tile-list entry reads: its triangle (batch-local index),
// Triangle.flags and, where they say its coverage decides, its coverage (with
// TRANSPARENCY), corners and (with SAMPLE_BOUNDS) bounds.
struct ListEntry {
    local: u32,
    flags: u32,
    cover: Cover,
    corners: Corners,
    slab0: vec4<f32>,
    slab1: vec4<f32>,
    slab2: vec4<f32>,
    slab3: vec4<f32>,
    coc: vec2<f32>,
}

// The entry of tile-list word `word`.
fn load_entry(word: u32) -> ListEntry {
    var e: ListEntry;
    e.local = entry_id(word);
    if TRANSPARENCY {
        e.flags = triangle_load(e.local, 7u).w;
        // Loaded by the entry's own lane and shared: the material and texture level are
        // storage loads, which llvmpipe runs lane by lane, so every lane loading the
        // shared entry's cost eight times as much.
        if (e.flags & TRIANGLE_COVERAGE) != 0u {
            e.cover = load_cover(e.local);
        }
    }
    e.corners = load_corners(e.local);
    if SAMPLE_BOUNDS {
        e.slab0 = textureLoad(sample_slabs, slab_texel(e.local, 0u), 0);
        e.slab1 = textureLoad(sample_slabs, slab_texel(e.local, 1u), 0);
        e.slab2 = textureLoad(sample_slabs, slab_texel(e.local, 2u), 0);
        e.slab3 = textureLoad(sample_slabs, slab_texel(e.local, 3u), 0);
        e.coc = setups[e.local].coc;
    }
    return e;
}

// Lane k's entry (lanes.wgsl).
fn share_entry(e: ListEntry, k: u32) -> ListEntry {
    var out: ListEntry;
    out.local = share_u32(e.local, k);
    if TRANSPARENCY {
        out.flags = share_u32(e.flags, k);
        out.cover = share_cover(e.cover, k);
    }
    out.corners.open0 = share_vec4(e.corners.open0, k);
    out.corners.open1 = share_vec4(e.corners.open1, k);
    out.corners.open2 = share_vec4(e.corners.open2, k);
    if MOTION {
        out.corners.close0 = share_vec4(e.corners.close0, k);
        out.corners.close1 = share_vec4(e.corners.close1, k);
        out.corners.close2 = share_vec4(e.corners.close2, k);
    }
    if CARRY_UV {
        out.corners.uv0 = share_vec2(e.corners.uv0, k);
        out.corners.uv1 = share_vec2(e.corners.uv1, k);
        out.corners.uv2 = share_vec2(e.corners.uv2, k);
    }
    if SAMPLE_BOUNDS {
        out.slab0 = share_vec4(e.slab0, k);
        out.slab1 = share_vec4(e.slab1, k);
        out.slab2 = share_vec4(e.slab2, k);
        out.slab3 = share_vec4(e.slab3, k);
        out.coc = share_vec2(e.coc, k);
    }
    return out;
}

// Lane k's coverage, as four words at a time.
fn share_cover(c: Cover, k: u32) -> Cover {
    let head = share_vec4(vec4<f32>(bitcast<f32>(c.mode), c.cutoff, c.opacity,
                                    bitcast<f32>(c.tex.first_level)), k);
    var out: Cover;
    out.mode = bitcast<u32>(head.x);
    out.cutoff = head.y;
    out.opacity = head.z;
    if TEXTURES {
        let tex = share_vec4(bitcast<vec4<f32>>(vec4<u32>(c.tex.levels, c.tex.filter_mode,
                                                          c.tex.wrap, c.level0.offset)), k);
        let level = share_vec4(vec4<f32>(c.tex.scale, bitcast<vec2<f32>>(
            vec2<u32>(c.level0.width, c.level0.height))), k);
        out.tex.first_level = bitcast<u32>(head.w);
        out.tex.levels = bitcast<u32>(tex.x);
        out.tex.filter_mode = bitcast<u32>(tex.y);
        out.tex.wrap = bitcast<u32>(tex.z);
        out.level0.offset = bitcast<u32>(tex.w);
        out.tex.scale = level.xy;
        out.level0.width = bitcast<u32>(level.z);
        out.level0.height = bitcast<u32>(level.w);
        out.uv0 = share_vec2(c.uv0, k);
        out.uv1 = share_vec2(c.uv1, k);
        out.uv2 = share_vec2(c.uv2, k);
    }
    return out;
}

// Tests the batch's four groups against tile-list entries [begin, end) of this dispatch's
// triangle batch, keeping the nearest hits; returns (exact tests, geometric hits). Every
// lane of a subgroup walks the same list (one tile, and cell), so the entries are loaded
// in blocks, one per lane, and each is shared with the others (lanes.wgsl): on llvmpipe a
// load whose address is not a constant runs lane by lane, so a load every lane made of the
// same entry cost eight where the block's costs one per lane. The entries come from the
// batch's textures (`triangle_load`, `list_texel`): a texel fetch costs llvmpipe about a
// twelfth of a storage load (`strata bench --device-costs`), a shuffle almost nothing.
//
// An entry whose whole-shutter bounds reach none of `cells` — the tile's culling cells that
// the subgroup's samples lie in (`subgroup_cells`), one on llvmpipe — is not tested at all:
// the block's entries that can reach them are found together and only they are looped
// over, so the loop bound shrinks (a software rasterizer runs masked work anyway). Binning
// marks the cells each entry reaches (bin.wgsl `reached_cells`), so the culling reads one
// word a lane: loading the bounds instead cost ≈ 5–10 % of a 2 M-triangle frame.
fn test_list(begin: u32, end: u32, cells: u32, r0: Rays4, r1: Rays4, r2: Rays4, r3: Rays4,
             b0: ptr<function, Best4>, b1: ptr<function, Best4>, b2: ptr<function, Best4>,
             b3: ptr<function, Best4>) -> vec2<u32> {
    var counts = vec2<u32>(0u);
    // Both loops test at the end of a pass: llvmpipe runs a loop body whose lanes have all
    // left once more, masked, before it sees they have, so a test at the top cost one more
    // pass of loads, shares and exact tests per block and per list. (A GPU skips the `if`
    // around each; llvmpipe runs such a loop once, masked, when it has nothing to do.)
    var block = begin;
    if block < end {
        loop {
            var keep = block + lane_index < end && lane_index < lane_count;
            // Only the lanes with an entry load one, and first only what the culling
            // reads: llvmpipe's loads run lane by lane and skip the lanes a branch leaves
            // out, which pays on lists shorter than a block and on entries the culling
            // drops (their corners were ≈ 15 % of a 131 k-triangle frame in motion and
            // defocus).
            var mine: ListEntry;
            var word = 0u;
            if keep {
                word = textureLoad(list_texels, list_texel(block + lane_index), 0).x;
                keep = (entry_cells(word) & cells) != 0u;
            }
            if keep {
                mine = load_entry(word);
            }
            var todo = lanes_ballot(keep);
            if todo != 0u {
                loop {
                    let k = firstTrailingBit(todo);
                    counts += test_entry(share_entry(mine, k), r0, r1, r2, r3, b0, b1, b2, b3);
                    todo &= todo - 1u;
                    if todo == 0u {
                        break;
                    }
                }
            }
            block += lane_count;
            if block >= end {
                break;
            }
        }
    }
    if DEFER_BARYCENTRICS {
        finish_best(r0, b0);
        if GROUPS > 1u {
            finish_best(r1, b1);
        }
        if GROUPS > 2u {
            finish_best(r2, b2);
        }
        if GROUPS > 3u {
            finish_best(r3, b3);
        }
    }
    return counts;
}

// The tile's culling cells that this subgroup's invocations lie in (common.wgsl
// `entry_cells`), each in `mine`; none where no lane has a pixel in the image.
fn subgroup_cells(valid: bool, mine: u32) -> u32 {
    return lanes_or(select(0u, mine, valid));
}

// The pixel of invocation `lid` in its tile for the pixel raster. With `Frame.cull_blocks`
// workgroup row r covers culling cell r, the 4×2-pixel block at column half r % 2 and row
// pair r / 2, and binning marks an entry with the blocks its bounds reach. Where bounds are
// about as tall as wide (defocus, no motion) an 8-pixel subgroup culls more as a block than
// as a row: bounds 6 pixels square reach 3.25 of a tile's blocks on average, but 4.0 of its
// rows (the 2 M-triangle grid with defocus: 17 % fewer tests). Pixel rows otherwise, which
// suit bounds that motion stretches along x.
fn cell_pixel(lid: vec3<u32>) -> vec3<u32> {
    if PACK > 1u || frame.cull_blocks == 0u {
        return lid;
    }
    return vec3<u32>((lid.y & 1u) * 4u + (lid.x & 3u), (lid.y >> 1u) * 2u + (lid.x >> 2u), 0u);
}

// The culling cells of invocation `lid`: its pixel's block (`cell_pixel`), or its PACK pixel
// rows. (The host takes blocks only for chunks of three samples or more, where PACK is 1
// unless the frame's lists are short; a packed raster meeting them culls nothing, which is
// merely slower.)
fn invocation_cells(lid: vec3<u32>) -> u32 {
    if frame.cull_blocks != 0u {
        return select(0xffu, 1u << lid.y, PACK == 1u);
    }
    return ((1u << PACK) - 1u) << (lid.y * PACK);
}

// Whether a group of four samples, `passing` those its bounds leave, is tested at all. A
// test whose samples all fail changes nothing (test4 counts and keeps only passing ones),
// so the branch is only worth it where the device skips it: without sample bounds a group
// passes whenever it holds a live sample, and llvmpipe would run the test anyway, paying
// for the branch's lane mask on top.
fn worth_testing(passing: vec4<bool>) -> bool {
    return !SAMPLE_BOUNDS || any(passing);
}

// Tests the batch's four groups against one entry.
fn test_entry(e: ListEntry, r0: Rays4, r1: Rays4, r2: Rays4, r3: Rays4,
              b0: ptr<function, Best4>, b1: ptr<function, Best4>, b2: ptr<function, Best4>,
              b3: ptr<function, Best4>) -> vec2<u32> {
    var counts = vec2<u32>(0u);
    let id = work.id_base + e.local;
    let cov = e.cover;
    // Groups of four skip the test when none of their live samples can hit: with
    // SAMPLE_BOUNDS, none inside the triangle's bounds for its time slab and lens offset
    // (GPUs skip the branch; CPU Vulkan runs it anyway, which is why the bounds are off
    // there). Each group's test is written once, so the compiler inlines it four times.
    var pass0 = r0.live;
    var pass1 = r1.live;
    var pass2 = r2.live;
    var pass3 = r3.live;
    if SAMPLE_BOUNDS {
        let slabs = array<vec4<f32>, 4>(e.slab0, e.slab1, e.slab2, e.slab3);
        pass0 &= !outside4(r0, slabs, e.coc);
        if GROUPS > 1u {
            pass1 &= !outside4(r1, slabs, e.coc);
        }
        if GROUPS > 2u {
            pass2 &= !outside4(r2, slabs, e.coc);
        }
        if GROUPS > 3u {
            pass3 &= !outside4(r3, slabs, e.coc);
        }
    }
    if worth_testing(pass0) {
        counts += test_group(e.corners, r0, pass0, cov, id, e.flags, b0);
    }
    if GROUPS > 1u && worth_testing(pass1) {
        counts += test_group(e.corners, r1, pass1, cov, id, e.flags, b1);
    }
    if GROUPS > 2u && worth_testing(pass2) {
        counts += test_group(e.corners, r2, pass2, cov, id, e.flags, b2);
    }
    if GROUPS > 3u && worth_testing(pass3) {
        counts += test_group(e.corners, r3, pass3, cov, id, e.flags, b3);
    }
    return counts;
}

fn store_batch(r0: Rays4, r1: Rays4, r2: Rays4, r3: Rays4, b0: Best4, b1: Best4, b2: Best4,
               b3: Best4) {
    store_best(r0, b0);
    if GROUPS > 1u {
        store_best(r1, b1);
    }
    if GROUPS > 2u {
        store_best(r2, b2);
    }
    if GROUPS > 3u {
        store_best(r3, b3);
    }
}

// Adds the counts of the subgroup's lanes (every lane active) to tile `tile`'s, from its
// first lane: per-pixel counters cost the raster two atomics per pixel and the resolve two
// loads, each a per-lane loop on llvmpipe.
fn count_tests(tile: u32, counts: vec2<u32>) {
    let total = lanes_add(counts);
    if lane_index == 0u && total.x > 0u {
        atomicAdd(&tile_tests[tile * 2u], total.x);
        atomicAdd(&tile_tests[tile * 2u + 1u], total.y);
    }
}

// Packed invocations (PACK > 1) hold 4 · GROUPS sample slots, PACKED_STRIDE per pixel: slot
// q is chunk sample q % PACKED_STRIDE of the pixel in row q / PACKED_STRIDE of the
// invocation's PACK rows. The stride is the chunk's samples per pixel rounded up to a power
// of two (the host picks GROUPS so), and slots past the chunk's samples are not live.
override PACKED_STRIDE: u32 = GROUPS * 4u / PACK;

fn packed_slot(tile: vec2<u32>, lid: vec3<u32>, q: u32) -> PixelSlot {
    return pixel_slot(tile, vec3<u32>(lid.x, lid.y * PACK + q / PACKED_STRIDE, 0u));
}

// Group `g` of a packed invocation; lanes of pixels past the image are not live.
fn packed_rays4(tile: vec2<u32>, lid: vec3<u32>, g: u32) -> Rays4 {
    let q = 4u * g + vec4<u32>(0u, 1u, 2u, 3u);
    let s0 = packed_slot(tile, lid, q.x);
    let s1 = packed_slot(tile, lid, q.y);
    let s2 = packed_slot(tile, lid, q.z);
    let s3 = packed_slot(tile, lid, q.w);
    let samples = q % PACKED_STRIDE;
    let live = samples < vec4<u32>(frame.chunk_spp);
    let k = min(samples, vec4<u32>(max(frame.chunk_spp, 1u) - 1u));
    let index = frame.sample_offset + k;
    var r = pack4(sample_ray(s0.px, s0.py, sample_at(s0.px, s0.py, s0.table_base, index.x)),
                  sample_ray(s1.px, s1.py, sample_at(s1.px, s1.py, s1.table_base, index.y)),
                  sample_ray(s2.px, s2.py, sample_at(s2.px, s2.py, s2.table_base, index.z)),
                  sample_ray(s3.px, s3.py, sample_at(s3.px, s3.py, s3.table_base, index.w)));
    r.index = index;
    r.at = vec4<u32>(s0.pixel, s1.pixel, s2.pixel, s3.pixel) * frame.chunk_spp + k;
    r.seed = vec4<u32>(0u);
    if TRANSPARENCY {
        r.seed = vec4<u32>(transparency_seed(s0.px, s0.py), transparency_seed(s1.px, s1.py),
                           transparency_seed(s2.px, s2.py), transparency_seed(s3.px, s3.py));
    }
    r.live = vec4<bool>(s0.valid, s1.valid, s2.valid, s3.valid) & live;
    return r;
}

fn write_pixel_sum(slot: PixelSlot, sum: vec3<f32>) {
    if slot.valid {
        store_pixel(slot.pixel, sum);
    }
}

// A pixel's chunk sum, or with `RESOLVE_CHUNK` what resolve.wgsl's `resolve` makes of it, bit
// for bit: the totals after the chunk, or on the last chunk the mean image. The frame's
// first chunk (sample offset 0; a resumed frame has chunks done) starts from zero totals.
fn store_pixel(pixel: u32, sum: vec3<f32>) {
    if !RESOLVE_CHUNK {
        pixel_sums[pixel] = vec4<f32>(sum, 0.0);
        return;
    }
    if ONE_CHUNK {
        // The totals of zero plus `sum`: the sum, with a compensation of zero.
        write_mean(pixel, sum / f32(frame.spp));
        return;
    }
    var total = Compensated(vec4<f32>(0.0), vec4<f32>(0.0));
    if frame.sample_offset > 0u {
        total = Compensated(total_sums[pixel], total_compensations[pixel]);
    }
    total = add_compensated(total, vec4<f32>(sum, 0.0));
    if frame.sample_offset + frame.chunk_spp < frame.spp {
        total_sums[pixel] = total.sum;
        total_compensations[pixel] = total.compensation;
    } else {
        write_mean(pixel, (total.sum + total.compensation).xyz / f32(frame.spp));
    }
}

fn write_mean(pixel: u32, mean: vec3<f32>) {
    image[pixel * 3u] = mean.x;
    image[pixel * 3u + 1u] = mean.y;
    image[pixel * 3u + 2u] = mean.z;
}

// A fused packed raster's pixel sums: each pixel's samples added in sample order from zero,
// as `shade_best` adds them, so packing changes no bit. `sum` carries a pixel's running sum
// from group to group (pixels of more than four slots span groups); a pixel's sum is written
// at its last slot: within the loop where a group holds several pixels (a stride under 4),
// else after the group that ends one, a condition known when compiling — a store in the loop
// costs llvmpipe its per-lane loop on every pass, masked or not. A loop, as in
// `shade_best`, for the compile time of the materials.
fn shade_packed(sum: vec3<f32>, tile: vec2<u32>, lid: vec3<u32>, g: u32, r: Rays4,
                best: Best4) -> vec3<f32> {
    var total = sum;
    var k = 0u;
    loop {
        let q = 4u * g + k;
        let slot = packed_slot(tile, lid, q);
        if r.live[k] {
            total += shade_one(slot, q % PACKED_STRIDE, best, k, lens_ray4(r, k));
        }
        if PACKED_STRIDE < 4u && q % PACKED_STRIDE == PACKED_STRIDE - 1u {
            write_pixel_sum(slot, total);
            total = vec3<f32>(0.0);
        }
        k += 1u;
        if k == 4u {
            break;
        }
    }
    if PACKED_STRIDE >= 4u && (4u * g + 4u) % PACKED_STRIDE == 0u {
        write_pixel_sum(packed_slot(tile, lid, 4u * g + 3u), total);
        total = vec3<f32>(0.0);
    }
    return total;
}

@compute @workgroup_size(8u, 8u / PACK)
fn raster(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    init_lanes();
    load_materials();
    var tile = workgroup_tile(wg);
    if COMPACT_TILES {
        tile = tile_xy(tile_order[1u + wg.x]);
    }
    // Packed (PACK > 1): the groups take their samples from PACK pixel rows; `slot` is the
    // first (with PACK = 1, the invocation's pixel).
    let at = cell_pixel(lid);
    let slot = packed_slot(tile, at, 0u);
    // The whole workgroup returns or none of it: every lane shares the list's entries
    // (`test_list`), so pixels past the image stay, with nothing live.
    if wg.z * BATCH >= frame.chunk_spp {
        return;
    }
    // Packed groups take a seed per lane (`packed_rays4`).
    if TRANSPARENCY && PACK == 1u {
        pixel_seed = transparency_seed(slot.px, slot.py);
    }
    // Pixels past the image test nothing (packed groups check their pixels themselves).
    let count = select(0u, frame.chunk_spp, slot.valid || PACK > 1u);
    // This dispatch's slice of the tile's list.
    let list_begin = tile_offsets[slot.tile];
    let list_len = tile_offsets[slot.tile + 1u] - list_begin;
    let begin = list_begin + min(work.list_begin, list_len);
    let end = list_begin + min(work.list_begin + work.list_count, list_len);
    // The subgroup's pixels (PACK rows per invocation; a packed group's pixels past the
    // image keep nothing live, so counting them in is merely conservative).
    let cells = subgroup_cells(slot.valid || PACK > 1u, invocation_cells(lid));
    var counts = vec2<u32>(0u);
    var sum = vec3<f32>(0.0);
    // A fused raster takes the chunk's batches in turn (plan.rs `fuse`: the host sizes the
    // chunk to the loop budget), so each pixel's sum is written once a chunk; otherwise each
    // batch is a workgroup of its own (z) and this loop runs once.
    var first = wg.z * BATCH;
    loop {
        // Groups past GROUPS stay empty (nothing live) and their code is compiled out.
        var r0: Rays4;
        var r1: Rays4;
        var r2: Rays4;
        var r3: Rays4;
        if PACK > 1u {
            r0 = packed_rays4(tile, lid, 0u);
            if GROUPS > 1u {
                r1 = packed_rays4(tile, lid, 1u);
            }
            if GROUPS > 2u {
                r2 = packed_rays4(tile, lid, 2u);
            }
            if GROUPS > 3u {
                r3 = packed_rays4(tile, lid, 3u);
            }
        } else {
            r0 = rays4(slot, first, count);
            if GROUPS > 1u {
                r1 = rays4(slot, first + 4u, count);
            }
            if GROUPS > 2u {
                r2 = rays4(slot, first + 8u, count);
            }
            if GROUPS > 3u {
                r3 = rays4(slot, first + 12u, count);
            }
        }
        var b0 = load_best(r0);
        var b1 = load_best(r1);
        var b2 = load_best(r2);
        var b3 = load_best(r3);
        counts += test_list(begin, end, cells, r0, r1, r2, r3, &b0, &b1, &b2, &b3);
        if FUSED_SHADE && PACK > 1u {
            // Packed chunks are one batch; their pixels' sums are written as they finish.
            var packed = shade_packed(vec3<f32>(0.0), tile, lid, 0u, r0, b0);
            if GROUPS > 1u {
                packed = shade_packed(packed, tile, lid, 1u, r1, b1);
            }
            if GROUPS > 2u {
                packed = shade_packed(packed, tile, lid, 2u, r2, b2);
            }
            if GROUPS > 3u {
                packed = shade_packed(packed, tile, lid, 3u, r3, b3);
            }
        } else if FUSED_SHADE {
            sum = shade_best(sum, slot, first, r0, b0);
            if GROUPS > 1u {
                sum = shade_best(sum, slot, first + 4u, r1, b1);
            }
            if GROUPS > 2u {
                sum = shade_best(sum, slot, first + 8u, r2, b2);
            }
            if GROUPS > 3u {
                sum = shade_best(sum, slot, first + 12u, r3, b3);
            }
        } else {
            store_batch(r0, r1, r2, r3, b0, b1, b2, b3);
        }
        first += BATCH;
        if !FUSED_SHADE || PACK > 1u || first >= frame.chunk_spp {
            break;
        }
    }
    if FUSED_SHADE && PACK == 1u {
        write_pixel_sum(slot, sum);
    }
    count_tests(slot.tile, counts);
}

// The tile row of workgroup row `y`. llvmpipe splits a dispatch's workgroups into one
// contiguous run per thread, in order (Mesa's lp_cs_tpool: num_iters / num_threads each, no
// stealing), so a frame whose costly tiles lie in one part of the image kept one thread busy
// while the others idled: a 2 M-triangle frame in two batches, each covering part of the
// image, ran on one core of two. The host picks a stride coprime with the row count, near
// 0.618 of it (a Weyl sequence), so that every run of consecutive workgroup rows spreads over
// the image; within a row tiles keep their order. A GPU's scheduler does not mind either way.
fn tile_row(y: u32) -> u32 {
    return (y * frame.row_stride) % frame.tiles_y;
}

// Tile i of the tiles in workgroup order (rows by `tile_row`), for the compacted dispatch.
fn ordered_tile(i: u32) -> u32 {
    let xy = tile_xy(i);
    return tile_row(xy.y) * frame.tiles_x + xy.x;
}

// The tile of workgroup (x, y) of a dispatch over the tiles (`tile_row`).
fn workgroup_tile(wg: vec3<u32>) -> vec2<u32> {
    return vec2<u32>(wg.x, tile_row(wg.y));
}

fn tile_xy(tile: u32) -> vec2<u32> {
    return vec2<u32>(tile % frame.tiles_x, tile / frame.tiles_x);
}

fn tile_is_busy(tile: u32) -> bool {
    return tile_offsets[tile + 1u] > tile_offsets[tile];
}

// Invocations of `order_tiles`, as of bin.wgsl's `bin_scan` (plan.rs `SCAN_THREADS`).
const ORDER_THREADS: u32 = 256u;
var<workgroup> busy_scan: array<u32, ORDER_THREADS>;

// Compact rasters, once per frame after binning (one workgroup): the tiles whose list is not
// empty, then the others, each in tile order, and the workgroup counts that dispatch the
// raster over the first and `fill_empty_tiles` over the second. Each invocation takes a run
// of at most 256 tiles (the host enables this for up to 65 535 tiles, a dispatch's limit).
@compute @workgroup_size(ORDER_THREADS)
fn order_tiles(@builtin(local_invocation_index) lid: u32) {
    let tiles = frame.tiles_x * frame.tiles_y;
    let per = (tiles + ORDER_THREADS - 1u) / ORDER_THREADS;
    let begin = min(lid * per, tiles);
    let end = min(begin + per, tiles);
    var busy = 0u;
    for (var i = begin; i < end; i++) {
        busy += select(0u, 1u, tile_is_busy(ordered_tile(i)));
    }
    busy_scan[lid] = busy;
    workgroupBarrier();
    // Hillis–Steele inclusive scan of the runs' busy counts (as bin_scan's; naga takes no
    // workgroup pointers as arguments, so it is written out here).
    for (var offset = 1u; offset < ORDER_THREADS; offset <<= 1u) {
        var add = 0u;
        if lid >= offset {
            add = busy_scan[lid - offset];
        }
        workgroupBarrier();
        busy_scan[lid] += add;
        workgroupBarrier();
    }
    let total = busy_scan[ORDER_THREADS - 1u];
    // This run's first busy slot, and its first empty one (after every busy tile).
    var b = busy_scan[lid] - busy;
    var e = total + begin - b;
    for (var i = begin; i < end; i++) {
        let t = ordered_tile(i);
        if tile_is_busy(t) {
            tile_order[1u + b] = t;
            b++;
        } else {
            tile_order[1u + e] = t;
            e++;
        }
    }
    if lid == 0u {
        tile_order[0] = total;
        tile_groups = array<u32, 6>(total, 1u, 1u, tiles - total, 1u, 1u);
    }
}

// Compact rasters: each pixel of a tile no triangle reaches sums the chunk's samples of the
// background one by one, as `shade_best` adds them, so its bits are those of the raster.
@compute @workgroup_size(8, 8)
fn fill_empty_tiles(@builtin(workgroup_id) wg: vec3<u32>,
                    @builtin(local_invocation_id) lid: vec3<u32>) {
    let slot = pixel_slot(tile_xy(tile_order[1u + tile_order[0] + wg.x]), lid);
    if !slot.valid {
        return;
    }
    var sum = vec3<f32>(0.0);
    for (var k = 0u; k < frame.chunk_spp; k++) {
        sum += frame.background.xyz;
    }
    store_pixel(slot.pixel, sum);
}

// Time cells: frames with motion and many small triangles. The pixel batches above test
// every sample of a pixel against the tile's whole list, which over the shutter holds every
// triangle that sweeps the tile. Here `order_samples` sorts each tile's chunk samples by
// time cell (an equal interval of the shutter, bin.wgsl), and `raster_cells` runs one
// workgroup per tile and cell: its invocations take batches of the cell's samples — from any
// pixels of the tile — through only that cell's list, which is far shorter. The list is the
// same for the whole workgroup, as a tile's list is for pixel batches, which lets llvmpipe
// load each entry once for all lanes instead of gathering per lane (measured: cells whose
// lists varied per invocation made each test 3× dearer), and the workgroup is as small as
// the cell's samples (llvmpipe runs every lane of a workgroup, finished or not). Per-sample
// results are the same as with pixel batches (every list is conservative for its cell);
// only the batches differ.

// Per tile: cells + 1 offsets of each cell's samples, then the samples sorted by cell as
// (pixel in tile << 8) | chunk sample. Scratch: each sample's cell.
@group(0) @binding(15) var<storage, read_write> sample_order: array<u32>;
@group(0) @binding(16) var<storage, read_write> sample_keys: array<u32>;
// The raster's indirect dispatch: (tiles x, tiles y, cells × parts), where a part is the
// CELL_LANES · BATCH samples one workgroup takes; the sort raises z to what its tile needs.
@group(0) @binding(17) var<storage, read_write> raster_groups: array<atomic<u32>, 3>;

// At most 32 cells: the counts below fit 8 KiB of workgroup memory.
const MAX_CELLS: u32 = 32u;
const TILE_PIXELS: u32 = TILE_SIZE * TILE_SIZE;
// [cell][pixel in tile]: samples, then write positions.
var<workgroup> cell_counts: array<u32, 2048>;
var<workgroup> cell_starts: array<u32, MAX_CELLS>;

fn cell_of(s: Sample) -> u32 {
    return min(u32(s.t * f32(frame.time_cells)), frame.time_cells - 1u);
}

// Tile `tile`'s region: its cell offsets, then its sorted samples (the host sizes the buffer
// as tiles · (cells + 1 + 64 · chunk_spp)).
fn tile_order_base(tile: u32) -> u32 {
    return tile * (frame.time_cells + 1u + TILE_PIXELS * frame.chunk_spp);
}

// One workgroup per tile: a counting sort of the tile's chunk samples by cell, stable in
// (pixel, sample) order, so the order and the batches are deterministic.
@compute @workgroup_size(8, 8)
fn order_samples(@builtin(workgroup_id) wg: vec3<u32>,
                 @builtin(local_invocation_id) lid: vec3<u32>) {
    let slot = pixel_slot(workgroup_tile(wg), lid);
    let lp = lid.y * TILE_SIZE + lid.x;
    let cells = frame.time_cells;
    let spp = frame.chunk_spp;
    for (var c = 0u; c < cells; c++) {
        cell_counts[c * TILE_PIXELS + lp] = 0u;
    }
    if slot.valid {
        for (var k = 0u; k < spp; k++) {
            let s = sample_at(slot.px, slot.py, slot.table_base, frame.sample_offset + k);
            let cell = cell_of(s);
            sample_keys[slot.pixel * spp + k] = cell;
            cell_counts[cell * TILE_PIXELS + lp] += 1u;
        }
    }
    workgroupBarrier();
    // Invocation c: exclusive prefix over the pixels of cell c, and the cell's total.
    if lp < cells {
        var run = 0u;
        for (var p = 0u; p < TILE_PIXELS; p++) {
            let n = cell_counts[lp * TILE_PIXELS + p];
            cell_counts[lp * TILE_PIXELS + p] = run;
            run += n;
        }
        cell_starts[lp] = run;
    }
    workgroupBarrier();
    let base = tile_order_base(slot.tile);
    if lp == 0u {
        var run = 0u;
        var most = 0u;
        for (var c = 0u; c < cells; c++) {
            let n = cell_starts[c];
            sample_order[base + c] = run;
            cell_starts[c] = run;
            run += n;
            most = max(most, n);
        }
        sample_order[base + cells] = run;
        let parts = (most + CELL_LANES * BATCH - 1u) / (CELL_LANES * BATCH);
        atomicMax(&raster_groups[2], cells * parts);
    }
    workgroupBarrier();
    if slot.valid {
        let first = base + cells + 1u;
        for (var k = 0u; k < spp; k++) {
            let cell = sample_keys[slot.pixel * spp + k];
            let at = cell_starts[cell] + cell_counts[cell * TILE_PIXELS + lp];
            cell_counts[cell * TILE_PIXELS + lp] += 1u;
            sample_order[first + at] = (lp << 8u) | k;
        }
    }
}

// The ray of sorted entry `entry` of tile `wg`, with its sample index, slot and seed.
struct CellRay {
    ray: SampleRay,
    index: u32,
    at: u32,
    seed: u32,
}

fn cell_ray(wg: vec3<u32>, entry: u32) -> CellRay {
    let lp = entry >> 8u;
    let k = entry & 0xffu;
    let slot = pixel_slot(workgroup_tile(wg), vec3<u32>(lp % TILE_SIZE, lp / TILE_SIZE, 0u));
    let index = frame.sample_offset + k;
    var out: CellRay;
    out.ray = sample_ray(slot.px, slot.py, sample_at(slot.px, slot.py, slot.table_base, index));
    out.index = index;
    out.at = slot.pixel * frame.chunk_spp + k;
    out.seed = 0u;
    if TRANSPARENCY {
        out.seed = transparency_seed(slot.px, slot.py);
    }
    return out;
}

// Sorted entries [first, first + 4) of the batch at `order_at` with `count` live (the rays
// of the others repeat the batch's last sample, or with none live, its first slot).
fn cell_rays4(wg: vec3<u32>, order_at: u32, first: u32, count: u32) -> Rays4 {
    let last = max(count, 1u) - 1u;
    let a = cell_ray(wg, sample_order[order_at + min(first, last)]);
    let b = cell_ray(wg, sample_order[order_at + min(first + 1u, last)]);
    let c = cell_ray(wg, sample_order[order_at + min(first + 2u, last)]);
    let d = cell_ray(wg, sample_order[order_at + min(first + 3u, last)]);
    var r = pack4(a.ray, b.ray, c.ray, d.ray);
    r.index = vec4<u32>(a.index, b.index, c.index, d.index);
    r.at = vec4<u32>(a.at, b.at, c.at, d.at);
    r.seed = vec4<u32>(a.seed, b.seed, c.seed, d.seed);
    r.live = first + vec4<u32>(0u, 1u, 2u, 3u) < vec4<u32>(count);
    return r;
}

// One workgroup per tile, cell and part (workgroup z = part · cells + cell), one invocation
// per batch of BATCH of the cell's sorted samples; hit state and shading are per sample, as
// with pixel batches.
@compute @workgroup_size(CELL_LANES)
fn raster_cells(@builtin(workgroup_id) wg: vec3<u32>,
                @builtin(local_invocation_index) lane: u32) {
    init_lanes();
    load_materials();
    let xy = workgroup_tile(wg);
    let tile = xy.y * frame.tiles_x + xy.x;
    let cells = frame.time_cells;
    let cell = wg.z % cells;
    let base = tile_order_base(tile);
    let cell_begin = sample_order[base + cell];
    let cell_end = sample_order[base + cell + 1u];
    let part = cell_begin + (wg.z / cells) * CELL_LANES * BATCH;
    // A part past the cell's samples (the dispatch has as many as the fullest cell needs)
    // leaves as a whole; within a part, lanes past the cell's samples stay, with nothing
    // live: every lane shares the list's entries (`test_list`).
    if part >= cell_end {
        return;
    }
    let first = part + lane * BATCH;
    let count = select(0u, min(BATCH, cell_end - first), first < cell_end);
    let order_at = base + cells + 1u + first;
    let list = tile * cells + cell;
    let list_begin = tile_offsets[list];
    let list_len = tile_offsets[list + 1u] - list_begin;
    let begin = list_begin + min(work.list_begin, list_len);
    let end = list_begin + min(work.list_begin + work.list_count, list_len);
    let r0 = cell_rays4(wg, order_at, 0u, count);
    let r1 = cell_rays4(wg, order_at, 4u, count);
    let r2 = cell_rays4(wg, order_at, 8u, count);
    let r3 = cell_rays4(wg, order_at, 12u, count);
    var b0 = load_best(r0);
    var b1 = load_best(r1);
    var b2 = load_best(r2);
    var b3 = load_best(r3);
    // A cell's samples come from the whole tile, which its list's bounds already reach.
    let counts = test_list(begin, end, 0xffu, r0, r1, r2, r3, &b0, &b1, &b2, &b3);
    store_batch(r0, r1, r2, r3, b0, b1, b2, b3);
    count_tests(tile, counts);
}

// Shades the samples [work.sample_begin, + work.sample_count) of each pixel whose winner lies
// in this dispatch's triangle batch (the background with the first batch) from the hit state,
// and adds them to the pixel's chunk sum.
@compute @workgroup_size(8, 8)
fn shade_samples(@builtin(workgroup_id) wg: vec3<u32>,
                 @builtin(local_invocation_id) lid: vec3<u32>) {
    load_materials();
    let slot = pixel_slot(workgroup_tile(wg), lid);
    if !slot.valid {
        return;
    }
    let begin = min(work.sample_begin, frame.chunk_spp);
    let end = min(work.sample_begin + work.sample_count, frame.chunk_spp);
    var sum = vec3<f32>(0.0);
    // Tested at the end of a pass, as in `test_list`: one shading fewer per pixel.
    var k = begin;
    if k < end {
        loop {
            let at = slot.pixel * frame.chunk_spp + k;
            let id = hit_depth_ids[at].y;
            if id == NO_HIT {
                if work.id_base == 0u {
                    sum += frame.background.xyz;
                }
            } else if id >= work.id_base && id - work.id_base < work.id_count {
                // Only a texture's level of detail needs the sample's ray again.
                var ray = LensRay(vec3<f32>(0.0), vec3<f32>(0.0, 0.0, 1.0), 0.0);
                if TEXTURES {
                    let s = sample_ray(slot.px, slot.py,
                                       sample_at(slot.px, slot.py, slot.table_base,
                                                 frame.sample_offset + k));
                    ray = LensRay(vec3<f32>(s.origin, 0.0), vec3<f32>(s.dir, 1.0), s.t);
                }
                let b = bitcast<vec2<f32>>(hit_barycentrics[at]);
                sum += surface(id - work.id_base, b, ray).xyz;
            }
            if RECORD_IDS && work.id_base == 0u {
                sample_ids[slot.pixel * frame.spp + frame.sample_offset + k] = id;
            }
            k++;
            if k >= end {
                break;
            }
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
    let slot = pixel_slot(wg.xy, lid);
    if !slot.valid {
        return;
    }
    let index = frame.sample_offset + wg.z;
    dumped[slot.pixel * frame.chunk_spp + wg.z] = sample_at(slot.px, slot.py, slot.table_base,
                                                            index);
}
