// material: what a hit looks like (colour) and how much of it is there (coverage), for the
// raster and shade entry points; the oracle's own version is src/cpu/material.rs (f64).
// Textures are filtered here by hand from a table of levels and one texture of texels (so
// every device filters alike, and the binding count stays two however many textures a scene
// has).

// Specialisation (src/gpu/pipelines.rs): bit k set when the frame has a material of kind k
// (MATERIAL_*), and a texture filtered by mode k (FILTER_*). A CPU Vulkan runs every branch
// under a lane mask, so the kinds and filters a frame lacks are compiled out.
override MATERIAL_KINDS: u32 = 15u;
override TEXTURE_FILTERS: u32 = 7u;

// Derived from the bit sets: overrides rather than functions, so that the host resolves them
// and drops what they rule out (src/gpu/specialise.rs decides `if`s on constants only).
override HAS_GRADIENT: bool = (MATERIAL_KINDS & (1u << MATERIAL_GRADIENT)) != 0u;
override HAS_CHECKER: bool = (MATERIAL_KINDS & (1u << MATERIAL_CHECKER)) != 0u;
override HAS_TEXTURE: bool = (MATERIAL_KINDS & (1u << MATERIAL_TEXTURE)) != 0u;
override HAS_NEAREST: bool = (TEXTURE_FILTERS & (1u << FILTER_NEAREST)) != 0u;
override HAS_BILINEAR: bool = (TEXTURE_FILTERS & (1u << FILTER_BILINEAR)) != 0u;
override HAS_TRILINEAR: bool = (TEXTURE_FILTERS & (1u << FILTER_TRILINEAR)) != 0u;
// The frame has one material: every hit reads material 0, loaded once per invocation.
override ONE_MATERIAL: bool = false;

// With ONE_MATERIAL, material 0, loaded by `load_materials` at an entry point's start, where
// every lane runs: llvmpipe loads even a constant address lane by lane inside a branch that
// some lanes skip (a sample that hit nothing), but once for all lanes outside.
var<private> material0: Material;

fn load_materials() {
    if ONE_MATERIAL {
        material0 = material_load(0u);
    }
}

// The material of triangle `local`.
fn material_at(local: u32) -> Material {
    if ONE_MATERIAL {
        return material0;
    }
    return material_load(triangle_load(local, 7u).z);
}

// Material i from its six texels, field by field as `Material` lays them out.
fn material_load(i: u32) -> Material {
    let at = i * MATERIAL_TEXELS;
    let head = textureLoad(material_texels, table_texel(at), 0);
    let tex = textureLoad(material_texels, table_texel(at + 3u), 0);
    let scale = textureLoad(material_texels, table_texel(at + 4u), 0);
    var m: Material;
    m.kind = head.x;
    m.cells = head.y;
    m.axis = head.z;
    m.alpha_mode = head.w;
    m.a = bitcast<vec4<f32>>(textureLoad(material_texels, table_texel(at + 1u), 0));
    m.b = bitcast<vec4<f32>>(textureLoad(material_texels, table_texel(at + 2u), 0));
    m.texture.first_level = tex.x;
    m.texture.levels = tex.y;
    m.texture.filter_mode = tex.z;
    m.texture.wrap = tex.w;
    m.texture.scale = bitcast<vec2<f32>>(scale.xy);
    m.cutoff = bitcast<f32>(textureLoad(material_texels, table_texel(at + 5u), 0).x);
    return m;
}

// Mip levels of every texture (common.wgsl `table_texel`), and their linear RGBA texels row
// by row (`image_texel`): both fetched from textures, as a coverage lookup makes 32 fetches
// and up to four level loads, and llvmpipe's texel fetches cost about a twelfth of its
// storage loads.
@group(0) @binding(13) var level_texels: texture_2d<u32>;
@group(0) @binding(14) var texels: texture_2d<f32>;

// Mip level i (common.wgsl `table_texel`).
fn texture_level(i: u32) -> TextureLevel {
    let t = textureLoad(level_texels, table_texel(i), 0);
    return TextureLevel(t.x, t.y, t.z, t.w);
}

fn image_fetch(i: u32) -> vec4<f32> {
    return textureLoad(texels, image_texel(i), 0);
}

