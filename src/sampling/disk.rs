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

/// ⌊a·b / 2³⁰⌋ for a, b ≤ 2³⁰. The shader computes the same floor from 16-bit limbs.
fn mul_q30(a: u32, b: u32) -> u32 {
    ((a as u64 * b as u64) >> 30) as u32
}

/// ⌊n·2²⁴ / d⌋ for n ≤ d ≤ 2²³, d > 0. The shader takes it from an f32 quotient that it
/// corrects exactly in integers (`ratio_q24` in common.wgsl; tested below).
fn ratio_q24(n: u32, d: u32) -> u32 {
    (((n as u64) << 24) / d as u64) as u32
}

/// Minimax coefficients in 2.30 fixed point (Remez on s = x² in [0, 1]) of
/// cos(π/4 · x) ≈ C₀ − s(C₁ − s(C₂ − s·C₃)) and sin(π/4 · x) ≈ x(S₀ − s(S₁ − s(S₂ − s·S₃))):
/// within 2.8·10⁻⁸ of cos and 2.5·10⁻⁹ of sin on [0, 1], and every bracket stays positive,
/// so unsigned fixed point holds each step.
const COS_Q30: [u32; 4] = [1_073_741_794, 331_168_021, 17_018_717, 342_395];
const SIN_Q30: [u32; 4] = [843_314_854, 86_699_750, 2_673_625, 38_606];

/// cos and sin of π/4 · x for x = `x_q24` / 2²⁴ in [0, 1], in 2.30 fixed point.
fn cos_sin_q30(x_q24: u32) -> [u32; 2] {
    let x = x_q24 << 6;
    let s = mul_q30(x, x);
    let horner = |c: [u32; 4]| {
        c[..3]
            .iter()
            .rev()
            .fold(c[3], |y, &coefficient| coefficient - mul_q30(s, y))
    };
    [horner(COS_Q30), mul_q30(x, horner(SIN_Q30))]
}

/// A 2.30 value in [0, 1] rounded to 24 bits: an f32 that every device computes exactly.
fn q30_to_f32(v: u32) -> f32 {
    ((v + 32) >> 6) as f32 * (1.0 / 16_777_216.0)
}

/// The concentric map of (u, v) = (`hu` ≫ 8, `hv` ≫ 8) / 2²⁴, the top 24 bits of two hash
/// values, in integer arithmetic: every step is exact or an integer floor, and the last one
/// is a single f32 product of two exactly representable values, so the GPU (whose sin, cos
/// and division may differ in the last bits) and the CPU give bit-identical lens points,
/// within 6·10⁻⁸ of the exact map. Mirrored by `concentric_disk_bits` in
/// `shaders/common.wgsl`.
pub fn concentric_disk_bits(hu: u32, hv: u32) -> [f32; 2] {
    // 2u − 1 and 2v − 1 in units of 2⁻²³.
    let a = (hu >> 8) as i32 - (1 << 23);
    let b = (hv >> 8) as i32 - (1 << 23);
    if a == 0 && b == 0 {
        return [0.0, 0.0];
    }
    let scale = 1.0 / 8_388_608.0;
    let (ua, ub) = (a.unsigned_abs(), b.unsigned_abs());
    // The sign of the ratio b/a (or a/b), which the sine takes.
    let negative = (a < 0) != (b < 0);
    if ua > ub {
        // r = a, φ = π/4 · b/a.
        let [c, s] = cos_sin_q30(ratio_q24(ub, ua)).map(q30_to_f32);
        let r = a as f32 * scale;
        [r * c, r * if negative { -s } else { s }]
    } else {
        // r = b, φ = π/2 − π/4 · a/b: cos φ = sin(π/4 · a/b), sin φ = cos(π/4 · a/b).
        let [c, s] = cos_sin_q30(ratio_q24(ua, ub)).map(q30_to_f32);
        let r = b as f32 * scale;
        [r * if negative { -s } else { s }, r * c]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ONE_Q30: u32 = 1 << 30;

    /// The shader's ratio (`ratio_q24` in shaders/common.wgsl): an f32 quotient from a
    /// reciprocal, here `ulps` off the correctly rounded one, corrected in integers.
    fn shader_ratio_q24(n: u32, d: u32, ulps: i32) -> u32 {
        let inv = 1.0 / d.max(1) as f32;
        let inv = f32::from_bits(inv.to_bits().wrapping_add_signed(ulps));
        let mut q = (n as f32 * inv * 16_777_216.0) as u32;
        // The remainder is small, so its u32 value read as i32 is exact.
        let mut r = (n << 24).wrapping_sub(q.wrapping_mul(d)) as i32;
        let c = (r as f32 * inv).floor() as i32;
        q = q.wrapping_add_signed(c);
        r -= c * d as i32;
        if r < 0 {
            q -= 1;
            r += d as i32;
        }
        if r >= d as i32 {
            q += 1;
        }
        q
    }

    /// The shader's ratio equals the exact quotient, also when its reciprocal is up to 3
    /// ulps off (Vulkan allows 2.5 for a division): at the ends of the range, near every kind
    /// of remainder boundary, and on 200 000 pseudo-random pairs.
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
            1 << 22,
            (1 << 23) - 1,
            1 << 23,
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
            let d = 1 + (x >> 7) % (1 << 23);
            let n = x.rotate_left(11) % (d + 1);
            pairs.push((n, d));
        }
        for (n, d) in pairs {
            for ulps in -3..=3 {
                assert_eq!(
                    shader_ratio_q24(n, d, ulps),
                    ratio_q24(n, d),
                    "n {n}, d {d}, reciprocal {ulps} ulps off"
                );
            }
        }
    }

    /// With the fixed-point floors, cos stays within 3·10⁻⁸ and sin within 5·10⁻⁹ over the
    /// whole octant, and both in range.
    #[test]
    fn fixed_point_cos_and_sin_are_within_their_bounds() {
        let mut worst = [0.0f64; 2];
        for x in (0..=1u32 << 24).step_by(37).chain([1 << 24]) {
            let theta = std::f64::consts::FRAC_PI_4 * x as f64 / 16_777_216.0;
            let got = cos_sin_q30(x);
            assert!(got.iter().all(|&v| v <= ONE_Q30), "x {x}: {got:?}");
            for (k, exact) in [theta.cos(), theta.sin()].into_iter().enumerate() {
                worst[k] = worst[k].max((got[k] as f64 / ONE_Q30 as f64 - exact).abs());
            }
        }
        assert!(
            worst[0] < 3e-8 && worst[1] < 5e-9,
            "largest differences {worst:?}"
        );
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
        assert!(worst < 1.5e-7, "largest difference {worst}");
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
}
