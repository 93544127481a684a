//! Separable Gaussian low-pass filter LP(A, σ) (study eq. 5.13–5.14), shared by BPMSE and
//! SSIM, and the separable convolution under it, which FLIP's filters use too.
//!
//! Kernel width ceil(3σ)·2 + 1, weights normalised to sum 1. Edges: **clamp-to-edge** (the
//! nearest edge pixel repeats), the one edge mode used by every metric in strata.
//!
//! Every output sums its taps in order from 0, one multiply and one add each, so results
//! equal the plain loop's bit for bit on every vector unit; speed comes from how the sums are
//! laid out: blocks of outputs in registers, rows padded whole, the horizontal pass's rows on
//! their own cache lines, the vertical pass in bands and strips that stay in L1.

use rayon::prelude::*;

use super::simd::{Vector, vector_unit, vectorised};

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
}

/// The output of a horizontal pass, input of a vertical one. Its rows start on 64-byte
/// cache lines, so the vertical pass's vector loads never straddle two, and lie `stride`
/// floats apart, one cache line more than the width rounded up, so that the rows the
/// vertical pass reads together do not all fall into the same L1 cache sets, as rows a
/// multiple of 4 kB apart would.
#[derive(Debug)]
pub struct RowPass {
    width: usize,
    height: usize,
    stride: usize,
    /// Where row 0 starts in `data`: the first float on a cache line.
    offset: usize,
    data: Vec<f32>,
}

/// Floats in a 64-byte cache line.
const LINE: usize = 16;

impl RowPass {
    pub fn new(width: usize, height: usize) -> Self {
        let stride = width.div_ceil(LINE) * LINE + LINE;
        let data = super::pool::zeroed(stride * height + LINE);
        let misalignment = (data.as_ptr() as usize % 64) / std::mem::size_of::<f32>();
        Self {
            width,
            height,
            stride,
            offset: (LINE - misalignment) % LINE,
            data,
        }
    }

    fn row(&self, y: usize) -> &[f32] {
        let start = self.offset + y * self.stride;
        &self.data[start..start + self.width]
    }

    fn rows_mut(&mut self) -> &mut [f32] {
        &mut self.data[self.offset..self.offset + self.stride * self.height]
    }
}

impl Drop for RowPass {
    fn drop(&mut self) {
        super::pool::recycle(std::mem::take(&mut self.data));
    }
}

/// Convolves `plane` with the Gaussian of standard deviation `sigma`, separably.
pub fn gaussian_blur(plane: &Plane, sigma: f64) -> Plane {
    let mut out = Plane::new(plane.width, plane.height, vec![0.0; plane.data.len()]);
    let mut scratch = RowPass::new(plane.width, plane.height);
    gaussian_blur_into(plane, sigma, &mut scratch, &mut out);
    out
}

/// `gaussian_blur` into `out` (the size of `plane`), with `scratch` for the horizontal
/// pass, both reused across calls so that a pyramid of blurs allocates nothing.
pub fn gaussian_blur_into(plane: &Plane, sigma: f64, scratch: &mut RowPass, out: &mut Plane) {
    let kernel = gaussian_kernel(sigma);
    if kernel.len() == 1 {
        out.data.copy_from_slice(&plane.data);
        return;
    }
    convolve_rows_into(plane, &kernel, scratch);
    convolve_columns_into(scratch, &kernel, out);
}

/// `dst[i] = Σ_k kernel[k] · tap(k)[i]`, summed in tap order from 0 in blocks of `G`
/// groups of `L` outputs, `L` being one vector register's lanes: the same multiplies and
/// adds in the same order as a plain loop (never fused), so every block shape gives
/// bit-identical results, while `G` independent add chains hide the adds' latency. Each
/// `tap(k)` holds at least `dst.len()` values.
#[inline(always)]
fn convolve_line<'a, const L: usize, const G: usize>(
    kernel: &[f32],
    dst: &mut [f32],
    tap: impl Fn(usize) -> &'a [f32],
) {
    let block = L * G;
    for (b, out) in dst.chunks_mut(block).enumerate() {
        let x = b * block;
        if out.len() == block {
            let mut acc = [[0.0f32; L]; G];
            for (k, &wk) in kernel.iter().enumerate() {
                add_tap(&mut acc, wk, &tap(k)[x..x + block]);
            }
            for (out, acc) in out.chunks_exact_mut(L).zip(&acc) {
                out.copy_from_slice(acc);
            }
        } else {
            // The last, partial block: the same sums, without whole vectors.
            let mut acc = [[0.0f32; L]; G];
            let acc = &mut acc.as_flattened_mut()[..out.len()];
            for (k, &wk) in kernel.iter().enumerate() {
                for (a, s) in acc.iter_mut().zip(&tap(k)[x..]) {
                    *a += wk * s;
                }
            }
            out.copy_from_slice(acc);
        }
    }
}

