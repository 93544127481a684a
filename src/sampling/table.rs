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

/// Where slow tables are cached: `$STRATA_CACHE_DIR`, else `$XDG_CACHE_HOME/strata`, else
/// `~/.cache/strata`.
pub fn cache_dir() -> Option<std::path::PathBuf> {
    if let Some(dir) = std::env::var_os("STRATA_CACHE_DIR") {
        return Some(dir.into());
    }
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(std::path::PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| std::path::PathBuf::from(h).join(".cache")))?;
    Some(base.join("strata"))
}

const CACHE_MAGIC: &[u8; 16] = b"strata-samples1\n";
/// Bump when a cached generator changes, so old tables are not reused.
const CACHE_VERSION: u32 = 1;

/// Loads the table keyed by (sampler, tile, spp, seed) from the cache, or generates it and
/// stores it (atomically; a cache that cannot be written is skipped, not an error).
pub fn cached(
    sampler: &str,
    tile: u32,
    spp: u32,
    seed: u32,
    generate: impl FnOnce() -> Vec<Sample>,
) -> crate::Result<Vec<Sample>> {
    let expected = (tile * tile * spp) as usize;
    let path = cache_dir().map(|d| {
        d.join(format!(
            "{sampler}-v{CACHE_VERSION}-{tile}px-{spp}spp-seed{seed}.bin"
        ))
    });
    if let Some(path) = &path
        && let Ok(bytes) = std::fs::read(path)
        && bytes.len() == CACHE_MAGIC.len() + expected * size_of::<Sample>()
        && bytes.starts_with(CACHE_MAGIC)
    {
        let body = &bytes[CACHE_MAGIC.len()..];
        return Ok(body
            .chunks_exact(size_of::<Sample>())
            .map(bytemuck::pod_read_unaligned)
            .collect());
    }
    let samples = generate();
    if let Some(path) = &path
        && let Some(dir) = path.parent()
        && std::fs::create_dir_all(dir).is_ok()
    {
        let _ = crate::image_io::write_atomically(path, |tmp| {
            let mut bytes = CACHE_MAGIC.to_vec();
            bytes.extend_from_slice(bytemuck::cast_slice(&samples));
            std::fs::write(tmp, bytes).map_err(|e| crate::Error::io(tmp, e))
        });
    }
    Ok(samples)
}
