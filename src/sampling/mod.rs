//! Sampling patterns: 5-D samples (x, y, t, u, v) plus a transparency threshold.
//!
//! A sample is a pure function of (pixel, sample index, seed), after pbrt-v4's sampler
//! contract. Two kinds of sampler exist:
//! - hashed ones (`random`) are evaluated on the fly from a counter-based hash, on the GPU
//!   and identically in the CPU oracle, with no repetition across the image;
//! - table ones (`stratified`, `grid`) are generated on the host as an N×N-pixel tile that repeats
//!   over the image (study §6.2), N chosen by [`table_tile_size`].

mod disk;
mod grid;
mod hash;
mod rng;
mod stratified;
mod table;

pub use disk::{concentric_disk, concentric_disk_f32};
pub use hash::{SECOND_HASH_KEY, pcg4d, unit_float};
pub use rng::Pcg32;
pub use table::{SampleTable, table_tile_size};

use bytemuck::{Pod, Zeroable};

use crate::error::{Error, Result};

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
    pub _pad: [f32; 2],
}

/// The sampling patterns, named as everywhere in strata.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SamplerKind {
    Random,
    Stratified,
    Grid,
}

impl SamplerKind {
    pub const ALL: [SamplerKind; 3] = [
        SamplerKind::Random,
        SamplerKind::Stratified,
        SamplerKind::Grid,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Random => "random",
            SamplerKind::Stratified => "stratified",
            SamplerKind::Grid => "grid",
        }
    }

    /// Hashed samplers need no table: the GPU evaluates them per sample.
    pub fn is_hashed(self) -> bool {
        matches!(self, SamplerKind::Random)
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

/// Where the rasterizer gets its samples from.
#[derive(Debug, Clone)]
pub enum SampleSource {
    /// Hash of (pixel, index, seed): `random`.
    Hashed { seed: u32 },
    /// A repeating tile generated on the host.
    Table(SampleTable),
}

impl SampleSource {
    /// Builds the source for `kind` at `spp` samples per pixel.
    pub fn new(kind: SamplerKind, spp: u32, seed: u32) -> Self {
        match kind {
            SamplerKind::Random => SampleSource::Hashed { seed },
            SamplerKind::Stratified => {
                SampleSource::Table(SampleTable::generate(spp, seed, stratified::pixel_samples))
            }
            SamplerKind::Grid => {
                SampleSource::Table(SampleTable::generate(spp, seed, grid::pixel_samples))
            }
        }
    }

    /// Sample `index` of pixel (px, py): what the GPU computes, bit for bit except for the
    /// sin/cos of the lens map in hashed samplers.
    pub fn sample(&self, px: u32, py: u32, index: u32) -> Sample {
        match self {
            SampleSource::Hashed { seed } => random_sample(px, py, index, *seed),
            SampleSource::Table(table) => table.get(px, py, index),
        }
    }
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
        lens: concentric_disk_f32(unit_float(h0[3]), unit_float(h1[0])),
        _pad: [0.0; 2],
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
        _pad: [0.0; 2],
    }
}

/// Rounds to f32 while keeping the value < 1 (rounding can reach 1.0 from below).
fn below_one(x: f64) -> f32 {
    (x as f32).min(1.0 - f32::EPSILON / 2.0)
}
