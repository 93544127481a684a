//! SSIM (Wang et al. 2004), MSSIM with the study's downsampling, and MS-SSIM (Wang,
//! Simoncelli & Bovik 2003), study §5.2 and §6.6.
//!
//! All run on the luminance of the linear image encoded with the sRGB curve (what a display
//! shows), with dynamic range L = 1, a Gaussian window of σ = 1.5 (11 taps) and K1 = 0.01,
//! K2 = 0.03. Window edges are clamp-to-edge, as everywhere in strata.

use rayon::prelude::*;

use super::blur::{Plane, RowPass, gaussian_blur_into};
use super::bpmse::check_same_size;
use super::pool::ScratchPlane;
use crate::error::{Error, Result};
use crate::image_io::{Image, linear_to_srgb};

pub const WINDOW_SIGMA: f64 = 1.5;
pub const K1: f64 = 0.01;
pub const K2: f64 = 0.03;
/// MS-SSIM scale weights (Table 6.2).
pub const MS_SSIM_WEIGHTS: [f64; 5] = [0.0448, 0.2856, 0.3001, 0.2363, 0.1333];
/// MSSIM downsamples to about this width first (study §6.6: half of 1024).
pub const MSSIM_WIDTH: u32 = 512;

/// Display-encoded luminance plane of an image.
pub fn display_luminance(image: &Image) -> Plane {
    let data = image
        .pixels
        .par_iter()
        .map(|&p| linear_to_srgb(crate::image_io::luminance(p)))
        .collect();
    Plane::new(image.width as usize, image.height as usize, data)
}

/// Mean luminance term l, contrast-structure term cs and SSIM over the image.
pub fn ssim_terms(x: &Plane, y: &Plane) -> (f64, f64, f64) {
    let c1 = (K1 * K1) as f32;
    let c2 = (K2 * K2) as f32;
    let (w, h) = (x.width, x.height);
    let mut rows = RowPass::new(w, h);
    let mut blur = |p: &Plane| {
        let mut out = ScratchPlane::new(w, h);
        gaussian_blur_into(p, WINDOW_SIGMA, &mut rows, &mut out);
        out
    };
    let product = |p: &Plane, q: &Plane| {
        let mut out = ScratchPlane::new(w, h);
        out.data
            .par_iter_mut()
            .zip(&p.data)
            .zip(&q.data)
            .for_each(|((o, &a), &b)| *o = a * b);
        out
    };
    let mu_x = blur(x);
    let mu_y = blur(y);
    let xx = blur(&product(x, x));
    let yy = blur(&product(y, y));
    let xy = blur(&product(x, y));
    // Fixed blocks summed in parallel, then in order: the same sums on any thread count.
    const BLOCK: usize = 4096;
    let blocks: Vec<[f64; 3]> = (0..x.data.len().div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            let mut sums = [0.0f64; 3];
            for i in b * BLOCK..((b + 1) * BLOCK).min(x.data.len()) {
                let (mx, my) = (mu_x.data[i], mu_y.data[i]);
                let vx = xx.data[i] - mx * mx;
                let vy = yy.data[i] - my * my;
                let cov = xy.data[i] - mx * my;
                let l = (2.0 * mx * my + c1) / (mx * mx + my * my + c1);
                let cs = (2.0 * cov + c2) / (vx + vy + c2);
                sums[0] += l as f64;
                sums[1] += cs as f64;
                sums[2] += (l * cs) as f64;
            }
            sums
        })
        .collect();
    let n = x.data.len() as f64;
    let [l, cs, ssim] = blocks.iter().fold([0.0f64; 3], |acc, b| {
        [acc[0] + b[0], acc[1] + b[1], acc[2] + b[2]]
    });
    (l / n, cs / n, ssim / n)
}

/// Mean SSIM of two planes.
pub fn ssim_planes(x: &Plane, y: &Plane) -> f64 {
    ssim_terms(x, y).2
}

pub fn ssim(a: &Image, b: &Image) -> Result<f64> {
    check_same_size(a, b)?;
    Ok(ssim_planes(&display_luminance(a), &display_luminance(b)))
}

/// Averages `factor × factor` blocks (dropping a partial last row/column of blocks).
pub fn downsample(p: &Plane, factor: usize) -> Plane {
    if factor <= 1 {
        return p.clone();
    }
    let (w, h) = (p.width / factor, p.height / factor);
    let mut data = vec![0.0f32; w * h];
    data.par_chunks_mut(w.max(1))
        .enumerate()
        .for_each(|(y, out)| {
            for (x, out) in out.iter_mut().enumerate() {
                let mut sum = 0.0f32;
                for dy in 0..factor {
                    let row = (y * factor + dy) * p.width;
                    for dx in 0..factor {
                        sum += p.data[row + x * factor + dx];
                    }
                }
                *out = sum / (factor * factor) as f32;
            }
        });
    Plane::new(w, h, data)
}

/// MSSIM: SSIM after box-downsampling to about 512 pixels wide.
pub fn mssim(a: &Image, b: &Image) -> Result<f64> {
    check_same_size(a, b)?;
    Ok(mssim_planes(&display_luminance(a), &display_luminance(b)))
}

/// MSSIM of two display luminance planes.
pub fn mssim_planes(x: &Plane, y: &Plane) -> f64 {
    // Never so coarse that a side becomes 0 pixels (a 100000×1 image stays one row).
    let factor = ((x.width as f64 / MSSIM_WIDTH as f64).round() as usize)
        .min(x.height)
        .max(1);
    ssim_planes(&downsample(x, factor), &downsample(y, factor))
}

/// MS-SSIM over 5 scales with 2×2 averaging between them; negative contrast-structure terms
/// are clamped to 0 before the weighted product.
pub fn ms_ssim(a: &Image, b: &Image) -> Result<f64> {
    check_same_size(a, b)?;
    let (x, y) = (display_luminance(a), display_luminance(b));
    let first = ssim_terms(&x, &y);
    ms_ssim_planes(&x, &y, first)
}

/// MS-SSIM of two display luminance planes whose full-resolution `ssim_terms` are `first`
/// (SSIM computes them too).
pub fn ms_ssim_planes(x: &Plane, y: &Plane, first: (f64, f64, f64)) -> Result<f64> {
    let min_side = 1usize << (MS_SSIM_WEIGHTS.len() - 1);
    if x.width < min_side * 2 || x.height < min_side * 2 {
        return Err(Error::bad_input(format!(
            "MS-SSIM needs images of at least {0}×{0} pixels for 5 scales, got {1}×{2}",
            min_side * 2,
            x.width,
            x.height
        )));
    }
    // x and y hold the scale after the one done, the first being `first`.
    let (mut x, mut y) = (downsample(x, 2), downsample(y, 2));
    let mut product = 1.0;
    for (scale, &weight) in MS_SSIM_WEIGHTS.iter().enumerate() {
        let (l, cs, _) = if scale == 0 {
            first
        } else {
            ssim_terms(&x, &y)
        };
        let last = scale == MS_SSIM_WEIGHTS.len() - 1;
        let term = if last { l * cs } else { cs };
        product *= term.max(0.0).powf(weight);
        if scale > 0 && !last {
            x = downsample(&x, 2);
            y = downsample(&y, 2);
        }
    }
    Ok(product)
}
