//! Sampling patterns: 5-D samples (x, y, t, u, v) plus a transparency threshold.
//!
//! A sample is a pure function of (pixel, sample index, seed), after pbrt-v4's sampler
//! contract. Two kinds of sampler exist:
//! - hashed ones (`random`, `sobol-owen`) are evaluated on the fly from a counter-based hash, on the GPU
//!   and identically in the CPU oracle, with no repetition across the image;
//! - table ones (all others) are generated on the host as an N×N-pixel tile that repeats
//!   over the image (study §6.2), N chosen by [`table_tile_size`].

mod best_candidate;
mod disk;
mod grid;
mod halton;
mod hash;
mod hwlds;
mod latin;
mod pmj02;
mod rng;
pub mod sobol;
mod sobol_owen;
mod stratified;
mod table;
pub use table::cache_dir;
mod zsobol;

pub use best_candidate::Distance;
pub use disk::{concentric_disk, concentric_disk_bits};
pub use hash::{SECOND_HASH_KEY, pcg4d, unit_float};
pub use hwlds::standard_positions;
pub use rng::Pcg32;
pub use table::{SampleTable, table_tile_size};

use bytemuck::{Pod, Zeroable};

use crate::error::{Error, Result};
use crate::progress::Progress;

/// One sample as the rasterizer consumes it. Keep in sync with `Sample` in
/// `shaders/common.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct Sample {
    /// Position inside the pixel, [0, 1)².
    pub x: f32,
    pub y: f32,
    /// Time in [0, 1) over the shutter.
    pub t: f32,
    /// Stochastic-transparency threshold in [0, 1).
    pub alpha: f32,
    /// Lens position on the unit disk (u, v after the concentric map).
    pub lens: [f32; 2],
    /// (u, v) in the unit square, before the concentric map (for export and analysis).
    pub square: [f32; 2],
}

impl Sample {
    /// The five sample dimensions in the unit hypercube: x, y (within the pixel), t, u, v.
    pub fn unit(&self) -> [f64; 5] {
        [self.x, self.y, self.t, self.square[0], self.square[1]].map(f64::from)
    }
}

/// Most samples per pixel any sampler generates (the study's references use 16384).
pub const MAX_SPP: u32 = 1 << 16;

/// The sampling patterns, named as everywhere in strata.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SamplerKind {
    Random,
    Stratified,
    Latin,
    BestCandidate,
    BestCandidateSqrt,
    Hwlds,
    Grid,
    SobolOwen,
    Zsobol,
    Pmj02,
    Halton,
}

impl SamplerKind {
    pub const ALL: [SamplerKind; 11] = [
        SamplerKind::Random,
        SamplerKind::Stratified,
        SamplerKind::Latin,
        SamplerKind::BestCandidate,
        SamplerKind::BestCandidateSqrt,
        SamplerKind::Hwlds,
        SamplerKind::Grid,
        SamplerKind::SobolOwen,
        SamplerKind::Zsobol,
        SamplerKind::Pmj02,
        SamplerKind::Halton,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Random => "random",
            SamplerKind::Stratified => "stratified",
            SamplerKind::Latin => "latin",
            SamplerKind::BestCandidate => "best-candidate",
            SamplerKind::BestCandidateSqrt => "best-candidate-sqrt",
            SamplerKind::Hwlds => "hwlds",
            SamplerKind::Grid => "grid",
            SamplerKind::SobolOwen => "sobol-owen",
            SamplerKind::Zsobol => "zsobol",
            SamplerKind::Pmj02 => "pmj02",
            SamplerKind::Halton => "halton",
        }
    }

    /// Hashed samplers need no table: the GPU evaluates them per sample.
    pub fn is_hashed(self) -> bool {
        matches!(self, SamplerKind::Random | SamplerKind::SobolOwen)
    }

    /// Tile width of this sampler's table (1 for hashed samplers, which have none).
    pub fn tile_size(self, spp: u32) -> u32 {
        match self {
            _ if self.is_hashed() => 1,
            SamplerKind::BestCandidate | SamplerKind::BestCandidateSqrt => {
                best_candidate::tile_size(spp)
            }
            _ => table_tile_size(spp),
        }
    }
}

impl std::fmt::Display for SamplerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SamplerKind {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = Self::ALL.iter().map(|k| k.name()).collect();
                Error::bad_input(format!(
                    "unknown sampler '{s}': choose one of {}",
                    names.join(", ")
                ))
            })
    }
}

/// The hash function of a hashed sampler; `HASH_SAMPLER` in `shaders/raster.wgsl`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HashedKind {
    Random = 1,
    SobolOwen = 2,
}

/// Where the rasterizer gets its samples from.
#[derive(Debug, Clone)]
pub enum SampleSource {
    /// Hash of (pixel, index, seed), evaluated per sample on the GPU.
    Hashed { kind: HashedKind, seed: u32 },
    /// A repeating tile generated on the host.
    Table(SampleTable),
}

impl SampleSource {
    /// The raster's `HASH_SAMPLER` constant: 0 for a table, else the hash kind.
    pub fn shader_kind(&self) -> u32 {
        match self {
            SampleSource::Hashed { kind, .. } => *kind as u32,
            SampleSource::Table(_) => 0,
        }
    }

    /// The table to upload; empty for hashed samplers, which the GPU evaluates itself.
    pub fn table_samples(&self) -> &[Sample] {
        match self {
            SampleSource::Table(t) => &t.samples,
            SampleSource::Hashed { .. } => &[],
        }
    }