// A sample's ray before any axis permutation: origin on the lens (z = 0), direction with
// z = 1, and its time.
struct LensRay {
    origin: vec3<f32>,
    dir: vec3<f32>,
    t: f32,
}

fn wrap_texel(i: i32, n: i32, mode: u32) -> i32 {
    if mode == WRAP_CLAMP {
        return clamp(i, 0, n - 1);
    }
    if mode == WRAP_MIRROR {
        let m = floor_mod(i, 2 * n);
        return select(2 * n - 1 - m, m, m < n);
    }
    return floor_mod(i, n);
}

fn texel_at(level: TextureLevel, x: i32, y: i32, wrap: u32) -> vec4<f32> {
    let w = i32(level.width);
    let h = i32(level.height);
    let tx = wrap_texel(x, w, wrap & 15u);
    let ty = wrap_texel(y, h, (wrap >> 4u) & 15u);
    return image_fetch(level.offset + u32(ty) * level.width + u32(tx));
}

// Bilinear between the four texel centres around st (texture coordinates, texel units
// of this level are st · size).
fn bilinear(level: TextureLevel, st: vec2<f32>, wrap: u32) -> vec4<f32> {
    let p = st * vec2<f32>(f32(level.width), f32(level.height)) - 0.5;
    let base = floor(p);
    let f = p - base;
    let x = i32(base.x);
    let y = i32(base.y);
    let top = mix(texel_at(level, x, y, wrap), texel_at(level, x + 1, y, wrap), f.x);
    let bottom = mix(texel_at(level, x, y + 1, wrap), texel_at(level, x + 1, y + 1, wrap), f.x);
    return mix(top, bottom, f.y);
}

// The texture at st with level of detail `lod` (log2 of the footprint in level-0 texels).
fn sample_texture(tex: TextureRef, st: vec2<f32>, lod: f32) -> vec4<f32> {
    let level0 = texture_level(tex.first_level);
    if HAS_NEAREST && tex.filter_mode == FILTER_NEAREST {
        let p = floor(st * vec2<f32>(f32(level0.width), f32(level0.height)));
        return texel_at(level0, i32(p.x), i32(p.y), tex.wrap);
    }
    if HAS_BILINEAR && tex.filter_mode == FILTER_BILINEAR {
        return bilinear(level0, st, tex.wrap);
    }
    if !HAS_TRILINEAR {
        return vec4<f32>(0.0);
    }
    let l = clamp(lod, 0.0, f32(tex.levels - 1u));
    let l0 = u32(floor(l));
    let l1 = min(l0 + 1u, tex.levels - 1u);
    let a = bilinear(texture_level(tex.first_level + l0), st, tex.wrap);
    let b = bilinear(texture_level(tex.first_level + l1), st, tex.wrap);
    return mix(a, b, l - f32(l0));
}

// A triangle's texture coordinates per vertex.
struct TriangleUvs {
    uv0: vec2<f32>,
    uv1: vec2<f32>,
    uv2: vec2<f32>,
}

// Those of batch triangle `local`, from its texels 6 and 7 (common.wgsl `triangle_texel`).
fn triangle_uvs(local: u32) -> TriangleUvs {
    let uv01 = bitcast<vec4<f32>>(triangle_load(local, 6u));
    return TriangleUvs(uv01.xy, uv01.zw, bitcast<vec2<f32>>(triangle_load(local, 7u).xy));
}

// A triangle's vertices at time t (camera space).
struct Vertices {
    p0: vec3<f32>,
    p1: vec3<f32>,
    p2: vec3<f32>,
}

fn vertices_at(local: u32, t: f32) -> Vertices {
    let a0 = corner(triangle_load(local, 0u)).xyz;
    let a1 = corner(triangle_load(local, 1u)).xyz;
    let a2 = corner(triangle_load(local, 2u)).xyz;
    if !MOTION {
        return Vertices(a0, a1, a2);
    }
    let b0 = corner(triangle_load(local, 3u)).xyz;
    let b1 = corner(triangle_load(local, 4u)).xyz;
    let b2 = corner(triangle_load(local, 5u)).xyz;
    return Vertices(a0 + t * (b0 - a0), a1 + t * (b1 - a1), a2 + t * (b2 - a2));
}

