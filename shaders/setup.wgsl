// setup: per triangle, conservative raster bounds over the whole shutter and lens, the tile
// range they cover, and flags. Reads frame, one batch of triangles; writes setups.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(1) @binding(0) var<uniform> work: Pass;
// The batch's triangles (common.wgsl `triangle_texel`).
@group(0) @binding(1) var triangle_texels: texture_2d<u32>;
@group(0) @binding(2) var<storage, read_write> setups: array<TriSetup>;
// Written only with SLABS (the frame's raster reads them: raster.wgsl `SAMPLE_BOUNDS`).
@group(0) @binding(3) var sample_slabs: texture_storage_2d<rgba32float, write>;

// Whether setup writes the per-sample time-slab bounds (common.wgsl `slab_texel`).
override SLABS: bool = true;

@compute @workgroup_size(64)
fn setup(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= work.id_count {
        return;
    }
    let vertices = tri_corners(i);
    var corners = array<vec3<f32>, 6>(vertices.open0, vertices.open1, vertices.open2,
                                      vertices.close0, vertices.close1, vertices.close2);

    var out: TriSetup;
    var flags = 0u;
    if any(vertices.open0 != vertices.close0) || any(vertices.open1 != vertices.close1)
        || any(vertices.open2 != vertices.close2) {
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
        var coc = vec2<f32>(FAR_DEPTH, -FAR_DEPTH);
        for (var k = 0u; k < 6u; k++) {
            let p = pinhole(corners[k]);
            lo = min(lo, p);
            hi = max(hi, p);
            let c = signed_coc(corners[k].z);
            coc = vec2<f32>(min(coc.x, c), max(coc.y, c));
        }
        // Inside the triangle depth lies between the corners', and 1/z with it.
        coc = vec2<f32>(coc.x - abs(coc.x) * 0.001, coc.y + abs(coc.y) * 0.001);
        let radius = max(abs(coc.x), abs(coc.y));
        if radius > 0.0 {
            flags |= FLAG_DEFOCUSED;
        }
        // Half a pixel of slack absorbs rounding in the projection.
        let grow = radius + 0.5;
        bounds = vec4<f32>(lo - grow, hi + grow);
        // Tighter per-sample bounds: by time slab, shifted by the sample's lens offset.
        if SLABS {
            for (var k = 0u; k < TIME_SLABS; k++) {
                let t0 = f32(k) / f32(TIME_SLABS);
                let t1 = f32(k + 1u) / f32(TIME_SLABS);
                textureStore(sample_slabs, slab_texel(i, k), slab_bounds(vertices, t0, t1));
            }
        }
        out.coc = coc;
    } else if !behind {
        // May reach z ≤ near during the shutter: its image is unbounded, so it gets the whole
        // screen and the raster's exact depth test decides.
        flags |= FLAG_CROSSES_NEAR | FLAG_DEFOCUSED;
        if SLABS {
            for (var k = 0u; k < TIME_SLABS; k++) {
                textureStore(sample_slabs, slab_texel(i, k), screen);
            }
        }
        out.coc = vec2<f32>(0.0);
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
