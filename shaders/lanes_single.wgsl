// lanes (single): for devices without subgroup operations, each invocation is a subgroup of
// one lane, so the raster loads every tile-list entry itself (lanes_subgroup.wgsl shares
// them between lanes).

var<private> lane_index: u32;
var<private> lane_count: u32;

fn init_lanes() {
    lane_index = 0u;
    lane_count = 1u;
}

fn lanes_ballot(keep: bool) -> u32 {
    return select(0u, 1u, keep);
}

fn lanes_or(v: u32) -> u32 {
    return v;
}

fn lanes_add(v: vec2<u32>) -> vec2<u32> {
    return v;
}

fn share_u32(v: u32, k: u32) -> u32 {
    return v;
}

fn share_vec2(v: vec2<f32>, k: u32) -> vec2<f32> {
    return v;
}

fn share_vec4(v: vec4<f32>, k: u32) -> vec4<f32> {
    return v;
}
