// common: declarations shared by every stage. Keep in sync with src/gpu/layout.rs,
// src/scene/geometry.rs and src/sampling/mod.rs (checked by gpu_structs_match_wgsl_layout).

const TILE_SIZE: u32 = 8u;
const NO_HIT: u32 = 0xffffffffu;
const FAR_DEPTH: f32 = 3.40282347e38;

// TriSetup.flags
const FLAG_VISIBLE: u32 = 1u;
const FLAG_MOVING: u32 = 2u;
const FLAG_DEFOCUSED: u32 = 4u;
const FLAG_CROSSES_NEAR: u32 = 8u;

// Material.kind
const MATERIAL_SOLID: u32 = 0u;
const MATERIAL_GRADIENT: u32 = 1u;
const MATERIAL_CHECKER: u32 = 2u;
const MATERIAL_TEXTURE: u32 = 3u;

// Material.alpha_mode
const ALPHA_OPAQUE: u32 = 0u;
const ALPHA_MASK: u32 = 1u;
const ALPHA_BLEND: u32 = 2u;

// TextureRef.filter_mode and the two wrap fields of TextureRef.wrap
const FILTER_NEAREST: u32 = 0u;
const FILTER_BILINEAR: u32 = 1u;
const FILTER_TRILINEAR: u32 = 2u;
const WRAP_REPEAT: u32 = 0u;
const WRAP_CLAMP: u32 = 1u;
const WRAP_MIRROR: u32 = 2u;

// i mod n in [0, n), as ((i % n) + n) % n, for 1 ≤ n ≤ 2^16 (textures are at most 16384
// texels a side, twice that for a mirrored wrap) and every i. Without integer division:
// llvmpipe divides lane by lane (x86 has no vector division), which was most of a trilinear
// coverage lookup's cost. The f32 quotient's relative error is below 2^-21 (division, two
// conversions, a product), so one step leaves |r| ≤ n + 2^10, exact in f32, and the second
// step's quotient is off by at most one, which the selects mend. The quotient is clamped
// into i32 range (n = 1 at the extremes); products wrap, and the remainders they give fit.
fn floor_mod(i: i32, n: i32) -> i32 {
    let inv = 1.0 / f32(n);
    let r = i - n * i32(clamp(floor(f32(i) * inv), -2147483648.0, 2147483520.0));
    let s = r - n * i32(floor(f32(r) * inv));
    return s + select(0, n, s < 0) - select(0, n, s >= n);
}

fn floor_mod4(i: vec4<i32>, n: vec4<i32>) -> vec4<i32> {
    let inv = 1.0 / vec4<f32>(n);
    let q = clamp(floor(vec4<f32>(i) * inv), vec4<f32>(-2147483648.0), vec4<f32>(2147483520.0));
    let r = i - n * vec4<i32>(q);
    let s = r - n * vec4<i32>(floor(vec4<f32>(r) * inv));
    let zero = vec4<i32>(0);
    return s + select(zero, n, s < zero) - select(zero, n, s >= n);
}

// Triangle.flags
const TRIANGLE_COVERAGE: u32 = 1u;
const TRIANGLE_TEXTURE_COVERAGE: u32 = 2u;

struct Frame {
    width: u32,
    height: u32,
    tiles_x: u32,
    tiles_y: u32,
    // Samples per pixel of the whole render; the per-sample hit state holds chunk_spp.
    spp: u32,
    // First sample index and sample count of this dispatch (samples run in chunks).
    sample_offset: u32,
    chunk_spp: u32,
    // Hash seed of hashed samplers; tile width of table samplers.
    seed: u32,
    table_tile: u32,
    half_width: f32,
    half_height: f32,
    film_per_pixel: f32,
    focal_distance: f32,
    aperture: f32,
    near: f32,
    // Time cells (bin.wgsl, raster.wgsl `raster_cells`): the shutter in time_cells equal
    // intervals; 1 for pixel batches. Binning without cells also counts the entries
    // estimate_cells would give (0: not counted), so the host can decide without binning twice.
    time_cells: u32,
    estimate_cells: u32,
    // Workgroup row y works on tile row y · row_stride mod tiles_y (`tile_row`).
    row_stride: u32,
    // The eight culling cells of a tile (bin.wgsl `reached_cells`, raster.wgsl
    // `subgroup_cells`): 1 for 4×2-pixel blocks, 0 for pixel rows.
    cull_blocks: u32,
    _pad2: u32,
    background: vec4<f32>,
}