/// `acc += w · s` for one tap of a block of G groups of L outputs (`s` holds L·G values):
/// one vector multiply and one add per group, each group a fixed-size array.
#[inline(always)]
fn add_tap<const L: usize, const G: usize>(acc: &mut [[f32; L]; G], w: f32, s: &[f32]) {
    for (g, acc) in acc.iter_mut().enumerate() {
        let Some(s) = s[g * L..].first_chunk::<L>() else {
            unreachable!("a block holds G groups")
        };
        for i in 0..L {
            acc[i] += w * s[i];
        }
    }
}

/// One horizontal line: `dst[i] = Σ_k kernel[k] · padded[i + k]`.
#[inline(always)]
fn row_line<const L: usize>(kernel: &[f32], padded: &[f32], dst: &mut [f32]) {
    convolve_line::<L, 4>(kernel, dst, |k| &padded[k..]);
}

/// Two horizontal lines at once: `big_dst[i] = Σ_j big[j] · padded[i + j]` and
/// `small_dst[i] = Σ_k small[k] · padded[i + o + k]`, o = (big.len() − small.len()) / 2
/// (both centred on the same input): each input vector is loaded once for both.
#[inline(always)]
fn row_pair_line<const L: usize>(
    big: &[f32],
    small: &[f32],
    padded: &[f32],
    big_dst: &mut [f32],
    small_dst: &mut [f32],
) {
    const G: usize = 4;
    let block = L * G;
    let n = big_dst.len();
    let o = (big.len() - small.len()) / 2;
    let full = n / block * block;
    let load = |x: usize| -> &[f32] { &padded[x..x + block] };
    for x in (0..full).step_by(block) {
        let (mut acc_big, mut acc_small) = ([[0.0f32; L]; G], [[0.0f32; L]; G]);
        let tap = add_tap::<L, G>;
        // Taps only the big kernel has, then those of both, then the big one's again.
        for (j, &wj) in big.iter().enumerate().take(o) {
            tap(&mut acc_big, wj, load(x + j));
        }
        for (k, &wk) in small.iter().enumerate() {
            let s = load(x + o + k);
            tap(&mut acc_big, big[o + k], s);
            tap(&mut acc_small, wk, s);
        }
        for (j, &wj) in big.iter().enumerate().skip(o + small.len()) {
            tap(&mut acc_big, wj, load(x + j));
        }
        for (dst, acc) in [(&mut *big_dst, &acc_big), (&mut *small_dst, &acc_small)] {
            for (d, a) in dst[x..x + block].chunks_exact_mut(L).zip(acc) {
                d.copy_from_slice(a);
            }
        }
    }
    row_line::<L>(big, &padded[full..], &mut big_dst[full..]);
    row_line::<L>(small, &padded[full + o..], &mut small_dst[full..]);
}

/// Part of one output row of the vertical pass: `dst[i] = Σ_k kernel[k] · rows[k][x0 + i]`.
#[inline(always)]
fn column_line<const L: usize>(kernel: &[f32], rows: &[&[f32]], x0: usize, dst: &mut [f32]) {
    convolve_line::<L, 4>(kernel, dst, |k| &rows[k][x0..]);
}

vectorised! {
    /// `row_line` on the widest vector unit.
    fn row_pass_line<L>(kernel: &[f32], padded: &[f32], dst: &mut [f32]) {
        row_line::<L>(kernel, padded, dst);
    }
}

vectorised! {
    /// `row_pair_line` on the widest vector unit.
    fn row_pass_pair_line<L>(
        big: &[f32],
        small: &[f32],
        padded: &[f32],
        big_dst: &mut [f32],
        small_dst: &mut [f32],
    ) {
        row_pair_line::<L>(big, small, padded, big_dst, small_dst);
    }
}

vectorised! {
    /// `column_line` on the widest vector unit.
    fn column_pass_line<L>(kernel: &[f32], rows: &[&[f32]], x0: usize, dst: &mut [f32]) {
        column_line::<L>(kernel, rows, x0, dst);
    }
}

/// Horizontal pass of the odd-length `kernel` (centred), clamp-to-edge: each row is padded
/// with its edge values, then convolved.
pub fn convolve_rows_into(plane: &Plane, kernel: &[f32], out: &mut RowPass) {
    convolve_rows_on(vector_unit(), plane, kernel, out);
}

