//! FLIP (Andersson et al. 2020, "FLIP: A Difference Evaluator for Alternating Images"), LDR,
//! on the sRGB-encoded 8-bit images, at 67 pixels per degree.
//!
//! A port of NVIDIA's reference C++ implementation (v1.2, with separable filters, as
//! vendored by the `nv-flip-sys` crate): the same f32 operations in the same order, so it
//! gives the same error map — `tests/metrics.rs` checks it against the reference — but runs
//! its separable filters on all cores and vector units with strata's convolution, which
//! makes it about ten times faster. Stages (paper §4):
//! 1. sRGB → linear RGB → XYZ → YCxCz (an opponent space).
//! 2. Colour pipeline: each channel filtered by its contrast sensitivity function (sums of
//!    Gaussians), back to linear RGB and clamped, to CIELAB with the Hunt adjustment, HyAB
//!    distance, compressed (exponent 0.7) and remapped to [0, 1].
//! 3. Feature pipeline: edges (first derivative of a Gaussian) and points (second
//!    derivative) of the normalised lightness; their difference weights the colour error:
//!    `ΔE_colour ^ (1 − ΔE_feature)`.

#![allow(clippy::excessive_precision)] // the reference's literals, as it writes them

use rayon::prelude::*;

use super::blur::{Plane, RowPass, convolve_columns_into, convolve_rows_into};
use super::bpmse::check_same_size;
use super::pool::ScratchPlane;
use crate::error::Result;
use crate::image_io::{Image, to_srgb8};

/// Pixels per degree of visual angle: a 0.7 m wide 4K display seen from 0.7 m (the
/// reference implementation's default).
pub const PIXELS_PER_DEGREE: f32 = 67.0;

// The reference's constants, written as it writes them (the f32 they round to is what
// counts); its π, 3.14159265358979f, rounds to `f32::consts::PI`.
use std::f32::consts::PI;
/// Colour error exponent, cut-off fraction and the share of [0, 1] below the cut-off.
const GQC: f32 = 0.7;
const GPC: f32 = 0.4;
const GPT: f32 = 0.95;
/// Feature detector width in degrees, and the feature error exponent.
const GW: f32 = 0.082;
const GQF: f32 = 0.5;
/// Contrast sensitivity functions as sums of Gaussians a·√(π/b)·exp(−π²x²/b): the first
/// for Y, Cx and Cz, the second for Cz only.
const A1: [f32; 3] = [1.0, 1.0, 34.1];
const B1: [f32; 3] = [0.0047, 0.0053, 0.04];
const A2: [f32; 3] = [0.0, 0.0, 13.5];
const B2: [f32; 3] = [1.0e-5, 1.0e-5, 0.025];
/// The D65 white point and its inverse.
const ILLUMINANT: [f32; 3] = [0.950_428_545, 1.0, 1.088_900_371];
const INV_ILLUMINANT: [f32; 3] = [1.052_156_925, 1.0, 0.918_357_670];

/// The reference's `Max` and `Min` macros (`x > y ? x : y`), kept for their NaN behaviour.
fn max(x: f32, y: f32) -> f32 {
    if x > y { x } else { y }
}

