//! Counter-based hashing shared bit-for-bit with `shaders/common.wgsl`.
//!
//! pcg4d (Jarzynski & Olano 2020, "Hash Functions for GPU Rendering") turns
//! (pixel x, pixel y, sample index, seed) into four independent 32-bit values with integer
//! arithmetic only, so the GPU and the CPU oracle produce identical sample coordinates.

/// pcg4d; wrapping u32 arithmetic, identical to WGSL's `u32` ops.
pub fn pcg4d(v: [u32; 4]) -> [u32; 4] {
    let mut v = v.map(|x| x.wrapping_mul(1664525).wrapping_add(1013904223));
    mix(&mut v);
    for x in &mut v {
        *x ^= *x >> 16;
    }
    mix(&mut v);
    v
}

fn mix(v: &mut [u32; 4]) {
    v[0] = v[0].wrapping_add(v[1].wrapping_mul(v[3]));
    v[1] = v[1].wrapping_add(v[2].wrapping_mul(v[0]));
    v[2] = v[2].wrapping_add(v[0].wrapping_mul(v[1]));
    v[3] = v[3].wrapping_add(v[1].wrapping_mul(v[2]));
}

/// The top 24 bits as a float in [0, 1), exactly representable in f32.
pub fn unit_float(h: u32) -> f32 {
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Seeds the second hash of a sample, for dimensions 5 and 6 (golden-ratio constant).
pub const SECOND_HASH_KEY: u32 = 0x9e37_79b9;
