// lanes (subgroups): the raster loads each tile-list entry in one lane of a subgroup and
// shares it with the others by shuffles (raster.wgsl `test_list`). Chosen where the device
// has subgroup operations; lanes_single.wgsl otherwise, with the same results.

// This invocation's lane and the lanes of its subgroup that load entries (at most 32, the
// bits of one ballot word), set by `init_lanes` where every lane is active (an entry
// point's start), so that lanes 0 … lane_count − 1 all take part.
var<private> lane_index: u32;
var<private> lane_count: u32;

fn init_lanes() {
    lane_index = subgroupExclusiveAdd(1u);
    lane_count = min(subgroupAdd(1u), 32u);
}

// The lanes below 32 whose `keep` is true, as bits.
fn lanes_ballot(keep: bool) -> u32 {
    return subgroupBallot(keep).x;
}

fn lanes_or(v: u32) -> u32 {
    return subgroupOr(v);
}

fn lanes_add(v: vec2<u32>) -> vec2<u32> {
    return subgroupAdd(v);
}

// Lane k's value of v; every lane of the subgroup must call it with the same k.
fn share_u32(v: u32, k: u32) -> u32 {
    return subgroupShuffle(v, k);
}

fn share_vec2(v: vec2<f32>, k: u32) -> vec2<f32> {
    return subgroupShuffle(v, k);
}

fn share_vec4(v: vec4<f32>, k: u32) -> vec4<f32> {
    return subgroupShuffle(v, k);
}
