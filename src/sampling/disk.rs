//! Concentric square-to-disk map (Shirley & Chiu 1997), study §3.8.
//!
//! Area-preserving and continuous, so stratification of (u, v) carries over to the lens.

use std::f64::consts::FRAC_PI_4;

/// Maps (u, v) in [0, 1)² to the unit disk.
pub fn concentric_disk(u: f64, v: f64) -> [f64; 2] {
    let a = 2.0 * u - 1.0;
    let b = 2.0 * v - 1.0;
    if a == 0.0 && b == 0.0 {
        return [0.0, 0.0];
    }
    let (r, phi) = if a.abs() > b.abs() {
        (a, FRAC_PI_4 * (b / a))
    } else {
        (b, 2.0 * FRAC_PI_4 - FRAC_PI_4 * (a / b))
    };
    [r * phi.cos(), r * phi.sin()]
}

/// π/4 in 2.30 fixed point.
const QUARTER_PI_Q30: u32 = 843_314_857;
const ONE_Q30: u32 = 1 << 30;

/// ⌊a·b / 2³⁰⌋ for a, b ≤ 2³⁰. The shader computes the same floor from 16-bit limbs.
fn mul_q30(a: u32, b: u32) -> u32 {
    ((a as u64 * b as u64) >> 30) as u32
}

/// ⌊n·2²⁸ / d⌋ for n ≤ d < 2²⁵: long division, 7 bits a step (as the shader does).
fn ratio_q28(n: u32, d: u32) -> u32 {
    ((n as u64) << 28).div_euclid(d as u64) as u32
}

/// cos and sin of θ = π/4 · x for x = `x_q28` / 2²⁸ in [0, 1], in 2.30 fixed point: Taylor
/// series to θ¹⁰ and θ¹¹ in Horner form (truncation below 2.5·10⁻⁸ at θ = π/4).
fn cos_sin_q30(x_q28: u32) -> [u32; 2] {
    let theta = mul_q30(QUARTER_PI_Q30, x_q28 << 2);
    let t2 = mul_q30(theta, theta);
    let horner = |divisors: [u32; 5]| {
        divisors
            .iter()
            .fold(ONE_Q30, |y, &d| ONE_Q30 - mul_q30(t2 / d, y))
    };
    let cos = horner([90, 56, 30, 12, 2]);
    let sin = mul_q30(theta, horner([110, 72, 42, 20, 6]));
    [cos, sin]
}

/// A 2.30 value in [0, 1] rounded to 24 bits: an f32 that every device computes exactly.
fn q30_to_f32(v: u32) -> f32 {
    ((v + 32) >> 6) as f32 * (1.0 / 16_777_216.0)
}