    /// Builds the source for `kind` at `spp` samples per pixel. Best-candidate tables are
    /// slow to make: they come from the on-disk cache when present (see [`table::cached`]).
    pub fn new(kind: SamplerKind, spp: u32, seed: u32, progress: &dyn Progress) -> Result<Self> {
        Self::build(kind, spp, seed, progress, true)
    }

    /// Like [`SampleSource::new`] but always generates (benchmarks time the generator).
    pub fn uncached(
        kind: SamplerKind,
        spp: u32,
        seed: u32,
        progress: &dyn Progress,
    ) -> Result<Self> {
        Self::build(kind, spp, seed, progress, false)
    }

    fn build(
        kind: SamplerKind,
        spp: u32,
        seed: u32,
        progress: &dyn Progress,
        use_cache: bool,
    ) -> Result<Self> {
        check_spp(spp)?;
        let tile = kind.tile_size(spp);
        // The raster wraps pixels into a table's tile by a mask (raster.wgsl `pixel_slot`).
        assert!(tile.is_power_of_two(), "{kind} tiles of {tile} pixels");
        let table = |samples| SampleSource::Table(SampleTable { tile, spp, samples });
        Ok(match kind {
            SamplerKind::Random => SampleSource::Hashed {
                kind: HashedKind::Random,
                seed,
            },
            SamplerKind::SobolOwen => SampleSource::Hashed {
                kind: HashedKind::SobolOwen,
                seed,
            },
            SamplerKind::Stratified => {
                SampleSource::Table(SampleTable::generate(spp, seed, stratified::pixel_samples))
            }
            SamplerKind::Latin => {
                SampleSource::Table(SampleTable::generate(spp, seed, latin::pixel_samples))
            }
            SamplerKind::Grid => {
                SampleSource::Table(SampleTable::generate(spp, seed, grid::pixel_samples))
            }
            SamplerKind::Pmj02 => {
                SampleSource::Table(SampleTable::generate(spp, seed, pmj02::pixel_samples))
            }
            SamplerKind::Hwlds => table(hwlds::tile_samples(tile, spp, seed)),
            SamplerKind::Halton => table(halton::tile_samples(tile, spp, seed)),
            SamplerKind::Zsobol => table(zsobol::tile_samples(tile, spp, seed)),
            SamplerKind::BestCandidate | SamplerKind::BestCandidateSqrt => {
                let metric = if kind == SamplerKind::BestCandidate {
                    Distance::Euclidean
                } else {
                    Distance::SqrtSum
                };
                let generate = || best_candidate::tile_samples(tile, spp, seed, metric, progress);
                if use_cache {
                    table(table::cached(kind.name(), tile, spp, seed, generate)?)
                } else {
                    table(generate())
                }
            }
        })
    }

    /// Sample `index` of pixel (px, py): what the GPU computes, bit for bit except for the
    /// sin/cos of the lens map in hashed samplers.
    pub fn sample(&self, px: u32, py: u32, index: u32) -> Sample {
        match self {
            SampleSource::Hashed {
                kind: HashedKind::Random,
                seed,
            } => random_sample(px, py, index, *seed),
            SampleSource::Hashed {
                kind: HashedKind::SobolOwen,
                seed,
            } => sobol_owen::sample(px, py, index, *seed),
            SampleSource::Table(table) => table.get(px, py, index),
        }
    }
}

/// Refuses sample counts a sampler cannot take: none, or more than [`MAX_SPP`].
pub fn check_spp(spp: u32) -> Result<()> {
    if spp == 0 {
        return Err(Error::bad_input(
            "0 samples per pixel: a render needs at least 1",
        ));
    }
    if spp > MAX_SPP {
        return Err(Error::Limits(format!(
            "too many samples per pixel ({spp}): at most {MAX_SPP} samples per pixel (a table of one pixel's samples stays ≤ 2 MiB; render more chunks of fewer samples and average for more)"
        )));
    }
    Ok(())
}

/// The `random` sampler: every dimension an independent hash value (study §3.9).
pub fn random_sample(px: u32, py: u32, index: u32, seed: u32) -> Sample {
    let h0 = pcg4d([px, py, index, seed]);
    let h1 = pcg4d([px, py, index, seed ^ SECOND_HASH_KEY]);
    Sample {
        x: unit_float(h0[0]),
        y: unit_float(h0[1]),
        t: unit_float(h0[2]),
        alpha: unit_float(h1[1]),
        lens: concentric_disk_bits(h0[3], h1[0]),
        square: [unit_float(h0[3]), unit_float(h1[0])],
    }
}

/// A sample from 0.32 fixed-point values of x, y, t, u, v and the threshold, with the
/// integer lens map the GPU uses (so hashed samplers built on it agree with the shader bit
/// for bit).
pub(crate) fn sample_from_bits(bits: [u32; 6]) -> Sample {
    let [x, y, t, u, v, alpha] = bits.map(unit_float);
    Sample {
        x,
        y,
        t,
        alpha,
        lens: concentric_disk_bits(bits[3], bits[4]),
        square: [u, v],
    }
}

/// Builds a [`Sample`] from unit-square coordinates, mapping (u, v) to the lens disk in f64.
pub(crate) fn sample_from_unit(x: f64, y: f64, t: f64, u: f64, v: f64, alpha: f64) -> Sample {
    let lens = concentric_disk(u, v);
    Sample {
        x: below_one(x),
        y: below_one(y),
        t: below_one(t),
        alpha: below_one(alpha),
        lens: [lens[0] as f32, lens[1] as f32],
        square: [below_one(u), below_one(v)],
    }
}

/// Rounds to f32 while keeping the value < 1 (rounding can reach 1.0 from below).
fn below_one(x: f64) -> f32 {
    (x as f32).min(1.0 - f32::EPSILON / 2.0)
}