// Level of detail at a hit: log2 of the texture footprint of one pixel, from the analytic
// derivatives of the barycentrics with respect to the raster position for rays from the
// same lens point at the same time. With c_i = (p_j − o) × (p_k − o) and C = Σ c_i,
// b_i = D·c_i / D·C, and dD/dx = (film_per_pixel, 0, 0), so
// ∂b_i/∂x = film_per_pixel · (c_i.x − b_i C.x) / D·C (and y alike).
fn texture_lod(local: u32, tex: TextureRef, bary: vec3<f32>, ray: LensRay) -> f32 {
    let v = vertices_at(local, ray.t);
    let r0 = v.p0 - ray.origin;
    let r1 = v.p1 - ray.origin;
    let r2 = v.p2 - ray.origin;
    let c0 = cross(r1, r2);
    let c1 = cross(r2, r0);
    let c2 = cross(r0, r1);
    let c = c0 + c1 + c2;
    let scale = frame.film_per_pixel / dot(ray.dir, c);
    let dbx = (vec3<f32>(c0.x, c1.x, c2.x) - bary * c.x) * scale;
    let dby = (vec3<f32>(c0.y, c1.y, c2.y) - bary * c.y) * scale;
    let uvs = triangle_uvs(local);
    let uv0 = uvs.uv0;
    let uv1 = uvs.uv1;
    let uv2 = uvs.uv2;
    let level0 = texture_level(tex.first_level);
    let size = vec2<f32>(f32(level0.width), f32(level0.height)) * tex.scale;
    let dx = (dbx.x * uv0 + dbx.y * uv1 + dbx.z * uv2) * size;
    let dy = (dby.x * uv0 + dby.y * uv1 + dby.z * uv2) * size;
    return log2(max(max(length(dx), length(dy)), 1e-30));
}

// Colour (rgb) and coverage (w) of triangle `local` at barycentrics (1 − b.x − b.y, b.x,
// b.y) seen by `ray` (the ray matters only for a texture's level of detail).
fn surface(local: u32, b: vec2<f32>, ray: LensRay) -> vec4<f32> {
    let uvs = triangle_uvs(local);
    let uv = surface_uv(b, uvs.uv0, uvs.uv1, uvs.uv2);
    return surface_at(local, b, uv, ray);
}

// The texture coordinates at barycentrics b of a triangle with vertex coordinates uv0 … uv2
// (the raster computes them at each hit it keeps, from the list entry it shares).
fn surface_uv(b: vec2<f32>, uv0: vec2<f32>, uv1: vec2<f32>, uv2: vec2<f32>) -> vec2<f32> {
    let b0 = 1.0 - b.x - b.y;
    return vec2<f32>(b0 * uv0.x + b.x * uv1.x + b.y * uv2.x,
                     b0 * uv0.y + b.x * uv1.y + b.y * uv2.y);
}

// `surface` with the texture coordinates at the hit already known.
fn surface_at(local: u32, b: vec2<f32>, uv: vec2<f32>, ray: LensRay) -> vec4<f32> {
    let bary = vec3<f32>(1.0 - b.x - b.y, b.x, b.y);
    let m = material_at(local);
    let u = uv.x;
    let v = uv.y;
    if TEXTURES && HAS_TEXTURE && m.kind == MATERIAL_TEXTURE {
        var lod = 0.0;
        if HAS_TRILINEAR && m.texture.filter_mode == FILTER_TRILINEAR {
            lod = texture_lod(local, m.texture, bary, ray);
        }
        let texel = sample_texture(m.texture, vec2<f32>(u, v) * m.texture.scale, lod);
        return vec4<f32>(m.a.xyz * texel.xyz, m.a.w * texel.w);
    }
    if HAS_GRADIENT && m.kind == MATERIAL_GRADIENT {
        var w = v;
        if m.axis == 0u {
            w = u;
        }
        w = clamp(w, 0.0, 1.0);
        return vec4<f32>(m.a.x + (m.b.x - m.a.x) * w, m.a.y + (m.b.y - m.a.y) * w,
                         m.a.z + (m.b.z - m.a.z) * w, m.a.w);
    }
    if HAS_CHECKER && m.kind == MATERIAL_CHECKER {
        let cells = f32(m.cells);
        let parity = (i32(floor(u * cells)) + i32(floor(v * cells))) & 1;
        if parity == 0 {
            return m.a;
        }
        return vec4<f32>(m.b.xyz, m.a.w);
    }
    return m.a;
}

