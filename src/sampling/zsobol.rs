//! `zsobol`: Morton-ordered Sobol' (Ahmed & Wonka 2020, "Screen-Space Blue-Noise Diffusion
//! of Monte Carlo Sampling Error via Hierarchical Ordering of Pixels"), after pbrt-v4's
//! ZSobolSampler. Pixel p of the N×N tile takes the Sobol' indices m(p)·S + i, where m is
//! the Morton code and S the spp rounded up to a power of two; the whole index is Owen
//! scrambled from its top bit down, which permutes the pixels' base-4 Morton digits
//! hierarchically, so consecutive pixels get cooperating, blue-noise-distributed samples.
//! Each pair of dimensions has its own index scramble and Owen-scrambled values. Here the
//! order runs within the repeating tile (a table), not over the whole image.

use super::sobol::{direction_numbers, hash_u32, owen_scramble, sobol_bits};
use super::{Sample, sample_from_bits};

fn morton(x: u32, y: u32) -> u32 {
    let spread = |mut v: u32| {
        v &= 0xffff;
        v = (v | (v << 8)) & 0x00ff_00ff;
        v = (v | (v << 4)) & 0x0f0f_0f0f;
        v = (v | (v << 2)) & 0x3333_3333;
        (v | (v << 1)) & 0x5555_5555
    };
    spread(x) | (spread(y) << 1)
}

pub fn tile_samples(tile: u32, spp: u32, seed: u32) -> Vec<Sample> {
    let per_pixel = spp.next_power_of_two();
    let bits = (tile * tile * per_pixel).trailing_zeros();
    let dim1 = direction_numbers(1);
    // Like pbrt-v4, every pair of dimensions — (x, y), (t, threshold), (u, v) — is the
    // (0, 2) Sobol' pair at its own hierarchically scrambled index.
    let group_seeds: Vec<u32> = (1..=3u32)
        .map(|g| hash_u32(seed ^ g.wrapping_mul(0x9e37_79b9)))
        .collect();
    let mut samples = Vec::with_capacity((tile * tile * spp) as usize);
    for py in 0..tile {
        for px in 0..tile {
            for i in 0..spp {
                let linear = morton(px, py) * per_pixel + i;
                let pair = |g: usize| {
                    let gs = group_seeds[g];
                    // Scramble within the 2^bits index space: top-aligned, then back down.
                    let index = if bits == 0 {
                        0
                    } else {
                        owen_scramble(linear << (32 - bits), gs) >> (32 - bits)
                    };
                    [
                        owen_scramble(index.reverse_bits(), hash_u32(gs ^ 0x68bc_21eb)),
                        owen_scramble(sobol_bits(index, &dim1), hash_u32(gs ^ 0x02e5_be93)),
                    ]
                };
                let ([x, y], [t, alpha], [u, v]) = (pair(0), pair(1), pair(2));
                samples.push(sample_from_bits([x, y, t, u, v, alpha]));
            }
        }
    }
    samples
}
