//! The oracle's materials: colour and coverage at a hit, in f64 from the definitions —
//! exact procedural patterns, textures filtered at texel centres (nearest, bilinear,
//! trilinear between mip levels at the level of detail of the ray's pixel footprint), and
//! the coverage rules (opaque, alpha mask, stochastic transparency with id-scrambled
//! thresholds). Each result carries whether the GPU's f32 may come out differently.

use super::raster::{Candidate, F32_ERROR, Ray, V3, cross, dot, sub, vertex};
use crate::sampling::sobol::hash_u32;
use crate::scene::{
    ALPHA_BLEND, ALPHA_MASK, FILTER_BILINEAR, FILTER_NEAREST, FrameGeometry, MATERIAL_CHECKER,
    MATERIAL_GRADIENT, MATERIAL_TEXTURE, TextureLevel, TextureRef, Triangle, WRAP_CLAMP,
    WRAP_MIRROR,
};

/// Colour and coverage of a hit.
#[derive(Debug, Clone, Copy)]
pub struct Surface {
    pub rgb: [f64; 3],
    pub coverage: f64,
    /// f32 barycentrics may land in another checker cell or texel, or move a colour by
    /// more than 10⁻⁶.
    pub colour_ambiguous: bool,
    /// Bound on the GPU's f32 error of `coverage`.
    pub coverage_error: f64,
}

/// Kensler's permutation of [0, 2^m) (`mask` = 2^m − 1) seeded by `p` (material.wgsl
/// `permute4`).
fn permute(index: u32, mask: u32, p: u32) -> u32 {
    let mut i = index ^ p;
    i = i.wrapping_mul(0xe170893d);
    i ^= p >> 16;
    i ^= (i & mask) >> 4;
    i ^= p >> 8;
    i = i.wrapping_mul(0x0929eb3f);
    i ^= p >> 23;
    i ^= (i & mask) >> 1;
    i = i.wrapping_mul(1 | (p >> 27));
    i = i.wrapping_mul(0x6935fa69);
    i ^= (i & mask) >> 11;
    i = i.wrapping_mul(0x74dcb303);
    i ^= (i & mask) >> 2;
    i = i.wrapping_mul(0x9e501cc3);
    i ^= (i & mask) >> 2;
    i = i.wrapping_mul(0xc860a3df);
    i &= mask;
    i ^= i >> 5;
    i.wrapping_add(p) & mask
}

/// Strata of the transparency thresholds: spp rounded up to a power of two.
pub fn threshold_strata(spp: u32) -> u32 {
    spp.max(1).next_power_of_two()
}

/// The stochastic-transparency threshold of sample `index` of pixel `pixel` with
/// transparency dimension `alpha` against triangle `id`, in units of 1/(256·strata):
/// stratum π(index) of a permutation seeded by the id and the pixel, jittered by the top 8
/// bits of `alpha`. Each layer's thresholds are stratified; two layers pair their strata
/// like a Latin hypercube, so overlapping layers converge to ordered compositing (the
/// study's XOR with the id ties them together; see material.wgsl).
pub fn threshold(alpha: f32, index: u32, spp: u32, id: u32, pixel: [u32; 2]) -> u32 {
    let pixel_seed = hash_u32(pixel[0] ^ hash_u32(pixel[1] ^ 0x2c1b3c6d));
    let stratum = permute(index, threshold_strata(spp) - 1, hash_u32(id ^ pixel_seed));
    (stratum << 8) | (alpha * 256.0) as u32
}

/// Which sample of which render a coverage decision is for.
#[derive(Debug, Clone, Copy)]
pub struct SampleAt {
    pub pixel: [u32; 2],
    pub index: u32,
    pub spp: u32,
    /// The sample's transparency dimension.
    pub alpha: f32,
}

/// Whether triangle `id`'s coverage keeps sample `at`, and whether f32 surely agrees.
pub fn keeps(frame: &FrameGeometry, id: u32, s: &Surface, at: &SampleAt) -> (bool, bool) {
    let m = &frame.materials[frame.triangles[id as usize].material as usize];
    let e = s.coverage_error;
    match m.alpha_mode {
        ALPHA_MASK => {
            let cutoff = m.cutoff as f64;
            (s.coverage >= cutoff, (s.coverage - cutoff).abs() > e)
        }
        ALPHA_BLEND => {
            let thr = threshold(at.alpha, at.index, at.spp, id, at.pixel) as f64;
            let strata = threshold_strata(at.spp);
            let scale = strata as f64 * 256.0;
            // The GPU rounds coverage × scale once to f32; with a constant coverage (e = 0)
            // both compare the same f32 product.
            let product = (s.coverage as f32 * (strata * 256) as f32) as f64;
            if e == 0.0 {
                (thr < product, true)
            } else {
                (
                    thr < s.coverage * scale,
                    (thr - s.coverage * scale).abs() > e * scale,
                )
            }
        }
        _ => (true, true),
    }
}