struct Triangle {
    open: array<vec4<f32>, 3>,
    close: array<vec4<f32>, 3>,
    uv: array<vec2<f32>, 3>,
    material: u32,
    flags: u32,
}

struct TextureRef {
    first_level: u32,
    levels: u32,
    filter_mode: u32,
    wrap: u32,
    scale: vec2<f32>,
    _pad: vec2<u32>,
}

struct Material {
    kind: u32,
    cells: u32,
    axis: u32,
    alpha_mode: u32,
    // rgb: colour or tint; w: coverage.
    a: vec4<f32>,
    b: vec4<f32>,
    texture: TextureRef,
    cutoff: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

struct TextureLevel {
    offset: u32,
    width: u32,
    height: u32,
    opaque: u32,
}

struct Sample {
    x: f32,
    y: f32,
    t: f32,
    alpha: f32,
    lens: vec2<f32>,
    // (u, v) before the concentric map.
    square: vec2<f32>,
}

// Time slabs of the shutter with their own pinhole bounds (`slab_texel`).
const TIME_SLABS: u32 = 4u;

// A batch's triangles live in a 2-D texture (the host's bytes, written to it directly):
// every pass fetches them from it, as llvmpipe's texel fetches cost about a
// twelfth of its storage loads, which run lane by lane (`strata bench --device-costs`).
// Texel k of triangle i is its bytes 16k … 16k + 15 (TRIANGLE_TEXELS of them: open corners
// 0–2, close corners 3–5, texture coordinates 6 and 7, then material and flags in 7's z and
// w), at (t mod TRIANGLE_TEXTURE_WIDTH, t / TRIANGLE_TEXTURE_WIDTH) with
// t = i · TRIANGLE_TEXELS + k.
const TRIANGLE_TEXELS: u32 = 8u;
const TRIANGLE_TEXTURE_WIDTH: u32 = 4096u;

// Texel i of a texture that holds a table `width` texels a row.
fn row_texel(i: u32, width: u32) -> vec2<u32> {
    return vec2<u32>(i % width, i / width);
}

fn triangle_texel(i: u32, k: u32) -> vec2<u32> {
    return row_texel(i * TRIANGLE_TEXELS + k, TRIANGLE_TEXTURE_WIDTH);
}

// A batch's tile lists live in a 2-D texture too (bin.wgsl `bin_scatter` writes it, the
// raster fetches from it), for the same reason as its triangles: list entry j is texel
// (j mod LIST_TEXTURE_WIDTH, j / LIST_TEXTURE_WIDTH).
const LIST_TEXTURE_WIDTH: u32 = 4096u;

fn list_texel(j: u32) -> vec2<u32> {
    return row_texel(j, LIST_TEXTURE_WIDTH);
}

// The frame's material textures, every mip level of each row by row (TextureLevel.offset),
// live in one 2-D texture as well: texel i of that table is texel
// (i mod IMAGE_TEXTURE_WIDTH, i / IMAGE_TEXTURE_WIDTH). Filtering stays by hand
// (material.wgsl), so every device filters alike.
const IMAGE_TEXTURE_WIDTH: u32 = 4096u;

fn image_texel(i: u32) -> vec2<u32> {
    return row_texel(i, IMAGE_TEXTURE_WIDTH);
}

// A table sampler's samples (`Sample`, eight words) live in a 2-D texture too, for the same
// reason: sample i is texels 2i and 2i + 1 (`sample_texel(i, 0 or 1)`) of a table
// SAMPLE_TEXTURE_WIDTH texels a row. From a storage buffer, whose loads llvmpipe runs lane
// by lane, they cost a table sampler's frame ≈ 16 ns a sample more than a hashed one's.
const SAMPLE_TEXTURE_WIDTH: u32 = 4096u;

fn sample_texel(i: u32, k: u32) -> vec2<u32> {
    return row_texel(i * 2u + k, SAMPLE_TEXTURE_WIDTH);
}

// So do the frame's materials (`Material`, six texels each: texel k of material i is texel
// 6i + k) and its textures' mip levels (`TextureLevel`, one texel each), each table
// TABLE_TEXTURE_WIDTH texels a row: shading loads a material per sample of a frame of
// several, and a texture lookup up to four levels.
const MATERIAL_TEXELS: u32 = 6u;
const TABLE_TEXTURE_WIDTH: u32 = 4096u;

fn table_texel(i: u32) -> vec2<u32> {
    return row_texel(i, TABLE_TEXTURE_WIDTH);
}

// A tile-list entry (bin.wgsl): the triangle's id within its batch in the low 24 bits (a
// frame holds at most 2^24 triangles, src/gpu/plan.rs), and above them the tile's culling
// cells its whole-shutter bounds reach, bit c for cell c (`Frame.cull_blocks`: pixel row c,
// or the 4×2-pixel block at column half c % 2 and row pair c / 2; never none: the tile is
// one they reach).
fn entry_id(entry: u32) -> u32 {
    return entry & 0xffffffu;
}

fn entry_cells(entry: u32) -> u32 {
    return entry >> 24u;
}

// Written by setup only for frames whose raster rejects samples by them (raster.wgsl
// `SAMPLE_BOUNDS`; setup.wgsl `SLABS`): per time slab k, the pinhole-projection bounds for t
// in [k/4, (k+1)/4], with slack (min x, min y, max x, max y), texel k of triangle i's
// TIME_SLABS in an rgba32float table TABLE_TEXTURE_WIDTH texels a row. A texture, as the
// corners are: from a storage buffer, whose loads llvmpipe runs lane by lane, their sixteen
// words an entry cost the 131 k-triangle grid in motion and defocus ≈ 2.6 s of its raster.
// Kept apart from TriSetup so that other frames neither compute nor store them.
fn slab_texel(i: u32, k: u32) -> vec2<u32> {
    return table_texel(i * TIME_SLABS + k);
}

// Written by setup: conservative raster-space bounds over the shutter and lens.
struct TriSetup {
    // Over the whole shutter and lens, for binning: min x, min y, max x, max y in pixels.
    bounds: vec4<f32>,
    // First and last tile, inclusive: x0, y0, x1, y1.
    tiles: vec4<u32>,
    // Signed circle of confusion in pixels per unit lens offset, min and max over the
    // corners: a sample at lens point l sees the triangle shifted by −l·c, c in this range.
    coc: vec2<f32>,
    flags: u32,
    _pad: u32,
}

// One dispatch's share of the work (group 1): every loop of an invocation is bounded by
// these counts, which the host sizes below the device's loop budget (src/gpu/plan.rs).
struct Pass {
    // The triangle batch: global id of its first triangle and its triangle count.
    id_base: u32,
    id_count: u32,
    // raster: the part of each tile's list this dispatch tests.
    list_begin: u32,
    list_count: u32,
    // shade: the chunk samples this dispatch shades.
    sample_begin: u32,
    sample_count: u32,
    // bin: tile rows per invocation (workgroup y picks which rows).
    rows: u32,
    // 1 on the first dispatch of a chunk that writes the state it then accumulates into.
    fresh: u32,
}

// A pixel's running colour total as a compensated f32 pair: Neumaier's variant of Kahan
// summation, whose sum + compensation carries about twice f32's precision, so 16384 spp in
// many chunks keep ~1e-7 relative accuracy (resolve.wgsl, raster.wgsl `store_pixel`).
struct Compensated {
    sum: vec4<f32>,
    compensation: vec4<f32>,
}

fn add_compensated(total: Compensated, x: vec4<f32>) -> Compensated {
    let sum = total.sum + x;
    // Whichever addend is larger lost no bits; the rounding error of the other is exact.
    let big = abs(total.sum) >= abs(x);
    let error = select((x - sum) + total.sum, (total.sum - sum) + x, big);
    return Compensated(sum, total.compensation + error);
}

// pcg4d (Jarzynski & Olano 2020); mirrored in src/sampling/hash.rs.
fn pcg4d(input: vec4<u32>) -> vec4<u32> {
    var v = input * 1664525u + 1013904223u;
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    v = v ^ (v >> vec4<u32>(16u));
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    return v;
}

fn unit_float(h: u32) -> f32 {
    return f32(h >> 8u) * (1.0 / 16777216.0);
}

// Concentric square-to-disk map (Shirley & Chiu), study §3.8, in integer arithmetic so
// that every device gives the CPU's lens points bit for bit (sin, cos and division may
// differ in their last bits between devices; integer ops, f32 estimates corrected exactly,
// and one f32 product of exactly representable values do not). Mirrored in
// src/sampling/disk.rs.

// floor(a * b / 2^30) for a, b <= 2^30, from 16-bit limbs (WGSL has no 64-bit integers).
fn mul_q30(a: u32, b: u32) -> u32 {
    let a1 = a >> 16u;
    let a0 = a & 0xffffu;
    let b1 = b >> 16u;
    let b0 = b & 0xffffu;
    let hi = a1 * b1;
    let mid = a1 * b0 + a0 * b1;
    let lo = a0 * b0;
    return hi * 4u + (mid >> 14u) + (((mid & 0x3fffu) + (lo >> 16u)) >> 14u);
}

// floor(n * 2^24 / d) for n <= d <= 2^23. CPUs have no vector integer division (llvmpipe
// divides lane by lane), so the quotient comes from an f32 reciprocal: with Vulkan's 2.5 ulp
// it is within 6 of the floor, so the remainder n·2^24 − q·d is below 2^26 in magnitude and
// exact in wrapping u32 arithmetic read as i32; one f32 step takes it to within one of the
// floor and one exact step each way finishes. src/sampling/disk.rs checks these steps with
// the reciprocal 3 ulps off. (The centre, d = 0, is the caller's.)
fn ratio_q24(n: u32, d: u32) -> u32 {
    let inv = 1.0 / f32(max(d, 1u));
    var q = u32(f32(n) * inv * 16777216.0);
    var r = bitcast<i32>((n << 24u) - q * d);
    let c = i32(floor(f32(r) * inv));
    q = bitcast<u32>(bitcast<i32>(q) + c);
    r -= c * i32(d);
    let low = r < 0;
    q -= select(0u, 1u, low);
    r += select(0, i32(d), low);
    q += select(0u, 1u, r >= i32(d));
    return q;
}

// Minimax polynomials in s = x² (src/sampling/disk.rs COS_Q30, SIN_Q30): every bracket is
// positive, so unsigned 2.30 fixed point holds each step.
fn horner_q30(s: u32, c: vec4<u32>) -> u32 {
    var y = c.z - mul_q30(s, c.w);
    y = c.y - mul_q30(s, y);
    return c.x - mul_q30(s, y);
}

fn q30_to_f32(v: u32) -> f32 {
    return f32((v + 32u) >> 6u) * (1.0 / 16777216.0);
}

// cos and sin of pi/4 * x for x = x_q24 / 2^24 in [0, 1], rounded to 24 bits.
fn cos_sin(x_q24: u32) -> vec2<f32> {
    let x = x_q24 << 6u;
    let s = mul_q30(x, x);
    let c = horner_q30(s, vec4<u32>(1073741794u, 331168021u, 17018717u, 342395u));
    let sine = mul_q30(x, horner_q30(s, vec4<u32>(843314854u, 86699750u, 2673625u, 38606u)));
    return vec2<f32>(q30_to_f32(c), q30_to_f32(sine));
}

// The map of (u, v) = (hu >> 8, hv >> 8) / 2^24, the top 24 bits of two hash values.
// Branch-free (a CPU Vulkan runs both sides of a branch): the octant pair picks the operands
// of one cos_sin and where its results go.
fn concentric_disk_bits(hu: u32, hv: u32) -> vec2<f32> {
    // 2u − 1 and 2v − 1 in units of 2^-23.
    let a = i32(hu >> 8u) - 8388608;
    let b = i32(hv >> 8u) - 8388608;
    let scale = 1.0 / 8388608.0;
    let ua = u32(abs(a));
    let ub = u32(abs(b));
    // The sign of the ratio b/a (or a/b), which the sine takes.
    let negative = (a < 0) != (b < 0);
    let a_major = ua > ub;
    let cs = cos_sin(ratio_q24(min(ua, ub), max(ua, ub)));
    let r = f32(select(b, a, a_major)) * scale;
    let sine = r * select(cs.y, -cs.y, negative);
    let p = select(vec2<f32>(sine, r * cs.x), vec2<f32>(r * cs.x, sine), a_major);
    // The centre (where the ratio is 0 / 0).
    return select(p, vec2<f32>(0.0), (a | b) == 0);
}

// The `random` sampler: independent hash values per dimension; mirrored in src/sampling/mod.rs.
fn random_sample(px: u32, py: u32, index: u32, seed: u32) -> Sample {
    let h0 = pcg4d(vec4<u32>(px, py, index, seed));
    let h1 = pcg4d(vec4<u32>(px, py, index, seed ^ 0x9e3779b9u));
    var s: Sample;
    s.x = unit_float(h0.x);
    s.y = unit_float(h0.y);
    s.t = unit_float(h0.z);
    s.alpha = unit_float(h1.y);
    s.lens = concentric_disk_bits(h0.w, h1.x);
    s.square = vec2<f32>(unit_float(h0.w), unit_float(h1.x));
    return s;
}

// lowbias32 finaliser; mirrored in src/sampling/sobol.rs.
fn hash_u32(input: u32) -> u32 {
    var x = input;
    x ^= x >> 16u;
    x *= 0x7feb352du;
    x ^= x >> 15u;
    x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

fn laine_karras(input: u32, seed: u32) -> u32 {
    var x = input + seed;
    x ^= x * 0x6c50b47cu;
    x ^= x * 0xb82f1e52u;
    x ^= x * 0xc7afe638u;
    x ^= x * 0x8d22f6e6u;
    return x;
}

// Hash-based Owen scrambling (Burley 2020).
fn owen_scramble(x: u32, seed: u32) -> u32 {
    return reverseBits(laine_karras(reverseBits(x), seed));
}

// Sobol' dimension 2 of `index` (dimension 1 is bit reversal); src/sampling/sobol_owen.rs
// multiplies by its direction numbers (Joe & Kuo) instead. Direction number k has bit 31 − j
// set exactly where j's bits are a subset of k's (Pascal's triangle mod 2, Lucas), so bit
// 31 − j of the product is the parity of the index's bits at the supersets of j: a superset
// transform in five shifts. A loop over the index's 32 bits with a table lookup each, three
// times per sample, was most of a sobol-owen billboard's raster on llvmpipe (02 at 16 spp:
// 1036 → 394 ms).
fn sobol_dim1_bits(index: u32) -> u32 {
    var w = index;
    w ^= (w >> 1u) & 0x55555555u;
    w ^= (w >> 2u) & 0x33333333u;
    w ^= (w >> 4u) & 0x0f0f0f0fu;
    w ^= (w >> 8u) & 0x00ff00ffu;
    w ^= (w >> 16u) & 0x0000ffffu;
    return reverseBits(w);
}

fn sobol_owen_group(index: u32, pixel_seed: u32, group: u32) -> vec2<u32> {
    let seed = hash_u32(pixel_seed ^ (group * 0x9e3779b9u));
    let shuffled = owen_scramble(index, seed);
    return vec2<u32>(owen_scramble(reverseBits(shuffled), hash_u32(seed ^ 0x68bc21ebu)),
                     owen_scramble(sobol_dim1_bits(shuffled), hash_u32(seed ^ 0x02e5be93u)));
}

// The `sobol-owen` sampler; mirrored in src/sampling/sobol_owen.rs.
fn sobol_owen_sample(px: u32, py: u32, index: u32, seed: u32) -> Sample {
    let pixel_seed = hash_u32(px ^ hash_u32(py ^ hash_u32(seed)));
    let xy = sobol_owen_group(index, pixel_seed, 0u);
    let ta = sobol_owen_group(index, pixel_seed, 1u);
    let uv = sobol_owen_group(index, pixel_seed, 2u);
    var s: Sample;
    s.x = unit_float(xy.x);
    s.y = unit_float(xy.y);
    s.t = unit_float(ta.x);
    s.alpha = unit_float(ta.y);
    s.square = vec2<f32>(unit_float(uv.x), unit_float(uv.y));
    s.lens = concentric_disk_bits(uv.x, uv.y);
    return s;
}
