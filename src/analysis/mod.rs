//! Analysis tools: a frame's cost against spp, star discrepancy, spectra, correlation
//! statistics, per-scene normalisation, dithering references, and a small canvas for figures.

pub mod cost_line;
pub mod discrepancy;
pub mod dither;
pub mod patterns;
pub mod plot;
pub mod spectrum;
pub mod stats;
