//! Error-diffusion dithering references (study §6.5): a high-quality reference dithered to
//! n + 1 grey levels looks like a render at n spp, so the two can be compared by metrics.
//!
//! Ostromoukhov's variable-coefficient error diffusion (SIGGRAPH 2001) in serpentine order,
//! and Floyd–Steinberg. Dithering to more than two levels bands like stratified sampling;
//! as in the study, noise of amplitude d/3 (d the level spacing) is added first, except to
//! pixels that are exactly black or white.

use crate::image_io::Image;
use crate::sampling::Pcg32;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DitherMethod {
    Ostromoukhov,
    FloydSteinberg,
}

/// Ostromoukhov's coefficients (right, down-left, down) for input levels 0…127 of the
/// position between two output levels; levels 128…255 mirror them. From the paper's table.
#[rustfmt::skip]
const OSTROMOUKHOV: [[u16; 3]; 128] = [
    [13, 0, 5], [13, 0, 5], [21, 0, 10], [7, 0, 4], [8, 0, 5], [47, 3, 28],
    [23, 3, 13], [15, 3, 8], [22, 6, 11], [43, 15, 20], [7, 3, 3], [501, 224, 211],
    [249, 116, 103], [165, 80, 67], [123, 62, 49], [489, 256, 191], [81, 44, 31], [483, 272, 181],
    [60, 35, 22], [53, 32, 19], [237, 148, 83], [471, 304, 161], [3, 2, 1], [481, 314, 185],
    [354, 226, 155], [1389, 866, 685], [227, 138, 125], [267, 158, 163], [327, 188, 220], [61, 34, 45],
    [627, 338, 505], [1227, 638, 1075], [20, 10, 19], [1937, 1000, 1767], [977, 520, 855], [657, 360, 551],
    [71, 40, 57], [2005, 1160, 1539], [337, 200, 247], [2039, 1240, 1425], [257, 160, 171], [691, 440, 437],
    [1045, 680, 627], [301, 200, 171], [177, 120, 95], [2141, 1480, 1083], [1079, 760, 513], [725, 520, 323],
    [137, 100, 57], [2209, 1640, 855], [53, 40, 19], [2243, 1720, 741], [565, 440, 171], [759, 600, 209],
    [1147, 920, 285], [2311, 1880, 513], [97, 80, 19], [335, 280, 57], [1181, 1000, 171], [793, 680, 95],
    [599, 520, 57], [2413, 2120, 171], [405, 360, 19], [2447, 2200, 57], [11, 10, 0], [158, 151, 3],
    [178, 179, 7], [1030, 1091, 63], [248, 277, 21], [318, 375, 35], [458, 571, 63], [878, 1159, 147],
    [5, 7, 1], [172, 181, 37], [97, 76, 22], [72, 41, 17], [119, 47, 29], [4, 1, 1],
    [4, 1, 1], [4, 1, 1], [4, 1, 1], [4, 1, 1], [4, 1, 1], [4, 1, 1],
    [4, 1, 1], [4, 1, 1], [65, 18, 17], [95, 29, 26], [185, 62, 53], [30, 11, 9],
    [35, 14, 11], [85, 37, 28], [55, 26, 19], [80, 41, 29], [155, 86, 59], [5, 3, 2],
    [5, 3, 2], [5, 3, 2], [5, 3, 2], [5, 3, 2], [5, 3, 2], [5, 3, 2],
    [5, 3, 2], [5, 3, 2], [5, 3, 2], [5, 3, 2], [5, 3, 2], [5, 3, 2],
    [305, 176, 119], [155, 86, 59], [105, 56, 39], [80, 41, 29], [65, 32, 23], [55, 26, 19],
    [335, 152, 113], [85, 37, 28], [115, 48, 37], [35, 14, 11], [355, 136, 109], [30, 11, 9],
    [365, 128, 107], [185, 62, 53], [25, 8, 7], [95, 29, 26], [385, 112, 103], [65, 18, 17],
    [395, 104, 101], [4, 1, 1],
];

/// Weights (right, down-left, down, down-right) for a pixel whose position between its two
/// nearest output levels is `frac` in [0, 1].
fn weights(method: DitherMethod, frac: f32) -> [f32; 4] {
    match method {
        DitherMethod::FloydSteinberg => [7.0 / 16.0, 3.0 / 16.0, 5.0 / 16.0, 1.0 / 16.0],
        DitherMethod::Ostromoukhov => {
            // The kernel is chosen from the value rounded to 8 bits (study §6.5).
            let mut i = (frac * 255.0).round().clamp(0.0, 255.0) as usize;
            if i > 127 {
                i = 255 - i;
            }
            let [r, dl, d] = OSTROMOUKHOV[i].map(f32::from);
            let sum = r + dl + d;
            [r / sum, dl / sum, d / sum, 0.0]
        }
    }
}

/// Dithers one plane in place to `levels` evenly spaced values in [0, 1].
fn dither_plane(
    plane: &mut [f32],
    width: usize,
    height: usize,
    levels: u32,
    method: DitherMethod,
    rng: &mut Pcg32,
) {
    let steps = (levels - 1) as f32;
    let d = 1.0 / steps;
    if levels > 2 {
        for v in plane.iter_mut() {
            if *v > 0.0 && *v < 1.0 {
                *v += d / 3.0 * (2.0 * rng.next_f64() as f32 - 1.0);
            }
        }
    }
    for y in 0..height {
        let reverse = y % 2 == 1;
        for step in 0..width {
            let x = if reverse { width - 1 - step } else { step };
            let i = y * width + x;
            // The value with diffused error may leave [0, 1]; the error kept is the full one.
            let v = plane[i];
            let scaled = v.clamp(0.0, 1.0) * steps;
            let q = scaled.round() / steps;
            let frac = scaled - scaled.floor();
            plane[i] = q;
            let error = v - q;
            let [right, down_left, down, down_right] = weights(method, frac);
            let forward = |dx: isize| -> Option<usize> {
                let nx = x as isize + if reverse { -dx } else { dx };
                (nx >= 0 && (nx as usize) < width).then_some(nx as usize)
            };
            if let Some(nx) = forward(1) {
                plane[y * width + nx] += error * right;
            }
            if y + 1 < height {
                let below = (y + 1) * width;
                if let Some(nx) = forward(-1) {
                    plane[below + nx] += error * down_left;
                }
                plane[below + x] += error * down;
                if let Some(nx) = forward(1) {
                    plane[below + nx] += error * down_right;
                }
            }
        }
    }
}

/// Dithers each channel of `image` to `levels` grey levels (n spp ↔ n + 1 levels).
pub fn dither(image: &Image, levels: u32, method: DitherMethod, seed: u64) -> Image {
    assert!(levels >= 2, "at least two levels");
    let (w, h) = (image.width as usize, image.height as usize);
    let mut rng = Pcg32::new(seed, 0xd17e);
    let mut channels: Vec<Vec<f32>> = (0..3).map(|c| image.channel(c)).collect();
    for plane in &mut channels {
        dither_plane(plane, w, h, levels, method, &mut rng);
    }
    let pixels = (0..w * h)
        .map(|i| [channels[0][i], channels[1][i], channels[2][i]])
        .collect();
    Image::new(image.width, image.height, pixels)
}

/// Swaps rows and columns (the study dithers horizontal gradients transposed).
pub fn transpose(image: &Image) -> Image {
    let (w, h) = (image.width as usize, image.height as usize);
    let pixels = (0..w * h)
        .map(|i| {
            let (x, y) = (i % h, i / h);
            image.pixels[x * w + y]
        })
        .collect();
    Image::new(image.height, image.width, pixels)
}
