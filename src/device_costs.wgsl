// `strata bench --device-costs`: what it costs an invocation to get the words of an entry
// that every lane of a subgroup needs (the raster's tile-list entries, `test_list`), by each
// way a compute shader has, to store words of its own, and whether work a branch or a loop
// leaves out still costs. Every kernel folds the same entries in the same order, into one
// word per invocation or into the words a store kernel leaves, so all must agree with the
// host (a disagreement is an error, not a timing).

struct Params {
    // Entries each invocation folds; the entry an invocation starts at is its workgroup's.
    entries: u32,
    // Entries in `words` (a power of two), ENTRY_WORDS words each.
    table_entries: u32,
    // Zero: the branch no lane takes reads its bound from the uniform, so that the compiler
    // cannot drop it.
    never: u32,
    _pad: u32,
}

const ENTRY_WORDS: u32 = 16u;
const TEXELS_PER_ENTRY: u32 = 4u;
// Texels per row of `texels`; a power of two.
const TEXTURE_WIDTH: u32 = 1024u;
const WORKGROUP: u32 = 64u;
// Workgroups of a dispatch (device_costs.rs `WORKGROUPS`).
const WORKGROUPS: u32 = 256u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> words: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read_write> folds: array<u32>;
@group(0) @binding(3) var texels: texture_2d<u32>;

var<workgroup> block_words: array<vec4<u32>, 256>;

fn rotl5(x: u32) -> u32 {
    return (x << 5u) | (x >> 27u);
}

// The fold of one entry's four vec4s into `acc`; `host_fold` in device_costs.rs is its twin.
fn fold(acc: u32, a: vec4<u32>, b: vec4<u32>, c: vec4<u32>, d: vec4<u32>) -> u32 {
    let v = (a ^ rotl5v(b)) + (c ^ rotl5v(d));
    return rotl5(acc) ^ (v.x + v.y + v.z + v.w);
}

fn rotl5v(x: vec4<u32>) -> vec4<u32> {
    return (x << vec4<u32>(5u)) | (x >> vec4<u32>(27u));
}

// Entry j of workgroup wg's sequence.
fn entry_index(wg: u32, j: u32) -> u32 {
    return (wg * 7u + j) & (params.table_entries - 1u);
}

fn entry_word(e: u32, w: u32) -> vec4<u32> {
    return words[e * TEXELS_PER_ENTRY + w];
}

struct EntryWords {
    a: vec4<u32>,
    b: vec4<u32>,
    c: vec4<u32>,
    d: vec4<u32>,
}

// The words of entry e from storage.
fn entry_words(e: u32) -> EntryWords {
    return EntryWords(entry_word(e, 0u), entry_word(e, 1u), entry_word(e, 2u), entry_word(e, 3u));
}

// The words of the first entry of workgroup wg's sequence, loaded once by the kernels that
// fold the same words again and again.
fn first_entry(wg: u32) -> EntryWords {
    return entry_words(entry_index(wg, 0u));
}

// The words of entry e from the texture.
fn entry_texels(e: u32) -> EntryWords {
    let texel = e * TEXELS_PER_ENTRY;
    let x = texel & (TEXTURE_WIDTH - 1u);
    let y = texel / TEXTURE_WIDTH;
    return EntryWords(textureLoad(texels, vec2<u32>(x, y), 0),
                      textureLoad(texels, vec2<u32>(x + 1u, y), 0),
                      textureLoad(texels, vec2<u32>(x + 2u, y), 0),
                      textureLoad(texels, vec2<u32>(x + 3u, y), 0));
}

// Baseline: the same fold of words this lane loaded once, so what remains is the loop and
// the fold (the other kernels' times minus this one's are what getting the words costs).
@compute @workgroup_size(8, 8, 1)
fn baseline(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let w = first_entry(wg.x);
    var acc = 0u;
    var j = 0u;
    loop {
        let k = vec4<u32>(j);
        acc = fold(acc, w.a ^ k, w.b, w.c, w.d);
        j += 1u;
        if j >= params.entries {
            break;
        }
    }
    folds[wg.x * WORKGROUP + lid] = acc;
}

