//! BPMSE, the band-pass pyramid mean square error (study §5.3, colour §5.4).
//!
//! Band k is LP(σk) − LP(σk+1) with σ = 0, ½, 1, 2, 4, 8, 16; FRMSE_k is the RMSE of the
//! band of the difference image (the filter is linear, so BP(A) − BP(B) = BP(A − B)), with
//! the Euclidean distance over R, G, B per pixel; BPMSE = Σ W_k FRMSE_k over the six bands.
//! The low-pass residual beyond σ = 16 is not used.

use rayon::prelude::*;

use super::blur::{Plane, gaussian_blur};
use crate::error::{Error, Result};
use crate::image_io::Image;

/// Standard deviations of the low-pass pyramid, in pixels.
pub const SIGMAS: [f64; 7] = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0];
/// Number of band-pass levels.
pub const BANDS: usize = 6;

/// How colour is compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColourMode {
    /// Euclidean distance over linear R, G, B (study eq. 5.18).
    Rgb,
    /// Rec. 709 luminance only (the study's weight fitting).
    Mono,
}

/// The six per-band errors FRMSE_1 … FRMSE_6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandErrors(pub [f64; BANDS]);

impl BandErrors {
    /// BPMSE with the given band weights.
    pub fn weighted(&self, weights: &[f64; BANDS]) -> f64 {
        self.0.iter().zip(weights).map(|(e, w)| e * w).sum()
    }
}

pub fn check_same_size(a: &Image, b: &Image) -> Result<()> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(Error::bad_input(format!(
            "image sizes differ: {}×{} and {}×{}",
            a.width, a.height, b.width, b.height
        )));
    }
    Ok(())
}

/// Difference planes A − B, one per compared channel.
fn difference_planes(a: &Image, b: &Image, mode: ColourMode) -> Vec<Plane> {
    let (w, h) = (a.width as usize, a.height as usize);
    match mode {
        ColourMode::Rgb => (0..3)
            .map(|c| {
                let data = a
                    .pixels
                    .par_iter()
                    .zip(&b.pixels)
                    .map(|(p, q)| p[c] - q[c])
                    .collect();
                Plane::new(w, h, data)
            })
            .collect(),
        ColourMode::Mono => {
            let data = a
                .pixels
                .par_iter()
                .zip(&b.pixels)
                .map(|(p, q)| crate::image_io::luminance(*p) - crate::image_io::luminance(*q))
                .collect();
            vec![Plane::new(w, h, data)]
        }
    }
}

/// Calls `visit(k, band)` for every band k of every channel's difference plane D.
/// Each low-pass is D ∗ g_σ from the unfiltered D (not a cascade of blurs).
fn for_each_band(a: &Image, b: &Image, mode: ColourMode, mut visit: impl FnMut(usize, &Plane)) {
    for diff in difference_planes(a, b, mode) {
        let mut finer = diff.clone();
        for (k, &sigma) in SIGMAS.iter().enumerate().skip(1) {
            let coarser = gaussian_blur(&diff, sigma);
            let band = finer.map2(&coarser, |f, c| f - c);
            visit(k - 1, &band);
            finer = coarser;
        }
    }
}

/// FRMSE_k of A against B for all six bands.
pub fn band_errors(a: &Image, b: &Image, mode: ColourMode) -> Result<BandErrors> {
    check_same_size(a, b)?;
    let mut sums = [0.0f64; BANDS];
    for_each_band(a, b, mode, |k, band| {
        // Fixed-size blocks summed in order: rayon's own `sum` splits by work stealing, which
        // would make the last bits depend on timing.
        let blocks: Vec<f64> = band
            .data
            .par_chunks(4096)
            .map(|block| block.iter().map(|&v| v as f64 * v as f64).sum())
            .collect();
        sums[k] += blocks.iter().sum::<f64>();
    });
    let n = a.pixels.len() as f64;
    Ok(BandErrors(sums.map(|s| (s / n).sqrt())))
}

/// BPMSE of A against B with `weights`.
pub fn bpmse(a: &Image, b: &Image, weights: &[f64; BANDS], mode: ColourMode) -> Result<f64> {
    Ok(band_errors(a, b, mode)?.weighted(weights))
}

/// Per-pixel weighted band error Σ_k W_k |BP_k(A − B)(p)| (Euclidean over channels): where
/// in the image the BPMSE comes from. Its mean is not BPMSE (RMS is taken per band there).
pub fn heatmap(a: &Image, b: &Image, weights: &[f64; BANDS], mode: ColourMode) -> Result<Plane> {
    check_same_size(a, b)?;
    let (w, h) = (a.width as usize, a.height as usize);
    // Squared band magnitude per pixel, summed over channels, for each band.
    let mut squared = vec![vec![0.0f32; w * h]; BANDS];
    for_each_band(a, b, mode, |k, band| {
        squared[k]
            .par_iter_mut()
            .zip(&band.data)
            .for_each(|(s, &v)| *s += v * v);
    });
    let data = (0..w * h)
        .into_par_iter()
        .map(|i| {
            (0..BANDS)
                .map(|k| weights[k] as f32 * squared[k][i].sqrt())
                .sum()
        })
        .collect();
    Ok(Plane::new(w, h, data))
}
