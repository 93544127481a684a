//! `sobol-owen`: Owen-scrambled Sobol' by hashing (Burley 2020, "Practical Hash-based Owen
//! Scrambling"), evaluated per pixel and sample with no table and no tiling; the same code
//! runs on the GPU (`shaders/common.wgsl`). The dimensions are padded in groups — (x, y),
//! (t, threshold), (u, v) — each group a 2-D Sobol' (0, 2)-sequence with its own shuffled
//! index and scramble seeds, all hashed from (pixel, seed).

use super::sobol::{hash_u32, owen_scramble};
use super::{Sample, sample_from_bits};

/// Direction numbers of Sobol' dimension 2 (dimension 1 is bit reversal). The shader computes
/// the same product its own way (`sobol_dim1_bits` in `shaders/common.wgsl`: a superset
/// transform); tests/samplers.rs compares the samples bit for bit.
fn sobol_dim1() -> [u32; 32] {
    super::sobol::direction_numbers(1)
}

fn sobol2(index: u32, dim1: &[u32; 32]) -> [u32; 2] {
    [index.reverse_bits(), super::sobol::sobol_bits(index, dim1)]
}

/// One shuffled, scrambled 2-D point of group `group` for sample `index` of a pixel.
fn group_point(index: u32, pixel_seed: u32, group: u32, dim1: &[u32; 32]) -> [u32; 2] {
    let seed = hash_u32(pixel_seed ^ group.wrapping_mul(0x9e37_79b9));
    let shuffled = owen_scramble(index, seed);
    let [a, b] = sobol2(shuffled, dim1);
    [
        owen_scramble(a, hash_u32(seed ^ 0x68bc_21eb)),
        owen_scramble(b, hash_u32(seed ^ 0x02e5_be93)),
    ]
}

pub fn sample(px: u32, py: u32, index: u32, seed: u32) -> Sample {
    let dim1 = sobol_dim1();
    let pixel_seed = hash_u32(px ^ hash_u32(py ^ hash_u32(seed)));
    let [x, y] = group_point(index, pixel_seed, 0, &dim1);
    let [t, alpha] = group_point(index, pixel_seed, 1, &dim1);
    let [u, v] = group_point(index, pixel_seed, 2, &dim1);
    sample_from_bits([x, y, t, u, v, alpha])
}
