//! BPMSE, the band-pass pyramid mean square error (study §5.3, colour §5.4).
//!
//! Band k is LP(σk) − LP(σk+1) with σ = 0, ½, 1, 2, 4, 8, 16; FRMSE_k is the RMSE of the
//! band of the difference image (the filter is linear, so BP(A) − BP(B) = BP(A − B)), with
//! the Euclidean distance over R, G, B per pixel; BPMSE = Σ W_k FRMSE_k over the six bands.
//! The low-pass residual beyond σ = 16 is not used.

use rayon::prelude::*;

use super::blur::{Plane, RowPass, gaussian_blur_then};
use super::pool::ScratchPlane;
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
fn difference_planes(a: &Image, b: &Image, mode: ColourMode) -> Vec<ScratchPlane> {
    let (w, h) = (a.width as usize, a.height as usize);
    let difference = |value: &(dyn Fn([f32; 3]) -> f32 + Sync)| {
        let mut plane = ScratchPlane::new(w, h);
        plane
            .data
            .par_iter_mut()
            .zip(&a.pixels)
            .zip(&b.pixels)
            .for_each(|((d, &p), &q)| *d = value(p) - value(q));
        plane
    };
    match mode {
        ColourMode::Rgb => vec![
            difference(&|p| p[0]),
            difference(&|p| p[1]),
            difference(&|p| p[2]),
        ],
        ColourMode::Mono => vec![difference(&crate::image_io::luminance)],
    }
}

/// Walks the pyramid of every channel's difference plane D: for each band k, `finish(k,
/// finer, coarser)` runs on each band of rows of the two low-passes as soon as the coarser
/// one is computed (band k is `finer − coarser` pixel by pixel), then `visit(k, results,
/// finer, coarser)` gets finish's results in order and the whole planes. Each low-pass is
/// D ∗ g_σ from the unfiltered D (not a cascade of blurs); three planes serve the pyramid.
fn for_each_band<T: Send>(
    a: &Image,
    b: &Image,
    mode: ColourMode,
    finish: impl Fn(usize, &[f32], &[f32]) -> T + Sync,
    mut visit: impl FnMut(usize, Vec<T>, &Plane, &Plane),
) {
    let (w, h) = (a.width as usize, a.height as usize);
    let mut scratch = RowPass::new(w, h);
    let mut finer = ScratchPlane::new(w, h);
    let mut coarser = ScratchPlane::new(w, h);
    for diff in difference_planes(a, b, mode) {
        for (k, &sigma) in SIGMAS.iter().enumerate().skip(1) {
            if k > 1 {
                std::mem::swap(&mut finer, &mut coarser);
            }
            // σ0 = 0: the finest low-pass is D itself.
            let finer = if k == 1 { &diff } else { &finer };
            let results =
                gaussian_blur_then(&diff, sigma, &mut scratch, &mut coarser, |first, rows| {
                    finish(k - 1, &finer.data[first..first + rows.len()], rows)
                });
            visit(k - 1, results, finer, &coarser);
        }
    }
}

/// Σ (f − c)² in f64, in 8 interleaved partial sums (added in a fixed order, so the result
/// does not depend on threads) that vector units add side by side instead of one long
/// chain of dependent adds.
fn squared_difference_sum(finer: &[f32], coarser: &[f32]) -> f64 {
    const LANES: usize = 8;
    let mut lanes = [0.0f64; LANES];
    let add = |lanes: &mut [f64; LANES], f: &[f32; LANES], c: &[f32; LANES]| {
        for i in 0..LANES {
            let v = (f[i] - c[i]) as f64;
            lanes[i] += v * v;
        }
    };
    let (f_blocks, f_rest) = finer.as_chunks::<LANES>();
    let (c_blocks, c_rest) = coarser.as_chunks::<LANES>();
    for (f, c) in f_blocks.iter().zip(c_blocks) {
        add(&mut lanes, f, c);
    }
    let (mut f, mut c) = ([0.0f32; LANES], [0.0f32; LANES]);
    f[..f_rest.len()].copy_from_slice(f_rest);
    c[..c_rest.len()].copy_from_slice(c_rest);
    add(&mut lanes, &f, &c);
    lanes.iter().sum()
}

/// FRMSE_k of A against B for all six bands.
pub fn band_errors(a: &Image, b: &Image, mode: ColourMode) -> Result<BandErrors> {
    check_same_size(a, b)?;
    let mut sums = [0.0f64; BANDS];
    for_each_band(
        a,
        b,
        mode,
        |_, finer, coarser| squared_difference_sum(finer, coarser),
        |k, rows, _, _| sums[k] += rows.iter().sum::<f64>(),
    );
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
    for_each_band(
        a,
        b,
        mode,
        |_, _, _| (),
        |k, _, finer, coarser| {
            squared[k]
                .par_iter_mut()
                .zip(&finer.data)
                .zip(&coarser.data)
                .for_each(|((s, &f), &c)| *s += (f - c) * (f - c));
        },
    );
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
