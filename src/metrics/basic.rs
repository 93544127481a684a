//! MSE, RMSE, PSNR and PSQNR (study §5.1, §5.5).

use rayon::prelude::*;

use super::bpmse::check_same_size;
use crate::error::Result;
use crate::image_io::{Image, linear_to_srgb, to_srgb8};

/// Mean over pixels and channels of the squared difference. Blocks of pixels are summed in
/// parallel, then the block sums in order: the same value on any number of threads.
pub fn mse(a: &Image, b: &Image) -> Result<f64> {
    check_same_size(a, b)?;
    let blocks: Vec<f64> = a
        .pixels
        .par_chunks(4096)
        .zip(b.pixels.par_chunks(4096))
        .map(|(pa, pb)| {
            pa.iter()
                .zip(pb)
                .flat_map(|(p, q)| (0..3).map(move |c| (f64::from(p[c]) - f64::from(q[c])).powi(2)))
                .sum()
        })
        .collect();
    Ok(blocks.iter().sum::<f64>() / (a.pixels.len() * 3) as f64)
}

pub fn rmse(a: &Image, b: &Image) -> Result<f64> {
    Ok(mse(a, b)?.sqrt())
}

/// PSNR in dB of linear images with peak value 1 (eq. 5.3); infinite for equal images.
pub fn psnr(a: &Image, b: &Image) -> Result<f64> {
    Ok(psnr_of_mse(mse(a, b)?))
}

/// PSNR in dB, peak 1, of a mean squared error.
pub fn psnr_of_mse(mse: f64) -> f64 {
    10.0 * (1.0 / mse).log10()
}

/// PSNR in dB of both images quantised to 8-bit sRGB, with peak 255: the error a viewer can
/// see on an 8-bit display.
pub fn psqnr(a: &Image, b: &Image) -> Result<f64> {
    check_same_size(a, b)?;
    Ok(psqnr_of_codes(&to_srgb8(&a.pixels), &to_srgb8(&b.pixels)))
}

/// PSQNR of two images given by their 8-bit sRGB codes (as `to_srgb8` makes them).
pub fn psqnr_of_codes(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len(), "code counts");
    // Integer sums are exact: the same on any number of threads.
    let sum: u64 = a
        .par_chunks(1 << 16)
        .zip(b.par_chunks(1 << 16))
        .map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(&p, &q)| (i64::from(p) - i64::from(q)).pow(2) as u64)
                .sum::<u64>()
        })
        .sum();
    let mse = sum as f64 / a.len() as f64;
    10.0 * (255.0f64 * 255.0 / mse).log10()
}

/// PSNR (peak 255) of an image's sRGB values against their own 8-bit quantisation. For
/// values spread evenly over the codes this is the study's PSQNR, 10·log10(255² · 12) ≈
/// 58.92 dB (eq. 5.20): approximation errors below it are invisible on an 8-bit display.
pub fn quantisation_psnr(a: &Image) -> f64 {
    let sum: f64 = a
        .pixels
        .iter()
        .flat_map(|p| p.iter().map(|&v| linear_to_srgb(v) as f64 * 255.0))
        .map(|v| (v - v.round()).powi(2))
        .sum();
    let mse = sum / (a.pixels.len() * 3) as f64;
    10.0 * (255.0f64 * 255.0 / mse).log10()
}

/// The study's theoretical 8-bit PSQNR: 10·log10((2^b − 1)² / (1/12)).
pub fn theoretical_psqnr(bits: u32) -> f64 {
    let peak = ((1u64 << bits) - 1) as f64;
    10.0 * (peak * peak * 12.0).log10()
}
