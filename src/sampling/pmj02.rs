//! `pmj02`: progressive multi-jittered (0, 2) sequences (Christensen, Kensler & Kilpatrick
//! 2018). Every power-of-two prefix of a pixel's samples is a (0, m, 2)-net: one sample in
//! each elementary interval of every shape. Generated with the stochastic construction of
//! Helmer, Christensen & Kensler (2021), which draws from the same distribution: the (0, 2)
//! Sobol' sequence under a fully random nested (Owen) scramble, drawn per pixel from the
//! seeded PRNG. (x, y), (t, threshold) and (u, v) are independent pmj02 sequences with
//! shuffled order (padding).

use super::sobol::{direction_numbers, owen_scramble, sobol_bits};
use super::{Pcg32, Sample, sample_from_bits};

pub fn pixel_samples(spp: u32, rng: &mut Pcg32) -> Vec<Sample> {
    let dim1 = direction_numbers(1);
    let mut groups = [[0u32; 2]; 3].map(|_| Vec::<[u32; 2]>::new());
    for g in &mut groups {
        let (shuffle, sx, sy) = (rng.next_u32(), rng.next_u32(), rng.next_u32());
        *g = (0..spp)
            .map(|i| {
                let j = owen_scramble(i, shuffle);
                [
                    owen_scramble(j.reverse_bits(), sx),
                    owen_scramble(sobol_bits(j, &dim1), sy),
                ]
            })
            .collect();
    }
    (0..spp as usize)
        .map(|k| {
            let [x, y] = groups[0][k];
            let [t, a] = groups[1][k];
            let [u, v] = groups[2][k];
            sample_from_bits([x, y, t, u, v, a])
        })
        .collect()
}