// Every lane loads the entry from storage itself (the same address in every lane).
@compute @workgroup_size(8, 8, 1)
fn lane_loads(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    var acc = 0u;
    var j = 0u;
    loop {
        let w = entry_words(entry_index(wg.x, j));
        acc = fold(acc, w.a, w.b, w.c, w.d);
        j += 1u;
        if j >= params.entries {
            break;
        }
    }
    folds[wg.x * WORKGROUP + lid] = acc;
}

// The workgroup loads a block of 64 entries into workgroup memory, one word per invocation
// and pass, then every invocation reads them at the same address.
@compute @workgroup_size(8, 8, 1)
fn workgroup_memory(@builtin(workgroup_id) wg: vec3<u32>,
                    @builtin(local_invocation_index) lid: u32) {
    var acc = 0u;
    var block = 0u;
    loop {
        workgroupBarrier();
        for (var w = 0u; w < TEXELS_PER_ENTRY; w++) {
            let slot = w * WORKGROUP + lid;
            let e = entry_index(wg.x, block + slot / TEXELS_PER_ENTRY);
            block_words[slot] = entry_word(e, slot % TEXELS_PER_ENTRY);
        }
        workgroupBarrier();
        let count = min(WORKGROUP, params.entries - block);
        var k = 0u;
        loop {
            let at = k * TEXELS_PER_ENTRY;
            acc = fold(acc, block_words[at], block_words[at + 1u], block_words[at + 2u],
                       block_words[at + 3u]);
            k += 1u;
            if k >= count {
                break;
            }
        }
        block += WORKGROUP;
        if block >= params.entries {
            break;
        }
    }
    folds[wg.x * WORKGROUP + lid] = acc;
}

// Every lane fetches the entry's texels from a 2-D texture (the same texels in every lane).
@compute @workgroup_size(8, 8, 1)
fn texel_fetch(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    var acc = 0u;
    var j = 0u;
    loop {
        let w = entry_texels(entry_index(wg.x, j));
        acc = fold(acc, w.a, w.b, w.c, w.d);
        j += 1u;
        if j >= params.entries {
            break;
        }
    }
    folds[wg.x * WORKGROUP + lid] = acc;
}

// Stores: what it costs an invocation to write four words at its own address, the way a
// raster writes a pixel (raster.wgsl `write_mean` stores three). Each pass stores the
// baseline's fold, alternating between two halves of the output so that no pass's store is
// dead.
@group(0) @binding(4) var<storage, read_write> stores: array<vec4<u32>>;
@group(0) @binding(5) var stored_texels: texture_storage_2d<rgba32uint, write>;

// 0: four scalar stores into `stores`; 1: one vec4 store; 2: one texel store.
fn store_kernel(wg: u32, lid: u32, how: u32) {
    let w = first_entry(wg);
    let invocation = wg * WORKGROUP + lid;
    let half = WORKGROUP * WORKGROUPS;
    var acc = 0u;
    var j = 0u;
    loop {
        let k = vec4<u32>(j);
        acc = fold(acc, w.a ^ k, w.b, w.c, w.d);
        let v = vec4<u32>(acc) + vec4<u32>(0u, 1u, 2u, 3u);
        let at = invocation + (j & 1u) * half;
        if how == 0u {
            stores[at].x = v.x;
            stores[at].y = v.y;
            stores[at].z = v.z;
            stores[at].w = v.w;
        } else if how == 1u {
            stores[at] = v;
        } else {
            textureStore(stored_texels, vec2<u32>(at % TEXTURE_WIDTH, at / TEXTURE_WIDTH), v);
        }
        j += 1u;
        if j >= params.entries {
            break;
        }
    }
}

@compute @workgroup_size(8, 8, 1)
fn scalar_stores(@builtin(workgroup_id) wg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    store_kernel(wg.x, lid, 0u);
}

@compute @workgroup_size(8, 8, 1)
fn vector_stores(@builtin(workgroup_id) wg: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    store_kernel(wg.x, lid, 1u);
}

