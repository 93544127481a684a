//! The uniform `grid` baseline: every pixel gets the same regular pattern, with x, y at the
//! centres of a `cols × rows` grid, t at the centres of spp intervals and u, v at the grid
//! centres too (sample k takes stratum k in every dimension). No randomness at all, so it
//! also puts samples exactly on pixel centres, which the watertightness tests rely on.

use super::stratified::strata_grid;
use super::{Pcg32, Sample, sample_from_unit};

pub fn pixel_samples(spp: u32, _rng: &mut Pcg32) -> Vec<Sample> {
    let (cols, rows) = strata_grid(spp);
    (0..spp)
        .map(|k| {
            let x = ((k % cols) as f64 + 0.5) / cols as f64;
            let y = ((k / cols) as f64 + 0.5) / rows as f64;
            let t = (k as f64 + 0.5) / spp as f64;
            sample_from_unit(x, y, t, x, y, t)
        })
        .collect()
}
