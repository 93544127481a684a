//! Sample tables: an N×N-pixel tile of samples that repeats over the image (study §6.2).

use rayon::prelude::*;

use super::{Pcg32, Sample};

/// Samples a table may hold: N is the largest power of two ≤ 16 with N²·spp ≤ this, so a
/// table is at most 2 MiB at ≤ 2048 spp and one pixel's samples (≥ 1×1) beyond.
pub const TABLE_SAMPLE_BUDGET: u64 = 1 << 16;

/// Tile width N for a table at `spp` samples per pixel.
pub fn table_tile_size(spp: u32) -> u32 {
    let mut n = 16u32;
    while n > 1 && (n as u64 * n as u64) * spp as u64 > TABLE_SAMPLE_BUDGET {
        n /= 2;
    }
    n
}

#[derive(Debug, Clone)]
pub struct SampleTable {
    /// Tile width and height in pixels.
    pub tile: u32,
    pub spp: u32,
    /// `tile × tile` pixels in row order, `spp` samples each.
    pub samples: Vec<Sample>,
}

impl SampleTable {
    /// Generates each tile pixel from its own PRNG stream, in parallel and deterministically.
    pub fn generate(spp: u32, seed: u32, pixel: fn(u32, &mut Pcg32) -> Vec<Sample>) -> Self {
        let tile = table_tile_size(spp);
        let samples = (0..tile * tile)
            .into_par_iter()
            .flat_map_iter(|p| pixel(spp, &mut Pcg32::new(seed as u64, p as u64)))
            .collect();
        Self { tile, spp, samples }
    }

    pub fn get(&self, px: u32, py: u32, index: u32) -> Sample {
        let pixel = (py % self.tile) * self.tile + px % self.tile;
        self.samples[(pixel * self.spp + index) as usize]
    }
}