// Kensler's hash-based permutation of [0, 2^m) ("Correlated Multi-Jittered Sampling", 2013,
// the power-of-two case, which needs no cycle walking): every step is a bijection of the
// low m bits. `mask` = 2^m − 1.
fn permute4(index: vec4<u32>, mask: u32, p: vec4<u32>) -> vec4<u32> {
    let w = vec4<u32>(mask);
    var i = index;
    i ^= p;
    i *= 0xe170893du;
    i ^= p >> vec4<u32>(16u);
    i ^= (i & w) >> vec4<u32>(4u);
    i ^= p >> vec4<u32>(8u);
    i *= 0x0929eb3fu;
    i ^= p >> vec4<u32>(23u);
    i ^= (i & w) >> vec4<u32>(1u);
    i *= vec4<u32>(1u) | (p >> vec4<u32>(27u));
    i *= 0x6935fa69u;
    i ^= (i & w) >> vec4<u32>(11u);
    i *= 0x74dcb303u;
    i ^= (i & w) >> vec4<u32>(2u);
    i *= 0x9e501cc3u;
    i ^= (i & w) >> vec4<u32>(2u);
    i *= 0xc860a3dfu;
    i &= w;
    i ^= i >> vec4<u32>(5u);
    return (i + p) & w;
}

// Strata of the thresholds: spp rounded up to a power of two.
fn threshold_strata() -> u32 {
    if frame.spp <= 1u {
        return 1u;
    }
    return 1u << (32u - countLeadingZeros(frame.spp - 1u));
}

// The raster's coverage lookups: four hits at once, vectorised, with the triangle's data
// loaded once (on a CPU Vulkan every load is a per-lane gather, and every branch runs).

fn wrap_texel4(i: vec4<i32>, n: vec4<i32>, mode: u32) -> vec4<i32> {
    if mode == WRAP_CLAMP {
        return clamp(i, vec4<i32>(0), n - 1);
    }
    if mode == WRAP_MIRROR {
        let m = floor_mod4(i, 2 * n);
        return select(2 * n - 1 - m, m, m < n);
    }
    return floor_mod4(i, n);
}

// Alpha of texel (x, y) of four levels (one per sample).
fn texel_alpha4(offset: vec4<u32>, size: vec4<i32>, height: vec4<i32>, x: vec4<i32>,
                y: vec4<i32>, wrap: u32) -> vec4<f32> {
    let tx = vec4<u32>(wrap_texel4(x, size, wrap & 15u));
    let ty = vec4<u32>(wrap_texel4(y, height, (wrap >> 4u) & 15u));
    let at = offset + ty * vec4<u32>(size) + tx;
    return vec4<f32>(image_fetch(at.x).w, image_fetch(at.y).w, image_fetch(at.z).w,
                     image_fetch(at.w).w);
}

// Bilinear alpha of four samples at (s, t), each on its own level `level`.
fn bilinear_alpha4(level: vec4<u32>, s: vec4<f32>, t: vec4<f32>, wrap: u32) -> vec4<f32> {
    // The four samples of a group mostly share a level: the others load theirs only where
    // it differs (llvmpipe's loads run lane by lane and skip the lanes a branch leaves out).
    let l0 = texture_level(level.x);
    var l1 = l0;
    var l2 = l0;
    var l3 = l0;
    if level.y != level.x {
        l1 = texture_level(level.y);
    }
    if level.z != level.x {
        l2 = texture_level(level.z);
    }
    if level.w != level.x {
        l3 = texture_level(level.w);
    }
    let offset = vec4<u32>(l0.offset, l1.offset, l2.offset, l3.offset);
    let w = vec4<u32>(l0.width, l1.width, l2.width, l3.width);
    let h = vec4<u32>(l0.height, l1.height, l2.height, l3.height);
    let px = s * vec4<f32>(w) - 0.5;
    let py = t * vec4<f32>(h) - 0.5;
    let bx = floor(px);
    let by = floor(py);
    let fx = px - bx;
    let fy = py - by;
    let x = vec4<i32>(bx);
    let y = vec4<i32>(by);
    let wi = vec4<i32>(w);
    let hi = vec4<i32>(h);
    let one = vec4<i32>(1);
    let top = mix(texel_alpha4(offset, wi, hi, x, y, wrap),
                  texel_alpha4(offset, wi, hi, x + one, y, wrap), fx);
    let bottom = mix(texel_alpha4(offset, wi, hi, x, y + one, wrap),
                     texel_alpha4(offset, wi, hi, x + one, y + one, wrap), fx);
    return mix(top, bottom, fy);
}

