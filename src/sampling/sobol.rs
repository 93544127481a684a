//! Sobol' generator matrices from Joe & Kuo's direction numbers (new-joe-kuo-6.21201, the
//! first dimensions), Owen scrambling by hashing (Laine & Karras 2011, Burley 2020), and the
//! radical inverse for Halton/Hammersley.

/// (degree s, coefficients a, initial m_1..m_s) for Sobol' dimensions 2…6; dimension 1 is
/// the van der Corput sequence.
const JOE_KUO: [(u32, u32, [u32; 4]); 5] = [
    (1, 0, [1, 0, 0, 0]),
    (2, 1, [1, 3, 0, 0]),
    (3, 1, [1, 3, 1, 0]),
    (3, 2, [1, 1, 1, 0]),
    (4, 1, [1, 1, 3, 3]),
];

/// Number of Sobol' dimensions available.
pub const SOBOL_DIMENSIONS: usize = JOE_KUO.len() + 1;

/// The 32 direction numbers v_1…v_32 of dimension `dim` (0-based), as 0.32 fixed point.
pub fn direction_numbers(dim: usize) -> [u32; 32] {
    let mut v = [0u32; 32];
    if dim == 0 {
        for (k, vk) in v.iter_mut().enumerate() {
            *vk = 1 << (31 - k);
        }
        return v;
    }
    let (s, a, m_init) = JOE_KUO[dim - 1];
    let s = s as usize;
    let mut m = [0u32; 32];
    m[..s].copy_from_slice(&m_init[..s]);
    for k in s..32 {
        // m_k = 2 a_1 m_{k−1} ⊕ 2² a_2 m_{k−2} ⊕ … ⊕ 2^s m_{k−s} ⊕ m_{k−s}
        let mut mk = m[k - s] ^ (m[k - s] << s);
        for j in 1..s {
            let bit = (a >> (s - 1 - j)) & 1;
            if bit == 1 {
                mk ^= m[k - j] << j;
            }
        }
        m[k] = mk;
    }
    for k in 0..32 {
        v[k] = m[k] << (31 - k);
    }
    v
}

/// Sobol' point `index` (natural order) in dimension `dim`, as 0.32 fixed point.
pub fn sobol_bits(index: u32, directions: &[u32; 32]) -> u32 {
    let mut x = 0;
    let mut i = index;
    let mut k = 0;
    while i != 0 {
        if i & 1 == 1 {
            x ^= directions[k];
        }
        i >>= 1;
        k += 1;
    }
    x
}

/// Gray-code order, as scipy's unscrambled `Sobol` draws its points.
pub fn gray(i: u32) -> u32 {
    i ^ (i >> 1)
}

/// Laine–Karras hash permutation: each bit of the result depends only on the same and
/// lower bits of the input, so applied to reversed bits it is an Owen (nested) scramble.
fn laine_karras(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Hash-based Owen scrambling of a 0.32 fixed-point value (Burley 2020): each bit is
/// flipped by a hash of the bits above it.
pub fn owen_scramble(x: u32, seed: u32) -> u32 {
    laine_karras(x.reverse_bits(), seed).reverse_bits()
}

/// A 32-bit hash for seeds (the lowbias32 finaliser).
pub fn hash_u32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// 0.32 fixed point to a float in [0, 1), keeping 24 bits (exact in f32).
pub fn bits_to_unit(x: u32) -> f64 {
    (x >> 8) as f64 / 16_777_216.0
}

/// Radical inverse of `i` in base `b` with the digit permutation `perm` (identity: plain).
pub fn radical_inverse(mut i: u64, base: u64, perm: Option<&[u8]>) -> f64 {
    let inv = 1.0 / base as f64;
    let (mut value, mut scale) = (0.0, inv);
    // Enough digits for double precision; permuted zero digits continue past the number.
    for _ in 0..(64.0 / (base as f64).log2()).ceil() as usize {
        let digit = (i % base) as usize;
        let d = perm.map_or(digit, |p| p[digit] as usize);
        value += d as f64 * scale;
        scale *= inv;
        i /= base;
        if i == 0 && perm.is_none() {
            break;
        }
    }
    value.min(1.0 - f64::EPSILON / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sobol_points_equal_scipy_reference() {
        // scipy.stats.qmc.Sobol(d=2, scramble=False).random(8)
        let want = [
            [0.0, 0.0],
            [0.5, 0.5],
            [0.75, 0.25],
            [0.25, 0.75],
            [0.375, 0.375],
            [0.875, 0.875],
            [0.625, 0.125],
            [0.125, 0.625],
        ];
        let d0 = direction_numbers(0);
        let d1 = direction_numbers(1);
        for (i, w) in want.iter().enumerate() {
            let g = gray(i as u32);
            let got = [sobol_bits(g, &d0), sobol_bits(g, &d1)].map(|b| b as f64 / 4294967296.0);
            assert_eq!(got, *w, "point {i}");
        }
    }

    #[test]
    fn direction_numbers_follow_the_joe_kuo_recurrence() {
        // new-joe-kuo-6.21201: dimension 3 has s = 2, a = 1, m = 1 3; the recurrence
        // m_k = 2·m_{k−1} ⊕ 4·m_{k−2} ⊕ m_{k−2} continues 3, 9, 29.
        let v = direction_numbers(2);
        let m: Vec<u32> = (0..5).map(|k| v[k] >> (31 - k)).collect();
        assert_eq!(m, vec![1, 3, 3, 9, 29]);
        // Dimension 2 (s = 1, a = 0, m = 1): m_k = 2·m_{k−1} ⊕ m_{k−1} → 1, 3, 5, 15, 17.
        let v = direction_numbers(1);
        let m: Vec<u32> = (0..5).map(|k| v[k] >> (31 - k)).collect();
        assert_eq!(m, vec![1, 3, 5, 15, 17]);
    }

    #[test]
    fn radical_inverse_base_two_and_three() {
        assert_eq!(radical_inverse(1, 2, None), 0.5);
        assert_eq!(radical_inverse(3, 2, None), 0.75);
        assert!((radical_inverse(5, 3, None) - (2.0 / 3.0 + 1.0 / 9.0)).abs() < 1e-15);
    }
}
