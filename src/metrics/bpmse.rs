//! BPMSE, the band-pass pyramid mean square error (study §5.3, colour §5.4).
//!
//! Band k is LP(σk) − LP(σk+1) with σ = 0, ½, 1, 2, 4, 8, 16; FRMSE_k is the RMSE of the
//! band of the difference image (the filter is linear, so BP(A) − BP(B) = BP(A − B)), with
//! the Euclidean distance over R, G, B per pixel; BPMSE = Σ W_k FRMSE_k over the six bands.
//! The low-pass residual beyond σ = 16 is not used. Mono BPMSE compares Rec. 709 luminance;
//! its bands are taken as the luminance of the three channels' bands (the same by
//! linearity, up to rounding), so one pyramid serves both modes.

use rayon::prelude::*;

use super::blur::{
    Plane, RowPass, convolve_columns_many_then, convolve_rows_pair_into, gaussian_kernel,
};
use super::pool::ScratchPlane;
use super::simd::{vector_unit, vectorised};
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

/// The difference planes A − B of the three channels, in one pass over the images.
fn difference_planes(a: &Image, b: &Image) -> [ScratchPlane; 3] {
    const RUN: usize = 4096;
    let (w, h) = (a.width as usize, a.height as usize);
    ScratchPlane::three(w, h, RUN, |run, [d0, d1, d2]| {
        let range = run * RUN..run * RUN + d0.len();
        for (i, (p, q)) in a.pixels[range.clone()]
            .iter()
            .zip(&b.pixels[range])
            .enumerate()
        {
            d0[i] = p[0] - q[0];
            d1[i] = p[1] - q[1];
            d2[i] = p[2] - q[2];
        }
    })
}

/// Rows of the two low-passes around one band of the pyramid, for the three channels:
/// the band is `finer[c][i] − coarser[c][i]`.
struct BandRows<'a> {
    finer: [&'a [f32]; 3],
    coarser: [&'a [f32]; 3],
}

impl BandRows<'_> {
    /// The band's value of channel `c` at pixel `i` of the rows.
    fn rgb(&self, i: usize) -> [f32; 3] {
        [0, 1, 2].map(|c| self.finer[c][i] - self.coarser[c][i])
    }

    /// The band of the luminance difference: by linearity, the luminance of the channels'
    /// bands (the same value as band-passing the luminance difference, up to rounding).
    fn mono(&self, i: usize) -> f32 {
        crate::image_io::luminance(self.rgb(i))
    }
}

/// Walks the band-pass pyramid of the three channels' difference planes D_c, band by band:
/// for band k, each channel's low-pass D_c ∗ g_σ (from the unfiltered D_c, not a cascade of
/// blurs) is computed, and `finish(k, first, rows)` runs on each run of rows starting at
/// pixel `first` as soon as the last channel's rows are done (in cache); `visit(k,
/// results)` gets finish's results in order. Six planes serve the pyramid.
fn for_each_band<T: Send>(
    a: &Image,
    b: &Image,
    finish: impl Fn(usize, usize, &BandRows) -> T + Sync,
    mut visit: impl FnMut(usize, usize, Vec<T>),
) {
    let (w, h) = (a.width as usize, a.height as usize);
    let diff = difference_planes(a, b);
    // The horizontal passes of σ_k and σ_k+1 are done together (odd k), the second kept for
    // the next band.
    let mut rows = [0, 1, 2].map(|_| RowPass::new(w, h));
    let mut next_rows = [0, 1, 2].map(|_| RowPass::new(w, h));
    let mut finer = [0, 1, 2].map(|_| ScratchPlane::new(w, h));
    let mut coarser = [0, 1, 2].map(|_| ScratchPlane::new(w, h));
    for (k, &sigma) in SIGMAS.iter().enumerate().skip(1) {
        if k > 1 {
            std::mem::swap(&mut finer, &mut coarser);
        }
        // σ0 = 0: the finest low-pass is D itself.
        let finer = if k == 1 { &diff } else { &finer };
        let kernel = gaussian_kernel(sigma);
        if k % 2 == 1 {
            let next = gaussian_kernel(SIGMAS[k + 1]);
            for ((d, rows), next_rows) in diff.iter().zip(&mut rows).zip(&mut next_rows) {
                convolve_rows_pair_into(d, &next, &kernel, next_rows, rows);
            }
        } else {
            std::mem::swap(&mut rows, &mut next_rows);
        }
        let [r0, r1, r2] = &rows;
        let [c0, c1, c2] = &mut coarser;
        let outs: [&mut Plane; 3] = [c0, c1, c2];
        let results = convolve_columns_many_then([r0, r1, r2], &kernel, outs, |first, rows| {
            let range = first..first + rows[0].len();
            let band = BandRows {
                finer: [0, 1, 2].map(|c| &finer[c].data[range.clone()]),
                coarser: rows,
            };
            finish(k - 1, first, &band)
        });
        visit(k - 1, w * h, results);
    }
}

/// Σ band² over the rows for each channel, and Σ of the luminance band², in f64. Each sum
/// is kept in 8 interleaved partial sums (added in a fixed order, so the result does not
/// depend on threads) that vector units add side by side instead of one long chain.
fn band_sums(band: &BandRows) -> ([f64; 3], f64) {
    band_sums_on(vector_unit(), band)
}

