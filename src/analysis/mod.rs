//! Analysis tools: correlation statistics, per-scene normalisation, dithering references.

pub mod dither;
pub mod stats;
