//! Separable Gaussian low-pass filter LP(A, σ) (study eq. 5.13–5.14), shared by BPMSE and SSIM.
//!
//! Kernel width ceil(3σ)·2 + 1, weights normalised to sum 1. Edges: **clamp-to-edge** (the
//! nearest edge pixel repeats), the one edge mode used by every metric in strata.

use rayon::prelude::*;

/// Normalised 1-D Gaussian weights of radius ceil(3σ); `[1]` for σ = 0.
pub fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    if sigma <= 0.0 {
        return vec![1.0];
    }
    let radius = (3.0 * sigma).ceil() as i64;
    let weights: Vec<f64> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = weights.iter().sum();
    weights.iter().map(|w| (w / sum) as f32).collect()
}

/// A single-channel image plane.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl Plane {
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Self {
        assert_eq!(data.len(), width * height, "plane size");
        Self {
            width,
            height,
            data,
        }
    }

    pub fn map2(&self, other: &Plane, f: impl Fn(f32, f32) -> f32 + Sync) -> Plane {
        let data = self
            .data
            .par_iter()
            .zip(&other.data)
            .map(|(&a, &b)| f(a, b))
            .collect();
        Plane::new(self.width, self.height, data)
    }
}

/// Convolves `plane` with the Gaussian of standard deviation `sigma`, separably.
pub fn gaussian_blur(plane: &Plane, sigma: f64) -> Plane {
    let kernel = gaussian_kernel(sigma);
    if kernel.len() == 1 {
        return plane.clone();
    }
    let horizontal = blur_rows(plane, &kernel);
    blur_columns(&horizontal, &kernel)
}

/// Outputs accumulated together in registers: each block of LANES outputs sums its taps
/// without touching memory in between, in the same tap order as a plain loop (the result is
/// identical), which the compiler turns into vector multiply-adds.
const LANES: usize = 16;

/// `dst[i] = Σ_k kernel[k] · tap(k)[i]` for the outputs of one block, taps in order; each
/// `tap(k)` holds at least `dst.len()` values.
#[inline(always)]
fn block<'a>(kernel: &[f32], dst: &mut [f32], tap: impl Fn(usize) -> &'a [f32]) {
    let mut acc = [0.0f32; LANES];
    if dst.len() == LANES {
        for (k, &wk) in kernel.iter().enumerate() {
            let s = &tap(k)[..LANES];
            for i in 0..LANES {
                acc[i] += wk * s[i];
            }
        }
    } else {
        for (k, &wk) in kernel.iter().enumerate() {
            for (a, s) in acc.iter_mut().zip(tap(k)).take(dst.len()) {
                *a += wk * s;
            }
        }
    }
    dst.copy_from_slice(&acc[..dst.len()]);
}

/// Horizontal pass: each row is padded with its edge values, then blocks of outputs sum
/// their taps in registers.
fn blur_rows(plane: &Plane, kernel: &[f32]) -> Plane {
    let (w, r) = (plane.width, kernel.len() / 2);
    let mut out = vec![0.0f32; plane.data.len()];
    out.par_chunks_mut(w)
        .zip(plane.data.par_chunks(w))
        .for_each_init(
            || vec![0.0f32; w + 2 * r],
            |padded, (dst, src)| {
                padded[..r].fill(src[0]);
                padded[r..r + w].copy_from_slice(src);
                padded[r + w..].fill(src[w - 1]);
                let padded = &padded[..];
                for (b, out) in dst.chunks_mut(LANES).enumerate() {
                    let x = b * LANES;
                    block(kernel, out, |k| &padded[x + k..]);
                }
            },
        );
    Plane::new(w, plane.height, out)
}

/// Vertical pass: each output row is a weighted sum of whole input rows (clamped), a block
/// of columns at a time.
fn blur_columns(plane: &Plane, kernel: &[f32]) -> Plane {
    let (w, h, r) = (plane.width, plane.height, kernel.len() as i64 / 2);
    let mut out = vec![0.0f32; plane.data.len()];
    out.par_chunks_mut(w).enumerate().for_each(|(y, dst)| {
        let rows: Vec<&[f32]> = (0..kernel.len())
            .map(|k| {
                let sy = (y as i64 + k as i64 - r).clamp(0, h as i64 - 1) as usize;
                &plane.data[sy * w..(sy + 1) * w]
            })
            .collect();
        for (b, out) in dst.chunks_mut(LANES).enumerate() {
            let x = b * LANES;
            block(kernel, out, |k| &rows[k][x..]);
        }
    });
    Plane::new(w, h, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_width_and_normalisation_follow_the_study() {
        for (sigma, width) in [(0.5, 5), (1.0, 7), (2.0, 13), (4.0, 25), (16.0, 97)] {
            let k = gaussian_kernel(sigma);
            assert_eq!(k.len(), width, "σ = {sigma}");
            let sum: f64 = k.iter().map(|&w| w as f64).sum();
            assert!((sum - 1.0).abs() < 1e-6);
        }
        assert_eq!(gaussian_kernel(0.0), vec![1.0]);
    }

    #[test]
    fn blur_preserves_constants_at_the_edges() {
        let plane = Plane::new(7, 5, vec![0.25; 35]);
        let blurred = gaussian_blur(&plane, 4.0);
        assert!(blurred.data.iter().all(|&v| (v - 0.25).abs() < 1e-6));
    }
}
