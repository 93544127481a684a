//! Image metrics against their definitions: BPMSE against a direct 2-D implementation,
//! band selectivity, SSIM against a direct windowed implementation and closed forms,
//! PSQNR against the study's quantisation formula, FLIP, dithering.

use strata::analysis::dither::{DitherMethod, dither};
use strata::image_io::Image;
use strata::metrics::basic::{psqnr, quantisation_psnr, theoretical_psqnr};
use strata::metrics::bpmse::{
    BANDS, ColourMode, SIGMAS, band_errors, bpmse, heatmap, heatmap_and_band_errors,
};
use strata::metrics::weights::{DEFAULT_F0, DEFAULT_PPD, csf_weights};
use strata::metrics::{flip, ssim};
use strata::sampling::Pcg32;

fn noise_image(w: u32, h: u32, seed: u64) -> Image {
    let mut rng = Pcg32::new(seed, 1);
    let pixels = (0..w * h)
        .map(|_| [0, 1, 2].map(|_| rng.next_f64() as f32))
        .collect();
    Image::new(w, h, pixels)
}

fn grey(w: u32, h: u32, f: impl Fn(u32, u32) -> f32) -> Image {
    let pixels = (0..w * h).map(|i| [f(i % w, i / w); 3]).collect();
    Image::new(w, h, pixels)
}

/// LP(D, σ) by a direct 2-D convolution with the outer product of the study's normalised
/// 1-D kernel, clamp-to-edge, in f64.
fn direct_lowpass(d: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    if sigma == 0.0 {
        return d.to_vec();
    }
    let r = (3.0 * sigma).ceil() as i64;
    let g: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = g.iter().sum();
    let g: Vec<f64> = g.iter().map(|v| v / sum).collect();
    let mut out = vec![0.0; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let mut acc = 0.0;
            for j in -r..=r {
                for i in -r..=r {
                    let sx = (x + i).clamp(0, w as i64 - 1) as usize;
                    let sy = (y + j).clamp(0, h as i64 - 1) as usize;
                    acc += g[(i + r) as usize] * g[(j + r) as usize] * d[sy * w + sx];
                }
            }
            out[y as usize * w + x as usize] = acc;
        }
    }
    out
}

fn direct_bpmse(a: &Image, b: &Image, weights: &[f64; BANDS]) -> f64 {
    let (w, h) = (a.width as usize, a.height as usize);
    let mut sums = [0.0; BANDS];
    for c in 0..3 {
        let d: Vec<f64> = a
            .pixels
            .iter()
            .zip(&b.pixels)
            .map(|(p, q)| p[c] as f64 - q[c] as f64)
            .collect();
        let lows: Vec<Vec<f64>> = SIGMAS
            .iter()
            .map(|&s| direct_lowpass(&d, w, h, s))
            .collect();
        for k in 0..BANDS {
            sums[k] += lows[k]
                .iter()
                .zip(&lows[k + 1])
                .map(|(f, c)| (f - c).powi(2))
                .sum::<f64>();
        }
    }
    (0..BANDS)
        .map(|k| weights[k] * (sums[k] / (w * h) as f64).sqrt())
        .sum()
}

#[test]
fn bpmse_of_identical_images_is_zero() {
    let a = noise_image(40, 30, 1);
    let w = csf_weights(DEFAULT_PPD, DEFAULT_F0);
    assert_eq!(bpmse(&a, &a, &w, ColourMode::Rgb).expect("bpmse"), 0.0);
    let map = heatmap(&a, &a, &w, ColourMode::Rgb).expect("heatmap");
    assert!(map.data.iter().all(|&v| v == 0.0));
}