/// Texture-space derivatives of the hit's texture coordinates (in level-0 texels) per
/// pixel step in x and in y, for rays from the same lens point at the same time: the
/// barycentrics are b_i = D·c_i / D·C with c_i = (p_j − o) × (p_k − o), C = Σ c_i, and a
/// pixel step moves D by film_per_pixel along x or y.
pub fn texel_derivatives(
    frame: &FrameGeometry,
    tri: &Triangle,
    ray: &Ray,
    bary: V3,
    size: [f64; 2],
) -> ([f64; 2], [f64; 2]) {
    let t = if tri.is_moving() { ray.t } else { 0.0 };
    let p = [0, 1, 2].map(|k| sub(vertex(tri, k, t), ray.origin));
    let c = [cross(p[1], p[2]), cross(p[2], p[0]), cross(p[0], p[1])];
    let total = [0, 1, 2].map(|i| c[0][i] + c[1][i] + c[2][i]);
    let scale = frame.camera.film_per_pixel as f64 / dot(ray.dir, total);
    let along = |axis: usize| {
        let db = [0, 1, 2].map(|i| (c[i][axis] - bary[i] * total[axis]) * scale);
        [0, 1].map(|k| (0..3).map(|i| db[i] * tri.uv[i][k] as f64).sum::<f64>() * size[k])
    };
    (along(0), along(1))
}

/// The texture coordinate `i` wrapped into 0..n.
fn wrap(i: i64, n: i64, mode: u32) -> i64 {
    match mode {
        WRAP_CLAMP => i.clamp(0, n - 1),
        WRAP_MIRROR => {
            let m = i.rem_euclid(2 * n);
            if m < n { m } else { 2 * n - 1 - m }
        }
        _ => i.rem_euclid(n),
    }
}

fn texel(frame: &FrameGeometry, level: &TextureLevel, x: i64, y: i64, modes: u32) -> [f64; 4] {
    let (w, h) = (level.width as i64, level.height as i64);
    let (x, y) = (wrap(x, w, modes & 15), wrap(y, h, (modes >> 4) & 15));
    let at = level.offset as usize + (y * w + x) as usize;
    frame.textures.texels[at].map(f64::from)
}

/// Bilinear filtering between the texel centres around (s, t) in [0, 1) units.
fn bilinear(frame: &FrameGeometry, level: &TextureLevel, st: [f64; 2], modes: u32) -> [f64; 4] {
    let x = st[0] * level.width as f64 - 0.5;
    let y = st[1] * level.height as f64 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let corners = [
        (texel(frame, level, x0, y0, modes), (1.0 - fx) * (1.0 - fy)),
        (texel(frame, level, x0 + 1, y0, modes), fx * (1.0 - fy)),
        (texel(frame, level, x0, y0 + 1, modes), (1.0 - fx) * fy),
        (texel(frame, level, x0 + 1, y0 + 1, modes), fx * fy),
    ];
    std::array::from_fn(|c| corners.iter().map(|(t, w)| t[c] * w).sum())
}

/// The filtered texture at `st` with level of detail `lod` (log2 level-0 texels per pixel).
pub fn sample_texture(frame: &FrameGeometry, tex: &TextureRef, st: [f64; 2], lod: f64) -> [f64; 4] {
    let levels = &frame.textures.levels[tex.first_level as usize..][..tex.levels as usize];
    match tex.filter_mode {
        FILTER_NEAREST => {
            let l = &levels[0];
            let x = (st[0] * l.width as f64).floor() as i64;
            let y = (st[1] * l.height as f64).floor() as i64;
            texel(frame, l, x, y, tex.wrap)
        }
        FILTER_BILINEAR => bilinear(frame, &levels[0], st, tex.wrap),
        _ => {
            let l = lod.clamp(0.0, (tex.levels - 1) as f64);
            let l0 = l.floor() as usize;
            let l1 = (l0 + 1).min(levels.len() - 1);
            let f = l - l0 as f64;
            let (a, b) = (
                bilinear(frame, &levels[l0], st, tex.wrap),
                bilinear(frame, &levels[l1], st, tex.wrap),
            );
            std::array::from_fn(|c| a[c] + (b[c] - a[c]) * f)
        }
    }
}

/// The level of detail of a texture at a hit: log2 of the larger of the two footprint
/// lengths in level-0 texels.
pub fn texture_lod(
    frame: &FrameGeometry,
    tri: &Triangle,
    tex: &TextureRef,
    ray: &Ray,
    bary: V3,
) -> f64 {
    let level0 = &frame.textures.levels[tex.first_level as usize];
    let size = [
        level0.width as f64 * tex.scale[0] as f64,
        level0.height as f64 * tex.scale[1] as f64,
    ];
    let (dx, dy) = texel_derivatives(frame, tri, ray, bary, size);
    let length = |d: [f64; 2]| d[0].hypot(d[1]);
    length(dx).max(length(dy)).max(1e-30).log2()
}

