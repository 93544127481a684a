//! Scrambled Halton sampling: bases 2, 3, 5, 7, 11, 13 for x, y, t, u, v and the
//! transparency threshold, each with one random permutation of its digits (the seed picks
//! them). Pixel k of the tile takes the consecutive
//! indices k·spp … k·spp + spp − 1, so x, y come out stratified inside each pixel.

use super::sobol::radical_inverse;
use super::{Pcg32, Sample, sample_from_unit};

const BASES: [u64; 6] = [2, 3, 5, 7, 11, 13];

pub fn tile_samples(tile: u32, spp: u32, seed: u32) -> Vec<Sample> {
    let mut rng = Pcg32::new(seed as u64, 0x4a17);
    let perms: Vec<Vec<u8>> = BASES
        .iter()
        .map(|&b| {
            let mut p: Vec<u8> = (0..b as u8).collect();
            rng.shuffle(&mut p);
            p
        })
        .collect();
    (0..(tile * tile) as u64 * spp as u64)
        .map(|index| {
            let d = |k: usize| radical_inverse(index, BASES[k], Some(&perms[k]));
            sample_from_unit(d(0), d(1), d(2), d(3), d(4), d(5))
        })
        .collect()
}
