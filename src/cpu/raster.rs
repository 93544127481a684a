//! The oracle's visibility and shading: f64, and formulated apart from the shader.
//!
//! The shader shears each ray onto a 2-D plane and runs f32 edge functions there (Woop,
//! Benthin & Wald 2013). The oracle instead takes the thin-lens ray in 3-D and decides with
//! triple products: the ray O + τD passes inside triangle (a, b, c) when the three signed
//! volumes `D · ((b − O) × (c − O))` (and cyclic) share the sign of their sum; depth comes
//! from the ray–plane intersection, barycentrics from the volumes. Everything is f64 on the
//! f32 values the renderer is given (vertices, camera, samples): the oracle renders that
//! scene exactly up to f64 rounding.
//!
//! Each decision also carries a forward bound on the GPU's f32 error ([`F32_ERROR`] units of
//! roundoff on each quantity), so a comparison can tell samples that f32 cannot settle —
//! within that bound of an edge, of another surface's depth, or of the near plane — from real
//! disagreements. `Visibility::ambiguous` marks them.

use crate::sampling::Sample;
use crate::scene::{CameraParams, TRIANGLE_COVERAGE, Triangle};

/// No triangle was hit.
pub const NO_HIT: u32 = u32::MAX;

/// Relative error bound assumed for the GPU's f32 quantities: 16 units of f32 roundoff
/// (2⁻²⁴) on each projected coordinate (lerp, lens offset, shear and projection round about
/// six times), applied to max-norm magnitudes. The differential tests check that no GPU
/// result lies outside it.
pub const F32_ERROR: f64 = 16.0 / 16_777_216.0;

pub(super) type V3 = [f64; 3];

pub(super) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(super) fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(super) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: V3) -> f64 {
    a[0].abs().max(a[1].abs()).max(a[2].abs())
}

/// A sample's ray: origin on the lens (z = 0), direction with z = 1 through the sample's
/// point on the focal plane.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    pub origin: V3,
    pub dir: V3,
    pub t: f64,
    /// The sample's transparency dimension.
    pub alpha: f32,
}

/// The thin-lens ray of sample `s` of pixel (px, py) (study §2.3): the film point
/// ((x − w/2)·fpp, (y − h/2)·fpp) at depth 1 is seen at depth zf through the lens centre; a
/// ray from lens point aperture·(lx, ly) aims at that focal-plane point.
pub fn sample_ray(cam: &CameraParams, px: u32, py: u32, s: &Sample, defocus: bool) -> Ray {
    let fpp = cam.film_per_pixel as f64;
    let film = [
        (px as f64 + s.x as f64 - cam.half_width as f64) * fpp,
        (py as f64 + s.y as f64 - cam.half_height as f64) * fpp,
    ];
    let (origin, dir) = if defocus {
        let zf = cam.focal_distance as f64;
        let lens = [
            cam.aperture as f64 * s.lens[0] as f64,
            cam.aperture as f64 * s.lens[1] as f64,
        ];
        let focus = [film[0] * zf, film[1] * zf, zf];
        let origin = [lens[0], lens[1], 0.0];
        let d = sub(focus, origin);
        (origin, [d[0] / zf, d[1] / zf, 1.0])
    } else {
        ([0.0; 3], [film[0], film[1], 1.0])
    };
    Ray {
        origin,
        dir,
        t: s.t as f64,
        alpha: s.alpha,
    }
}

/// Vertex k of `tri` at time t (linear between shutter open and close).
pub(super) fn vertex(tri: &Triangle, k: usize, t: f64) -> V3 {
    let a = tri.open[k].map(f64::from);
    let b = tri.close[k].map(f64::from);
    [0, 1, 2].map(|i| a[i] + t * (b[i] - a[i]))
}

/// Which of two triangles sharing an edge owns a ray passing exactly through it: the one on
/// whose side the edge runs in the positive lexicographic direction. Shared edges traversed
/// in opposite directions (or equal directions with opposite orientation) get one owner.
fn owns_edge(from: V3, to: V3, positive: bool) -> bool {
    let d = sub(to, from);
    let forward = d[0] > 0.0 || (d[0] == 0.0 && (d[1] > 0.0 || (d[1] == 0.0 && d[2] > 0.0)));
    forward == positive
}