fn convolve_rows_on(unit: Vector, plane: &Plane, kernel: &[f32], out: &mut RowPass) {
    assert_eq!(
        (out.width, out.height),
        (plane.width, plane.height),
        "output size"
    );
    let (w, stride) = (plane.width, out.stride);
    out.rows_mut()
        .par_chunks_mut(stride)
        .zip(plane.data.par_chunks(w))
        .for_each_init(
            || vec![0.0f32; w + kernel.len()],
            |padded, (dst, src)| {
                let input = pad_row(src, kernel.len() / 2, padded);
                row_pass_line(unit, kernel, input, &mut dst[..w]);
            },
        );
}

/// Horizontal passes of two centred kernels at once, `big` at least as long as `small`:
/// each input value is loaded once for both (loads bound the horizontal pass), and each
/// output sums its taps in order, as `convolve_rows_into` does.
pub fn convolve_rows_pair_into(
    plane: &Plane,
    big: &[f32],
    small: &[f32],
    out_big: &mut RowPass,
    out_small: &mut RowPass,
) {
    convolve_rows_pair_on(vector_unit(), plane, big, small, out_big, out_small);
}

fn convolve_rows_pair_on(
    unit: Vector,
    plane: &Plane,
    big: &[f32],
    small: &[f32],
    out_big: &mut RowPass,
    out_small: &mut RowPass,
) {
    assert!(big.len() >= small.len(), "the big kernel first");
    for out in [&*out_big, &*out_small] {
        assert_eq!(
            (out.width, out.height),
            (plane.width, plane.height),
            "output size"
        );
    }
    let (w, stride) = (plane.width, out_big.stride);
    out_big
        .rows_mut()
        .par_chunks_mut(stride)
        .zip(out_small.rows_mut().par_chunks_mut(stride))
        .zip(plane.data.par_chunks(w))
        .for_each_init(
            || vec![0.0f32; w + big.len()],
            |padded, ((dst_big, dst_small), src)| {
                let input = pad_row(src, big.len() / 2, padded);
                row_pass_pair_line(
                    unit,
                    big,
                    small,
                    input,
                    &mut dst_big[..w],
                    &mut dst_small[..w],
                );
            },
        );
}

/// Row `src` copied into `padded` between r copies of each edge value (clamp to edge), for
/// a kernel of radius r: value `i + k` of the result is output i's tap k. Passing the whole
/// row at once keeps every vector block whole but the last (rows split at their edges had
/// partial blocks at both ends, which cost as much as the rest of the row).
fn pad_row<'a>(src: &[f32], r: usize, padded: &'a mut [f32]) -> &'a [f32] {
    let w = src.len();
    padded[..r].fill(src[0]);
    padded[r..r + w].copy_from_slice(src);
    padded[r + w..w + 2 * r].fill(src[w - 1]);
    &padded[..w + 2 * r]
}

/// Vertical pass of the odd-length `kernel` (centred), clamp-to-edge: each output row is a
/// weighted sum of whole input rows.
pub fn convolve_columns_into(rows: &RowPass, kernel: &[f32], out: &mut Plane) {
    convolve_columns_on(vector_unit(), [rows], kernel, [out], |_, _| ());
}

/// `convolve_columns_into` of N planes of one size at once, calling `finish(first, bands)`
/// on each band of finished output rows (starting at pixel `first`) of every output while
/// they are still in the cache; the results come back in band order.
pub fn convolve_columns_many_then<const N: usize, T: Send>(
    rows: [&RowPass; N],
    kernel: &[f32],
    out: [&mut Plane; N],
    finish: impl Fn(usize, [&[f32]; N]) -> T + Sync,
) -> Vec<T> {
    convolve_columns_on(vector_unit(), rows, kernel, out, finish)
}

/// Output rows done together by the vertical pass.
const BAND_ROWS: usize = 16;

