// bounds: the conservative raster bounds setup and binning share (each stage declares
// `frame`).

// Pinhole raster position of a camera-space point in front of the camera.
fn pinhole(p: vec3<f32>) -> vec2<f32> {
    return p.xy / p.z / frame.film_per_pixel + vec2<f32>(frame.half_width, frame.half_height);
}

// Signed circle of confusion in pixels per unit lens offset at depth z (study §2.3):
// aperture · (1/z − 1/zf); a lens point l moves the image of a depth-z point by −l·c.
fn signed_coc(z: f32) -> f32 {
    return frame.aperture * (1.0 / z - 1.0 / frame.focal_distance) / frame.film_per_pixel;
}

// Bounds of the three vertices' pinhole projections over t in [t0, t1], with slack.
fn slab_bounds(tri: Triangle, t0: f32, t1: f32) -> vec4<f32> {
    var lo = vec2<f32>(FAR_DEPTH);
    var hi = vec2<f32>(-FAR_DEPTH);
    for (var k = 0u; k < 3u; k++) {
        let a = tri.open[k].xyz;
        let b = tri.close[k].xyz;
        // Each vertex image moves monotonically in x and y while z > 0, so the ends of the
        // slab bound it.
        let p0 = pinhole(a + t0 * (b - a));
        let p1 = pinhole(a + t1 * (b - a));
        lo = min(lo, min(p0, p1));
        hi = max(hi, max(p0, p1));
    }
    return vec4<f32>(lo - 0.5, hi + 0.5);
}
