//! Renders checked against images known in closed form: a moving edge is a linear ramp, a
//! defocused quad is a rectangle convolved with the circle-of-confusion disk.

mod common;

use common::*;
use strata::{SamplerKind, Scene};

/// Scene 1 at time t has the billboard's left edge at raster x = t·width, so pixel column
/// px is covered for a fraction (px + ½) / width of the shutter.
fn ramp(width: u32, height: u32) -> Vec<[f32; 3]> {
    (0..width * height)
        .map(|i| [((i % width) as f32 + 0.5) / width as f32; 3])
        .collect()
}

#[test]
fn moving_edge_gives_a_linear_ramp() {
    let scene = scene("01-billboard-motion");
    let [w, h] = [128, 96];
    let image = render_gpu(&scene, &settings(SamplerKind::Stratified, 64, [w, h]));
    let expected = ramp(w, h);
    // Stratified t: only the strata the moving edge passes during the pixel's x extent
    // (1/128 of the shutter, half a stratum) can be partly covered.
    let worst = max_abs_diff(&image.pixels, &expected);
    assert!(worst <= 1.5 / 64.0, "worst pixel off the ramp by {worst}");
    // A least-squares line through all pixels has the ramp's slope and intercept.
    let n = (w * h) as f64;
    let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
    for (i, p) in image.pixels.iter().enumerate() {
        let x = (i as u32 % w) as f64 + 0.5;
        let y = p[0] as f64;
        sx += x;
        sy += y;
        sxx += x * x;
        sxy += x * y;
    }
    let slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    let intercept = (sy - slope * sx) / n;
    assert!(
        (slope * w as f64 - 1.0).abs() < 0.005,
        "ramp slope {slope}, want 1/{w}"
    );
    assert!(intercept.abs() < 2e-3, "ramp intercept {intercept}, want 0");
}

#[test]
fn sixteen_thousand_spp_in_bounded_chunks_converges_to_the_ramp() {
    let scene = scene("01-billboard-motion");
    let [w, h] = [16, 12];
    let s = settings(SamplerKind::Stratified, 16384, [w, h]);
    let image = render_gpu(&scene, &s);
    assert!(
        image.stats.chunks >= 64,
        "16384 spp ran in {} chunks",
        image.stats.chunks
    );
    // Padded stratification pairs t with x at random, so the edge position within the pixel
    // still adds noise: about 1e-3 RMS at 16384 spp (random sampling: 3.5e-3).
    let expected = ramp(w, h);
    let error = rmse(&image.pixels, &expected);
    assert!(error < 2e-3, "16384-spp reference RMSE to the ramp {error}");
    let cpu = render_cpu(&scene, &s);
    let diff = max_abs_diff(&image.pixels, &cpu.pixels);
    assert!(
        diff < 1e-5,
        "GPU chunked accumulation differs from the CPU oracle by {diff}"
    );
}