/// One triangle as seen by one ray.
#[derive(Debug, Clone, Copy)]
pub struct Candidate {
    /// The exact decision (f64, with the tie rule on edges).
    pub hit: bool,
    /// Whether f32 arithmetic within the error bound reaches the same decision.
    pub certain: bool,
    /// Camera-space depth of the ray's point on the triangle's plane, clamped to the
    /// vertices' depth range (the point lies inside their hull when it is a hit).
    pub depth: f64,
    pub depth_error: f64,
    pub bary: V3,
    pub bary_error: V3,
}

/// The ray against one triangle at the sample's time; `None` when it certainly misses.
pub fn intersect(tri: &Triangle, ray: &Ray, moving: bool, near: f64) -> Option<Candidate> {
    let t = if moving { ray.t } else { 0.0 };
    let v = [0, 1, 2].map(|k| vertex(tri, k, t));
    let rel = v.map(|p| sub(p, ray.origin));
    // The error model follows the GPU's arithmetic (Woop et al.): along the ray's dominant
    // axis k it projects each vertex, q = rel − D′·rel[k] with D′ = D / D[k] (|D′| ≤ 1), with
    // an error of about ε·(|rel| + |D′|·|rel[k]|), and takes 2-D cross products of the
    // projections; its edge function is the volume below divided by D[k].
    let k = (0..3)
        .max_by(|&i, &j| ray.dir[i].abs().total_cmp(&ray.dir[j].abs()))
        .unwrap_or(2);
    let unit = ray.dir.map(|d| d / ray.dir[k]);
    let volume = |b: usize, c: usize| dot(ray.dir, cross(rel[b], rel[c]));
    // Cheap early out for the many triangles far from the ray: the error bound below is at
    // most 2·ε·|D[k]|·R²·(1 + |D′|)², R the largest vertex offset.
    let reach = rel.iter().map(|&r| norm(r)).fold(0.0, f64::max) * (1.0 + norm(unit));
    let coarse = 2.0 * F32_ERROR * ray.dir[k].abs() * reach * reach;
    let volumes = [volume(1, 2), volume(2, 0), volume(0, 1)];
    let sum = volumes[0] + volumes[1] + volumes[2];
    if volumes
        .iter()
        .any(|&x| if sum > 0.0 { x < -coarse } else { x > coarse })
    {
        return None;
    }
    let offset = rel.map(|r| {
        let q = sub(r, unit.map(|d| d * r[k]));
        (norm(q), norm(r) + norm(unit) * r[k].abs())
    });
    let volume_scale = F32_ERROR * ray.dir[k].abs();
    // Signed volume for the edge opposite each vertex, and its f32 error bound.
    let edge = |a: usize| {
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let ((qb, rb), (qc, rc)) = (offset[b], offset[c]);
        (volumes[a], volume_scale * (qb * rc + rb * qc))
    };
    let e = [edge(0), edge(1), edge(2)];
    let det = e[0].0 + e[1].0 + e[2].0;
    let det_error: f64 = e.iter().map(|x| x.1).sum();
    let positive = det > 0.0;
    let side = |x: f64| if positive { x } else { -x };
    if det == 0.0 && det_error == 0.0 {
        return None;
    }
    // Clearly outside one edge: a miss whatever f32 rounding does.
    if e.iter().any(|&(value, err)| side(value) < -err) {
        return None;
    }
    let inside = det != 0.0
        && (0..3).all(|a| {
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            let value = side(e[a].0);
            value > 0.0 || (value == 0.0 && owns_edge(v[b], v[c], positive))
        });
    let clear_inside = e.iter().all(|&(value, err)| side(value) > err);

    // Depth where the ray meets the triangle's plane (origin z = 0, direction z = 1).
    let normal = cross(sub(v[1], v[0]), sub(v[2], v[0]));
    let facing = dot(ray.dir, normal);
    let plane_depth = if facing != 0.0 {
        dot(sub(v[0], ray.origin), normal) / facing
    } else {
        v[0][2]
    };
    let (z_lo, z_hi) = v.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p[2]), hi.max(p[2]))
    });
    let depth = plane_depth.clamp(z_lo, z_hi);
    let z_scale = v.iter().map(|p| p[2].abs()).fold(0.0, f64::max);
    // A triangle of constant depth (facing the camera) is hit at exactly that depth on the
    // GPU too, whose depth is clamped to the same range: coplanar overlaps tie exactly.
    let depth_error = if z_lo == z_hi {
        0.0
    } else if det != 0.0 {
        (0..3)
            .map(|a| e[a].1 * (v[a][2] - depth).abs())
            .sum::<f64>()
            / det.abs()
            + F32_ERROR * z_scale
    } else {
        f64::INFINITY
    };
    let bary = if det != 0.0 {
        [e[0].0 / det, e[1].0 / det, e[2].0 / det]
    } else {
        [1.0 / 3.0; 3]
    };
    let bary_error = [0, 1, 2].map(|a| {
        if det != 0.0 {
            (e[a].1 + bary[a].abs() * det_error) / det.abs()
        } else {
            f64::INFINITY
        }
    });
    let in_front = depth > near;
    let near_certain = (depth - near).abs() > depth_error;
    if !in_front && near_certain {
        return None;
    }
    Some(Candidate {
        hit: inside && in_front,
        certain: clear_inside && near_certain,
        depth,
        depth_error,
        bary,
        bary_error,
    })
}