vectorised! {
    /// `band_sums` compiled for a vector unit; the partial sums do not depend on it.
    fn band_sums_on<L>(band: &BandRows) -> ([f64; 3], f64) {
    const LANES: usize = 8;
    let mut sums = [[0.0f64; LANES]; 4];
    let mut add = |f: [&[f32; LANES]; 3], c: [&[f32; LANES]; 3]| {
        for i in 0..LANES {
            let d = [f[0][i] - c[0][i], f[1][i] - c[1][i], f[2][i] - c[2][i]];
            let luminance = crate::image_io::luminance(d);
            for (sum, v) in sums.iter_mut().zip([d[0], d[1], d[2], luminance]) {
                sum[i] += v as f64 * v as f64;
            }
        }
    };
    let n = band.finer[0].len();
    let whole = n / LANES * LANES;
    fn lanes_at(s: &[f32], start: usize) -> &[f32; LANES] {
        let Some(lanes) = s[start..].first_chunk() else {
            unreachable!("whole blocks")
        };
        lanes
    }
    for start in (0..whole).step_by(LANES) {
        let [f0, f1, f2] = band.finer;
        let [c0, c1, c2] = band.coarser;
        add(
            [
                lanes_at(f0, start),
                lanes_at(f1, start),
                lanes_at(f2, start),
            ],
            [
                lanes_at(c0, start),
                lanes_at(c1, start),
                lanes_at(c2, start),
            ],
        );
    }
    // The rest, padded with zeros (which add nothing).
    let pad = |s: &[f32]| {
        let mut lanes = [0.0f32; LANES];
        lanes[..n - whole].copy_from_slice(&s[whole..]);
        lanes
    };
    let (f, c) = (band.finer.map(pad), band.coarser.map(pad));
    add([&f[0], &f[1], &f[2]], [&c[0], &c[1], &c[2]]);
    let total = |s: &[f64; LANES]| s.iter().sum::<f64>();
    (
        [total(&sums[0]), total(&sums[1]), total(&sums[2])],
        total(&sums[3]),
    )
}
}

/// FRMSE_k of A against B for all six bands, in RGB and in luminance, from one pyramid.
pub fn band_errors_rgb_and_mono(a: &Image, b: &Image) -> Result<(BandErrors, BandErrors)> {
    check_same_size(a, b)?;
    let (mut rgb, mut mono) = ([0.0f64; BANDS], [0.0f64; BANDS]);
    for_each_band(
        a,
        b,
        |_, _, band| band_sums(band),
        |k, _, runs| {
            for (channels, luminance) in runs {
                rgb[k] += channels[0] + channels[1] + channels[2];
                mono[k] += luminance;
            }
        },
    );
    let n = a.pixels.len();
    Ok((frmse(rgb, n), frmse(mono, n)))
}

/// FRMSE_k of A against B for all six bands.
pub fn band_errors(a: &Image, b: &Image, mode: ColourMode) -> Result<BandErrors> {
    let (rgb, mono) = band_errors_rgb_and_mono(a, b)?;
    Ok(match mode {
        ColourMode::Rgb => rgb,
        ColourMode::Mono => mono,
    })
}

/// BPMSE of A against B with `weights`.
pub fn bpmse(a: &Image, b: &Image, weights: &[f64; BANDS], mode: ColourMode) -> Result<f64> {
    Ok(band_errors(a, b, mode)?.weighted(weights))
}

/// Per-pixel weighted band error Σ_k W_k |BP_k(A − B)(p)| (Euclidean over channels): where
/// in the image the BPMSE comes from. Its mean is not BPMSE (RMS is taken per band there).
pub fn heatmap(a: &Image, b: &Image, weights: &[f64; BANDS], mode: ColourMode) -> Result<Plane> {
    Ok(heatmap_and_band_errors(a, b, weights, mode)?.0)
}

/// [`heatmap`] and [`band_errors`] in `mode` from one pyramid (the viewer shows both).
pub fn heatmap_and_band_errors(
    a: &Image,
    b: &Image,
    weights: &[f64; BANDS],
    mode: ColourMode,
) -> Result<(Plane, BandErrors)> {
    check_same_size(a, b)?;
    let (w, h) = (a.width as usize, a.height as usize);
    // Squared band magnitude per pixel, summed over channels, for each band.
    let mut squared = vec![vec![0.0f32; w * h]; BANDS];
    let (mut rgb, mut mono) = ([0.0f64; BANDS], [0.0f64; BANDS]);
    for_each_band(
        a,
        b,
        |_, first, band| {
            let squares: Vec<f32> = (0..band.finer[0].len())
                .map(|i| match mode {
                    ColourMode::Rgb => band.rgb(i).iter().map(|v| v * v).sum(),
                    ColourMode::Mono => band.mono(i) * band.mono(i),
                })
                .collect();
            (first, squares, band_sums(band))
        },
        |k, _, runs| {
            for (first, squares, (channels, luminance)) in runs {
                squared[k][first..first + squares.len()].copy_from_slice(&squares);
                rgb[k] += channels[0] + channels[1] + channels[2];
                mono[k] += luminance;
            }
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
    let sums = match mode {
        ColourMode::Rgb => rgb,
        ColourMode::Mono => mono,
    };
    Ok((Plane::new(w, h, data), frmse(sums, a.pixels.len())))
}

/// FRMSE_k from the sums of squared band values over `n` pixels.
fn frmse(sums: [f64; BANDS], n: usize) -> BandErrors {
    BandErrors(sums.map(|s| (s / n as f64).sqrt()))
}