/// Scene 3 with a larger lens so the circle of confusion spans several pixels at 64×48.
fn defocused_quad() -> Scene {
    let text = std::fs::read_to_string(format!(
        "{}/scenes/03-billboard-defocus.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("scene 3");
    let text = text
        .replace("aperture = 0.1", "aperture = 0.5")
        .replace("resolution = [1024, 768]", "resolution = [64, 48]");
    Scene::from_toml("defocused-quad", &text).expect("valid scene")
}

/// Area of the disk of radius r centred at (cx, cy) inside [x0, x1] × [y0, y1], by
/// midpoint integration of the disk's vertical chords.
fn disk_rect_overlap(cx: f64, cy: f64, r: f64, rect: [f64; 4]) -> f64 {
    const STEPS: usize = 256;
    let [x0, y0, x1, y1] = rect;
    let a = (cx - r).max(x0);
    let b = (cx + r).min(x1);
    if a >= b {
        return 0.0;
    }
    let dx = (b - a) / STEPS as f64;
    (0..STEPS)
        .map(|i| {
            let x = a + (i as f64 + 0.5) * dx;
            let half = (r * r - (x - cx).powi(2)).max(0.0).sqrt();
            ((cy + half).min(y1) - (cy - half).max(y0)).max(0.0) * dx
        })
        .sum()
}

/// The rectangle convolved with the disk, box-filtered over each pixel (8×8 midpoints).
fn analytic_defocus(scene: &Scene) -> Vec<[f32; 3]> {
    let frame = scene.geometry(None).expect("geometry");
    let cam = frame.camera;
    let fpp = cam.film_per_pixel as f64;
    let z = 5.0; // the billboard's depth: camera at z = 5 looking at the origin
    let radius = cam.aperture as f64 * (1.0 / z - 1.0 / cam.focal_distance as f64).abs() / fpp;
    let (hw, hh) = (cam.half_width as f64, cam.half_height as f64);
    let rect = [
        hw - 1.0 / z / fpp,
        hh - 0.75 / z / fpp,
        hw + 1.0 / z / fpp,
        hh + 0.75 / z / fpp,
    ];
    let disk = std::f64::consts::PI * radius * radius;
    (0..cam.width * cam.height)
        .map(|i| {
            let (px, py) = ((i % cam.width) as f64, (i / cam.width) as f64);
            let mut sum = 0.0;
            for sy in 0..8 {
                for sx in 0..8 {
                    let x = px + (sx as f64 + 0.5) / 8.0;
                    let y = py + (sy as f64 + 0.5) / 8.0;
                    sum += disk_rect_overlap(x, y, radius, rect) / disk;
                }
            }
            [(sum / 64.0) as f32; 3]
        })
        .collect()
}

#[test]
fn defocused_quad_converges_to_rectangle_convolved_with_disk() {
    let scene = defocused_quad();
    let expected = analytic_defocus(&scene);
    let [w, h] = scene.resolution();
    let error = |sampler, spp| -> f64 {
        let seeds = [1, 2, 3, 4];
        let sum: f64 = seeds
            .iter()
            .map(|&seed| {
                let mut s = settings(sampler, spp, [w, h]);
                s.seed = seed;
                rmse(&render_gpu(&scene, &s).pixels, &expected).powi(2)
            })
            .sum();
        (sum / seeds.len() as f64).sqrt()
    };
    let (e4, e16, e64) = (
        error(SamplerKind::Random, 4),
        error(SamplerKind::Random, 16),
        error(SamplerKind::Random, 64),
    );
    eprintln!("defocused quad, random RMSE at 4/16/64 spp: {e4:.5} {e16:.5} {e64:.5}");
    // Monte Carlo: RMSE ∝ 1/√spp, so each 4× in spp halves it.
    for (lo, hi, ratio) in [(4, 16, e4 / e16), (16, 64, e16 / e64)] {
        assert!(
            (1.7..2.35).contains(&ratio),
            "random RMSE {lo}→{hi} spp fell by {ratio:.3}, not ≈ 2 (errors {e4:.5} {e16:.5} {e64:.5})"
        );
    }
    // A 1024-spp render sits on the analytic image, and stratification beats random.
    let reference = render_gpu(&scene, &settings(SamplerKind::Stratified, 1024, [w, h]));
    let close = rmse(&reference.pixels, &expected);
    assert!(
        close < 3e-3,
        "1024-spp stratified RMSE to the analytic image {close}"
    );
    let bias: f64 = reference
        .pixels
        .iter()
        .zip(&expected)
        .map(|(p, q)| (p[0] - q[0]) as f64)
        .sum::<f64>()
        / expected.len() as f64;
    assert!(
        bias.abs() < 5e-4,
        "mean difference to the analytic image {bias}"
    );
    let stratified = error(SamplerKind::Stratified, 64);
    eprintln!("1024-spp stratified RMSE {close:.5}; 64-spp stratified {stratified:.5}");
    assert!(
        stratified < e64,
        "stratified {stratified} vs random {e64} at 64 spp"
    );
}

#[test]
fn half_open_shutter_exposes_half_the_motion() {
    let text = std::fs::read_to_string(format!(
        "{}/scenes/01-billboard-motion.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("scene 1");
    let text = text.replace("aperture = 0.0", "aperture = 0.0\nshutter = [0.0, 0.5]");
    let scene = Scene::from_toml("half-shutter", &text).expect("valid scene");
    let [w, h] = [128u32, 96u32];
    let image = render_gpu(&scene, &settings(SamplerKind::Stratified, 64, [w, h]));
    // The edge now stops at mid-screen: coverage min(1, 2x / width).
    let expected: Vec<[f32; 3]> = (0..w * h)
        .map(|i| [(2.0 * ((i % w) as f32 + 0.5) / w as f32).min(1.0); 3])
        .collect();
    let worst = max_abs_diff(&image.pixels, &expected);
    assert!(worst <= 2.5 / 64.0, "half-shutter image off by {worst}");
    assert!(rmse(&image.pixels, &expected) < 0.01);
}