@compute @workgroup_size(8, 8, 1)
fn texel_stores(@builtin(workgroup_id) wg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    store_kernel(wg.x, lid, 2u);
}

// -- subgroups --
// Kernels below need subgroup operations; the host drops them where the device has none.

// Folds every entry of a block, lane k's words `w` for each lane k whose `have` is set, in
// lane order: the words shared by shuffles (raster.wgsl `test_list`).
fn fold_shared(acc_in: u32, w: EntryWords, have: bool) -> u32 {
    var acc = acc_in;
    var todo = subgroupBallot(have).x;
    loop {
        let k = firstTrailingBit(todo);
        acc = fold(acc, subgroupShuffle(w.a, k), subgroupShuffle(w.b, k),
                   subgroupShuffle(w.c, k), subgroupShuffle(w.d, k));
        todo &= todo - 1u;
        if todo == 0u {
            break;
        }
    }
    return acc;
}

// Each lane of a subgroup loads one entry of a block from storage (`from_texture`: fetches
// it from the texture), then the block's entries are shared (`fold_shared`).
fn shared_kernel(wg: u32, lid: u32, from_texture: bool) {
    let lane = subgroupExclusiveAdd(1u);
    let lanes = min(subgroupAdd(1u), 32u);
    var acc = 0u;
    var block = 0u;
    loop {
        let mine = entry_index(wg, block + lane);
        let have = block + lane < params.entries && lane < lanes;
        var w: EntryWords;
        if from_texture {
            w = entry_texels(mine);
        } else if have {
            w = entry_words(mine);
        }
        acc = fold_shared(acc, w, have);
        block += lanes;
        if block >= params.entries {
            break;
        }
    }
    folds[wg * WORKGROUP + lid] = acc;
}

// The raster's way before the sixth session: one storage load per lane, then shuffles.
@compute @workgroup_size(8, 8, 1)
fn shuffles(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    shared_kernel(wg.x, lid, false);
}

// The raster's way now: one texel fetch per lane, then shuffles.
@compute @workgroup_size(8, 8, 1)
fn texel_shuffles(@builtin(workgroup_id) wg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    shared_kernel(wg.x, lid, true);
}

// Sixteen folds of an entry's words that every lane of the subgroup either runs or skips
// (while j < `limit`): with a limit of 0 a GPU skips them; the time says whether this
// device does. `as_loop`: the folds are a loop of 16 passes or none, its test at the top
// (a loop ends when its last lane leaves, so this is how a CPU device skips work, after one
// more masked pass over the body); otherwise they sit under an `if` on the same condition.
fn skip_kernel(wg: u32, lid: u32, limit: u32, as_loop: bool) {
    let w = first_entry(wg);
    var acc = 0u;
    var j = 0u;
    loop {
        let k = vec4<u32>(j);
        acc = fold(acc, w.a ^ k, w.b, w.c, w.d);
        let enter = subgroupAny(j < limit);
        if as_loop {
            let trips = select(0u, 16u, enter);
            var inner = acc;
            for (var i = 0u; i < trips; i++) {
                inner = fold(inner, w.a, w.b ^ vec4<u32>(i), w.c, w.d);
            }
            acc ^= inner;
        } else if enter {
            var inner = acc;
            for (var i = 0u; i < 16u; i++) {
                inner = fold(inner, w.a, w.b ^ vec4<u32>(i), w.c, w.d);
            }
            acc ^= inner;
        }
        j += 1u;
        if j >= params.entries {
            break;
        }
    }
    folds[wg * WORKGROUP + lid] = acc;
}

@compute @workgroup_size(8, 8, 1)
fn branch_taken(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    skip_kernel(wg.x, lid, params.entries, false);
}

@compute @workgroup_size(8, 8, 1)
fn branch_skipped(@builtin(workgroup_id) wg: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    skip_kernel(wg.x, lid, params.never, false);
}

@compute @workgroup_size(8, 8, 1)
fn loop_taken(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    skip_kernel(wg.x, lid, params.entries, true);
}

@compute @workgroup_size(8, 8, 1)
fn loop_skipped(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    skip_kernel(wg.x, lid, params.never, true);
}