fn min(x: f32, y: f32) -> f32 {
    if x > y { y } else { x }
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_rgb_to_xyz([r, g, b]: [f32; 3]) -> [f32; 3] {
    let a11 = 10_135_552.0f32 / 24_577_794.0;
    let a12 = 8_788_810.0f32 / 24_577_794.0;
    let a13 = 4_435_075.0f32 / 24_577_794.0;
    let a21 = 2_613_072.0f32 / 12_288_897.0;
    let a22 = 8_788_810.0f32 / 12_288_897.0;
    let a23 = 887_015.0f32 / 12_288_897.0;
    let a31 = 1_425_312.0f32 / 73_733_382.0;
    let a32 = 8_788_810.0f32 / 73_733_382.0;
    let a33 = 70_074_185.0f32 / 73_733_382.0;
    [
        a11 * r + a12 * g + a13 * b,
        a21 * r + a22 * g + a23 * b,
        a31 * r + a32 * g + a33 * b,
    ]
}

fn xyz_to_linear_rgb([x, y, z]: [f32; 3]) -> [f32; 3] {
    [
        3.241_003_275 * x + -1.537_398_934 * y + -0.498_615_861 * z,
        -0.969_224_334 * x + 1.875_930_071 * y + 0.041_554_224 * z,
        0.055_639_423 * x + -0.204_011_202 * y + 1.057_148_933 * z,
    ]
}

// Written out per channel rather than with `[_; 3]::map`, which the per-pixel loops do
// not always inline.
fn xyz_to_ycxcz(xyz: [f32; 3]) -> [f32; 3] {
    let x = xyz[0] * INV_ILLUMINANT[0];
    let y = xyz[1] * INV_ILLUMINANT[1];
    let z = xyz[2] * INV_ILLUMINANT[2];
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

fn ycxcz_to_xyz([l, cx, cz]: [f32; 3]) -> [f32; 3] {
    let y = (l + 16.0) / 116.0;
    let (cx, cz) = (cx / 500.0, cz / 200.0);
    [
        (y + cx) * ILLUMINANT[0],
        y * ILLUMINANT[1],
        (y - cz) * ILLUMINANT[2],
    ]
}

fn xyz_to_cielab(xyz: [f32; 3]) -> [f32; 3] {
    cielab_of_f([
        cielab_f(xyz[0] * INV_ILLUMINANT[0]),
        cielab_f(xyz[1] * INV_ILLUMINANT[1]),
        cielab_f(xyz[2] * INV_ILLUMINANT[2]),
    ])
}

/// CIELAB's f of one XYZ coordinate relative to the white point: a cube root (the
/// reference's powf(v, 1/3)) above (6/29)³, linear below.
fn cielab_f(v: f32) -> f32 {
    let delta = 6.0f32 / 29.0;
    let delta_square = delta * delta;
    let delta_cube = delta * delta_square;
    let factor = 1.0 / (3.0 * delta_square);
    let term = 4.0f32 / 29.0;
    if v > delta_cube {
        v.powf(1.0 / 3.0)
    } else {
        factor * v + term
    }
}

/// L*, a*, b* of f(X), f(Y), f(Z).
fn cielab_of_f([x, y, z]: [f32; 3]) -> [f32; 3] {
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

/// CIELAB with the Hunt adjustment of both chroma axes.
fn hunt([l, a, b]: [f32; 3]) -> [f32; 3] {
    [l, 0.01 * l * a, 0.01 * l * b]
}

/// HyAB: city-block distance in lightness, Euclidean in chroma.
fn hyab(p: [f32; 3], q: [f32; 3]) -> f32 {
    (p[0] - q[0]).abs() + ((p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2])).sqrt()
}

/// The largest compressed colour distance, between green and blue.
fn max_distance() -> f32 {
    let lab = |rgb| hunt(xyz_to_cielab(linear_rgb_to_xyz(rgb)));
    hyab(lab([0.0, 1.0, 0.0]), lab([0.0, 0.0, 1.0])).powf(GQC)
}

fn gaussian(x2: f32, a: f32, b: f32) -> f32 {
    let pi_sq = PI * PI;
    a * (PI / b).sqrt() * (-pi_sq * x2 / b).exp()
}

/// The square root of a Gaussian's weight, to separate a sum of two Gaussians into two
/// separable passes whose squares add up.
fn gaussian_sqrt(x2: f32, a: f32, b: f32) -> f32 {
    let pi_sq = PI * PI;
    (a * (PI / b).sqrt()).sqrt() * (-pi_sq * x2 / b).exp()
}

fn spatial_filter_radius(ppd: f32) -> usize {
    let pi_sq = PI * PI;
    let widest = max(max(max(B1[0], B1[1]), max(B1[2], B2[0])), max(B2[1], B2[2]));
    (3.0 * (widest / (2.0 * pi_sq)).sqrt() * ppd).ceil() as usize
}

/// The colour pipeline's 1-D filters: Y, Cx, and the two halves of Cz.
struct SpatialFilters {
    y: Vec<f32>,
    cx: Vec<f32>,
    cz1: Vec<f32>,
    cz2: Vec<f32>,
}

fn spatial_filters(ppd: f32) -> SpatialFilters {
    let radius = spatial_filter_radius(ppd) as i32;
    let delta_x = 1.0 / ppd;
    let (mut y, mut cx, mut cz1, mut cz2) = (vec![], vec![], vec![], vec![]);
    let (mut sum_y, mut sum_cx, mut sum_cz1, mut sum_cz2) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for x in -radius..=radius {
        let ix = x as f32 * delta_x;
        let ix2 = ix * ix;
        let g = [
            gaussian(ix2, A1[0], B1[0]),
            gaussian(ix2, A1[1], B1[1]),
            gaussian_sqrt(ix2, A1[2], B1[2]),
            gaussian_sqrt(ix2, A2[2], B2[2]),
        ];
        y.push(g[0]);
        cx.push(g[1]);
        cz1.push(g[2]);
        cz2.push(g[3]);
        sum_y += g[0];
        sum_cx += g[1];
        sum_cz1 += g[2];
        sum_cz2 += g[3];
    }
    let (norm_y, norm_cx) = (1.0 / sum_y, 1.0 / sum_cx);
    let norm_cz = 1.0 / (sum_cz1 * sum_cz1 + sum_cz2 * sum_cz2).sqrt();
    let scale = |v: Vec<f32>, s: f32| v.into_iter().map(|w| w * s).collect();
    SpatialFilters {
        y: scale(y, norm_y),
        cx: scale(cx, norm_cx),
        cz1: scale(cz1, norm_cz),
        cz2: scale(cz2, norm_cz),
    }
}

/// The feature detectors' 1-D filters: Gaussian, its first and second derivative, each
/// normalised (the Gaussian to sum 1, the derivatives' positive and negative weights to 1
/// and −1).
struct FeatureFilters {
    g: Vec<f32>,
    dg: Vec<f32>,
    ddg: Vec<f32>,
}

fn feature_filters(ppd: f32) -> FeatureFilters {
    let std_dev = 0.5 * GW * ppd;
    let radius = (3.0 * std_dev).ceil() as i32;
    let (mut g, mut dg, mut ddg) = (vec![], vec![], vec![]);
    let (mut g_sum, mut dg_neg, mut dg_pos, mut ddg_neg, mut ddg_pos) =
        (0.0f32, 0.0, 0.0, 0.0, 0.0);
    for x in -radius..=radius {
        let xf = x as f32;
        let gx = (-(xf * xf) / (2.0 * std_dev * std_dev)).exp();
        g_sum += gx;
        let d = -xf * gx;
        if d > 0.0 {
            dg_pos += d;
        } else {
            dg_neg -= d;
        }
        let dd = (xf * xf / (std_dev * std_dev) - 1.0) * gx;
        if dd > 0.0 {
            ddg_pos += dd;
        } else {
            ddg_neg -= dd;
        }
        g.push(gx);
        dg.push(d);
        ddg.push(dd);
    }
    FeatureFilters {
        g: g.into_iter().map(|v| v / g_sum).collect(),
        dg: dg
            .into_iter()
            .map(|v| v / if v > 0.0 { dg_pos } else { dg_neg })
            .collect(),
        ddg: ddg
            .into_iter()
            .map(|v| v / if v > 0.0 { ddg_pos } else { ddg_neg })
            .collect(),
    }
}

/// One image in YCxCz, a plane per channel, from its 8-bit sRGB codes (R, G, B per pixel).
fn ycxcz_planes(width: usize, height: usize, codes: &[u8]) -> [ScratchPlane; 3] {
    let linear: Vec<f32> = (0..=255u8)
        .map(|c| srgb_to_linear(f32::from(c) / 255.0))
        .collect();
    ScratchPlane::three(width, height, width, |row, [r0, r1, r2]| {
        let codes = &codes[3 * width * row..3 * width * (row + 1)];
        for (x, c) in codes.chunks_exact(3).enumerate() {
            let rgb = [
                linear[c[0] as usize],
                linear[c[1] as usize],
                linear[c[2] as usize],
            ];
            [r0[x], r1[x], r2[x]] = xyz_to_ycxcz(linear_rgb_to_xyz(rgb));
        }
    })
}

/// `plane` filtered with `horizontal` along rows (into `rows`), then `vertical` along
/// columns into `out`.
fn separable(
    plane: &Plane,
    horizontal: &[f32],
    vertical: &[f32],
    rows: &mut RowPass,
    out: &mut Plane,
) {
    convolve_rows_into(plane, horizontal, rows);
    convolve_columns_into(rows, vertical, out);
}

/// Hunt-adjusted CIELAB of an image's YCxCz planes filtered by the contrast sensitivity
/// functions, clamped to the displayable colours in between.
fn filtered_lab(
    planes: &[ScratchPlane; 3],
    filters: &SpatialFilters,
    rows: &mut RowPass,
) -> [ScratchPlane; 3] {
    let (w, h) = (planes[0].width, planes[0].height);
    let mut filtered = [0, 1, 2, 3].map(|_| ScratchPlane::new(w, h));
    let [y, cx, cz1, cz2] = &mut filtered;
    separable(&planes[0], &filters.y, &filters.y, rows, y);
    separable(&planes[1], &filters.cx, &filters.cx, rows, cx);
    separable(&planes[2], &filters.cz1, &filters.cz1, rows, cz1);
    separable(&planes[2], &filters.cz2, &filters.cz2, rows, cz2);
    // Row by row in three loops: the arithmetic before and after the cube roots runs on
    // whole rows, which the compiler vectorises, around the cube roots' powf calls.
    ScratchPlane::three(w, h, w, |row, [l, a, b]| {
        let range = row * w..(row + 1) * w;
        let (y, cx) = (&y.data[range.clone()], &cx.data[range.clone()]);
        let (cz1, cz2) = (&cz1.data[range.clone()], &cz2.data[range]);
        // Filtered YCxCz → clamped linear RGB → XYZ relative to the white point.
        for i in 0..w {
            let ycxcz = [y[i], cx[i], cz1[i] + cz2[i]];
            let [red, green, blue] = xyz_to_linear_rgb(ycxcz_to_xyz(ycxcz));
            let clamp = |v| min(max(v, 0.0), 1.0);
            let xyz = linear_rgb_to_xyz([clamp(red), clamp(green), clamp(blue)]);
            l[i] = xyz[0] * INV_ILLUMINANT[0];
            a[i] = xyz[1] * INV_ILLUMINANT[1];
            b[i] = xyz[2] * INV_ILLUMINANT[2];
        }
        for v in l.iter_mut().chain(a.iter_mut()).chain(b.iter_mut()) {
            *v = cielab_f(*v);
        }
        for i in 0..w {
            [l[i], a[i], b[i]] = hunt(cielab_of_f([l[i], a[i], b[i]]));
        }
    })
}

/// Stage 2: the colour error of every pixel, in [0, 1].
fn colour_difference(
    reference: &[ScratchPlane; 3],
    test: &[ScratchPlane; 3],
    ppd: f32,
    rows: &mut RowPass,
) -> ScratchPlane {
    let filters = spatial_filters(ppd);
    let p = filtered_lab(reference, &filters, rows);
    let q = filtered_lab(test, &filters, rows);
    let cmax = max_distance();
    let pccmax = GPC * cmax;
    let mut colour = ScratchPlane::new(p[0].width, p[0].height);
    colour.data.par_iter_mut().enumerate().for_each(|(i, out)| {
        let d = hyab(
            [p[0].data[i], p[1].data[i], p[2].data[i]],
            [q[0].data[i], q[1].data[i], q[2].data[i]],
        )
        .powf(GQC);
        // [0, pccmax) maps to [0, gpt), the rest to [gpt, 1].
        *out = if d < pccmax {
            d * (GPT / pccmax)
        } else {
            GPT + ((d - pccmax) / (cmax - pccmax)) * (1.0 - GPT)
        };
    });
    colour
}

/// Edge and point strength of the normalised lightness `y` of one image, per pixel.
fn features(y: &Plane, filters: &FeatureFilters, rows: &mut RowPass) -> [ScratchPlane; 2] {
    let (w, h) = (y.width, y.height);
    let (one_over_116, sixteen_over_116) = (1.0f32 / 116.0, 16.0f32 / 116.0);
    let mut normalised = ScratchPlane::new(w, h);
    normalised
        .data
        .par_iter_mut()
        .zip(&y.data)
        .for_each(|(n, &v)| *n = v * one_over_116 + sixteen_over_116);
    let mut derivatives = [0, 1, 2, 3].map(|_| ScratchPlane::new(w, h));
    let [dx, ddx, dy, ddy] = &mut derivatives;
    // The Gaussian along rows serves both derivatives along columns.
    convolve_rows_into(&normalised, &filters.g, rows);
    convolve_columns_into(rows, &filters.dg, dy);
    convolve_columns_into(rows, &filters.ddg, ddy);
    separable(&normalised, &filters.dg, &filters.g, rows, dx);
    separable(&normalised, &filters.ddg, &filters.g, rows, ddx);
    let mut strength = [0, 1].map(|_| ScratchPlane::new(w, h));
    let [edge, point] = &mut strength;
    edge.data
        .par_iter_mut()
        .zip(point.data.par_iter_mut())
        .enumerate()
        .for_each(|(i, (edge, point))| {
            *edge = (dx.data[i] * dx.data[i] + dy.data[i] * dy.data[i]).sqrt();
            *point = (ddx.data[i] * ddx.data[i] + ddy.data[i] * ddy.data[i]).sqrt();
        });
    strength
}

/// Per-pixel FLIP error in [0, 1].
pub fn flip_map(reference: &Image, test: &Image) -> Result<Vec<f32>> {
    check_same_size(reference, test)?;
    Ok(flip_map_of_codes(
        reference.width as usize,
        reference.height as usize,
        &to_srgb8(&reference.pixels),
        &to_srgb8(&test.pixels),
    ))
}

/// [`flip_map`] of two images given by their 8-bit sRGB codes (R, G, B per pixel, as
/// `to_srgb8` makes them).
pub fn flip_map_of_codes(width: usize, height: usize, reference: &[u8], test: &[u8]) -> Vec<f32> {
    assert_eq!(reference.len(), 3 * width * height, "reference size");
    assert_eq!(test.len(), 3 * width * height, "test size");
    let ppd = PIXELS_PER_DEGREE;
    let reference = ycxcz_planes(width, height, reference);
    let test = ycxcz_planes(width, height, test);
    let mut rows = RowPass::new(width, height);
    let colour = colour_difference(&reference, &test, ppd, &mut rows);
    let filters = feature_filters(ppd);
    let [edge_p, point_p] = features(&reference[0], &filters, &mut rows);
    let [edge_q, point_q] = features(&test[0], &filters, &mut rows);
    let normalisation = 1.0 / 2.0f32.sqrt();
    (0..colour.data.len())
        .into_par_iter()
        .map(|i| {
            let edge = (edge_p.data[i] - edge_q.data[i]).abs();
            let point = (point_p.data[i] - point_q.data[i]).abs();
            // Hidden from the optimiser, which would turn powf(x, 0.5) into sqrt(x): exact,
            // but then not the reference's powf, which may differ in the last bit.
            let feature = (normalisation * max(edge, point)).powf(std::hint::black_box(GQF));
            colour.data[i].powf(1.0 - feature)
        })
        .collect()
}

/// Mean FLIP error.
pub fn flip(reference: &Image, test: &Image) -> Result<f64> {
    Ok(mean(&flip_map(reference, test)?))
}

/// Mean of an error map.
pub fn mean(map: &[f32]) -> f64 {
    map.iter().map(|&v| v as f64).sum::<f64>() / map.len() as f64
}
