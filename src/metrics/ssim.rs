//! SSIM (Wang et al. 2004), MSSIM with the study's downsampling, and MS-SSIM (Wang,
//! Simoncelli & Bovik 2003), study §5.2 and §6.6.
//!
//! All run on the luminance of the linear image encoded with the sRGB curve (what a display
//! shows), with dynamic range L = 1, a Gaussian window of σ = 1.5 (11 taps) and K1 = 0.01,
//! K2 = 0.03. Window edges are clamp-to-edge, as everywhere in strata.

use super::blur::{Plane, gaussian_blur};
use super::bpmse::check_same_size;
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
    let data = image.luminance().into_iter().map(linear_to_srgb).collect();
    Plane::new(image.width as usize, image.height as usize, data)
}

/// Mean luminance term l and contrast-structure term cs over the image.
fn ssim_terms(x: &Plane, y: &Plane) -> (f64, f64, f64) {
    let c1 = (K1 * K1) as f32;
    let c2 = (K2 * K2) as f32;
    let blur = |p: &Plane| gaussian_blur(p, WINDOW_SIGMA);
    let mu_x = blur(x);
    let mu_y = blur(y);
    let xx = blur(&x.map2(x, |a, b| a * b));
    let yy = blur(&y.map2(y, |a, b| a * b));
    let xy = blur(&x.map2(y, |a, b| a * b));
    let (mut l_sum, mut cs_sum, mut ssim_sum) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..x.data.len() {
        let (mx, my) = (mu_x.data[i], mu_y.data[i]);
        let vx = xx.data[i] - mx * mx;
        let vy = yy.data[i] - my * my;
        let cov = xy.data[i] - mx * my;
        let l = (2.0 * mx * my + c1) / (mx * mx + my * my + c1);
        let cs = (2.0 * cov + c2) / (vx + vy + c2);
        l_sum += l as f64;
        cs_sum += cs as f64;
        ssim_sum += (l * cs) as f64;
    }
    let n = x.data.len() as f64;
    (l_sum / n, cs_sum / n, ssim_sum / n)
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
    for y in 0..h {
        for x in 0..w {
            let mut sum = 0.0f32;
            for dy in 0..factor {
                let row = (y * factor + dy) * p.width;
                for dx in 0..factor {
                    sum += p.data[row + x * factor + dx];
                }
            }
            data[y * w + x] = sum / (factor * factor) as f32;
        }
    }
    Plane::new(w, h, data)
}

/// MSSIM: SSIM after box-downsampling to about 512 pixels wide.
pub fn mssim(a: &Image, b: &Image) -> Result<f64> {
    check_same_size(a, b)?;
    // Never so coarse that a side becomes 0 pixels (a 100000×1 image stays one row).
    let factor = ((a.width as f64 / MSSIM_WIDTH as f64).round() as usize)
        .min(a.height as usize)
        .max(1);
    let x = downsample(&display_luminance(a), factor);
    let y = downsample(&display_luminance(b), factor);
    Ok(ssim_planes(&x, &y))
}

/// MS-SSIM over 5 scales with 2×2 averaging between them; negative contrast-structure terms
/// are clamped to 0 before the weighted product.
pub fn ms_ssim(a: &Image, b: &Image) -> Result<f64> {
    check_same_size(a, b)?;
    let min_side = 1u32 << (MS_SSIM_WEIGHTS.len() - 1);
    if a.width < min_side * 2 || a.height < min_side * 2 {
        return Err(Error::bad_input(format!(
            "MS-SSIM needs images of at least {0}×{0} pixels for 5 scales, got {1}×{2}",
            min_side * 2,
            a.width,
            a.height
        )));
    }
    let mut x = display_luminance(a);
    let mut y = display_luminance(b);
    let mut product = 1.0;
    for (scale, &weight) in MS_SSIM_WEIGHTS.iter().enumerate() {
        let (l, cs, _) = ssim_terms(&x, &y);
        let last = scale == MS_SSIM_WEIGHTS.len() - 1;
        let term = if last { l * cs } else { cs };
        product *= term.max(0.0).powf(weight);
        if !last {
            x = downsample(&x, 2);
            y = downsample(&y, 2);
        }
    }
    Ok(product)
}