#[test]
fn heatmap_walk_gives_the_same_band_errors_and_the_mono_bands_are_the_luminance_ones() {
    let (a, b) = (noise_image(75, 41, 4), noise_image(75, 41, 5));
    let w = csf_weights(DEFAULT_PPD, DEFAULT_F0);
    for mode in [ColourMode::Rgb, ColourMode::Mono] {
        let (map, bands) = heatmap_and_band_errors(&a, &b, &w, mode).expect("heatmap");
        assert_eq!(bands, band_errors(&a, &b, mode).expect("bands"), "{mode:?}");
        assert_eq!(map, heatmap(&a, &b, &w, mode).expect("heatmap"), "{mode:?}");
    }
    // Mono from the channels' bands equals the direct definition on the luminance images.
    let luminance = |image: &Image| {
        let pixels = image
            .pixels
            .iter()
            .map(|&p| [strata::image_io::luminance(p); 3])
            .collect();
        Image::new(image.width, image.height, pixels)
    };
    let mono = bpmse(&a, &b, &w, ColourMode::Mono).expect("mono");
    // Three equal channels: the RGB Euclidean norm is √3 times the luminance band's.
    let direct = direct_bpmse(&luminance(&a), &luminance(&b), &w) / 3.0f64.sqrt();
    let rel = (mono - direct).abs() / direct;
    assert!(
        rel < 1e-6,
        "mono {mono} vs direct {direct}: relative {rel:e}"
    );
}

#[test]
fn bpmse_matches_direct_definition() {
    // 70×50 keeps the σ = 16 kernel (97 taps) wider than the image: edges matter; 261×90
    // has rows wider than every kernel and not a whole number of vector blocks.
    for (w, h, weights) in [
        (70, 50, csf_weights(DEFAULT_PPD, DEFAULT_F0)),
        (70, 50, [1.0, 0.5, 0.25, 2.0, 1.0, 3.0]),
        (261, 90, csf_weights(DEFAULT_PPD, DEFAULT_F0)),
    ] {
        let a = noise_image(w, h, 2);
        let b = noise_image(w, h, 3);
        let fast = bpmse(&a, &b, &weights, ColourMode::Rgb).expect("bpmse");
        let direct = direct_bpmse(&a, &b, &weights);
        let rel = (fast - direct).abs() / direct;
        assert!(
            rel < 1e-6,
            "fast {fast} vs direct {direct}: relative {rel:e}"
        );
    }
}

/// Response of the study's discrete, normalised Gaussian of σ to a cosine of frequency f.
fn lowpass_response(sigma: f64, f: f64) -> f64 {
    if sigma == 0.0 {
        return 1.0;
    }
    let r = (3.0 * sigma).ceil() as i64;
    let g: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = g.iter().sum();
    (-r..=r)
        .zip(&g)
        .map(|(i, w)| w / sum * (2.0 * std::f64::consts::PI * f * i as f64).cos())
        .sum()
}

fn band_response(k: usize, f: f64) -> f64 {
    (lowpass_response(SIGMAS[k], f) - lowpass_response(SIGMAS[k + 1], f)).abs()
}

fn cosine_band_errors(base: &Image, f: f64) -> [f64; BANDS] {
    let pattern = grey(base.width, base.height, |x, _| {
        0.05 * (2.0 * std::f64::consts::PI * f * x as f64).cos() as f32
    });
    let test = Image::new(
        base.width,
        base.height,
        base.pixels
            .iter()
            .zip(&pattern.pixels)
            .map(|(p, q)| [0, 1, 2].map(|c| p[c] + q[c]))
            .collect(),
    );
    band_errors(base, &test, ColourMode::Rgb).expect("bands").0
}

#[test]
fn band_limited_pattern_lands_in_its_band() {
    let base = noise_image(512, 32, 4);
    let frequencies: Vec<f64> = (1..=500).map(|i| i as f64 * 0.001).collect();
    for band in 1..BANDS {
        // The frequency where this band most exceeds every other band.
        let margin = |f: f64| {
            band_response(band, f)
                - (0..BANDS)
                    .filter(|&j| j != band)
                    .map(|j| band_response(j, f))
                    .fold(0.0, f64::max)
        };
        let f = frequencies
            .iter()
            .copied()
            .max_by(|&x, &y| margin(x).total_cmp(&margin(y)))
            .expect("f");
        assert!(margin(f) > 0.0, "band {band} never dominates");
        let errors = cosine_band_errors(&base, f);
        let loudest = (0..BANDS)
            .max_by(|&i, &j| errors[i].total_cmp(&errors[j]))
            .expect("bands");
        assert_eq!(
            loudest, band,
            "a cosine of {f:.3} cycles/px; FRMSE per band {errors:?}"
        );
    }
    // With the study's discrete kernels the finest band (σ 0 → ½) never dominates: LP(½)
    // keeps 57 % of a Nyquist pattern. It still responds most to the finest pattern.
    let at_nyquist = cosine_band_errors(&base, 0.5)[0];
    let coarser = cosine_band_errors(&base, 0.25)[0];
    assert!(
        at_nyquist > 2.0 * coarser,
        "band 1: {at_nyquist} at Nyquist vs {coarser} at ¼"
    );
}

