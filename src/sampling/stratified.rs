//! Padded stratified sampling (study §3.10): x, y in 2-D strata, t in 1-D strata, u, v in
//! 2-D strata, each jittered, and the three sets randomly associated per pixel.
//!
//! A non-square spp uses the most square factorisation `cols × rows = spp` (rows ≥ cols);
//! a prime spp degenerates to `1 × spp` strips, which still put one sample in each row.

use super::{Pcg32, Sample, sample_from_unit};

/// The most square `cols × rows == n` with `cols ≤ rows`.
pub fn strata_grid(n: u32) -> (u32, u32) {
    let mut cols = (n as f64).sqrt() as u32;
    while cols > 1 && !n.is_multiple_of(cols) {
        cols -= 1;
    }
    let cols = cols.max(1);
    (cols, n / cols)
}

/// Jittered points of a `cols × rows` grid over [0, 1)², in stratum order.
fn jittered_2d(n: u32, rng: &mut Pcg32) -> Vec<[f64; 2]> {
    let (cols, rows) = strata_grid(n);
    (0..n)
        .map(|k| {
            let (i, j) = (k % cols, k / cols);
            [
                (i as f64 + rng.next_f64()) / cols as f64,
                (j as f64 + rng.next_f64()) / rows as f64,
            ]
        })
        .collect()
}

pub fn pixel_samples(spp: u32, rng: &mut Pcg32) -> Vec<Sample> {
    let xy = jittered_2d(spp, rng);
    let mut t: Vec<f64> = (0..spp)
        .map(|k| (k as f64 + rng.next_f64()) / spp as f64)
        .collect();
    let mut uv = jittered_2d(spp, rng);
    rng.shuffle(&mut t);
    rng.shuffle(&mut uv);
    (0..spp as usize)
        .map(|k| {
            let alpha = rng.next_f64();
            sample_from_unit(xy[k][0], xy[k][1], t[k], uv[k][0], uv[k][1], alpha)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strata_grid_is_most_square_factorisation() {
        assert_eq!(strata_grid(16), (4, 4));
        assert_eq!(strata_grid(8), (2, 4));
        assert_eq!(strata_grid(7), (1, 7));
        assert_eq!(strata_grid(1), (1, 1));
        assert_eq!(strata_grid(2), (1, 2));
    }

    #[test]
    fn stratified_puts_one_sample_in_every_stratum() {
        let mut rng = Pcg32::new(7, 0);
        for spp in [1, 2, 4, 8, 16, 64] {
            let samples = pixel_samples(spp, &mut rng);
            let (cols, rows) = strata_grid(spp);
            let mut xy = vec![0; spp as usize];
            let mut t = vec![0; spp as usize];
            for s in &samples {
                let i = (s.x * cols as f32) as u32;
                let j = (s.y * rows as f32) as u32;
                xy[(j * cols + i) as usize] += 1;
                t[(s.t * spp as f32) as usize] += 1;
                assert!(s.lens[0].hypot(s.lens[1]) <= 1.0 + 1e-6);
            }
            assert!(xy.iter().all(|&c| c == 1), "xy strata at {spp} spp: {xy:?}");
            assert!(t.iter().all(|&c| c == 1), "t strata at {spp} spp: {t:?}");
        }
    }
}