/// A sample's visible surface.
#[derive(Debug, Clone, Copy)]
pub struct Visibility {
    pub id: u32,
    pub hit: Option<Candidate>,
    /// Exact hits found (every triangle's exact decision).
    pub hits: u32,
    /// f32 arithmetic within the error bound may pick another triangle (or none).
    pub ambiguous: bool,
}

/// Whether a triangle's coverage keeps a sample at a candidate hit, and whether f32 surely
/// decides the same: `(kept, certain)`.
pub type Coverage<'a> = dyn Fn(u32, &Candidate) -> (bool, bool) + 'a;

/// The nearest triangle along `ray` whose coverage keeps the sample (`keeps`, asked only for
/// triangles flagged `TRIANGLE_COVERAGE`), by brute force; equal depth goes to the lower id.
/// `others` is scratch space, reused across calls to save an allocation per sample.
pub fn visible(
    triangles: &[Triangle],
    moving: &[bool],
    ray: &Ray,
    near: f64,
    keeps: &Coverage,
    others: &mut Vec<(u32, Candidate)>,
) -> Visibility {
    let mut best: Option<(u32, Candidate)> = None;
    others.clear();
    let mut hits = 0;
    for (id, tri) in triangles.iter().enumerate() {
        let Some(mut c) = intersect(tri, ray, moving[id], near) else {
            continue;
        };
        let id = id as u32;
        // Geometric hits, as the GPU counts them (before coverage).
        hits += c.hit as u32;
        if tri.flags & TRIANGLE_COVERAGE != 0 && (c.hit || !c.certain) {
            let (kept, certain) = keeps(id, &c);
            c.hit &= kept;
            c.certain &= certain;
        }
        let nearer = |b: &Option<(u32, Candidate)>| match b {
            None => true,
            Some((bid, bc)) => c.depth < bc.depth || (c.depth == bc.depth && id < *bid),
        };
        if c.hit && nearer(&best) {
            if let Some(old) = best.take() {
                others.push(old);
            }
            best = Some((id, c));
        } else {
            others.push((id, c));
        }
    }
    // Ambiguous when the winner itself is uncertain, or another surface could take its
    // place: an uncertain one not clearly behind it, or a hit at a depth f32 cannot order.
    let ambiguous = match &best {
        None => others.iter().any(|(_, c)| !c.certain),
        Some((_, b)) => {
            !b.certain
                || others.iter().any(|(_, c)| {
                    let reach = c.depth_error + b.depth_error;
                    if c.certain {
                        // Exact depths (reach 0) tie the same way on both: the lower id.
                        c.hit && reach > 0.0 && (c.depth - b.depth).abs() <= reach
                    } else {
                        c.depth - b.depth <= reach
                    }
                })
        }
    };
    Visibility {
        id: best.map_or(NO_HIT, |b| b.0),
        hit: best.map(|b| b.1),
        hits,
        ambiguous,
    }
}