// A triangle's coverage as the raster needs it, loaded once per list entry (field by field:
// each load is a gather on a CPU Vulkan).
struct Cover {
    mode: u32,
    cutoff: f32,
    opacity: f32,
    tex: TextureRef,
    uv0: vec2<f32>,
    uv1: vec2<f32>,
    uv2: vec2<f32>,
    level0: TextureLevel,
}

fn load_cover(local: u32) -> Cover {
    let m = material_at(local);
    var c: Cover;
    c.mode = m.alpha_mode;
    c.cutoff = m.cutoff;
    c.opacity = m.a.w;
    if TEXTURES {
        c.tex = m.texture;
        let uvs = triangle_uvs(local);
        c.uv0 = uvs.uv0;
        c.uv1 = uvs.uv1;
        c.uv2 = uvs.uv2;
        c.level0 = texture_level(c.tex.first_level);
    }
    return c;
}

// Coverage of four hits on a textured triangle (its `Cover`) at barycentrics (b1, b2): the
// vertices (x, y, z per vertex, at each sample's time) and the rays' origins (ox, oy) and
// direction (dx, dy, 1) give the level of detail as `texture_lod` does.
fn texture_coverage4(cov: Cover, b1: vec4<f32>, b2: vec4<f32>,
                     ax: vec4<f32>, ay: vec4<f32>, az: vec4<f32>,
                     bx: vec4<f32>, by: vec4<f32>, bz: vec4<f32>,
                     cx: vec4<f32>, cy: vec4<f32>, cz: vec4<f32>,
                     ox: vec4<f32>, oy: vec4<f32>, dx: vec4<f32>, dy: vec4<f32>) -> vec4<f32> {
    let b0 = 1.0 - b1 - b2;
    let uv0 = cov.uv0;
    let uv1 = cov.uv1;
    let uv2 = cov.uv2;
    let tex = cov.tex;
    let s = (b0 * uv0.x + b1 * uv1.x + b2 * uv2.x) * tex.scale.x;
    let t = (b0 * uv0.y + b1 * uv1.y + b2 * uv2.y) * tex.scale.y;
    let first = vec4<u32>(tex.first_level);
    if HAS_NEAREST && tex.filter_mode == FILTER_NEAREST {
        let l = cov.level0;
        let x = vec4<i32>(floor(s * f32(l.width)));
        let y = vec4<i32>(floor(t * f32(l.height)));
        return cov.opacity * texel_alpha4(vec4<u32>(l.offset), vec4<i32>(i32(l.width)),
                                          vec4<i32>(i32(l.height)), x, y, tex.wrap);
    }
    if HAS_BILINEAR && tex.filter_mode == FILTER_BILINEAR {
        return cov.opacity * bilinear_alpha4(first, s, t, tex.wrap);
    }
    if !HAS_TRILINEAR {
        return vec4<f32>(cov.opacity);
    }
    // c_i = (p_j − o) × (p_k − o); the lens origin has z = 0.
    let r0x = ax - ox;
    let r0y = ay - oy;
    let r1x = bx - ox;
    let r1y = by - oy;
    let r2x = cx - ox;
    let r2y = cy - oy;
    let c0x = r1y * cz - bz * r2y;
    let c0y = bz * r2x - r1x * cz;
    let c0z = r1x * r2y - r1y * r2x;
    let c1x = r2y * az - cz * r0y;
    let c1y = cz * r0x - r2x * az;
    let c1z = r2x * r0y - r2y * r0x;
    let c2x = r0y * bz - az * r1y;
    let c2y = az * r1x - r0x * bz;
    let c2z = r0x * r1y - r0y * r1x;
    let sx = c0x + c1x + c2x;
    let sy = c0y + c1y + c2y;
    let sz = c0z + c1z + c2z;
    let scale = frame.film_per_pixel / (dx * sx + dy * sy + sz);
    let d0x = (c0x - b0 * sx) * scale;
    let d1x = (c1x - b1 * sx) * scale;
    let d2x = (c2x - b2 * sx) * scale;
    let d0y = (c0y - b0 * sy) * scale;
    let d1y = (c1y - b1 * sy) * scale;
    let d2y = (c2y - b2 * sy) * scale;
    let size = vec2<f32>(f32(cov.level0.width), f32(cov.level0.height)) * tex.scale;
    let dsx = (d0x * uv0.x + d1x * uv1.x + d2x * uv2.x) * size.x;
    let dtx = (d0x * uv0.y + d1x * uv1.y + d2x * uv2.y) * size.y;
    let dsy = (d0y * uv0.x + d1y * uv1.x + d2y * uv2.x) * size.x;
    let dty = (d0y * uv0.y + d1y * uv1.y + d2y * uv2.y) * size.y;
    let footprint = max(sqrt(dsx * dsx + dtx * dtx), sqrt(dsy * dsy + dty * dty));
    let lod = clamp(log2(max(footprint, vec4<f32>(1e-30))), vec4<f32>(0.0),
                    vec4<f32>(f32(tex.levels - 1u)));
    let l0 = vec4<u32>(floor(lod));
    let l1 = min(l0 + 1u, vec4<u32>(tex.levels - 1u));
    let a = bilinear_alpha4(first + l0, s, t, tex.wrap);
    let b = bilinear_alpha4(first + l1, s, t, tex.wrap);
    return cov.opacity * mix(a, b, lod - vec4<f32>(l0));
}

