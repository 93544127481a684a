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
/// `~/.cache/strata`. `STRATA_CACHE_DIR=""` turns the cache off (never the working folder).
pub fn cache_dir() -> Option<std::path::PathBuf> {
    if let Some(dir) = std::env::var_os("STRATA_CACHE_DIR") {
        return (!dir.is_empty()).then(|| dir.into());
    }
    let base = std::env::var_os("XDG_CACHE_HOME")
        .filter(|d| !d.is_empty())
        .map(std::path::PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME")
                .filter(|h| !h.is_empty())
                .map(|h| std::path::PathBuf::from(h).join(".cache"))
        })?;
    Some(base.join("strata"))
}

const CACHE_MAGIC: &[u8; 16] = b"strata-samples2\n";
/// Bump when a cached generator changes, so old tables are not reused.
const CACHE_VERSION: u32 = 1;

/// Whether every dimension of `s` lies where a generator puts it: x, y, t, alpha and the
/// square lens coordinates in [0, 1), the lens point on the unit disk.
fn in_range(s: &Sample) -> bool {
    let unit = |v: f32| (0.0..1.0).contains(&v);
    [s.x, s.y, s.t, s.alpha, s.square[0], s.square[1]]
        .into_iter()
        .all(unit)
        && s.lens.iter().all(|v| v.is_finite())
        && s.lens[0] * s.lens[0] + s.lens[1] * s.lens[1] <= 1.0 + 1e-5
}

/// A cached table's bytes: magic, FNV-64 checksum of the samples, samples. `None` when the
/// file is not a valid table of `expected` samples (wrong length, checksum or values).
fn decode(bytes: &[u8], expected: usize) -> Option<Vec<Sample>> {
    let header = CACHE_MAGIC.len() + 8;
    if bytes.len() != header + expected * size_of::<Sample>() || !bytes.starts_with(CACHE_MAGIC) {
        return None;
    }
    let stored = u64::from_le_bytes(bytes[CACHE_MAGIC.len()..header].try_into().ok()?);
    let body = &bytes[header..];
    if crate::checkpoint::fingerprint([body]) != stored {
        return None;
    }
    let samples: Vec<Sample> = body
        .chunks_exact(size_of::<Sample>())
        .map(bytemuck::pod_read_unaligned)
        .collect();
    samples.iter().all(in_range).then_some(samples)
}

fn encode(samples: &[Sample]) -> Vec<u8> {
    let body: &[u8] = bytemuck::cast_slice(samples);
    let mut bytes = CACHE_MAGIC.to_vec();
    bytes.extend_from_slice(&crate::checkpoint::fingerprint([body]).to_le_bytes());
    bytes.extend_from_slice(body);
    bytes
}

/// Loads the table keyed by (sampler, tile, spp, seed) from the cache, or generates it and
/// stores it (atomically; a cache that cannot be written is skipped, not an error). A cached
/// file is data from disk: one that fails its checksum or holds a value out of range is
/// regenerated and replaced, never used.
pub fn cached(
    sampler: &str,
    tile: u32,
    spp: u32,
    seed: u32,
    generate: impl FnOnce() -> Vec<Sample>,
) -> crate::Result<Vec<Sample>> {
    let expected = tile as usize * tile as usize * spp as usize;
    let path = cache_dir().map(|d| {
        d.join(format!(
            "{sampler}-v{CACHE_VERSION}-{tile}px-{spp}spp-seed{seed}.bin"
        ))
    });
    if let Some(path) = &path
        && let Ok(bytes) = std::fs::read(path)
        && let Some(samples) = decode(&bytes, expected)
    {
        return Ok(samples);
    }
    let samples = generate();
    if let Some(path) = &path
        && let Some(dir) = path.parent()
        && std::fs::create_dir_all(dir).is_ok()
    {
        let _ = crate::image_io::write_atomically(path, |tmp| {
            std::fs::write(tmp, encode(&samples)).map_err(|e| crate::Error::io(tmp, e))
        });
    }
    Ok(samples)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> Vec<Sample> {
        (0..8)
            .map(|i| Sample {
                x: i as f32 / 8.0,
                y: 0.5,
                t: 0.25,
                alpha: 0.75,
                lens: [0.6, -0.6],
                square: [0.1, 0.9],
            })
            .collect()
    }

    #[test]
    fn cached_tables_are_verified_before_use() {
        let good = encode(&table());
        assert_eq!(decode(&good, 8), Some(table()));
        assert_eq!(decode(&good, 7), None, "wrong length");
        let mut flipped = good.clone();
        *flipped.last_mut().expect("bytes") ^= 1;
        assert_eq!(decode(&flipped, 8), None, "checksum");
        // Garbage with a valid checksum (a file written by something else): range check.
        let mut garbage = table();
        garbage[3].x = -1.1e28;
        assert_eq!(decode(&encode(&garbage), 8), None, "x out of [0, 1)");
        garbage[3].x = 0.5;
        garbage[3].lens = [1.0, 1.0];
        assert_eq!(
            decode(&encode(&garbage), 8),
            None,
            "lens point off the disk"
        );
        let mut old = good;
        old[..16].copy_from_slice(b"strata-samples1\n");
        assert_eq!(decode(&old, 8), None, "old format");
    }
}
