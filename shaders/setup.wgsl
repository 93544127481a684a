// setup: per triangle, conservative raster bounds over the whole shutter and lens, the tile
// range they cover, and flags. Reads frame, triangles; writes setups.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<storage, read> triangles: array<Triangle>;
@group(0) @binding(2) var<storage, read_write> setups: array<TriSetup>;

// Pinhole raster position of a camera-space point in front of the camera.
fn pinhole(p: vec3<f32>) -> vec2<f32> {
    return p.xy / p.z / frame.film_per_pixel + vec2<f32>(frame.half_width, frame.half_height);
}

// Circle-of-confusion radius in pixels at depth z (study §2.3): aperture · |1/z − 1/zf|.
fn coc_radius(z: f32) -> f32 {
    return frame.aperture * abs(1.0 / z - 1.0 / frame.focal_distance) / frame.film_per_pixel;
}

@compute @workgroup_size(64)
fn setup(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= frame.triangle_count {
        return;
    }
    let tri = triangles[i];
    var corners: array<vec3<f32>, 6>;
    corners[0] = tri.open[0].xyz;
    corners[1] = tri.open[1].xyz;
    corners[2] = tri.open[2].xyz;
    corners[3] = tri.close[0].xyz;
    corners[4] = tri.close[1].xyz;
    corners[5] = tri.close[2].xyz;

    var out: TriSetup;
    var flags = 0u;
    if any(tri.open[0] != tri.close[0]) || any(tri.open[1] != tri.close[1])
        || any(tri.open[2] != tri.close[2]) {
        flags |= FLAG_MOVING;
    }
    var z_min = corners[0].z;
    var z_max = corners[0].z;
    for (var k = 1u; k < 6u; k++) {
        z_min = min(z_min, corners[k].z);
        z_max = max(z_max, corners[k].z);
    }
    let screen = vec4<f32>(0.0, 0.0, f32(frame.width), f32(frame.height));
    var bounds = screen;
    // Depth is linear in t, so if every corner is behind the near plane at both ends of
    // the shutter the whole triangle is, throughout.
    let behind = z_max <= frame.near;
    if !behind && z_min > frame.near {
        // Entirely in front during the shutter: for a fixed time and lens point the image is
        // the triangle of projected vertices; over time each vertex image moves on a segment
        // and its lens offset |1/z − 1/zf| is largest at an end, so the box of the six
        // pinhole projections grown by the largest circle of confusion holds every image.
        var lo = vec2<f32>(FAR_DEPTH);
        var hi = vec2<f32>(-FAR_DEPTH);
        var coc = 0.0;
        for (var k = 0u; k < 6u; k++) {
            let p = pinhole(corners[k]);
            lo = min(lo, p);
            hi = max(hi, p);
            coc = max(coc, coc_radius(corners[k].z));
        }
        if coc > 0.0 {
            flags |= FLAG_DEFOCUSED;
        }
        // Half a pixel of slack absorbs rounding in the projection.
        let grow = coc * 1.001 + 0.5;
        bounds = vec4<f32>(lo - grow, hi + grow);
    } else if !behind {
        // May reach z ≤ near during the shutter: its image is unbounded, so it gets the whole
        // screen and the raster's exact depth test decides.
        flags |= FLAG_CROSSES_NEAR | FLAG_DEFOCUSED;
    }
    let on_screen = bounds.x < screen.z && bounds.y < screen.w && bounds.z >= 0.0
        && bounds.w >= 0.0;
    if !behind && on_screen {
        flags |= FLAG_VISIBLE;
        let clipped = vec4<f32>(max(bounds.xy, vec2<f32>(0.0)), min(bounds.zw, screen.zw));
        let last = vec2<u32>(frame.tiles_x - 1u, frame.tiles_y - 1u);
        let t0 = min(vec2<u32>(clipped.xy) / TILE_SIZE, last);
        let t1 = min(vec2<u32>(clipped.zw) / TILE_SIZE, last);
        out.tiles = vec4<u32>(t0, t1);
    }
    out.bounds = bounds;
    out.flags = flags;
    setups[i] = out;
}
