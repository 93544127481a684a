// bounds: the conservative raster bounds setup and binning share (each stage declares
// `frame`).

// A triangle's vertices at shutter open and close, in camera space: loaded once per
// triangle where binning bounds several time cells (it loaded the whole `Triangle` again for
// each), and named rather than indexed, as llvmpipe keeps a dynamically indexed private
// array in memory, with a gather per access.
struct TriCorners {
    open0: vec3<f32>,
    open1: vec3<f32>,
    open2: vec3<f32>,
    close0: vec3<f32>,
    close1: vec3<f32>,
    close2: vec3<f32>,
}

// Corner texel k of triangle `i` of the batch (common.wgsl `triangle_texel`;
// `triangle_texels` is each stage's binding): texel fetches cost llvmpipe a twelfth of
// storage loads.
fn corner_at(i: u32, k: u32) -> vec3<f32> {
    return bitcast<vec3<f32>>(textureLoad(triangle_texels, triangle_texel(i, k), 0).xyz);
}

// The corners of triangle `i` of the batch.
fn tri_corners(i: u32) -> TriCorners {
    return TriCorners(corner_at(i, 0u), corner_at(i, 1u), corner_at(i, 2u), corner_at(i, 3u),
                      corner_at(i, 4u), corner_at(i, 5u));
}

// Pinhole raster position of a camera-space point in front of the camera.
fn pinhole(p: vec3<f32>) -> vec2<f32> {
    return p.xy / p.z / frame.film_per_pixel + vec2<f32>(frame.half_width, frame.half_height);
}

// Signed circle of confusion in pixels per unit lens offset at depth z (study §2.3):
// aperture · (1/z − 1/zf); a lens point l moves the image of a depth-z point by −l·c.
fn signed_coc(z: f32) -> f32 {
    return frame.aperture * (1.0 / z - 1.0 / frame.focal_distance) / frame.film_per_pixel;
}

// `box` (lo, hi) grown to hold the pinhole images of vertex a → b over t in [t0, t1]: each
// vertex image moves monotonically in x and y while z > 0, so the ends of the slab bound it.
fn grow_by_vertex_slab(box: vec4<f32>, a: vec3<f32>, b: vec3<f32>, t0: f32, t1: f32)
    -> vec4<f32> {
    let p0 = pinhole(a + t0 * (b - a));
    let p1 = pinhole(a + t1 * (b - a));
    return vec4<f32>(min(box.xy, min(p0, p1)), max(box.zw, max(p0, p1)));
}

// Bounds of the three vertices' pinhole projections over t in [t0, t1], with slack.
fn slab_bounds(c: TriCorners, t0: f32, t1: f32) -> vec4<f32> {
    var box = vec4<f32>(vec2<f32>(FAR_DEPTH), vec2<f32>(-FAR_DEPTH));
    box = grow_by_vertex_slab(box, c.open0, c.close0, t0, t1);
    box = grow_by_vertex_slab(box, c.open1, c.close1, t0, t1);
    box = grow_by_vertex_slab(box, c.open2, c.close2, t0, t1);
    return vec4<f32>(box.xy - 0.5, box.zw + 0.5);
}