fn convolve_columns_on<const N: usize, T: Send>(
    unit: Vector,
    srcs: [&RowPass; N],
    kernel: &[f32],
    outs: [&mut Plane; N],
    finish: impl Fn(usize, [&[f32]; N]) -> T + Sync,
) -> Vec<T> {
    let (w, h) = (srcs[0].width, srcs[0].height);
    for (src, out) in srcs.iter().zip(&outs) {
        assert_eq!((src.width, src.height), (w, h), "input size");
        assert_eq!((out.width, out.height), (w, h), "output size");
    }
    let r = kernel.len() as i64 / 2;
    // The bands of rows of every output, band by band.
    let mut chunks = outs.map(|out| out.data.chunks_mut(w * BAND_ROWS));
    let bands: Vec<[&mut [f32]; N]> = (0..h.div_ceil(BAND_ROWS))
        .map(|_| {
            chunks.each_mut().map(|c| {
                let Some(band) = c.next() else {
                    unreachable!("every output has h rows")
                };
                band
            })
        })
        .collect();
    // Bands of output rows, each done in strips of columns: the input rows one strip needs
    // (up to 16 + 96 rows of 256 bytes for σ = 16) stay in the L1 cache while the rows of
    // the band reuse them, where whole rows (4 kB each at 1024 wide) would not.
    const STRIP: usize = 64;
    bands
        .into_par_iter()
        .enumerate()
        .map(|(band, mut dsts)| {
            let y0 = (band * BAND_ROWS) as i64;
            for (src, dst) in srcs.iter().zip(dsts.iter_mut()) {
                // The input rows of the band's outputs, clamped at the edges: output row
                // dy reads rows[dy..dy + kernel.len()].
                let rows: Vec<&[f32]> = (0..(dst.len() / w + kernel.len() - 1) as i64)
                    .map(|i| src.row((y0 + i - r).clamp(0, h as i64 - 1) as usize))
                    .collect();
                for x0 in (0..w).step_by(STRIP) {
                    let x1 = (x0 + STRIP).min(w);
                    for (dy, dst_row) in dst.chunks_mut(w).enumerate() {
                        let window = &rows[dy..dy + kernel.len()];
                        column_pass_line(unit, kernel, window, x0, &mut dst_row[x0..x1]);
                    }
                }
            }
            finish(band * BAND_ROWS * w, dsts.each_ref().map(|d| &**d))
        })
        .collect()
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
    fn every_vector_unit_gives_the_baseline_bits_and_the_plain_sum() {
        // Widths around the block sizes (16, 32, 64) leave partial blocks; 7 is narrower
        // than the kernel (radius 6) and 12 exactly twice its radius.
        for (w, h) in [(131, 9), (7, 30), (12, 5)] {
            vector_units_match_the_plain_sum(w, h);
        }
    }

    fn vector_units_match_the_plain_sum(w: usize, h: usize) {
        let data: Vec<f32> = (0..w * h)
            .map(|i| ((i * 7919) % 1000) as f32 / 999.0 - 0.3)
            .collect();
        let plane = Plane::new(w, h, data);
        let kernel = gaussian_kernel(2.0);
        let r = kernel.len() / 2;
        // The definition, summed in tap order: what every unit must reproduce exactly.
        let at = |x: i64, y: i64| {
            let (x, y) = (x.clamp(0, w as i64 - 1), y.clamp(0, h as i64 - 1));
            plane.data[y as usize * w + x as usize]
        };
        let plain = |dx: i64, dy: i64| -> Vec<f32> {
            (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as i64, (i / w) as i64);
                    kernel.iter().enumerate().fold(0.0f32, |acc, (k, &wk)| {
                        let o = k as i64 - r as i64;
                        acc + wk * at(x + o * dx, y + o * dy)
                    })
                })
                .collect()
        };
        let (plain_rows, plain_columns) = (plain(1, 0), plain(0, 1));
        let (mut rows, mut out) = (RowPass::new(w, h), plane.clone());
        let read =
            |rows: &RowPass| -> Vec<f32> { (0..h).flat_map(|y| rows.row(y).to_vec()).collect() };
        let wide = gaussian_kernel(5.0);
        let mut wide_rows = RowPass::new(w, h);
        for unit in super::super::simd::available_units() {
            convolve_rows_on(unit, &plane, &kernel, &mut rows);
            assert_eq!(read(&rows), plain_rows, "{unit:?} rows");
            // Two kernels at once: the same bits as each alone.
            convolve_rows_pair_on(unit, &plane, &wide, &kernel, &mut wide_rows, &mut rows);
            assert_eq!(read(&rows), plain_rows, "{unit:?} rows of a pair");
            let mut alone = RowPass::new(w, h);
            convolve_rows_on(unit, &plane, &wide, &mut alone);
            assert_eq!(
                read(&wide_rows),
                read(&alone),
                "{unit:?} wide rows of a pair"
            );
            let mut copy = RowPass::new(w, h);
            convolve_rows_on(unit, &plane, &[1.0], &mut copy);
            convolve_columns_on(unit, [&copy], &kernel, [&mut out], |_, _| ());
            assert_eq!(out.data, plain_columns, "{unit:?} columns");
        }
    }

    #[test]
    fn blur_preserves_constants_at_the_edges() {
        let plane = Plane::new(7, 5, vec![0.25; 35]);
        let blurred = gaussian_blur(&plane, 4.0);
        assert!(blurred.data.iter().all(|&v| (v - 0.25).abs() < 1e-6));
    }
}
