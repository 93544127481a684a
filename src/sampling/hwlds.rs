//! Hardware-friendly low-discrepancy sampling, `hwlds` (study §6.2 item 6, §3.13).
//!
//! x, y: the standard D3D11 / Vulkan multisample positions for 1, 2, 4, 8 and 16 spp, a
//! centred Hammersley set otherwise; the same in every pixel. t, u, v and the transparency
//! threshold: Sobol' dimensions 1–4 with one random digital shift (XOR) per dimension and
//! tile. Pixels cooperate: pixel slot s (a random permutation of the tile's N² pixels) takes
//! the Sobol' indices s, s + N², s + 2N², …, so the tile as a whole holds the first N²·spp
//! points of the sequence while each pixel's points stay stratified in t.

use super::sobol::{bits_to_unit, direction_numbers, radical_inverse, sobol_bits};
use super::{Pcg32, Sample, sample_from_unit};

/// Standard sample positions, offsets from the pixel centre in 1/16 pixel, +y down.
pub fn standard_positions(spp: u32) -> Option<&'static [(i8, i8)]> {
    const P1: [(i8, i8); 1] = [(0, 0)];
    const P2: [(i8, i8); 2] = [(4, 4), (-4, -4)];
    const P4: [(i8, i8); 4] = [(-2, -6), (6, -2), (-6, 2), (2, 6)];
    const P8: [(i8, i8); 8] = [
        (1, -3),
        (-1, 3),
        (5, 1),
        (-3, -5),
        (-5, 5),
        (-7, -1),
        (3, 7),
        (7, -7),
    ];
    const P16: [(i8, i8); 16] = [
        (1, 1),
        (-1, -3),
        (-3, 2),
        (4, -1),
        (-5, -2),
        (2, 5),
        (5, 3),
        (3, -5),
        (-2, 6),
        (0, -7),
        (-4, -6),
        (-6, 4),
        (-8, 0),
        (7, -4),
        (6, 7),
        (-7, -8),
    ];
    match spp {
        1 => Some(&P1),
        2 => Some(&P2),
        4 => Some(&P4),
        8 => Some(&P8),
        16 => Some(&P16),
        _ => None,
    }
}

/// Pixel-relative x, y of sample `i` of `spp`.
pub fn position(i: u32, spp: u32) -> [f64; 2] {
    match standard_positions(spp) {
        Some(p) => [
            0.5 + p[i as usize].0 as f64 / 16.0,
            0.5 + p[i as usize].1 as f64 / 16.0,
        ],
        None => [
            (i as f64 + 0.5) / spp as f64,
            (radical_inverse(i as u64, 2, None) + 0.5 / spp as f64).fract(),
        ],
    }
}

pub fn tile_samples(tile: u32, spp: u32, seed: u32) -> Vec<Sample> {
    let pixels = tile * tile;
    let mut rng = Pcg32::new(seed as u64, 0x4877_6c64);
    let mut slots: Vec<u32> = (0..pixels).collect();
    rng.shuffle(&mut slots);
    let dirs: Vec<[u32; 32]> = (1..5).map(direction_numbers).collect();
    let shifts: Vec<u32> = (0..4).map(|_| rng.next_u32()).collect();
    let mut samples = Vec::with_capacity((pixels * spp) as usize);
    for &slot in &slots {
        for i in 0..spp {
            let index = i * pixels + slot;
            let dim = |d: usize| bits_to_unit(sobol_bits(index, &dirs[d]) ^ shifts[d]);
            let [x, y] = position(i, spp);
            samples.push(sample_from_unit(x, y, dim(0), dim(1), dim(2), dim(3)));
        }
    }
    samples
}