/// The concentric map of (u, v) = (`hu` ≫ 8, `hv` ≫ 8) / 2²⁴, the top 24 bits of two hash
/// values, in integer arithmetic: every step is exact or an integer floor, and the last one
/// is a single f32 product of two exactly representable values, so the GPU (whose sin, cos
/// and division may differ in the last bits) and the CPU give bit-identical lens points.
/// Mirrored by `concentric_disk_bits` in `shaders/common.wgsl`.
pub fn concentric_disk_bits(hu: u32, hv: u32) -> [f32; 2] {
    let a = 2 * (hu >> 8) as i32 - (1 << 24);
    let b = 2 * (hv >> 8) as i32 - (1 << 24);
    if a == 0 && b == 0 {
        return [0.0, 0.0];
    }
    let scale = 1.0 / 16_777_216.0;
    let (ua, ub) = (a.unsigned_abs(), b.unsigned_abs());
    // The sign of the ratio b/a (or a/b), which the sine takes.
    let negative = (a < 0) != (b < 0);
    if ua > ub {
        // r = a, φ = π/4 · b/a.
        let [c, s] = cos_sin_q30(ratio_q28(ub, ua)).map(q30_to_f32);
        let r = a as f32 * scale;
        [r * c, r * if negative { -s } else { s }]
    } else {
        // r = b, φ = π/2 − π/4 · a/b: cos φ = sin(π/4 · a/b), sin φ = cos(π/4 · a/b).
        let [c, s] = cos_sin_q30(ratio_q28(ua, ub)).map(q30_to_f32);
        let r = b as f32 * scale;
        [r * if negative { -s } else { s }, r * c]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shader's long-division step (`div_step_q7` in shaders/common.wgsl): an f32
    /// quotient, here `ulps` off the correctly rounded one, corrected in integers.
    fn shader_div_step(num: u32, d: u32, ulps: i64) -> (u32, u32) {
        let f = num as f32 / d as f32;
        let f = f32::from_bits((f.to_bits() as i64 + ulps).max(0) as u32);
        let mut q = f as u32;
        // The shader's u32 products wrap; the argument says they never need to.
        if q.checked_mul(d).expect("q·d fits u32") > num {
            q -= 1;
        }
        let mut r = num - q * d;
        if r >= d {
            q += 1;
            r -= d;
        }
        (q, r)
    }

    fn shader_ratio_q28(n: u32, d: u32, ulps: i64) -> u32 {
        let q = (n >= d) as u32;
        let (mut q, mut r) = (q, n - q * d);
        for _ in 0..4 {
            let (step, rest) = shader_div_step(r << 7, d, ulps);
            (q, r) = ((q << 7) | step, rest);
        }
        q
    }

    /// The shader's ratio (f32 quotients corrected in integers, since CPU Vulkan divides
    /// integers lane by lane) equals the exact u64 quotient, also when the f32 division is up
    /// to 3 ulps off (Vulkan allows 2.5): at the ends of the range, near every kind of
    /// remainder boundary, and on 200 000 pseudo-random pairs.
    #[test]
    fn shader_ratio_steps_equal_the_exact_quotient() {
        let mut pairs = Vec::new();
        for d in [
            1u32,
            2,
            3,
            7,
            127,
            128,
            129,
            255,
            65_537,
            1 << 24,
            (1 << 25) - 1,
        ] {
            for n in [0, 1, d / 3, d / 2, d.saturating_sub(1), d] {
                pairs.push((n.min(d), d));
            }
        }
        let mut x = 0x2545_f491_u32;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            let d = 1 + (x >> 7) % ((1 << 25) - 1);
            let n = x.rotate_left(11) % (d + 1);
            pairs.push((n, d));
        }
        for (n, d) in pairs {
            for ulps in -3..=3 {
                assert_eq!(
                    shader_ratio_q28(n, d, ulps),
                    ratio_q28(n, d),
                    "n {n}, d {d}, f32 quotient {ulps} ulps off"
                );
            }
        }
    }

    #[test]
    fn fixed_point_map_is_the_concentric_map_to_f32_precision() {
        let mut worst = 0.0f64;
        for i in 0..4096u32 {
            let hu = i.wrapping_mul(0x9e37_79b9);
            let hv = i.wrapping_mul(0x85eb_ca6b) ^ 0x5bd1_e995;
            let u = (hu >> 8) as f64 / 16_777_216.0;
            let v = (hv >> 8) as f64 / 16_777_216.0;
            let exact = concentric_disk(u, v);
            let fixed = concentric_disk_bits(hu, hv);
            for k in 0..2 {
                worst = worst.max((exact[k] - fixed[k] as f64).abs());
            }
        }
        assert!(worst < 2.5e-7, "largest difference {worst}");
    }

    #[test]
    fn fixed_point_map_handles_the_centre_and_the_diagonals() {
        let half = 1u32 << 31;
        assert_eq!(concentric_disk_bits(half, half), [0.0, 0.0]);
        // u = v = 0 is the corner (−1, −1): radius 1 at 225°.
        let [x, y] = concentric_disk_bits(0, 0);
        let expect = -std::f64::consts::FRAC_1_SQRT_2;
        assert!((x as f64 - expect).abs() < 1e-7 && (y as f64 - expect).abs() < 1e-7);
    }

    #[test]
    fn ratio_matches_seven_bit_long_division() {
        for (n, d) in [
            (0, 1),
            (1, 1),
            (3, 7),
            (16_777_215, 16_777_216),
            (12345, 16_000_000),
        ] {
            let mut q = n / d;
            let mut r = n % d;
            for _ in 0..4 {
                r <<= 7;
                q = (q << 7) | (r / d);
                r %= d;
            }
            assert_eq!(q, ratio_q28(n, d), "{n}/{d}");
        }
    }
}
