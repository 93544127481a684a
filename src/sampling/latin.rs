//! Latin hypercube (n-rooks) sampling per pixel (study §3.11): every dimension is split into
//! spp strata with one sample each, and the dimensions are paired by random permutations.

use super::{Pcg32, Sample, sample_from_unit};

pub fn pixel_samples(spp: u32, rng: &mut Pcg32) -> Vec<Sample> {
    let mut dims: Vec<Vec<f64>> = (0..6)
        .map(|_| {
            let mut d: Vec<f64> = (0..spp)
                .map(|k| (k as f64 + rng.next_f64()) / spp as f64)
                .collect();
            rng.shuffle(&mut d);
            d
        })
        .collect();
    // The first dimension can stay in stratum order: only the pairing matters.
    dims[0].sort_by(f64::total_cmp);
    (0..spp as usize)
        .map(|k| {
            sample_from_unit(
                dims[0][k], dims[1][k], dims[2][k], dims[3][k], dims[4][k], dims[5][k],
            )
        })
        .collect()
}