/// SSIM by explicit windows (2-D Gaussian, clamp-to-edge), in f64.
fn direct_ssim(x: &[f64], y: &[f64], w: usize, h: usize) -> f64 {
    let (c1, c2) = (0.01f64.powi(2), 0.03f64.powi(2));
    let r = 5i64;
    let g: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * 1.5 * 1.5)).exp())
        .collect();
    let gs: f64 = g.iter().sum();
    let mut total = 0.0;
    for py in 0..h as i64 {
        for px in 0..w as i64 {
            let (mut mx, mut my, mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for j in -r..=r {
                for i in -r..=r {
                    let wgt = g[(i + r) as usize] * g[(j + r) as usize] / (gs * gs);
                    let sx = (px + i).clamp(0, w as i64 - 1) as usize;
                    let sy = (py + j).clamp(0, h as i64 - 1) as usize;
                    let (a, b) = (x[sy * w + sx], y[sy * w + sx]);
                    mx += wgt * a;
                    my += wgt * b;
                    xx += wgt * a * a;
                    yy += wgt * b * b;
                    xy += wgt * a * b;
                }
            }
            let (vx, vy, cov) = (xx - mx * mx, yy - my * my, xy - mx * my);
            total += (2.0 * mx * my + c1) * (2.0 * cov + c2)
                / ((mx * mx + my * my + c1) * (vx + vy + c2));
        }
    }
    total / (w * h) as f64
}

#[test]
fn ssim_matches_a_direct_windowed_implementation() {
    let a = noise_image(24, 20, 5);
    let b = grey(24, 20, |x, y| ((x * 7 + y * 3) % 11) as f32 / 11.0);
    let la = ssim::display_luminance(&a);
    let lb = ssim::display_luminance(&b);
    let to64 =
        |p: &strata::metrics::blur::Plane| p.data.iter().map(|&v| v as f64).collect::<Vec<_>>();
    let direct = direct_ssim(&to64(&la), &to64(&lb), 24, 20);
    let ours = ssim::ssim(&a, &b).expect("ssim");
    assert!(
        (ours - direct).abs() < 1e-5,
        "ssim {ours} vs direct {direct}"
    );
}

#[test]
fn ssim_family_closed_forms() {
    let a = noise_image(64, 64, 6);
    assert!((ssim::ssim(&a, &a).expect("ssim") - 1.0).abs() < 1e-6);
    assert!((ssim::ms_ssim(&a, &a).expect("ms-ssim") - 1.0).abs() < 1e-6);
    assert!((ssim::mssim(&a, &a).expect("mssim") - 1.0).abs() < 1e-6);
    // Two constant images: cs = 1 and SSIM = (2ab + C1) / (a² + b² + C1) on display values.
    let (la, lb) = (0.2f32, 0.6f32);
    let ca = grey(32, 32, |_, _| strata::image_io::srgb_to_linear(la));
    let cb = grey(32, 32, |_, _| strata::image_io::srgb_to_linear(lb));
    let c1 = 0.01f64 * 0.01;
    let (a64, b64) = (la as f64, lb as f64);
    let want = (2.0 * a64 * b64 + c1) / (a64 * a64 + b64 * b64 + c1);
    let got = ssim::ssim(&ca, &cb).expect("ssim");
    assert!(
        (got - want).abs() < 1e-4,
        "constant-image SSIM {got}, closed form {want}"
    );
    // Noise lowers every member of the family.
    let b = noise_image(64, 64, 7);
    assert!(ssim::ms_ssim(&a, &b).expect("ms-ssim") < 0.9);
    assert!(ssim::ms_ssim(&noise_image(16, 16, 1), &noise_image(16, 16, 1)).is_err());
}

