//! The per-sample visibility test and shading, in f32, written as in `shaders/raster.wgsl`
//! (same names, same operation order) so both backends agree bit for bit.

use crate::sampling::Sample;
use crate::scene::{CameraParams, MATERIAL_CHECKER, MATERIAL_GRADIENT, Material, Triangle};

/// No triangle was hit.
pub const NO_HIT: u32 = u32::MAX;

/// The ray of one sample in sheared form (Woop, Benthin & Wald 2013): origin on the lens,
/// direction with z = 1, so a vertex projects to `(p.xy - origin) - shear * p.z`.
#[derive(Debug, Clone, Copy)]
pub struct SampleRay {
    pub origin: [f32; 2],
    pub shear: [f32; 2],
    pub t: f32,
    /// Raster position in pixels, for the bounding-box reject.
    pub raster: [f32; 2],
}

pub fn sample_ray(cam: &CameraParams, px: u32, py: u32, s: &Sample, defocus: bool) -> SampleRay {
    let rx = px as f32 + s.x;
    let ry = py as f32 + s.y;
    let fx = (rx - cam.half_width) * cam.film_per_pixel;
    let fy = (ry - cam.half_height) * cam.film_per_pixel;
    let mut origin = [0.0f32; 2];
    let mut shear = [fx, fy];
    if defocus {
        origin = [cam.aperture * s.lens[0], cam.aperture * s.lens[1]];
        // The ray meets the focal plane z = zf at (fx, fy) * zf.
        shear = [
            fx - origin[0] / cam.focal_distance,
            fy - origin[1] / cam.focal_distance,
        ];
    }
    SampleRay {
        origin,
        shear,
        t: s.t,
        raster: [rx, ry],
    }
}

/// A hit: camera-space depth and barycentric weights of the three vertices.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub depth: f32,
    pub bary: [f32; 3],
}

fn vertex_at(tri: &Triangle, k: usize, t: f32, moving: bool) -> [f32; 3] {
    let a = tri.open[k];
    if !moving {
        return [a[0], a[1], a[2]];
    }
    let b = tri.close[k];
    [
        a[0] + t * (b[0] - a[0]),
        a[1] + t * (b[1] - a[1]),
        a[2] + t * (b[2] - a[2]),
    ]
}

/// Top-left fill rule on an edge vector d (from the edge's start to its end, oriented so the
/// triangle lies on the positive side): exactly one of two triangles sharing an edge owns it.
fn owns_edge(dx: f32, dy: f32) -> bool {
    dy > 0.0 || (dy == 0.0 && dx < 0.0)
}

fn edge_inside(e: f32, dx: f32, dy: f32, positive: bool) -> bool {
    if positive {
        e > 0.0 || (e == 0.0 && owns_edge(dx, dy))
    } else {
        e < 0.0 || (e == 0.0 && owns_edge(-dx, -dy))
    }
}

/// Watertight ray–triangle test at the sample's time; `None` if missed or nearer than `near`.
pub fn intersect(tri: &Triangle, ray: &SampleRay, moving: bool, near: f32) -> Option<Hit> {
    let project = |k: usize| {
        let p = vertex_at(tri, k, ray.t, moving);
        [
            (p[0] - ray.origin[0]) - ray.shear[0] * p[2],
            (p[1] - ray.origin[1]) - ray.shear[1] * p[2],
            p[2],
        ]
    };
    let a = project(0);
    let b = project(1);
    let c = project(2);
    // Edge functions: e0 for edge b→c (weight of a), e1 for c→a, e2 for a→b.
    let e0 = b[0] * c[1] - b[1] * c[0];
    let e1 = c[0] * a[1] - c[1] * a[0];
    let e2 = a[0] * b[1] - a[1] * b[0];
    let det = e0 + e1 + e2;
    if det == 0.0 {
        return None;
    }
    let positive = det > 0.0;
    if !(edge_inside(e0, c[0] - b[0], c[1] - b[1], positive)
        && edge_inside(e1, a[0] - c[0], a[1] - c[1], positive)
        && edge_inside(e2, b[0] - a[0], b[1] - a[1], positive))
    {
        return None;
    }
    let depth = (e0 * a[2] + e1 * b[2] + e2 * c[2]) / det;
    // Written so that a NaN depth is rejected too, like the shader's `!(depth > near)`.
    if depth.partial_cmp(&near) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    Some(Hit {
        depth,
        bary: [e0 / det, e1 / det, e2 / det],
    })
}

/// Nearest wins; equal depth goes to the lower triangle id, so the result is order-free.
pub fn is_nearer(depth: f32, id: u32, best_depth: f32, best_id: u32) -> bool {
    depth < best_depth || (depth == best_depth && id < best_id)
}

pub fn shade(tri: &Triangle, hit: &Hit, materials: &[Material]) -> [f32; 3] {
    let m = &materials[tri.material as usize];
    let b = hit.bary;
    let u = b[0] * tri.uv[0][0] + b[1] * tri.uv[1][0] + b[2] * tri.uv[2][0];
    let v = b[0] * tri.uv[0][1] + b[1] * tri.uv[1][1] + b[2] * tri.uv[2][1];
    let rgb = |c: [f32; 4]| [c[0], c[1], c[2]];
    match m.kind {
        MATERIAL_GRADIENT => {
            let w = (if m.axis == 0 { u } else { v }).clamp(0.0, 1.0);
            [0, 1, 2].map(|i| m.a[i] + (m.b[i] - m.a[i]) * w)
        }
        MATERIAL_CHECKER => {
            let cells = m.cells as f32;
            let parity = ((u * cells).floor() as i32 + (v * cells).floor() as i32) & 1;
            if parity == 0 { rgb(m.a) } else { rgb(m.b) }
        }
        // MATERIAL_SOLID, as in the shader's fall-through.
        _ => rgb(m.a),
    }
}