/// Colour and coverage of triangle `tri` at `hit`, seen along `ray`.
pub fn surface(frame: &FrameGeometry, tri: &Triangle, hit: &Candidate, ray: &Ray) -> Surface {
    let m = &frame.materials[tri.material as usize];
    let b = hit.bary;
    let interpolate = |k: usize| -> (f64, f64) {
        let value: f64 = (0..3).map(|i| b[i] * tri.uv[i][k] as f64).sum();
        let error: f64 = (0..3)
            .map(|i| hit.bary_error[i] * (tri.uv[i][k] as f64).abs())
            .sum::<f64>()
            + F32_ERROR * value.abs();
        (value, error)
    };
    let (u, du) = interpolate(0);
    let (v, dv) = interpolate(1);
    let rgb = |c: [f32; 4]| [c[0] as f64, c[1] as f64, c[2] as f64];
    let opacity = m.a[3] as f64;
    let plain = |rgb: [f64; 3], colour_ambiguous: bool| Surface {
        rgb,
        coverage: opacity,
        colour_ambiguous,
        coverage_error: 0.0,
    };
    match m.kind {
        MATERIAL_GRADIENT => {
            let (w, dw) = if m.axis == 0 { (u, du) } else { (v, dv) };
            let w = w.clamp(0.0, 1.0);
            let (a, z) = (rgb(m.a), rgb(m.b));
            // Flag the sample when f32 barycentrics may move its colour visibly (grazing
            // views, huge lenses): more than 10⁻⁶ per channel.
            let span = (0..3).map(|i| (z[i] - a[i]).abs()).fold(0.0, f64::max);
            plain(
                [0, 1, 2].map(|i| a[i] + (z[i] - a[i]) * w),
                dw * span > 1e-6,
            )
        }
        MATERIAL_CHECKER => {
            let cells = m.cells as f64;
            let near_line = |x: f64, dx: f64| {
                let s = x * cells;
                (s - s.round()).abs() <= dx * cells + F32_ERROR * s.abs()
            };
            let parity = ((u * cells).floor() as i64 + (v * cells).floor() as i64) & 1;
            let colour = if parity == 0 { rgb(m.a) } else { rgb(m.b) };
            plain(colour, near_line(u, du) || near_line(v, dv))
        }
        MATERIAL_TEXTURE => {
            let tex = &m.texture;
            let (sx, sy) = (tex.scale[0] as f64, tex.scale[1] as f64);
            let st = [u * sx, v * sy];
            let lod = if tex.filter_mode == FILTER_NEAREST || tex.filter_mode == FILTER_BILINEAR {
                0.0
            } else {
                texture_lod(frame, tri, tex, ray, b)
            };
            let texel = sample_texture(frame, tex, st, lod);
            let level0 = &frame.textures.levels[tex.first_level as usize];
            let (w, h) = (level0.width as f64, level0.height as f64);
            // How far the GPU's f32 texture coordinates (and level of detail) may be off:
            // the uv bound, and 10⁻⁴ of the footprint (log2: 1.5·10⁻⁴ levels).
            let ds = du * sx + F32_ERROR * st[0].abs();
            let dt = dv * sy + F32_ERROR * st[1].abs();
            let nearest = tex.filter_mode == FILTER_NEAREST;
            let near_edge = |x: f64, e: f64| (x - x.round()).abs() <= e;
            let (colour_spread, alpha_spread) = if nearest {
                // A nearest lookup within that of a texel edge may read the neighbour.
                let at_edge = near_edge(st[0] * w, ds * w) || near_edge(st[1] * h, dt * h);
                let all = if at_edge { f64::INFINITY } else { 0.0 };
                (all, all)
            } else {
                // Filtered values are continuous: their spread over the corners of that box
                // bounds the error (exact for bilinear pieces, conservative enough across).
                let dl = if tex.filter_mode == FILTER_BILINEAR {
                    0.0
                } else {
                    1.5e-4
                };
                let mut spread = [0.0f64; 4];
                for (ks, kt, kl) in [
                    (-1.0, -1.0, -1.0),
                    (1.0, -1.0, 1.0),
                    (-1.0, 1.0, 1.0),
                    (1.0, 1.0, -1.0),
                ] {
                    let other = sample_texture(
                        frame,
                        tex,
                        [st[0] + ks * ds, st[1] + kt * dt],
                        lod + kl * dl,
                    );
                    for c in 0..4 {
                        spread[c] = spread[c].max((other[c] - texel[c]).abs());
                    }
                }
                let tint = (0..3).map(|c| m.a[c] as f64).fold(0.0, f64::max);
                let colour = (0..3).map(|c| spread[c]).fold(0.0, f64::max) * tint;
                // f32 rounding of the filter weights themselves.
                let rounding = 8.0 * F32_ERROR * texel.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
                (colour + rounding, spread[3] + rounding)
            };
            Surface {
                rgb: [0, 1, 2].map(|c| m.a[c] as f64 * texel[c]),
                coverage: opacity * texel[3],
                // Flagged when f32 may move the colour by more than 10⁻⁵.
                colour_ambiguous: colour_spread > 1e-5,
                coverage_error: alpha_spread * opacity,
            }
        }
        // MATERIAL_SOLID.
        _ => plain(rgb(m.a), false),
    }
}