#[test]
fn psqnr_of_an_image_against_its_own_quantisation_is_the_study_value() {
    // sRGB values spread evenly over the 8-bit codes: quantisation error is uniform in ±½.
    let mut rng = Pcg32::new(8, 2);
    let img = Image::new(
        256,
        256,
        (0..256 * 256)
            .map(|_| [0, 1, 2].map(|_| strata::image_io::srgb_to_linear(rng.next_f64() as f32)))
            .collect(),
    );
    let want = theoretical_psqnr(8);
    assert!((want - 58.9226).abs() < 1e-3, "10·log10(780300) = {want}");
    let got = quantisation_psnr(&img);
    assert!(
        (got - want).abs() < 0.1,
        "quantisation PSNR {got} dB vs {want} dB"
    );
    assert!(psqnr(&img, &img).expect("psqnr").is_infinite());
}

#[test]
fn flip_of_identical_images_is_zero_and_grows_with_error() {
    let a = noise_image(48, 48, 9);
    assert_eq!(flip::flip(&a, &a).expect("flip"), 0.0);
    let b = noise_image(48, 48, 10);
    assert!(flip::flip(&a, &b).expect("flip") > 0.1);
}

/// The error map of NVIDIA's reference implementation (C++, through `nv-flip`).
fn reference_flip_map(a: &Image, b: &Image) -> Vec<f32> {
    let encode = |image: &Image| {
        let bytes = strata::image_io::to_srgb8(&image.pixels);
        nv_flip::FlipImageRgb8::with_data(image.width, image.height, &bytes)
    };
    nv_flip::flip(encode(a), encode(b), nv_flip::DEFAULT_PIXELS_PER_DEGREE).to_vec()
}

#[test]
fn flip_equals_nvidias_reference_implementation() {
    // Noise against noise, a smooth image against a blurred and shifted copy (small errors,
    // where the feature term matters), images narrower than the filters, odd sizes.
    let smooth = |w, h, shift: f32| {
        Image::new(
            w,
            h,
            (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f32 + shift, (i / w) as f32);
                    [
                        0.5 + 0.5 * (x * 0.11).sin() * (y * 0.07).cos(),
                        ((x + y) / (w + h) as f32).clamp(0.0, 1.0),
                        if (x as u32 / 9 + y as u32 / 7).is_multiple_of(2) {
                            0.9
                        } else {
                            0.05
                        },
                    ]
                })
                .collect(),
        )
    };
    for (w, h) in [(131, 77), (7, 5), (1, 1), (300, 41)] {
        let pairs = [
            (noise_image(w, h, 11), noise_image(w, h, 12)),
            (smooth(w, h, 0.0), smooth(w, h, 0.6)),
        ];
        for (a, b) in pairs {
            let ours = flip::flip_map(&a, &b).expect("flip");
            let theirs = reference_flip_map(&a, &b);
            assert_eq!(ours.len(), theirs.len());
            let worst = ours
                .iter()
                .zip(&theirs)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0f32, f32::max);
            assert!(worst == 0.0, "{w}×{h}: largest difference {worst:e}");
        }
    }
}

#[test]
fn dithering_keeps_levels_and_mean() {
    let ramp = grey(128, 64, |x, _| x as f32 / 127.0);
    for method in [DitherMethod::Ostromoukhov, DitherMethod::FloydSteinberg] {
        for levels in [2u32, 5, 17] {
            let d = dither(&ramp, levels, method, 1);
            let step = 1.0 / (levels - 1) as f32;
            for p in &d.pixels {
                let k = p[0] / step;
                assert!(
                    (k - k.round()).abs() < 1e-4,
                    "{method:?}: {} is not one of {levels} levels",
                    p[0]
                );
            }
            // Error diffusion preserves local means: column means follow the ramp.
            for x in (8..120).step_by(16) {
                let mean: f32 = (0..64)
                    .map(|y| d.pixels[(y * 128 + x) as usize][0])
                    .sum::<f32>()
                    / 64.0;
                let want = x as f32 / 127.0;
                assert!(
                    (mean - want).abs() < 0.08,
                    "{method:?} {levels} levels, column {x}: {mean} vs {want}"
                );
            }
        }
    }
}