// Stochastic-transparency thresholds of four samples (global indices `index`) against
// triangle `id`: stratum π(index) of `threshold_strata()`, π a permutation seeded by the
// triangle id and the pixel, jittered within the stratum by the sample's own transparency
// dimension. Each layer's thresholds are stratified, and two overlapping layers pair their
// strata like a Latin hypercube, so the image converges to ordered alpha compositing. (The
// study, §6.2, XORs the sampler's value with the polygon id: that ties two layers'
// thresholds to each other and biases their product.) Returned in units of
// 1/(256·strata), exact in f32 (below 2^24); the oracle computes the same integers
// (src/cpu/material.rs `threshold`).
// `hash_u32` of four words.
fn hash_u32x4(input: vec4<u32>) -> vec4<u32> {
    var x = input;
    x ^= x >> vec4<u32>(16u);
    x *= 0x7feb352du;
    x ^= x >> vec4<u32>(15u);
    x *= 0x846ca68bu;
    x ^= x >> vec4<u32>(16u);
    return x;
}

// Thresholds of four samples (sample indices `index`, their pixels' `seeds`) for triangle id.
fn thresholds4(alpha: vec4<f32>, index: vec4<u32>, id: u32, seeds: vec4<u32>) -> vec4<f32> {
    let stratum = permute4(index, threshold_strata() - 1u, hash_u32x4(vec4<u32>(id) ^ seeds));
    return vec4<f32>((stratum << vec4<u32>(8u)) | vec4<u32>(alpha * 256.0));
}

// The seed that pixel (px, py) scrambles its thresholds with.
fn transparency_seed(px: u32, py: u32) -> u32 {
    return hash_u32(px ^ hash_u32(py ^ 0x2c1b3c6du));
}

// Whether coverage `c` keeps a sample with threshold `thr` (units of 1/(256·strata)) under
// the material's mode; the product c·256·strata is rounded once, as the oracle rounds it.
fn keeps4(mode: u32, cutoff: f32, c: vec4<f32>, thr: vec4<f32>) -> vec4<bool> {
    if mode == ALPHA_MASK {
        return c >= vec4<f32>(cutoff);
    }
    if mode == ALPHA_BLEND {
        return thr < c * f32(threshold_strata() * 256u);
    }
    return vec4<bool>(true);
}
