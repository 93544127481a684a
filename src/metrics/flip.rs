//! FLIP (Andersson et al. 2020) through NVIDIA's reference implementation (`nv-flip`), the
//! outside perceptual reference: LDR FLIP on the sRGB-encoded 8-bit images.

use super::bpmse::check_same_size;
use crate::error::Result;
use crate::image_io::{Image, srgb8};

fn to_flip(image: &Image) -> nv_flip::FlipImageRgb8 {
    let bytes: Vec<u8> = image.pixels.iter().flat_map(|p| p.map(srgb8)).collect();
    nv_flip::FlipImageRgb8::with_data(image.width, image.height, &bytes)
}

/// Per-pixel FLIP error in [0, 1], at the crate's default 67 pixels per degree.
pub fn flip_map(reference: &Image, test: &Image) -> Result<Vec<f32>> {
    check_same_size(reference, test)?;
    let map = nv_flip::flip(
        to_flip(reference),
        to_flip(test),
        nv_flip::DEFAULT_PIXELS_PER_DEGREE,
    );
    Ok(map.to_vec())
}

/// Mean FLIP error.
pub fn flip(reference: &Image, test: &Image) -> Result<f64> {
    let map = flip_map(reference, test)?;
    Ok(map.iter().map(|&v| v as f64).sum::<f64>() / map.len() as f64)
}
