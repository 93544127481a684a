// common: declarations shared by every stage. Keep in sync with src/gpu/layout.rs,
// src/scene/geometry.rs and src/sampling/mod.rs (checked by gpu_structs_match_wgsl_layout).

const TILE_SIZE: u32 = 16u;
const NO_HIT: u32 = 0xffffffffu;
const FAR_DEPTH: f32 = 3.40282347e38;
const QUARTER_PI: f32 = 0.78539816339744830962;

// TriSetup.flags
const FLAG_VISIBLE: u32 = 1u;
const FLAG_MOVING: u32 = 2u;
const FLAG_DEFOCUSED: u32 = 4u;
const FLAG_CROSSES_NEAR: u32 = 8u;

// Material.kind
const MATERIAL_SOLID: u32 = 0u;
const MATERIAL_GRADIENT: u32 = 1u;
const MATERIAL_CHECKER: u32 = 2u;

struct Frame {
    width: u32,
    height: u32,
    tiles_x: u32,
    tiles_y: u32,
    triangle_count: u32,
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
    background: vec4<f32>,
}

struct Triangle {
    open: array<vec4<f32>, 3>,
    close: array<vec4<f32>, 3>,
    uv: array<vec2<f32>, 3>,
    material: u32,
    _pad: u32,
}

struct Material {
    kind: u32,
    cells: u32,
    axis: u32,
    _pad: u32,
    a: vec4<f32>,
    b: vec4<f32>,
}

struct Sample {
    x: f32,
    y: f32,
    t: f32,
    alpha: f32,
    lens: vec2<f32>,
    _pad: vec2<f32>,
}

// Written by setup: conservative raster-space bounds over the shutter and lens.
struct TriSetup {
    // min x, min y, max x, max y in pixels.
    bounds: vec4<f32>,
    // First and last tile, inclusive: x0, y0, x1, y1.
    tiles: vec4<u32>,
    flags: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Written by raster for every pixel and chunk: the sum of the chunk's sample colours.
struct PixelOut {
    sum: vec4<f32>,
    tests: u32,
    hits: u32,
    _pad0: u32,
    _pad1: u32,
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

// Concentric square-to-disk map (Shirley & Chiu), study §3.8; mirrored in src/sampling/disk.rs.
fn concentric_disk(u: f32, v: f32) -> vec2<f32> {
    let a = 2.0 * u - 1.0;
    let b = 2.0 * v - 1.0;
    if a == 0.0 && b == 0.0 {
        return vec2<f32>(0.0);
    }
    var r: f32;
    var phi: f32;
    if abs(a) > abs(b) {
        r = a;
        phi = QUARTER_PI * (b / a);
    } else {
        r = b;
        phi = 2.0 * QUARTER_PI - QUARTER_PI * (a / b);
    }
    return vec2<f32>(r * cos(phi), r * sin(phi));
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
    s.lens = concentric_disk(unit_float(h0.w), unit_float(h1.x));
    return s;
}
